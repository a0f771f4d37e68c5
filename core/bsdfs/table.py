"""The material table record the compiled BSDFs read: MaterialTable, a namedtuple of
contiguous arrays with one row per material (numba passes it to compiled code as one
argument), built once per table of BsdfParams (BsdfParams.compiled()).

Mix rows are flattened here: a Mix row k's leaves (the non-Mix materials its nested Mix
Shaders end in) are rows leaf_start[k] .. leaf_start[k] + leaf_count[k] - 1 of leaf_mat
(their material rows), leaf_weight (the product of the factors on the way down, float64)
and leaf_tint (the leaf's table colour times the colours of the Mixes between; the Mix
row's own colour is the per-hit one, which tints the leaves of side color_side[k] only
where that is 0 or 1) and leaf_side (0: under the Mix's first component,
1: its second). Leaves of weight 0 are left out. A Mix row whose factor comes per point
(point_inputs) keeps both sides, leaf_weight being a leaf's weight within its side. The albedo tables
of core.bsdfs.albedo ride along as E, Eavg and S."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from . import MIX, albedo

MaterialTable = namedtuple("MaterialTable", [
    "kind", "color", "ior", "alpha", "metallic", "transmission", "specular", "transmission_only", "delta_only",
    "multiscatter", "principled_v1", "point_inputs", "color_side", "coat", "coat_alpha", "coat_ior", "coat_tint", "leaf_start", "leaf_count", "leaf_mat", "leaf_weight", "leaf_tint",
    "leaf_side",
    "E", "Eavg", "S"])

# (field, dtype) of the per-material columns: fixed, so that compiled code sees one type
_COLUMNS = (("kind", np.int32), ("ior", np.float32), ("alpha", np.float32), ("metallic", np.float32),
            ("transmission", np.float32), ("specular", np.float32), ("transmission_only", np.bool_),
            ("delta_only", np.bool_), ("multiscatter", np.bool_), ("principled_v1", np.bool_),
            ("point_inputs", np.bool_), ("color_side", np.int8), ("coat", np.float32), ("coat_alpha", np.float32), ("coat_ior", np.float32))
MAX_MIX_DEPTH = 64


def _rows(p, table):
    """The materials of BsdfParams p, and of its `table` (the rows Mix rows refer to) when
    that is another one: (columns, mix references as rows of the result)."""
    parts = [p] if table is None or table is p else [p, table]
    cols = {name: np.concatenate([np.asarray(q.__getattribute__(name)) for q in parts]) for name, _ in _COLUMNS}
    cols["color"] = np.concatenate([np.asarray(q.color, np.float32).reshape(-1, 3) for q in parts])
    cols["coat_tint"] = np.concatenate([np.asarray(q.coat_tint, np.float32).reshape(-1, 3) for q in parts])
    off = len(p) if len(parts) == 2 else 0        # p's Mix rows refer to the table's rows
    refs = [(np.asarray(q.mix_a, np.int64) + o, np.asarray(q.mix_b, np.int64) + o,
             np.asarray(q.mix_factor, np.float64)) for q, o in zip(parts, (off, off))]
    return cols, tuple(np.concatenate(r) for r in zip(*refs))


def _leaves(k, kind, color, mix_a, mix_b, factor, out, weight=1.0, tint=(1.0, 1.0, 1.0), depth=0, side=None,
            top=None):
    """Append the (material, weight, tint, side) leaves of Mix row k to out: side 0 under
    the top Mix's first component, 1 under its second; `top`: the top Mix's weights of
    its two components (None: 1 - factor and factor)."""
    if depth > MAX_MIX_DEPTH:
        raise ValueError(f"material {k}: Mix Shaders nested deeper than {MAX_MIX_DEPTH} (a cycle?)")
    f = float(factor[k])
    for i, (child, w) in enumerate(zip((int(mix_a[k]), int(mix_b[k])), top or (1.0 - f, f))):
        s = i if side is None else side
        if w * weight <= 0:
            continue
        if not 0 <= child < len(kind):
            raise ValueError(f"material {k}: Mix component {child} is not a material of the table")
        t = tuple(tint[c] * float(color[child, c]) for c in range(3))
        if kind[child] == MIX:
            _leaves(child, kind, color, mix_a, mix_b, factor, out, w * weight, t, depth + 1, s)
        else:
            out.append((child, w * weight, t, s))


def build(p) -> MaterialTable:
    cols, (mix_a, mix_b, factor) = _rows(p, getattr(p, "table", None))
    kind, n = cols["kind"], len(cols["kind"])
    start, count = np.zeros(n, np.int64), np.zeros(n, np.int64)
    leaves = []
    is_mix = np.flatnonzero(kind == MIX)
    # rows with the same components and factor share their leaves (a table of per-point
    # rows repeats them)
    keys = np.stack([mix_a[is_mix], mix_b[is_mix], factor[is_mix].view(np.int64),
                     cols["point_inputs"][is_mix].astype(np.int64)], 1)
    uniq, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    point = cols["point_inputs"]
    for u, k in enumerate(is_mix[first]):
        s0 = len(leaves)
        # a factor given per point: both sides' leaves at their weight within the side
        _leaves(k, kind, cols["color"], mix_a, mix_b, factor, leaves, top=(1.0, 1.0) if point[k] else None)
        start[is_mix[inverse.reshape(-1) == u]] = s0
        count[is_mix[inverse.reshape(-1) == u]] = len(leaves) - s0
    t = albedo.tables()
    c = lambda a, dt: np.ascontiguousarray(a, dt)
    return MaterialTable(
        **{name: c(cols[name], dt) for name, dt in _COLUMNS}, color=c(cols["color"], np.float32),
        coat_tint=c(cols["coat_tint"], np.float32),
        leaf_start=start, leaf_count=count, leaf_mat=c([l[0] for l in leaves], np.int64).reshape(-1),
        leaf_weight=c([l[1] for l in leaves], np.float64).reshape(-1),
        leaf_tint=c([l[2] for l in leaves], np.float32).reshape(-1, 3),
        leaf_side=c([l[3] for l in leaves], np.int8).reshape(-1),
        E=c(t["E"], np.float64), Eavg=c(t["Eavg"], np.float64), S=c(t["S"], np.float64))
