"""Dispatch over the kinds that are one BSDF (every kind but MIX), for one point of a
material row with colour c (RGB tuple). The row arrives as scalars (Row, read once from
the table record by row()) and the albedo tables E, Eavg, S as the only arrays: compiled
code that holds the record's 19 arrays pays their reference counts on every call, so only
the outermost functions hold it.

A material row reads its GGX alpha, metallic and transmission from the table, or, where
its material computes them per point (a node graph on those sockets), from the point's
`inputs`.

sample -> (ws, weight RGB, pdf, delta); eval_pdf -> (f RGB, pdf(wg -> ws), pdf(ws -> wg));
f_pdf -> (f RGB, pdf(wg -> ws)) (a Mix's leaves);
pdf(..., d) -> the delta part's pseudo-density when d, else the non-delta density."""
from collections import namedtuple

import numpy as np

from ..kernels import njit
from . import CONDUCTOR, DIELECTRIC, DIFFUSE, GLASS, IMPORTANCE, MIRROR, PRINCIPLED
from . import conductor, dielectric, diffuse, glass, mirror, principled
from .microfacet import ALPHA_DELTA
from .vec import runtime, scale

ZERO = (0.0, 0.0, 0.0)

# one material row's parameters (core.bsdfs.table.MaterialTable's columns), as scalars
Row = namedtuple("Row", "kind ior alpha metallic transmission specular tonly ms v1 coat coat_alpha coat_ior coat_tint")


@njit
def row(mt, k, inputs):
    """Row k's scalars; a row whose material reads them at the point (mt.point_inputs)
    takes roughness (GGX alpha = its square), metallic and transmission from `inputs`
    (float64 3-tuple), a rough lobe's alpha kept from the ideal one's range (the kind is
    fixed per material)."""
    kind = np.int64(mt.kind[k])
    alpha, met, tr = np.float64(mt.alpha[k]), np.float64(mt.metallic[k]), np.float64(mt.transmission[k])
    if mt.point_inputs[k]:
        a = inputs[0] * inputs[0]
        alpha = a if kind == PRINCIPLED else max(a, ALPHA_DELTA)
        met, tr = inputs[1], inputs[2]
    tint = mt.coat_tint[k]
    return Row(kind, np.float64(mt.ior[k]), alpha, met, tr, np.float64(mt.specular[k]), mt.transmission_only[k],
               mt.multiscatter[k], mt.principled_v1[k], np.float64(mt.coat[k]), np.float64(mt.coat_alpha[k]),
               np.float64(mt.coat_ior[k]), (np.float64(tint[0]), np.float64(tint[1]), np.float64(tint[2])))


@njit
def sample(r, E, Eavg, S, c, wg, ns, ng, u0, u1, u2, mode):
    kind = r.kind
    if kind == DIFFUSE:
        ws, w, p = diffuse.sample(c, wg, ns, ng, u0, u1)
        return ws, w, p, False
    if kind == CONDUCTOR:
        ws, w, p = conductor.sample(c, r.alpha, r.ms, E, Eavg, wg, ns, ng, u0, u1, mode)
        return ws, w, p, False
    if kind == DIELECTRIC:
        ws, w, p = dielectric.sample(c, r.ior, r.alpha, r.tonly, wg, ns, ng, u0, u1, u2, mode)
        return ws, w, p, False
    if kind == MIRROR:
        ws, w, p = mirror.sample(c, r.metallic, wg, ns, ng)
        return ws, w, p, True
    if kind == GLASS:
        ws, w, p = glass.sample(c, r.ior, r.tonly, wg, ns, ng, u2, mode)
        return ws, w, p, True
    if kind == PRINCIPLED:
        return principled.sample(r, E, Eavg, S, c, wg, ns, ng, u0, u1, u2, mode)
    return ZERO, ZERO, 0.0, False


@njit
def eval_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode):
    kind = r.kind
    if kind == DIFFUSE:
        return diffuse.eval_pdf(c, wg, ws, ns, ng)
    if kind == CONDUCTOR:
        return conductor.eval_pdf(c, r.alpha, r.ms, E, Eavg, wg, ws, ns, ng, mode)
    if kind == DIELECTRIC:
        return dielectric.eval_pdf(c, r.ior, r.alpha, r.tonly, wg, ws, ns, ng, mode)
    if kind == MIRROR:
        return ZERO, mirror.pdf(wg, ns), mirror.pdf(ws, ns)
    if kind == GLASS:
        return ZERO, glass.pdf(r.ior, r.tonly, wg, ws, ns, ng), glass.pdf(r.ior, r.tonly, ws, wg, ns, ng)
    if kind == PRINCIPLED:
        return principled.eval_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode)
    return ZERO, 0.0, 0.0


@njit
def f_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode):
    """The non-delta part of eval_pdf without the reverse density: (f RGB, pdf(wg -> ws))."""
    kind = r.kind
    if kind == PRINCIPLED:
        f, fwd, _, _ = principled.f_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode)
        return f, fwd
    if kind == MIRROR or kind == GLASS:
        return ZERO, 0.0
    if kind == DIELECTRIC:
        f, fwd = dielectric.f_pdf(r.ior, r.alpha, r.tonly, wg, ws, ns, ng, mode)
        return scale(c, f), fwd
    f, fwd, _ = eval_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode)   # diffuse, conductor: rev is cheap
    return f, fwd


@njit
def pdf(r, E, Eavg, S, c, wg, ws, ns, ng, d):
    kind = r.kind
    if kind == PRINCIPLED:
        return principled.pdf(r, E, Eavg, S, c, wg, ws, ns, ng, d)
    if kind == MIRROR:
        return mirror.pdf(wg, ns) if d else 0.0
    if kind == GLASS:
        return glass.pdf(r.ior, r.tonly, wg, ws, ns, ng) if d else 0.0
    if d:
        return 0.0
    if kind == DIFFUSE:
        return diffuse.pdf(wg, ws, ns, ng)
    if kind == CONDUCTOR:
        return conductor.pdf(r.alpha, wg, ws, ns, ng)
    if kind == DIELECTRIC:
        return dielectric.f_pdf(r.ior, r.alpha, r.tonly, wg, ws, ns, ng, runtime(IMPORTANCE))[1]
    return 0.0
