"""Dispatch over the kinds that are one BSDF (every kind but MIX), for one point of
material row k of the table record mt (core.bsdfs.table) with colour c (RGB tuple).

sample -> (ws, weight RGB, pdf, delta); eval_pdf -> (f RGB, pdf(wg -> ws), pdf(ws -> wg));
pdf(..., d) -> the delta part's pseudo-density when d, else the non-delta density."""
import numpy as np

from ..kernels import njit
from . import CONDUCTOR, DIELECTRIC, DIFFUSE, GLASS, IMPORTANCE, MIRROR, PRINCIPLED
from . import conductor, dielectric, diffuse, glass, mirror, principled
from .vec import runtime

ZERO = (0.0, 0.0, 0.0)


@njit
def sample(mt, k, c, wg, ns, ng, u0, u1, u2, mode):
    kind = mt.kind[k]
    if kind == DIFFUSE:
        ws, w, p = diffuse.sample(c, wg, ns, ng, u0, u1)
        return ws, w, p, False
    if kind == CONDUCTOR:
        ws, w, p = conductor.sample(c, np.float64(mt.alpha[k]), mt.multiscatter[k], mt.E, mt.Eavg, wg, ns, ng, u0, u1, mode)
        return ws, w, p, False
    if kind == DIELECTRIC:
        ws, w, p = dielectric.sample(c, np.float64(mt.ior[k]), np.float64(mt.alpha[k]), mt.transmission_only[k],
                                     wg, ns, ng, u0, u1, u2, mode)
        return ws, w, p, False
    if kind == MIRROR:
        ws, w, p = mirror.sample(c, np.float64(mt.metallic[k]), wg, ns, ng)
        return ws, w, p, True
    if kind == GLASS:
        ws, w, p = glass.sample(c, np.float64(mt.ior[k]), mt.transmission_only[k], wg, ns, ng, u2, mode)
        return ws, w, p, True
    if kind == PRINCIPLED:
        return principled.sample(mt, k, c, wg, ns, ng, u0, u1, u2, mode)
    return ZERO, ZERO, 0.0, False


@njit
def eval_pdf(mt, k, c, wg, ws, ns, ng, mode):
    kind = mt.kind[k]
    if kind == DIFFUSE:
        return diffuse.eval_pdf(c, wg, ws, ns, ng)
    if kind == CONDUCTOR:
        return conductor.eval_pdf(c, np.float64(mt.alpha[k]), mt.multiscatter[k], mt.E, mt.Eavg, wg, ws, ns, ng, mode)
    if kind == DIELECTRIC:
        return dielectric.eval_pdf(c, np.float64(mt.ior[k]), np.float64(mt.alpha[k]), mt.transmission_only[k],
                                   wg, ws, ns, ng, mode)
    if kind == MIRROR:
        return ZERO, mirror.pdf(wg, ns), mirror.pdf(ws, ns)
    if kind == GLASS:
        ior, tonly = np.float64(mt.ior[k]), mt.transmission_only[k]
        return ZERO, glass.pdf(ior, tonly, wg, ws, ns, ng), glass.pdf(ior, tonly, ws, wg, ns, ng)
    if kind == PRINCIPLED:
        return principled.eval_pdf(mt, k, c, wg, ws, ns, ng, mode)
    return ZERO, 0.0, 0.0


@njit
def pdf(mt, k, c, wg, ws, ns, ng, d):
    kind = mt.kind[k]
    if kind == PRINCIPLED:
        return principled.pdf(mt, k, c, wg, ws, ns, ng, d)
    if kind == MIRROR:
        return mirror.pdf(wg, ns) if d else 0.0
    if kind == GLASS:
        return glass.pdf(np.float64(mt.ior[k]), mt.transmission_only[k], wg, ws, ns, ng) if d else 0.0
    if d:
        return 0.0
    if kind == DIFFUSE:
        return diffuse.pdf(wg, ws, ns, ng)
    if kind == CONDUCTOR:
        return conductor.pdf(np.float64(mt.alpha[k]), wg, ws, ns, ng)
    if kind == DIELECTRIC:
        return dielectric.f_pdf(np.float64(mt.ior[k]), np.float64(mt.alpha[k]), mt.transmission_only[k], wg, ws, ns, ng, runtime(IMPORTANCE))[1]
    return 0.0
