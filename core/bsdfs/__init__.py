"""BSDFs, one file each, written once as scalar compiled (numba) functions over one
shading point; core.bsdfs.dispatch picks the BSDF of a point by its material kind
(bsdf_sample, bsdf_eval_pdf, bsdf_pdf: the calls of every compiled kernel, signatures in
its docstring), reading the material table record of core.bsdfs.table.

This module's functions are their batch form, over surface points (rows) with `m` the
rows' material parameters (a BsdfParams), each one compiled loop over the rows:
  sample(m, wg, ns, ng, u, mode) -> (ws, weight, pdf, delta)
  evaluate(m, wg, ws, ns, ng, mode) -> f            (no cosine; 0 for delta lobes)
  pdf(m, wg, ws, ns, ng, delta=None) -> density of sampling ws given wg
  eval_pdf(m, wg, ws, ns, ng, mode) -> (f, pdf(wg -> ws), pdf(ws -> wg))
                                     (what a connection needs, in one pass)
(directions and weights (n, 3) float32, densities float64, delta bool).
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

from ..geometry import rows, vectors

RADIANCE = 0
IMPORTANCE = 1
DIFFUSE, MIRROR, GLASS, CONDUCTOR, DIELECTRIC, PRINCIPLED, MIX = 0, 1, 2, 3, 4, 5, 6


@dataclass
class BsdfParams:
    """Material parameters of a batch of surface points (one row each). Fields after `ior`
    default to neutral values, so kinds that ignore them need not pass them. Fields are
    not changed after the first BSDF call that reads them, except by assigning a new
    array (compiled() notices that)."""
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
    point_inputs: np.ndarray = None       # (n,) bool: roughness, metallic and transmission (a MIX:
                                          # its factor) are the point's `inputs` (its material's
                                          # node graph), not these
    color_side: np.ndarray = None         # (n,) MIX: the component (0, 1) the per-point colour tints; -1: both
    coat: np.ndarray = None               # (n,) PRINCIPLED: the coat layer's weight (0: none)
    coat_alpha: np.ndarray = None         # (n,) its GGX alpha
    coat_ior: np.ndarray = None           # (n,) its IOR
    coat_tint: np.ndarray = None          # (n, 3) its tint at normal incidence
    inputs: np.ndarray = None             # (n, 3) float32: a point's (roughness, metallic,
                                          # transmission), or a MIX's (factor, 0, 0)
    table: "BsdfParams" = None            # MIX: every material's parameters (not per row)

    def __post_init__(self):
        n = len(self.kind)
        zero = lambda dt: np.zeros(n, dt)
        for name, dt in (("alpha", np.float32), ("metallic", np.float32), ("transmission", np.float32),
                         ("transmission_only", bool), ("mix_a", np.int32), ("mix_b", np.int32),
                         ("mix_factor", np.float32), ("multiscatter", bool),
                         ("principled_v1", bool), ("point_inputs", bool), ("coat", np.float32),
                         ("coat_alpha", np.float32)):
            if getattr(self, name) is None:
                setattr(self, name, zero(dt))
        if self.color_side is None:
            self.color_side = np.full(n, -1, np.int8)
        if self.coat_ior is None:
            self.coat_ior = np.full(n, 1.5, np.float32)
        if self.coat_tint is None:
            self.coat_tint = np.ones((n, 3), np.float32)
        if self.specular is None:
            self.specular = np.ones(n, np.float32)
        if self.inputs is None:
            self.inputs = np.zeros((n, 3), np.float32)
        if self.delta_only is None:
            self.delta_only = (self.kind == MIRROR) | (self.kind == GLASS)

    def take(self, idx) -> "BsdfParams":
        """Rows idx; each field is gathered when first read (a diffuse walk reads 3 of 13)."""
        return _Rows(self, idx)

    def compiled(self):
        """This table as the record compiled code reads (core.bsdfs.table.MaterialTable),
        built on first use and again only when a field was given a new array."""
        key = tuple(self.__dict__.get(f) for f in _FIELDS)
        if self.table is not None and self.table is not self:
            key += tuple(self.table.__dict__.get(f) for f in _FIELDS)
        memo = self.__dict__.get("_compiled")
        if memo is None or len(memo[0]) != len(key) or any(a is not b for a, b in zip(memo[0], key)):
            from .table import build
            memo = (key, build(self))
            self.__dict__["_compiled"] = memo
        return memo[1]

    def __len__(self) -> int:
        return len(self.kind)


_FIELDS = tuple(f.name for f in fields(BsdfParams) if f.name != "table")
_FIELD_SET = frozenset(_FIELDS)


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
        if name in _FIELD_SET:
            a = getattr(d["_src"], name)
            v = rows(a, d["_idx"])
            d[name] = v
            return v
        return object.__getattribute__(self, name)

    def __len__(self) -> int:
        return len(self.__dict__["_idx"])


from . import batch  # noqa: E402  (the BSDF modules import the constants above)


def _resolve(m):
    """(table record, material rows int64, per-row colours and inputs as (3, n) float32) of m."""
    if isinstance(m, _Rows):
        src, idx = m._src, m._idx
        while isinstance(src, _Rows):
            src, idx = src._src, np.asarray(src._idx)[idx]
        mt, idx = src.compiled(), np.ascontiguousarray(idx, np.int64)
    else:
        mt, idx = m.compiled(), np.arange(len(m), dtype=np.int64)
    return mt, idx, _soa(m.color), _soa(m.inputs)


def _soa(a, dtype=np.float32):
    """An (n, 3) batch as the (3, n) C-contiguous array the row loops read (no copy for
    core.geometry's column-major batches)."""
    return np.ascontiguousarray(np.asarray(a).T, dtype)


def sample(m, wg, ns, ng, u, mode, adjoint=False):
    """adjoint: a light walk's weights, with Veach's shading-normal factor applied
    (core.bsdfs.vec.adjoint_weight)."""
    mt, idx, col, inp = _resolve(m)
    n = len(idx)
    ws, weight, pdf_, delta = vectors(n), vectors(n), np.empty(n), np.empty(n, bool)
    batch.sample_rows(mt, idx, col, inp, _soa(wg), _soa(ns), _soa(ng), _soa(u, np.float64), int(mode), bool(adjoint),
                      ws.T, weight.T, pdf_, delta)
    return ws, weight, pdf_, delta


def eval_pdf(m, wg, ws, ns, ng, mode):
    mt, idx, col, inp = _resolve(m)
    n = len(idx)
    f, fwd, rev = vectors(n), np.empty(n), np.empty(n)
    batch.eval_pdf_rows(mt, idx, col, inp, _soa(wg), _soa(ws), _soa(ns), _soa(ng), int(mode), f.T, fwd, rev)
    return f, fwd, rev


def evaluate(m, wg, ws, ns, ng, mode):
    return eval_pdf(m, wg, ws, ns, ng, mode)[0]


def pdf(m, wg, ws, ns, ng, delta=None):
    """Density of ws given wg; `delta` (per row) picks the delta or the non-delta part
    (see the module docstring), None the material's own kind."""
    mt, idx, col, inp = _resolve(m)
    n = len(idx)
    flag = np.full(n, -1, np.int8) if delta is None else \
        np.ascontiguousarray(np.broadcast_to(np.asarray(delta, bool), (n,)), np.int8)
    out = np.empty(n)
    batch.pdf_rows(mt, idx, col, inp, _soa(wg), _soa(ws), _soa(ns), _soa(ng), flag, out)
    return out


def is_delta(m) -> np.ndarray:
    """Rows without a non-delta lobe (not connectable); takes BsdfParams or a kind array
    (kinds alone cannot tell a MIX of two delta materials: use the params)."""
    if isinstance(m, BsdfParams):
        return m.delta_only
    return (m == MIRROR) | (m == GLASS)
