"""BSDFs, one file each, one vectorised protocol.

Every BSDF module provides, over batches of surface points (rows), with `m` the rows'
material parameters (a BsdfParams):
  sample(wg, ns, ng, m, u, mode) -> (ws, weight, pdf, delta)
  evaluate(wg, ws, ns, ng, m, mode) -> f            (no cosine; 0 for delta lobes)
  pdf(wg, ws, ns, ng, m) -> density of sampling ws given wg
  eval_pdf(wg, ws, ns, ng, m, mode) -> (f, pdf(wg -> ws), pdf(ws -> wg))
                                     (what a connection needs, in one pass)
The functions of this module dispatch on m.kind with the same arguments, m first.
`wg` is the given direction (where the walk came from), `ws` the sampled one; both point
away from the surface. `mode` is RADIANCE on camera walks (wg looks towards the camera) and
IMPORTANCE on light walks (wg looks towards the light). `weight` = f |ws.ns| / pdf.
The reverse density is pdf() with the arguments swapped.

Delta lobes return, in place of the Dirac density, the pseudo-density
    P * (eta_sampled / eta_given) / |wg.ns|
with P the lobe's discrete probability. Used consistently on both sides of every MIS ratio
it makes the weights those of a vanishingly rough lobe (the refraction Jacobian included),
and any consistent choice keeps the weights a partition of unity.

The geometric-versus-shading normal correction for light paths is not a BSDF property and
lives in core.paths (Veach's adjoint factor)."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

RADIANCE = 0
IMPORTANCE = 1

from . import diffuse, glass, mirror  # noqa: E402  (they import the mode constants)

DIFFUSE, MIRROR, GLASS = 0, 1, 2


@dataclass
class BsdfParams:
    """Material parameters of a batch of surface points (one row each)."""
    kind: np.ndarray        # (n,) BSDF kind
    color: np.ndarray       # (n, 3) albedo / reflectance / tint
    ior: np.ndarray         # (n,) index of refraction inside the surface

    def take(self, idx) -> "BsdfParams":
        return BsdfParams(*(getattr(self, f.name)[idx] for f in fields(self)))

    def __len__(self) -> int:
        return len(self.kind)


MODULES = {DIFFUSE: diffuse, MIRROR: mirror, GLASS: glass}
IS_DELTA = {DIFFUSE: False, MIRROR: True, GLASS: True}


def _groups(kind: np.ndarray):
    """(kind, row indices) per BSDF kind present; indices None when one kind covers all."""
    if len(kind) == 0:
        return
    counts = np.bincount(kind, minlength=len(MODULES))
    present = np.flatnonzero(counts)
    if len(present) == 1:
        yield int(present[0]), None
    else:
        for k in present:
            yield int(k), np.nonzero(kind == k)[0]


def sample(m, wg, ns, ng, u, mode):
    n = len(m)
    ws = np.zeros((n, 3), np.float32)
    weight = np.zeros((n, 3), np.float32)
    pdf = np.zeros(n, np.float64)
    delta = np.zeros(n, bool)
    for k, idx in _groups(m.kind):
        mod = MODULES[k]
        if idx is None:
            return mod.sample(wg, ns, ng, m, u, mode)
        r = mod.sample(wg[idx], ns[idx], ng[idx], m.take(idx), u[idx], mode)
        ws[idx], weight[idx], pdf[idx], delta[idx] = r
    return ws, weight, pdf, delta


def evaluate(m, wg, ws, ns, ng, mode):
    f = np.zeros((len(m), 3), np.float32)
    for k, idx in _groups(m.kind):
        if IS_DELTA[k]:
            continue
        mod = MODULES[k]
        if idx is None:
            return mod.evaluate(wg, ws, ns, ng, m, mode)
        f[idx] = mod.evaluate(wg[idx], ws[idx], ns[idx], ng[idx], m.take(idx), mode)
    return f


def pdf(m, wg, ws, ns, ng):
    out = np.zeros(len(m), np.float64)
    for k, idx in _groups(m.kind):
        mod = MODULES[k]
        if idx is None:
            return mod.pdf(wg, ws, ns, ng, m)
        out[idx] = mod.pdf(wg[idx], ws[idx], ns[idx], ng[idx], m.take(idx))
    return out


def eval_pdf(m, wg, ws, ns, ng, mode):
    n = len(m)
    f = np.zeros((n, 3), np.float32)
    fwd = np.zeros(n, np.float64)
    rev = np.zeros(n, np.float64)
    for k, idx in _groups(m.kind):
        mod = MODULES[k]
        if idx is None:
            return mod.eval_pdf(wg, ws, ns, ng, m, mode)
        f[idx], fwd[idx], rev[idx] = mod.eval_pdf(wg[idx], ws[idx], ns[idx], ng[idx], m.take(idx), mode)
    return f, fwd, rev


def is_delta(kind: np.ndarray) -> np.ndarray:
    return (kind == MIRROR) | (kind == GLASS)
