"""Emissive triangles: mesh emission (two-sided, as Blender's Emission shader) and the
one-sided rectangle and disk area lights, which the scene preparation tessellates.
Uniform area sampling; emission is cosine-distributed about the geometric normal."""
from __future__ import annotations

import numpy as np

from ..geometry import columns, full_vectors, luminance, rows, scale, to_world, where3, zero_vectors
from ..sampling import cosine_hemisphere, uniform_triangle


class EmissiveTriangles:
    def __init__(self, tri_ids, p0, e1, e2, ng, area, radiance, two_sided, n_scene_tris, group=None):
        """group: (n,) the light shape (rectangle, disk) each triangle belongs to, -1 for
        mesh triangles (the light tree takes a shape as one leaf)."""
        self.tri_ids = np.asarray(tri_ids, np.int64)
        self.group = None if group is None else np.asarray(group, np.int64)
        self.p0, self.e1, self.e2, self.ng = columns(p0), columns(e1), columns(e2), columns(ng)
        self.area = np.asarray(area, np.float64)
        self.L = columns(np.asarray(radiance, np.float32).reshape(-1, 3))
        self.two_sided = np.asarray(two_sided, bool)
        self.n_scene_tris = n_scene_tris
        # rows every triangle shares (one light's radiance, a rectangle's normal): filled
        # rather than gathered, 1/6 of the cost
        self._same = {name: a[0] for name, a in (("ng", self.ng), ("L", self.L), ("area", self.area),
                                                 ("two_sided", self.two_sided)) if len(a) and (a == a[0]).all()}
        # per scene triangle lookups for camera-path hits
        self._slot = np.full(n_scene_tris, -1, np.int64)
        self._slot[self.tri_ids] = np.arange(len(self.tri_ids))

    def power(self) -> np.ndarray:
        sides = np.where(self.two_sided, 2.0, 1.0)
        return np.pi * self.area * sides * np.maximum(luminance(self.L.astype(np.float64)), 0)

    def scatter_select(self, select: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_scene_tris, np.float64)
        out[self.tri_ids] = select
        return out

    def sample(self, k, u1, u2):
        b1, b2 = uniform_triangle(u1, u2)
        p = rows(self.p0, k) + scale(rows(self.e1, k), b1) + scale(rows(self.e2, k), b2)
        return (p, self._per_row("ng", k), self._per_row("L", k), self._per_row("two_sided", k),
                1.0 / self._per_row("area", k))

    def _per_row(self, name, k):
        same = self._same.get(name)
        if same is None:
            a = getattr(self, name)
            return rows(a, k) if a.ndim == 2 else a[k]
        return full_vectors(len(k), same, same.dtype) if np.ndim(same) else np.full(len(k), same)

    def lookup(self, tri):
        """Radiance, sidedness and area of scene triangles (zero radiance if not emissive)."""
        slot = self._slot[tri]
        em = slot >= 0
        s = np.where(em, slot, 0)
        if len(self.tri_ids) == 0:
            n = len(tri)
            return zero_vectors(n), np.ones(n, bool), np.ones(n)
        L = where3(em, rows(self.L, s), 0)
        return L, np.where(em, self.two_sided[s], True), np.where(em, self.area[s], 1.0)


def sample_direction(n, two_sided, u1, u2):
    """Cosine-weighted about n; two-sided emitters pick a side with probability 1/2."""
    if not two_sided.any():        # one-sided lights (rectangles, disks): no side to pick
        return to_world(cosine_hemisphere(np.minimum(u1, np.float32(0.99999994)), u2), n)
    flip = two_sided & (u1 < 0.5)
    u1 = np.where(two_sided, np.where(flip, 2 * u1, 2 * u1 - 1), u1).astype(np.float32)
    u1 = np.clip(u1, 0, np.float32(0.99999994))
    nn = where3(flip, -n, n, n.dtype)
    return to_world(cosine_hemisphere(u1, u2), nn)
