"""Which emitter a sample uses: a step of its own, before a point is sampled on the chosen
emitter by its kind (dispatch.py).

Light paths pick emitter k with probability select[k] proportional to its power (lights
at infinity: the power through the disk of the scene's bounding sphere), by binary search
of the CDF. Next-event estimation picks it by the light tree (light_tree.py: by its
estimated contribution at the shading point x of normal n) when the record holds one
(et.tree: empty arrays when there is none, or light_sampling is "power"), else by power
too; the same next-event probability then enters s = 1 and s = 0's rival density.

Scalar functions (compiled), et: the EmitterTable:
    pick_origin(et, u) -> (k, probability)     the emitter a light path starts from
    pick_nee(et, u, xx, xy, xz, nx, ny, nz) -> (k, probability)   the emitter next-event
                                               estimation from x joins (-1, 0: the tree
                                               finds no light that reaches x)
    nee_select_pdf(et, k, xx, xy, xz, nx, ny, nz) -> probability that pick_nee gives k
Loops over rows read et.tree, et.cdf and et.select once, before the loop, and pick by
tree_choose(tree, ...) or power_pick(cdf, select, u) themselves, as pick_nee does (a
function that reads a record in a branch counts references to its arrays on every call)."""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from .light_tree import tree_choose, tree_pmf
from .warps import cdf_index


def _pick_origin(et, u):
    k = cdf_index(et.cdf, 0, len(et.cdf), np.float64(u))
    return k, et.select[k]


pick_origin = _jit(_pick_origin)


def _power_pick(cdf, select, u):
    k = cdf_index(cdf, 0, len(cdf), np.float64(u))
    return k, select[k]


power_pick = _jit(_power_pick)


def _pick_nee(et, u, xx, xy, xz, nx, ny, nz):
    cdf, select, tree = et.cdf, et.select, et.tree
    if len(tree.share) == 0:
        return power_pick(cdf, select, u)
    return tree_choose(tree, np.float64(xx), np.float64(xy), np.float64(xz), np.float64(nx), np.float64(ny),
                       np.float64(nz), np.float64(u))


pick_nee = _jit(_pick_nee)


def _nee_select_pdf(et, k, xx, xy, xz, nx, ny, nz):
    select, tree = et.select, et.tree
    if len(tree.share) == 0:
        return select[k]
    return tree_pmf(tree, np.float64(xx), np.float64(xy), np.float64(xz), np.float64(nx), np.float64(ny),
                    np.float64(nz), k)


nee_select_pdf = _jit(_nee_select_pdf)
