"""The BSDF of one shading point, by material kind: what every compiled kernel calls.

    bsdf_sample(mt, k, cr, cg, cb, inputs, wg, ns, ng, u0, u1, u2, mode)
        -> (wsx, wsy, wsz, wr, wg, wb, pdf, delta)
    bsdf_eval_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, mode)
        -> (fr, fg, fb, pdf_fwd, pdf_rev)
    bsdf_f_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, mode) -> (fr, fg, fb, pdf_fwd)
    bsdf_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, delta_flag) -> pdf

  mt          the material table record (core.bsdfs.table.MaterialTable; BsdfParams.compiled())
  k           the material row (any integer type)
  cr, cg, cb  the hit's colour (texture x vertex colour; mt.color[k] when there is none), float
  inputs      the hit's (roughness, metallic, transmission), a Mix's (factor, 0, 0), where its
              material computes them per point (mt.point_inputs[k]; read by no other row),
              3-tuple of floats
  wg, ws      given and sampled directions, unit, pointing away from the surface
  ns, ng      shading and geometric normals, unit
              (all four: 3-tuples of floats)
  u0, u1, u2  uniform numbers in [0, 1) (u0, u1 pick the direction, u2 the lobe)
  mode        RADIANCE (0, camera walks) or IMPORTANCE (1, light walks), int
  delta_flag  -1: the material's own kind (mt.delta_only[k]), 0: the non-delta part, 1: the
              delta part (the pseudo-density), as core.bsdfs.pdf's delta=None/False/True
Returns float64; (wsx, wsy, wsz) is rounded to float32 values (the validity tests judged
that direction), weight = f |ws.ns| / pdf, pdf 0 for a lost sample, delta a bool: "the
sample came from a delta lobe" (the pdf is then its pseudo-density). f has no cosine and
covers the non-delta part; pdf_rev is the density of wg given ws. The meaning of every
quantity is core.bsdfs' (its module docstring); the geometric-versus-shading normal
correction of light paths is the caller's (core.paths). Inlined into each kernel that calls
them (a call would count references to every array of the record, on every row); they widen their
arguments to float64 and int64 first, so the BSDFs below compile once whatever the
caller's types. A constant argument (a literal mode or flag in the caller) compiles its own
copy of the dispatch function; core.bsdfs.vec.runtime(x) passes it as a run-time value.
The record of a PreparedScene is scene.table.compiled(). Each function holds the record
only as an uncounted view (core.bsdfs.vec.borrowed: every compiled function that holds an
array pays two atomic reference counts per call) and hands the BSDFs the row's scalars
(core.bsdfs.leaf.row) and the albedo tables."""
import numpy as np

from ..kernels import njit
from . import DIFFUSE, MIX
from . import diffuse, leaf, mix
from .vec import borrowed, f64


@njit(inline="always")
def _factor(mt, row, q):
    """A Mix row's factor at the point (its inputs' first), or -1: the table's."""
    return q[0] if mt.point_inputs[row] else -1.0


@njit(inline="always")
def bsdf_sample(mt, k, cr, cg, cb, inputs, wg, ns, ng, u0, u1, u2, mode):
    mt = borrowed(mt)
    row, c, g, s, n, q = np.int64(k), f64((cr, cg, cb)), f64(wg), f64(ns), f64(ng), f64(inputs)
    kind = mt.kind[row]
    if kind == DIFFUSE:     # the commonest kind skips a call level (one costs about its math)
        ws, w, p = diffuse.sample(c, g, s, n, np.float64(u0), np.float64(u1))
        return ws[0], ws[1], ws[2], w[0], w[1], w[2], p, False
    if kind == MIX:
        ws, w, p, d = mix.sample(mt, row, _factor(mt, row, q), c, g, s, n, np.float64(u0), np.float64(u1),
                                 np.float64(u2), np.int64(mode))
    else:
        ws, w, p, d = leaf.sample(leaf.row(mt, row, q), mt.E, mt.Eavg, mt.S, c, g, s, n, np.float64(u0), np.float64(u1),
                                  np.float64(u2), np.int64(mode))
    return ws[0], ws[1], ws[2], w[0], w[1], w[2], p, d


@njit(inline="always")
def bsdf_eval_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, mode):
    mt = borrowed(mt)
    row, c, g, o, s, n, q = np.int64(k), f64((cr, cg, cb)), f64(wg), f64(ws), f64(ns), f64(ng), f64(inputs)
    kind = mt.kind[row]
    if kind == DIFFUSE:
        f, fwd, rev = diffuse.eval_pdf(c, g, o, s, n)
    elif kind == MIX:
        f, fwd, rev = mix.eval_pdf(mt, row, _factor(mt, row, q), c, g, o, s, n, np.int64(mode))
    else:
        f, fwd, rev = leaf.eval_pdf(leaf.row(mt, row, q), mt.E, mt.Eavg, mt.S, c, g, o, s, n, np.int64(mode))
    return f[0], f[1], f[2], fwd, rev


@njit(inline="always")
def bsdf_f_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, mode):
    """bsdf_eval_pdf without the reverse density (path tracing's next-event estimation
    needs none; a Principled BSDF would spend as long again on it): f RGB, pdf."""
    mt = borrowed(mt)
    row, c, g, o, s, n, q = np.int64(k), f64((cr, cg, cb)), f64(wg), f64(ws), f64(ns), f64(ng), f64(inputs)
    kind = mt.kind[row]
    if kind == DIFFUSE:
        f, fwd, _ = diffuse.eval_pdf(c, g, o, s, n)
    elif kind == MIX:
        f, fwd = mix.f_pdf(mt, row, _factor(mt, row, q), c, g, o, s, n, np.int64(mode))
    else:
        f, fwd = leaf.f_pdf(leaf.row(mt, row, q), mt.E, mt.Eavg, mt.S, c, g, o, s, n, np.int64(mode))
    return f[0], f[1], f[2], fwd


@njit(inline="always")
def bsdf_pdf(mt, k, cr, cg, cb, inputs, wg, ws, ns, ng, delta_flag):
    mt = borrowed(mt)
    row, c, g, o, s, n, q = np.int64(k), f64((cr, cg, cb)), f64(wg), f64(ws), f64(ns), f64(ng), f64(inputs)
    d = mt.delta_only[row] if delta_flag < 0 else delta_flag > 0
    kind = mt.kind[row]
    if kind == DIFFUSE:
        return 0.0 if d else diffuse.pdf(g, o, s, n)
    if kind == MIX:
        return mix.pdf(mt, row, _factor(mt, row, q), c, g, o, s, n, d)
    return leaf.pdf(leaf.row(mt, row, q), mt.E, mt.Eavg, mt.S, c, g, o, s, n, d)
