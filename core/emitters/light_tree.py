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
importances; the pmf of a light is the product of those shares along its path. A leaf is
an item: one light, or the triangles of one rectangle or disk light (the tree cannot tell
them apart), picked within it by power.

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
from .warps import cdf_index

LightTree = namedtuple("LightTree", (
    "node",       # (M, 12) per node: box centre (3), squared half diagonal, cone axis (3), cos and
                  # sin theta_o, cos theta_e, power, 1 if some light of it emits from both faces
    "right", "parent", "leaf_item",   # (M,) right child (-1: a leaf), parent (-1: root), a leaf's item
    "leaf_of",                    # (I,) the leaf of each item
    "item_of", "share",           # (L,) per emitter: its item (-1: none), its share of the item's power
    "item_start", "member", "member_cdf",   # item i's emitters member[item_start[i]:item_start[i+1]], cumulative shares
    "inf_of",     # (L,) per emitter: its index among the lights at infinity (-1: none)
    "inf",        # (K, 6) per light at infinity: 1 for a sun, direction to it (3), cos of its
                  # half angle, irradiance E (sun) or luminance integral over directions (world)
    "inf_light",  # (K,) their emitter indices
))
# columns of LightTree.node
CX, R2, AX, COS_O, SIN_O, COS_E, PHI, TWO = 0, 3, 4, 7, 8, 9, 10, 11

ENV_KIND, SUN_KIND = 0, 1


# cones are widened by this much (radians) when merged and for spots: rounding never
# shuts out a direction that a light does emit along
SLACK = 1e-6
ONE_MINUS_EPS = 1.0 - 2.0 ** -53


# ------------------------------------------------------------------ build (numpy)

def build(count, item_of, lo, hi, axis, cos_o, cos_e, phi, two, inf_light=(), inf_sun=(), inf_w=None,
          inf_cos=(), inf_scale=()) -> LightTree:
    """The tree over `count` emitters (bounds lo, hi, axis, cos_o, cos_e, phi, two: (count, ...)
    arrays). Its leaves are items: the emitters of one item_of value >= 0 (the triangles of
    a rectangle light, say) make one leaf, bounded by all of them, within which an emitter
    is picked by its share of the power; item_of < 0 or phi = 0: not in the tree. inf_*: the
    lights at infinity (emitter index, sun or world, direction towards the sun, cos of its
    half angle, irradiance E of a sun or the luminance integral of a world)."""
    lo, hi, axis = (np.asarray(a, np.float64).reshape(-1, 3) for a in (lo, hi, axis))
    cos_o, cos_e, phi = (np.asarray(a, np.float64).reshape(-1) for a in (cos_o, cos_e, phi))
    two = np.asarray(two, bool).reshape(-1)
    item_of = np.asarray(item_of, np.int64).reshape(-1).copy()
    item_of[~(phi > 0)] = -1
    items, item_of[item_of >= 0] = np.unique(item_of[item_of >= 0], return_inverse=True)
    b = _item_bounds(item_of, len(items), lo, hi, axis, cos_o, cos_e, phi, two)
    member, item_start, share, member_cdf = b.pop("member"), b.pop("start"), b.pop("share"), b.pop("cdf")
    order = _leaf_order(0.5 * (b["lo"] + b["hi"])) if len(items) else np.zeros(0, np.int64)
    n = len(order)
    M = max(2 * n - 1, 0)
    nodes = dict(lo=np.zeros((M, 3)), hi=np.zeros((M, 3)), axis=np.zeros((M, 3)), cos_o=np.zeros(M),
                 cos_e=np.zeros(M), phi=np.zeros(M), two=np.zeros(M, bool), right=np.full(M, -1, np.int64),
                 parent=np.full(M, -1, np.int64), light=np.full(M, -1, np.int64))
    leaf_of = np.full(n, -1, np.int64)
    for start, end, idx in reversed(_layout(n, nodes)):
        leaf = end - start == 1
        it, k = order[start[leaf]], idx[leaf]
        nodes["light"][k] = it
        leaf_of[it] = k
        for name in ("lo", "hi", "axis", "cos_o", "cos_e", "phi", "two"):
            nodes[name][k] = b[name][it]
        _merge(nodes, idx[~leaf])
    inf_light = np.asarray(inf_light, np.int64).reshape(-1)
    inf_of = np.full(count, -1, np.int64)
    inf_of[inf_light] = np.arange(len(inf_light))
    K = len(inf_light)
    inf = np.zeros((K, 6))
    inf[:, 0] = np.asarray(inf_sun, bool).reshape(K)
    if inf_w is not None:
        inf[:, 1:4] = np.asarray(inf_w, np.float64).reshape(K, 3)
    inf[:, 4], inf[:, 5] = np.asarray(inf_cos, np.float64).reshape(K), np.asarray(inf_scale, np.float64).reshape(K)
    return LightTree(_pack(nodes), nodes["right"], nodes["parent"], nodes["light"], leaf_of, item_of, share,
                     item_start, member, member_cdf, inf_of, inf, inf_light)


def _item_bounds(item_of, n_items, lo, hi, axis, cos_o, cos_e, phi, two):
    """Bounds of each item over its emitters, and the emitters of each (sorted by item)
    with their shares of its power and the cumulative shares."""
    member = np.flatnonzero(item_of >= 0)
    member = member[np.argsort(item_of[member], kind="stable")]
    it = item_of[member]
    start = np.searchsorted(it, np.arange(n_items + 1))
    out = dict(member=member, start=start.astype(np.int64))
    share = np.zeros(len(item_of))
    cdf = np.zeros(len(member))
    if not n_items:
        return dict(out, share=share, cdf=cdf, lo=np.zeros((0, 3)), hi=np.zeros((0, 3)))
    s = start[:-1]
    item_phi = np.add.reduceat(phi[member], s)
    share[member] = phi[member] / item_phi[it]
    cdf = np.cumsum(share[member])
    cdf -= np.concatenate([[0.0], cdf[start[1:-1] - 1]])[it]      # restart in each item
    cdf[start[1:] - 1] = 1.0
    # a cone of normals holding every member's: about their mean axis, out to the widest
    mean = np.add.reduceat(axis[member], s)
    norm = np.linalg.norm(mean, axis=1)
    w = np.where(norm[:, None] > 1e-9, mean / np.maximum(norm, 1e-300)[:, None], axis[member[s]])
    reach = np.arccos(np.clip(cos_o[member], -1, 1)) + np.arccos(np.clip(np.einsum("ij,ij->i", w[it], axis[member]), -1, 1))
    theta = np.maximum.reduceat(reach, s) + SLACK
    theta = np.where(norm > 1e-9, theta, np.pi)
    return dict(out, share=share, cdf=cdf, lo=np.minimum.reduceat(lo[member], s), hi=np.maximum.reduceat(hi[member], s),
                axis=w, cos_o=np.where(theta < np.pi, np.cos(np.minimum(theta, np.pi)), -1.0),
                cos_e=np.minimum.reduceat(cos_e[member], s), phi=item_phi,
                two=np.maximum.reduceat(two[member].astype(np.int8), s).astype(bool))


def _pack(nodes):
    """The node table the compiled code reads (LightTree.node)."""
    M = len(nodes["phi"])
    node = np.zeros((M, 12))
    half = 0.5 * (nodes["hi"] - nodes["lo"])
    node[:, CX:CX + 3] = 0.5 * (nodes["lo"] + nodes["hi"])
    node[:, R2] = np.einsum("ij,ij->i", half, half)
    node[:, AX:AX + 3] = nodes["axis"]
    node[:, COS_O] = nodes["cos_o"]
    node[:, SIN_O] = np.sqrt(np.maximum(0.0, 1.0 - nodes["cos_o"] ** 2))
    node[:, COS_E], node[:, PHI], node[:, TWO] = nodes["cos_e"], nodes["phi"], nodes["two"]
    return node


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


cos_sub = _jit(_cos_sub)


def _sin_sub(sin_a, cos_a, sin_b, cos_b):
    """sin(max(0, a - b))."""
    if cos_a > cos_b:
        return 0.0
    return sin_a * cos_b - cos_a * sin_b


sin_sub = _jit(_sin_sub)


def _importance(node, i, p, n):
    """Importance of node i (a row of LightTree.node) at point p (3-tuple) with normal n
    (3-tuple; zeros: none)."""
    dx, dy, dz = p[0] - node[i, CX], p[1] - node[i, CX + 1], p[2] - node[i, CX + 2]
    d2 = dx * dx + dy * dy + dz * dz
    r2 = node[i, R2]
    # directions from p to the box's bounding sphere: all of them from inside it
    if d2 > r2:
        s2 = r2 / d2
        cos_b, sin_b = np.sqrt(1.0 - s2), np.sqrt(s2)
    else:
        cos_b, sin_b = -1.0, 0.0
    inv = 1.0 / np.sqrt(d2) if d2 > 0 else 0.0
    wx, wy, wz = dx * inv, dy * inv, dz * inv
    cos_o = node[i, COS_O]
    if cos_o <= -1.0:          # normals all round (points, spheres): some faces p, cos_p = 1
        cos_p = 1.0
    else:
        cos_w = node[i, AX] * wx + node[i, AX + 1] * wy + node[i, AX + 2] * wz
        if node[i, TWO] != 0:
            cos_w = abs(cos_w)
        sin_w = np.sqrt(max(0.0, 1.0 - cos_w * cos_w))
        sin_o = node[i, SIN_O]
        cos_x = cos_sub(sin_w, cos_w, sin_o, cos_o)
        sin_x = sin_sub(sin_w, cos_w, sin_o, cos_o)
        cos_p = cos_sub(sin_x, cos_x, sin_b, cos_b)
        if cos_p < node[i, COS_E]:
            return 0.0
    imp = node[i, PHI] * cos_p / max(d2, r2, 1e-300)
    if n[0] != 0.0 or n[1] != 0.0 or n[2] != 0.0:
        cos_i = abs(wx * n[0] + wy * n[1] + wz * n[2])
        sin_i = np.sqrt(max(0.0, 1.0 - cos_i * cos_i))
        imp *= cos_sub(sin_i, cos_i, sin_b, cos_b)
    return max(imp, 0.0)


importance = _jit(_importance)


def _infinite_importance(inf, k, n):
    """Importance of light k at infinity (a row of LightTree.inf) at a point of normal n
    (module docstring)."""
    has_n = n[0] != 0.0 or n[1] != 0.0 or n[2] != 0.0
    s = inf[k, 5]
    if inf[k, 0] == 0:
        return np.pi * s * (0.25 if has_n else 1.0)
    if not has_n:
        return np.pi * s
    cos_i = min(abs(inf[k, 1] * n[0] + inf[k, 2] * n[1] + inf[k, 3] * n[2]), 1.0)
    sin_i = np.sqrt(max(0.0, 1.0 - cos_i * cos_i))
    cm = inf[k, 4]
    return np.pi * s * max(cos_sub(sin_i, cos_i, np.sqrt(max(0.0, 1.0 - cm * cm)), cm), 0.0)


infinite_importance = _jit(_infinite_importance)


def _root_importance(node, inf, p, n):
    """(importance of the tree's root, total with the lights at infinity)."""
    w_tree = importance(node, 0, p, n) if len(node) else 0.0
    total = w_tree
    for k in range(len(inf)):
        total += infinite_importance(inf, k, n)
    return w_tree, total


root_importance = _jit(_root_importance)


def _descend(node, right, leaf_item, p, n, u, pmf):
    """From the root to a leaf, each child by its share of the two importances: (item, its
    probability, a uniform left over)."""
    i = 0
    while right[i] >= 0:
        a, b = i + 1, right[i]
        ca, cb = importance(node, a, p, n), importance(node, b, p, n)
        s = ca + cb
        if not s > 0:
            return -1, 0.0, u
        pa, pb = ca / s, cb / s
        if u < pa:
            i, pmf, u = a, pmf * pa, min(u / pa, ONE_MINUS_EPS)
        else:
            i, pmf, u = b, pmf * pb, min((u - pa) / pb, ONE_MINUS_EPS)
    return leaf_item[i], pmf, u


descend = _jit(_descend)


def _choose(node, right, leaf_item, leaf_of, item_of, share, item_start, member, member_cdf, inf_of, inf, inf_light,
            p, n, u):
    """(emitter index, its probability) for a shading point p with normal n (3-tuples; n
    zeros: no surface, as in a medium) and a uniform u in [0, 1); (-1, 0) when no light
    can reach p. The arguments before p are a LightTree's fields."""
    w_tree, total = root_importance(node, inf, p, n)
    if not total > 0:
        return -1, 0.0
    x = u * total
    if not x < w_tree:
        x -= w_tree
        last = -1
        for k in range(len(inf)):
            wk = infinite_importance(inf, k, n)
            if wk > 0:
                last = k
                if x < wk:
                    return inf_light[k], wk / total
                x -= wk
        if last >= 0:            # rounding took x past the end
            return inf_light[last], infinite_importance(inf, last, n) / total
        x = w_tree * ONE_MINUS_EPS
    item, pmf, u = descend(node, right, leaf_item, p, n, min(x / w_tree, ONE_MINUS_EPS), w_tree / total)
    if item < 0:
        return -1, 0.0
    start = item_start[item]                 # the member by its share of the item's power
    e = member[start + cdf_index(member_cdf, start, item_start[item + 1] - start, u)]
    return e, pmf * share[e]


choose_arrays = _jit(_choose)


def _pmf(node, right, parent, leaf_of, item_of, share, inf_of, inf, p, n, light):
    """The probability with which choose picks emitter `light` (the arguments before p: a
    LightTree's fields)."""
    w_tree, total = root_importance(node, inf, p, n)
    if not total > 0:
        return 0.0
    k = inf_of[light]
    if k >= 0:
        return infinite_importance(inf, k, n) / total
    item = item_of[light]
    if item < 0:
        return 0.0
    i = leaf_of[item]
    pdf = w_tree / total * share[light]
    while i != 0:
        par = parent[i]
        a, b = par + 1, right[par]
        ca, cb = importance(node, a, p, n), importance(node, b, p, n)
        s = ca + cb
        if not s > 0:
            return 0.0
        pdf *= (ca if i == a else cb) / s
        i = par
    return pdf


pmf_arrays = _jit(_pmf)


def _tree_choose(t, px, py, pz, nx, ny, nz, u):
    """choose for a LightTree record t (the emitters' record holds one)."""
    return choose_arrays(t.node, t.right, t.leaf_item, t.leaf_of, t.item_of, t.share, t.item_start, t.member,
                         t.member_cdf, t.inf_of, t.inf, t.inf_light, (px, py, pz), (nx, ny, nz), u)


tree_choose = _jit(_tree_choose)


def _tree_pmf(t, px, py, pz, nx, ny, nz, light):
    return pmf_arrays(t.node, t.right, t.parent, t.leaf_of, t.item_of, t.share, t.inf_of, t.inf, (px, py, pz),
                      (nx, ny, nz), light)


tree_pmf = _jit(_tree_pmf)


def empty() -> LightTree:
    """A tree of no lights (the emitters' record without one), arrays of the built dtypes."""
    i, f = np.zeros(0, np.int64), np.zeros(0)
    return LightTree(np.zeros((0, 12)), i, i, i, i, i, f, i, i, f, i, np.zeros((0, 6)), i)


# ------------------------------------------------------------------ batches

def _choose_rows(node, right, leaf_item, leaf_of, item_of, share, item_start, member, member_cdf, inf_of, inf,
                 inf_light, x, nrm, pos, u, out_light, out_pmf):
    """choose for rows pos[i] of points x and normals nrm (N, 3), uniforms u[i]."""
    for i in range(len(pos)):
        a = pos[i]
        p = (np.float64(x[a, 0]), np.float64(x[a, 1]), np.float64(x[a, 2]))
        n = (np.float64(nrm[a, 0]), np.float64(nrm[a, 1]), np.float64(nrm[a, 2]))
        out_light[i], out_pmf[i] = choose_arrays(node, right, leaf_item, leaf_of, item_of, share, item_start, member,
                                                 member_cdf, inf_of, inf, inf_light, p, n, np.float64(u[i]))


choose_rows = _jit(_choose_rows)


def _pmf_rows(node, right, parent, leaf_of, item_of, share, inf_of, inf, x, nrm, light, out):
    for i in range(len(light)):
        p = (np.float64(x[i, 0]), np.float64(x[i, 1]), np.float64(x[i, 2]))
        n = (np.float64(nrm[i, 0]), np.float64(nrm[i, 1]), np.float64(nrm[i, 2]))
        out[i] = pmf_arrays(node, right, parent, leaf_of, item_of, share, inf_of, inf, p, n, light[i]) \
            if light[i] >= 0 else 0.0


pmf_rows = _jit(_pmf_rows)


def _choose_fields(t):
    return (t.node, t.right, t.leaf_item, t.leaf_of, t.item_of, t.share, t.item_start, t.member, t.member_cdf,
            t.inf_of, t.inf, t.inf_light)


def _pmf_fields(t):
    return t.node, t.right, t.parent, t.leaf_of, t.item_of, t.share, t.inf_of, t.inf


def _normals(n, count):
    return np.zeros((count, 3), np.float32) if n is None else n


def choose_many(tree, x, n, u, pos=None):
    """(emitter index, pmf) for each point x (N, 3) with normals n (None: none) and uniforms
    u (M,); pos: the rows of x and n to use (default all, M = N). The compiled code reads
    the tree's arrays one by one (a record passed down by value costs as much as the math)."""
    pos = np.arange(len(u), dtype=np.intp) if pos is None else pos
    light, prob = np.empty(len(pos), np.int64), np.empty(len(pos))
    choose_rows(*_choose_fields(tree), x, _normals(n, len(x)), pos, u, light, prob)
    return light, prob


def pmf_many(tree, x, n, light):
    out = np.empty(len(light))
    pmf_rows(*_pmf_fields(tree), x, _normals(n, len(x)), np.asarray(light, np.int64), out)
    return out


def choose(tree, p, n, u):
    """choose_many for one point p (3,), normal n (3,) or None, uniform u: (light, pmf)."""
    light, prob = choose_many(tree, np.asarray(p, np.float64).reshape(1, 3),
                              None if n is None else np.asarray(n, np.float64).reshape(1, 3), np.array([float(u)]))
    return int(light[0]), float(prob[0])


def pmf(tree, p, n, light):
    """pmf_many for one point p (3,), normal n (3,) or None, emitter `light`."""
    return float(pmf_many(tree, np.asarray(p, np.float64).reshape(1, 3),
                          None if n is None else np.asarray(n, np.float64).reshape(1, 3), [light])[0])
