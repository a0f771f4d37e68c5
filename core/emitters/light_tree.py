"""Many-light sampling: next-event estimation picks a light by its estimated contribution
at the shading point, through a bounding volume hierarchy over the emitters (a "light
tree", as pbrt-v4's BVHLightSampler and Cycles from 3.5 on).

Every node bounds its lights by a box, a cone of emission normals (axis, theta_o) with the
spread theta_e beyond it that emission reaches (a diffuse emitter: pi/2), whether any
emits from both faces, and their total power phi. Its importance at a point p of normal n
is pbrt-v4's LightBounds::Importance:
    phi cos(theta') cos(theta'_i) / d²,
theta' the smallest angle between an emission normal of the node and the direction to p
(zero when no light of the node faces p: theta' > theta_e), theta'_i the smallest angle
between n and a direction to the box (its bounding sphere), both with the angle the sphere
subtends from p taken off; n = 0 (no surface) drops the cos(theta'_i) factor. A point inside
the bounding sphere sees the whole sphere of directions (both cosines 1), and its d² is
clamped at the sphere's squared radius (pbrt clamps at |diagonal| / 2, a length, not a
squared one). Sampling walks from the root choosing each child by its share of the two
importances; the pmf of a light is the product of those shares along its path.

Lights at infinity (sun, world) are not in the tree. They compete with its root at the
shading point by an importance of the same scale (pbrt's phi / d² of a diffuse emitter is
pi x the irradiance it brings): pi x the irradiance they can bring to a surface at p, the
world pi/4 x its luminance integral over directions (a hemisphere's cosine-weighted quarter
of it; pi x the integral with n = 0), a sun pi E cos(max(0, theta_i - its half angle)).
pbrt's fixed share (1 / (lights at infinity + 1)) gives a dim world half of all picks in a
lamp-lit room, and the power share a world of a big scene almost all of them.

The tree is built in numpy (`build`): the lights are ordered by recursive median splits
along the longest axis of their centroids, all nodes of a level at once, and the node
bounds are merged bottom-up. Nodes are stored depth first (the left child of node i is
i + 1, the right one `right[i]`) as a record of arrays (`LightTree`) that the compiled
`choose` and `pmf` read."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..kernels import _jit

LightTree = namedtuple("LightTree", (
    "lo", "hi", "axis",      # (M, 3) node box and cone axis
    "cos_o", "cos_e",        # (M,) cos theta_o (normals' cone), cos theta_e (spread beyond it)
    "phi", "two",            # (M,) power; bool: some light of the node emits from both faces
    "right", "parent", "light",   # (M,) right child (-1: a leaf), parent (-1: root), leaf's light
    "leaf_of", "inf_of",     # (L,) per emitter: its leaf (-1: none), its index among lights at infinity (-1: none)
    "inf_light", "inf_sun", "inf_w", "inf_cos", "inf_scale",   # (K,) lights at infinity
))

ENV_KIND, SUN_KIND = 0, 1


def _compiled(fn, **options):
    """fn compiled by numba (the Python function itself when numba is off, DUALITY_JIT=0)."""
    return _jit(fn, **options) or fn

# cones are widened by this much (radians) when merged and for spots: rounding never
# shuts out a direction that a light does emit along
SLACK = 1e-6
ONE_MINUS_EPS = 1.0 - 2.0 ** -53


# ------------------------------------------------------------------ build (numpy)

def build(count, local, lo, hi, axis, cos_o, cos_e, phi, two, inf_light=(), inf_sun=(), inf_w=None,
          inf_cos=(), inf_scale=()) -> LightTree:
    """The tree over `count` emitters: those with `local` True and phi > 0 become leaves
    (bounds lo, hi, axis, cos_o, cos_e, phi, two: (count, ...) arrays); inf_*: the lights at
    infinity (emitter index, sun or world, direction towards the sun, cos of its half angle,
    irradiance E of a sun or the luminance integral of a world)."""
    ids = np.flatnonzero(np.asarray(local, bool) & (np.asarray(phi, np.float64) > 0))
    lo, hi, axis = (np.asarray(a, np.float64).reshape(-1, 3) for a in (lo, hi, axis))
    cos_o, cos_e, phi = (np.asarray(a, np.float64).reshape(-1) for a in (cos_o, cos_e, phi))
    two = np.asarray(two, bool).reshape(-1)
    order = ids[_leaf_order(0.5 * (lo[ids] + hi[ids]))] if len(ids) else ids
    n = len(order)
    M = max(2 * n - 1, 0)
    nodes = dict(lo=np.zeros((M, 3)), hi=np.zeros((M, 3)), axis=np.zeros((M, 3)), cos_o=np.zeros(M),
                 cos_e=np.zeros(M), phi=np.zeros(M), two=np.zeros(M, bool), right=np.full(M, -1, np.int64),
                 parent=np.full(M, -1, np.int64), light=np.full(M, -1, np.int64))
    leaf_of = np.full(count, -1, np.int64)
    levels = _layout(n, nodes)
    for start, end, idx in reversed(levels):
        leaf = end - start == 1
        li = order[start[leaf]]
        k = idx[leaf]
        nodes["light"][k] = li
        leaf_of[li] = k
        for name, src in (("lo", lo), ("hi", hi), ("axis", axis), ("cos_o", cos_o), ("cos_e", cos_e),
                          ("phi", phi), ("two", two)):
            nodes[name][k] = src[li]
        _merge(nodes, idx[~leaf])
    inf_light = np.asarray(inf_light, np.int64).reshape(-1)
    inf_of = np.full(count, -1, np.int64)
    inf_of[inf_light] = np.arange(len(inf_light))
    K = len(inf_light)
    return LightTree(nodes["lo"], nodes["hi"], nodes["axis"], nodes["cos_o"], nodes["cos_e"], nodes["phi"],
                     nodes["two"], nodes["right"], nodes["parent"], nodes["light"], leaf_of, inf_of, inf_light,
                     np.asarray(inf_sun, bool).reshape(K),
                     np.zeros((K, 3)) if inf_w is None else np.asarray(inf_w, np.float64).reshape(K, 3),
                     np.asarray(inf_cos, np.float64).reshape(K), np.asarray(inf_scale, np.float64).reshape(K))


def _leaf_order(c):
    """Positions 0..n-1 of centroids c (n, 3) ordered so that each node's range [a, b)
    splits at a + ceil((b - a) / 2) into two halves along the range's longest axis."""
    n = len(c)
    order = np.arange(n)
    start, end = np.array([0]), np.array([n])
    while True:
        split = end - start > 1
        if not split.any():
            return order
        size = end - start
        rid = np.repeat(np.arange(len(start)), size)
        co = c[order]
        ext = np.maximum.reduceat(co, start) - np.minimum.reduceat(co, start)
        ax = np.argmax(ext, axis=1)
        key = co[np.arange(n), ax[rid]]
        order = order[np.lexsort((key, rid))]
        mid = start + (size + 1) // 2
        start = np.concatenate([start[~split], start[split], mid[split]])
        end = np.concatenate([end[~split], mid[split], end[split]])
        srt = np.argsort(start, kind="stable")
        start, end = start[srt], end[srt]


def _layout(n, nodes):
    """Ranges (start, end, node index) of the leaf order per level, root first, with the
    depth-first indices and right/parent links written to `nodes`."""
    if n == 0:
        return []
    levels = []
    start, end, idx = np.array([0]), np.array([n]), np.array([0])
    while len(start):
        levels.append((start, end, idx))
        inner = end - start > 1
        s, e, i = start[inner], end[inner], idx[inner]
        mid = s + (e - s + 1) // 2
        left, right = i + 1, i + 2 * (mid - s)
        nodes["right"][i] = right
        nodes["parent"][left] = i
        nodes["parent"][right] = i
        start, end, idx = np.concatenate([s, mid]), np.concatenate([mid, e]), np.concatenate([left, right])
    return levels


def _merge(nodes, k):
    """Bounds of inner nodes k from their two children (already filled)."""
    if not len(k):
        return
    a, b = k + 1, nodes["right"][k]
    nodes["lo"][k] = np.minimum(nodes["lo"][a], nodes["lo"][b])
    nodes["hi"][k] = np.maximum(nodes["hi"][a], nodes["hi"][b])
    nodes["phi"][k] = nodes["phi"][a] + nodes["phi"][b]
    nodes["cos_e"][k] = np.minimum(nodes["cos_e"][a], nodes["cos_e"][b])
    nodes["two"][k] = nodes["two"][a] | nodes["two"][b]
    nodes["axis"][k], nodes["cos_o"][k] = cone_union(nodes["axis"][a], nodes["cos_o"][a], nodes["axis"][b],
                                                     nodes["cos_o"][b])


def cone_union(wa, ca, wb, cb):
    """The cone (axis, cos of half angle) holding cones (wa, ca) and (wb, cb), row by row
    (pbrt-v4's DirectionCone Union), widened by SLACK."""
    ta, tb = np.arccos(np.clip(ca, -1, 1)), np.arccos(np.clip(cb, -1, 1))
    cr = np.cross(wa, wb)
    sin_d = np.linalg.norm(cr, axis=1)
    td = np.arctan2(sin_d, np.einsum("ij,ij->i", wa, wb))
    a_holds = np.minimum(td + tb, np.pi) <= ta
    b_holds = np.minimum(td + ta, np.pi) <= tb
    to = 0.5 * (ta + td + tb) + SLACK
    whole = (to >= np.pi) | (sin_d == 0)
    tr = to - ta
    k = cr / np.where(sin_d > 0, sin_d, 1)[:, None]
    # wa rotated by tr about k (k is orthogonal to wa: Rodrigues' formula loses its last term)
    w = wa * np.cos(tr)[:, None] + np.cross(k, wa) * np.sin(tr)[:, None]
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    cos = np.where(whole, -1.0, np.cos(np.minimum(to, np.pi)))
    w = np.where(whole[:, None], wa, w)
    w = np.where(b_holds[:, None], wb, w)
    w = np.where(a_holds[:, None], wa, w)
    cos = np.where(b_holds, cb, cos)
    cos = np.where(a_holds, ca, cos)
    return w, cos


# ------------------------------------------------------------------ importance (compiled)

def _cos_sub(sin_a, cos_a, sin_b, cos_b):
    """cos(max(0, a - b)) for angles a, b in [0, pi] by their sines and cosines."""
    if cos_a > cos_b:
        return 1.0
    return cos_a * cos_b + sin_a * sin_b


cos_sub = _compiled(_cos_sub, inline="always")


def _sin_sub(sin_a, cos_a, sin_b, cos_b):
    """sin(max(0, a - b))."""
    if cos_a > cos_b:
        return 0.0
    return sin_a * cos_b - cos_a * sin_b


sin_sub = _compiled(_sin_sub, inline="always")


def _importance(tree, i, p, n):
    """Importance of node i at point p (3-tuple) with normal n (3-tuple; zeros: none)."""
    lo, hi = tree.lo, tree.hi
    dx = p[0] - 0.5 * (lo[i, 0] + hi[i, 0])
    dy = p[1] - 0.5 * (lo[i, 1] + hi[i, 1])
    dz = p[2] - 0.5 * (lo[i, 2] + hi[i, 2])
    hx, hy, hz = 0.5 * (hi[i, 0] - lo[i, 0]), 0.5 * (hi[i, 1] - lo[i, 1]), 0.5 * (hi[i, 2] - lo[i, 2])
    d2 = dx * dx + dy * dy + dz * dz
    r2 = hx * hx + hy * hy + hz * hz
    # directions from p to the box's bounding sphere: all of them from inside it
    cos_b = np.sqrt(max(0.0, 1.0 - r2 / d2)) if d2 > r2 else -1.0
    sin_b = np.sqrt(max(0.0, 1.0 - cos_b * cos_b))
    dist = np.sqrt(d2)
    inv = 1.0 / dist if dist > 0 else 0.0
    wx, wy, wz = dx * inv, dy * inv, dz * inv
    cos_w = tree.axis[i, 0] * wx + tree.axis[i, 1] * wy + tree.axis[i, 2] * wz
    if tree.two[i]:
        cos_w = abs(cos_w)
    sin_w = np.sqrt(max(0.0, 1.0 - cos_w * cos_w))
    cos_o = tree.cos_o[i]
    sin_o = np.sqrt(max(0.0, 1.0 - cos_o * cos_o))
    cos_x = cos_sub(sin_w, cos_w, sin_o, cos_o)
    sin_x = sin_sub(sin_w, cos_w, sin_o, cos_o)
    cos_p = cos_sub(sin_x, cos_x, sin_b, cos_b)
    if cos_p < tree.cos_e[i]:
        return 0.0
    imp = tree.phi[i] * cos_p / max(d2, r2, 1e-300)
    if n[0] != 0.0 or n[1] != 0.0 or n[2] != 0.0:
        cos_i = abs(wx * n[0] + wy * n[1] + wz * n[2])
        sin_i = np.sqrt(max(0.0, 1.0 - cos_i * cos_i))
        imp *= cos_sub(sin_i, cos_i, sin_b, cos_b)
    return max(imp, 0.0)


importance = _compiled(_importance)


def _infinite_importance(tree, k, n):
    """Importance of light k at infinity at a point of normal n (module docstring)."""
    has_n = n[0] != 0.0 or n[1] != 0.0 or n[2] != 0.0
    s = tree.inf_scale[k]
    if not tree.inf_sun[k]:
        return np.pi * s * (0.25 if has_n else 1.0)
    if not has_n:
        return np.pi * s
    w = tree.inf_w[k]
    cos_i = min(abs(w[0] * n[0] + w[1] * n[1] + w[2] * n[2]), 1.0)
    sin_i = np.sqrt(max(0.0, 1.0 - cos_i * cos_i))
    cm = tree.inf_cos[k]
    return np.pi * s * max(cos_sub(sin_i, cos_i, np.sqrt(max(0.0, 1.0 - cm * cm)), cm), 0.0)


infinite_importance = _compiled(_infinite_importance)


def _root_importance(tree, p, n):
    """(importance of the tree's root, total with the lights at infinity)."""
    w_tree = importance(tree, 0, p, n) if len(tree.phi) else 0.0
    total = w_tree
    for k in range(len(tree.inf_light)):
        total += infinite_importance(tree, k, n)
    return w_tree, total


root_importance = _compiled(_root_importance)


def _descend(tree, p, n, u, pmf):
    """From the root to a leaf, each child by its share of the two importances."""
    node = 0
    while tree.right[node] >= 0:
        a, b = node + 1, tree.right[node]
        ca, cb = importance(tree, a, p, n), importance(tree, b, p, n)
        s = ca + cb
        if not s > 0:
            return -1, 0.0
        pa, pb = ca / s, cb / s
        if u < pa:
            node, pmf, u = a, pmf * pa, min(u / pa, ONE_MINUS_EPS)
        else:
            node, pmf, u = b, pmf * pb, min((u - pa) / pb, ONE_MINUS_EPS)
    return tree.light[node], pmf


descend = _compiled(_descend)


def _choose(tree, p, n, u):
    """(emitter index, its probability) for a shading point p with normal n (3-tuples; n
    zeros: no surface, as in a medium) and a uniform u in [0, 1); (-1, 0) when no light
    can reach p."""
    w_tree, total = root_importance(tree, p, n)
    if not total > 0:
        return -1, 0.0
    x = u * total
    if x < w_tree:
        return descend(tree, p, n, min(x / w_tree, ONE_MINUS_EPS), w_tree / total)
    x -= w_tree
    last = -1
    for k in range(len(tree.inf_light)):
        wk = infinite_importance(tree, k, n)
        if wk > 0:
            last = k
            if x < wk:
                return tree.inf_light[k], wk / total
            x -= wk
    # rounding took x past the end
    if last >= 0:
        return tree.inf_light[last], infinite_importance(tree, last, n) / total
    return descend(tree, p, n, ONE_MINUS_EPS, w_tree / total)


choose = _compiled(_choose)


def _pmf(tree, p, n, light):
    """The probability with which choose(tree, p, n, .) picks emitter `light`."""
    w_tree, total = root_importance(tree, p, n)
    if not total > 0:
        return 0.0
    k = tree.inf_of[light]
    if k >= 0:
        return infinite_importance(tree, k, n) / total
    node = tree.leaf_of[light]
    if node < 0:
        return 0.0
    pdf = w_tree / total
    while node != 0:
        par = tree.parent[node]
        a, b = par + 1, tree.right[par]
        ca, cb = importance(tree, a, p, n), importance(tree, b, p, n)
        s = ca + cb
        if not s > 0:
            return 0.0
        pdf *= (ca if node == a else cb) / s
        node = par
    return pdf


pmf = _compiled(_pmf)


# ------------------------------------------------------------------ batches

def _choose_rows(tree, x, nrm, pos, u, out_light, out_pmf):
    """choose for rows pos[i] of points x and normals nrm (N, 3), uniforms u[i]."""
    for i in range(len(pos)):
        a = pos[i]
        p = (np.float64(x[a, 0]), np.float64(x[a, 1]), np.float64(x[a, 2]))
        n = (np.float64(nrm[a, 0]), np.float64(nrm[a, 1]), np.float64(nrm[a, 2]))
        out_light[i], out_pmf[i] = choose(tree, p, n, np.float64(u[i]))


choose_rows = _compiled(_choose_rows)


def _pmf_rows(tree, x, nrm, light, out):
    for i in range(len(light)):
        p = (np.float64(x[i, 0]), np.float64(x[i, 1]), np.float64(x[i, 2]))
        n = (np.float64(nrm[i, 0]), np.float64(nrm[i, 1]), np.float64(nrm[i, 2]))
        out[i] = pmf(tree, p, n, light[i]) if light[i] >= 0 else 0.0


pmf_rows = _compiled(_pmf_rows)


def _normals(n, count):
    return np.zeros((count, 3), np.float32) if n is None else n


def choose_many(tree, x, n, u, pos=None):
    """(emitter index, pmf) for each point x (N, 3) with normals n (None: none) and uniforms
    u (M,); pos: the rows of x and n to use (default all, M = N)."""
    pos = np.arange(len(u), dtype=np.intp) if pos is None else pos
    light, prob = np.empty(len(pos), np.int64), np.empty(len(pos))
    choose_rows(tree, x, _normals(n, len(x)), pos, u, light, prob)
    return light, prob


def pmf_many(tree, x, n, light):
    out = np.empty(len(light))
    pmf_rows(tree, x, _normals(n, len(x)), np.asarray(light, np.int64), out)
    return out
