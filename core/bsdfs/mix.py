"""Mix of materials by factors (Blender's Mix Shader): f = (1-k) f_a + k f_b.

Nested Mix Shaders are flattened when the material table is built (core.bsdfs.table)
into one mixture over their leaves (the non-Mix materials), with product weights w_l and
product tints: the same distribution as the nested choice, delta pseudo-densities
included. A leaf is picked with probability w_l (so a delta sample's weight is the
leaf's own); a non-delta sample gets the mixture density sum_l w_l pdf_l and f |cos| / pdf
over the non-delta parts of all leaves; a delta sample gets the mixture pseudo-density
sum_l w_l pdf_l(delta). A leaf's colour is its own table colour times the colours of the
Mixes between (the tint) times the Mix row's colour at the hit (1, or the Mix material's
texture x vertex colour: it tints every leaf; the leaves' own textures and vertex colours
are not resolved per hit). Leaf j of Mix row k is leaf_start[k] + j, j < leaf_count[k]."""
from ..kernels import njit
from . import leaf
from .vec import dot, runtime, scale


@njit
def _tint(mt, j, c):
    return (c[0] * mt.leaf_tint[j, 0], c[1] * mt.leaf_tint[j, 1], c[2] * mt.leaf_tint[j, 2])


@njit
def _pick(mt, k, u):
    """Leaf picked by u over the weights, and u remapped to [0, 1)."""
    j, end, lo = mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k] - 1, 0.0
    while j < end and u >= lo + mt.leaf_weight[j]:
        lo += mt.leaf_weight[j]
        j += 1
    w = mt.leaf_weight[j]
    return j, min(max((u - lo) / w if w > 0 else 0.0, 0.0), 1.0 - 1e-7)


@njit
def _row(mt, j):
    """Leaf j's material row (core.bsdfs.leaf.Row; a leaf reads nothing per point)."""
    return leaf.row(mt, mt.leaf_mat[j], (0.0, 0.0, 0.0))


@njit
def pdf(mt, k, c, wg, ws, ns, ng, d):
    p = 0.0
    for j in range(mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k]):
        p += mt.leaf_weight[j] * leaf.pdf(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, j, c), wg, ws, ns, ng, d)
    return p


@njit
def f_pdf(mt, k, c, wg, ws, ns, ng, mode):
    """Non-delta f (RGB) and mixture density of ws, one pass over the leaves."""
    fr = fg = fb = p = 0.0
    for j in range(mt.leaf_start[k], mt.leaf_start[k] + mt.leaf_count[k]):
        f, pj = leaf.f_pdf(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, j, c), wg, ws, ns, ng, mode)
        w = mt.leaf_weight[j]
        fr, fg, fb = fr + w * f[0], fg + w * f[1], fb + w * f[2]
        p += w * pj
    return (fr, fg, fb), p


@njit
def sample(mt, k, c, wg, ns, ng, u0, u1, u2, mode):
    """(ws, weight RGB, pdf, delta)."""
    j, u_re = _pick(mt, k, u2)
    ws, w, p, delta = leaf.sample(_row(mt, j), mt.E, mt.Eavg, mt.S, _tint(mt, j, c), wg, ns, ng, u0, u1, u_re, mode)
    zero = (0.0, 0.0, 0.0)
    if not p > 0:       # a lost leaf sample (no density there) is lost for the mixture
        return ws, zero, 0.0, delta
    if delta:
        p = pdf(mt, k, c, wg, ws, ns, ng, delta)
    else:
        f, p = f_pdf(mt, k, c, wg, ws, ns, ng, mode)
        w = scale(f, abs(dot(ws, ns)) / p if p > 0 else 0.0)
    return ws, (w if p > 0 else zero), (p if p > 0 else 0.0), delta


@njit
def eval_pdf(mt, k, c, wg, ws, ns, ng, mode):
    f, fwd = f_pdf(mt, k, c, wg, ws, ns, ng, mode)
    return f, fwd, pdf(mt, k, c, ws, wg, ns, ng, runtime(False))
