"""Mix of materials by factors (Blender's Mix Shader): f = (1-k) f_a + k f_b.

Nested Mix Shaders are flattened when the material table is built (core.bsdfs.table)
into one mixture over their leaves (the non-Mix materials), with product weights w_l and
product tints: the same distribution as the nested choice, delta pseudo-densities
included. A leaf is picked with probability w_l (so a delta sample's weight is the
leaf's own); a non-delta sample gets the mixture density sum_l w_l pdf_l and f |cos| / pdf
over the non-delta parts of all leaves; a delta sample gets the mixture pseudo-density
sum_l w_l pdf_l(delta). A leaf's colour is its own table colour times the colours of the
Mixes between (the tint) times the Mix row's colour at the hit (1, or the Mix material's
texture x vertex colour: it tints every leaf, or the leaves of one side where the row's
color_side says so; the leaves' own textures and vertex colours are not resolved per hit). Leaf j of Mix row k is leaf_start[k] + j, j < leaf_count[k].
`f`: the Mix's factor at the point where its material computes it (a node graph), which
weighs each side's leaves anew; -1: the table's weights."""
import numpy as np

from ..kernels import njit
from . import leaf
from .vec import dot, runtime, scale


@njit
def _tint(mt, k, j, c):
    """Leaf j's colour in Mix row k: its tint, times the per-hit colour c where that tints
    its side (mt.color_side[k]: 0 or 1; -1: every leaf)."""
    side = mt.color_side[k]
    if side >= 0 and mt.leaf_side[j] != side:
        return (np.float64(mt.leaf_tint[j, 0]), np.float64(mt.leaf_tint[j, 1]), np.float64(mt.leaf_tint[j, 2]))
    return (np.float64(c[0]) * mt.leaf_tint[j, 0], np.float64(c[1]) * mt.leaf_tint[j, 1],
            np.float64(c[2]) * mt.leaf_tint[j, 2])


@njit
def _w(mt, j, f):
    """Leaf j's weight: the table's (f < 0), or its weight within its side times that
    side's share of the point's factor f."""
    w = mt.leaf_weight[j]
    if f < 0:
        return w
    return w * (f if mt.leaf_side[j] else 1.0 - f)


@njit
def _pick(mt, k, f, u):
    """Leaf picked by u over the weights, and u remapped to [0, 1)."""
    j, end, lo = mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k] - 1, 0.0
    while j < end and u >= lo + _w(mt, j, f):
        lo += _w(mt, j, f)
        j += 1
    w = _w(mt, j, f)
    return j, min(max((u - lo) / w if w > 0 else 0.0, 0.0), 1.0 - 1e-7)


@njit
def _row(mt, j):
    """Leaf j's material row (core.bsdfs.leaf.Row; a leaf reads nothing per point)."""
    return leaf.row(mt, mt.leaf_mat[j], (0.0, 0.0, 0.0))


@njit
def pdf(mt, k, f, c, wg, ws, ns, ng, d):
    p = 0.0
    for j in range(mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k]):
        p += _w(mt, j, f) * leaf.pdf(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, k, j, c), wg, ws, ns, ng, d)
    return p


@njit
def f_pdf(mt, k, f, c, wg, ws, ns, ng, mode):
    """Non-delta f (RGB) and mixture density of ws, one pass over the leaves."""
    fr = fg = fb = p = 0.0
    for j in range(mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k]):
        fj, pj = leaf.f_pdf(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, k, j, c), wg, ws, ns, ng, mode)
        w = _w(mt, j, f)
        fr, fg, fb = fr + w * fj[0], fg + w * fj[1], fb + w * fj[2]
        p += w * pj
    return (fr, fg, fb), p


@njit
def sample(mt, k, f, c, wg, ns, ng, u0, u1, u2, mode):
    """(ws, weight RGB, pdf, delta)."""
    j, u_re = _pick(mt, k, f, u2)
    ws, w, p, delta = leaf.sample(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, k, j, c), wg, ns, ng, u0, u1, u_re, mode)
    zero = (0.0, 0.0, 0.0)
    if not p > 0:       # a lost leaf sample (no density there) is lost for the mixture
        return ws, zero, 0.0, delta
    if delta:
        p = pdf(mt, k, f, c, wg, ws, ns, ng, delta)
    else:
        fm, p = f_pdf(mt, k, f, c, wg, ws, ns, ng, mode)
        w = scale(fm, abs(dot(ws, ns)) / p if p > 0 else 0.0)
    return ws, (w if p > 0 else zero), (p if p > 0 else 0.0), delta


@njit
def eval_pdf(mt, k, f, c, wg, ws, ns, ng, mode):
    fm, fwd = f_pdf(mt, k, f, c, wg, ws, ns, ng, mode)
    return fm, fwd, pdf(mt, k, f, c, ws, wg, ns, ng, runtime(False))
