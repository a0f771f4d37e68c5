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

Mixtures (PRINCIPLED with roughness 0, MIX of a delta and a non-delta material) have delta
and non-delta lobes. sample() reports `delta` for a sample from a delta lobe, with the
pseudo-density sum_l P_l * pseudo_l over the mixture's delta lobes on ws's side (P_l the
lobe-selection probability); otherwise pdf = sum_l P_l pdf_l over the non-delta lobes and
weight = f |ws.ns| / pdf with f the non-delta part. evaluate() and eval_pdf() cover only
the non-delta part. pdf(..., delta) takes the vertex's flag ("the lobe used there was
delta"): True gives the delta pseudo-density, False the non-delta density, None (the
default) the material's own kind (delta for pure-delta materials). A path through a mixed
vertex that used a delta lobe is a delta vertex for MIS: no connection can produce it
(connections evaluate only the non-delta part), and every technique that can produce it
passes that vertex by sampling, forward with the pseudo-density sample() returned and
backward with pdf(delta=True): the same function of (wg, ws), so the weights stay a
partition of unity. A vertex is connectable when its material has a non-delta part
(`is_delta` is "no non-delta lobe").

The geometric-versus-shading normal correction for light paths is not a BSDF property and
lives in core.paths (Veach's adjoint factor)."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..geometry import put_rows, rows, zero_vectors

RADIANCE = 0
IMPORTANCE = 1

from . import conductor, dielectric, diffuse, glass, mirror, mix, principled  # noqa: E402  (they import the mode constants)

DIFFUSE, MIRROR, GLASS, CONDUCTOR, DIELECTRIC, PRINCIPLED, MIX = 0, 1, 2, 3, 4, 5, 6


@dataclass
class BsdfParams:
    """Material parameters of a batch of surface points (one row each). Fields after `ior`
    default to neutral values, so kinds that ignore them need not pass them."""
    kind: np.ndarray        # (n,) BSDF kind
    color: np.ndarray       # (n, 3) albedo / reflectance / tint (Principled: base colour)
    ior: np.ndarray         # (n,) index of refraction inside the surface
    alpha: np.ndarray = None              # (n,) GGX alpha = roughness^2
    metallic: np.ndarray = None           # (n,) Principled metallic blend
    transmission: np.ndarray = None       # (n,) Principled transmission blend
    specular: np.ndarray = None           # (n,) Principled: scale of the dielectric Fresnel
    transmission_only: np.ndarray = None  # (n,) bool: Refraction BSDF (no reflection lobe)
    mix_a: np.ndarray = None              # (n,) MIX: first material (row of `table`)
    mix_b: np.ndarray = None              # (n,) MIX: second material
    mix_factor: np.ndarray = None         # (n,) MIX: weight of mix_b (Blender's Fac)
    delta_only: np.ndarray = None         # (n,) bool: the material has no non-delta lobe
    multiscatter: np.ndarray = None       # (n,) bool: Multiscatter GGX energy compensation
                                          # (PRINCIPLED; CONDUCTOR with the Principled metal's F)
    principled_v1: np.ndarray = None      # (n,) bool: PRINCIPLED as Blender < 4.0 defines it
    table: "BsdfParams" = None            # MIX: every material's parameters (not per row)

    def __post_init__(self):
        n = len(self.kind)
        zero = lambda dt: np.zeros(n, dt)
        for name, dt in (("alpha", np.float32), ("metallic", np.float32), ("transmission", np.float32),
                         ("transmission_only", bool), ("mix_a", np.int32), ("mix_b", np.int32),
                         ("mix_factor", np.float32), ("multiscatter", bool),
                         ("principled_v1", bool)):
            if getattr(self, name) is None:
                setattr(self, name, zero(dt))
        if self.specular is None:
            self.specular = np.ones(n, np.float32)
        if self.delta_only is None:
            self.delta_only = (self.kind == MIRROR) | (self.kind == GLASS)

    def take(self, idx) -> "BsdfParams":
        """Rows idx; each field is gathered when first read (a diffuse walk reads 3 of 13)."""
        return _Rows(self, idx)

    def __len__(self) -> int:
        return len(self.kind)


_FIELDS = frozenset(f.name for f in fields(BsdfParams)) - {"table"}


class _Rows(BsdfParams):
    """BsdfParams of some rows of another (a material table, or rows of rows), gathering a
    field on first access; assigning a field (e.g. the per-hit colour) overrides it."""

    def __init__(self, src: BsdfParams, idx):
        d = self.__dict__
        idx = np.asarray(idx)
        d["_src"], d["_idx"], d["table"] = src, np.flatnonzero(idx) if idx.dtype == bool else idx, src.table

    def __getattribute__(self, name):
        d = object.__getattribute__(self, "__dict__")
        if name in d:
            return d[name]
        if name in _FIELDS:
            a = getattr(d["_src"], name)
            v = rows(a, d["_idx"])
            d[name] = v
            return v
        return object.__getattribute__(self, name)

    def __len__(self) -> int:
        return len(self.__dict__["_idx"])


MODULES = {DIFFUSE: diffuse, MIRROR: mirror, GLASS: glass, CONDUCTOR: conductor, DIELECTRIC: dielectric,
           PRINCIPLED: principled, MIX: mix}
IS_DELTA = {DIFFUSE: False, MIRROR: True, GLASS: True, CONDUCTOR: False, DIELECTRIC: False,
            PRINCIPLED: False, MIX: False}
MIXED = {PRINCIPLED, MIX}       # kinds whose rows may hold delta and non-delta lobes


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


def sample(m, wg, ns, ng, u, mode, cos_wg=None):
    """cos_wg: optionally (wg.ng, wg.ns), which the Lambertian sampler reuses."""
    n = len(m)
    ws = weight = pdf = delta = None
    for k, idx in _groups(m.kind):
        mod = MODULES[k]
        if idx is None:
            if k == DIFFUSE:
                return mod.sample(wg, ns, ng, m, u, mode, cos_wg)
            return mod.sample(wg, ns, ng, m, u, mode)
        if ws is None:
            ws, weight = zero_vectors(n), zero_vectors(n)
            pdf, delta = np.zeros(n, np.float64), np.zeros(n, bool)
        r = mod.sample(rows(wg, idx), rows(ns, idx), rows(ng, idx), m.take(idx), rows(u, idx), mode)
        put_rows(ws, idx, r[0])
        put_rows(weight, idx, r[1])
        pdf[idx], delta[idx] = r[2], r[3]
    if ws is None:        # no rows
        return zero_vectors(n), zero_vectors(n), np.zeros(n, np.float64), np.zeros(n, bool)
    return ws, weight, pdf, delta


def evaluate(m, wg, ws, ns, ng, mode):
    f = zero_vectors(len(m))
    for k, idx in _groups(m.kind):
        if IS_DELTA[k]:
            continue
        mod = MODULES[k]
        if idx is None:
            return mod.evaluate(wg, ws, ns, ng, m, mode)
        put_rows(f, idx, mod.evaluate(rows(wg, idx), rows(ws, idx), rows(ns, idx), rows(ng, idx), m.take(idx), mode))
    return f


def _pdf_kind(k, wg, ws, ns, ng, m, d):
    mod = MODULES[k]
    if k in MIXED:
        return mod.pdf(wg, ws, ns, ng, m, d)
    p = mod.pdf(wg, ws, ns, ng, m)
    return np.where(d, p, 0.0) if IS_DELTA[k] else np.where(d, 0.0, p)


def pdf(m, wg, ws, ns, ng, delta=None):
    """Density of ws given wg; `delta` (per row) picks the delta or the non-delta part
    (see the module docstring), None the material's own kind."""
    d = m.delta_only if delta is None else np.broadcast_to(np.asarray(delta, bool), (len(m),))
    out = np.zeros(len(m), np.float64)
    for k, idx in _groups(m.kind):
        if idx is None:
            return _pdf_kind(k, wg, ws, ns, ng, m, d)
        out[idx] = _pdf_kind(k, rows(wg, idx), rows(ws, idx), rows(ns, idx), rows(ng, idx), m.take(idx), d[idx])
    return out


def eval_pdf(m, wg, ws, ns, ng, mode):
    n = len(m)
    f = zero_vectors(n)
    fwd = np.zeros(n, np.float64)
    rev = np.zeros(n, np.float64)
    for k, idx in _groups(m.kind):
        mod = MODULES[k]
        if idx is None:
            return mod.eval_pdf(wg, ws, ns, ng, m, mode)
        fi, fwd[idx], rev[idx] = mod.eval_pdf(rows(wg, idx), rows(ws, idx), rows(ns, idx), rows(ng, idx), m.take(idx), mode)
        put_rows(f, idx, fi)
    return f, fwd, rev


def is_delta(m) -> np.ndarray:
    """Rows without a non-delta lobe (not connectable); takes BsdfParams or a kind array
    (kinds alone cannot tell a MIX of two delta materials: use the params)."""
    if isinstance(m, BsdfParams):
        return m.delta_only
    return (m == MIRROR) | (m == GLASS)
