"""Emissive triangles: mesh emission (two-sided, as Blender's Emission shader) and the
one-sided rectangle and disk area lights, which the scene preparation tessellates.

A point is uniform on the triangle, p = p0 + b1 e1 + b2 e2 with b1 = u2 sqrt(u1), b2 = 1 -
sqrt(u1), area density 1 / area (next-event estimation and light paths alike). Emission
is cosine-distributed about the geometric normal n: one-sided, pdf max(cos, 0) / pi; two-
sided, a side picked with probability 1/2 (u1 < 1/2, then rescaled), pdf |cos| / (2 pi).
Power: pi x area x sides x luminance(L).

A triangle whose material has an emission program (a texture) emits scale x the program's
factor at each point (core.shaders.run.emission_at); its L is that radiance's mean over the
triangle, which its power and the light tree take.

Scalar functions (compiled):
    triangle_point(p0, e1, e2, k, u1, u2) -> (px, py, pz) float32, on triangle k of the tables
    triangle_uv(u1, u2) -> (b1, b2), the barycentrics of that point
    uv_at(p0, e1, e2, k, px, py, pz) -> (b1, b2) float32 of point p on triangle k
    cosine_emission(nx, ny, nz, two_sided, u1, u2) -> (dx, dy, dz) float32
    area_pdf_dir(two_sided, c) -> float64 solid-angle density of a direction of cosine c"""
from __future__ import annotations

import numpy as np

from .. import geometry as geo      # a module: core.geometry may be mid-import (it imports core.kernels)
from ..kernels import _jit
from .warps import cosine_about


def _triangle_uv(u1, u2):
    """The barycentrics (b1, b2) of the uniform point of uniforms u1, u2."""
    su = np.sqrt(u1)
    return u2 * su, np.float32(1.0) - su


triangle_uv = _jit(_triangle_uv, inline="always")


def _triangle_point(p0, e1, e2, k, u1, u2):
    b1, b2 = triangle_uv(u1, u2)
    return (p0[k, 0] + e1[k, 0] * b1 + e2[k, 0] * b2, p0[k, 1] + e1[k, 1] * b1 + e2[k, 1] * b2,
            p0[k, 2] + e1[k, 2] * b1 + e2[k, 2] * b2)


triangle_point = _jit(_triangle_point)


def _uv_at(p0, e1, e2, k, px, py, pz):
    """The barycentrics (b1, b2) of point p on triangle k (float32, clamped to the
    triangle: a hit's rounding stays inside)."""
    dx, dy, dz = np.float64(px - p0[k, 0]), np.float64(py - p0[k, 1]), np.float64(pz - p0[k, 2])
    ax, ay, az = np.float64(e1[k, 0]), np.float64(e1[k, 1]), np.float64(e1[k, 2])
    bx, by, bz = np.float64(e2[k, 0]), np.float64(e2[k, 1]), np.float64(e2[k, 2])
    aa, ab, bb = ax * ax + ay * ay + az * az, ax * bx + ay * by + az * bz, bx * bx + by * by + bz * bz
    da, db = dx * ax + dy * ay + dz * az, dx * bx + dy * by + dz * bz
    det = aa * bb - ab * ab
    if not det > 0.0:
        return np.float32(0.0), np.float32(0.0)
    b1 = min(max((bb * da - ab * db) / det, 0.0), 1.0)
    b2 = min(max((aa * db - ab * da) / det, 0.0), 1.0 - b1)
    return np.float32(b1), np.float32(b2)


uv_at = _jit(_uv_at)


def _cosine_emission(nx, ny, nz, two_sided, u1, u2):
    top = np.float32(0.99999994)       # u1 < 1: never tangent
    if two_sided:
        flip = u1 < 0.5
        u1 = np.float32(2) * u1 if flip else np.float32(2) * u1 - np.float32(1.0)
        if flip:
            nx, ny, nz = -nx, -ny, -nz
    return cosine_about(nx, ny, nz, min(max(u1, np.float32(0.0)), top), u2)


cosine_emission = _jit(_cosine_emission)


def _area_pdf_dir(two_sided, c):
    c = np.float64(c)
    return (0.5 * abs(c) if two_sided else max(c, 0.0)) / np.pi


area_pdf_dir = _jit(_area_pdf_dir)


def _points(p0, e1, e2, k, u1, u2, p):
    for i in range(len(k)):
        p[i, 0], p[i, 1], p[i, 2] = triangle_point(p0, e1, e2, k[i], u1[i], u2[i])


_points_k = _jit(_points)


class EmissiveTriangles:
    """The emissive triangles' tables (triangle k: scene triangle tri_ids[k])."""

    def __init__(self, tri_ids, p0, e1, e2, ng, area, radiance, two_sided, n_scene_tris, group=None, prog=None,
                 scale=None, shading=None):
        """group: (n,) the light shape (rectangle, disk) each triangle belongs to, -1 for
        mesh triangles (the light tree takes a shape as one leaf). prog: (n,) the emission
        program row of each triangle (-1: none; the row in shading, the scene's
        core.surfaces.Geometry), scale: (n, 3) what its factor multiplies."""
        self.tri_ids = np.asarray(tri_ids, np.int64)
        self.group = None if group is None else np.asarray(group, np.int64)
        self.p0, self.e1, self.e2, self.ng = geo.columns(p0), geo.columns(e1), geo.columns(e2), geo.columns(ng)
        self.area = np.asarray(area, np.float64)
        self.L = geo.columns(np.asarray(radiance, np.float32).reshape(-1, 3))
        self.two_sided = np.asarray(two_sided, bool)
        self.n_scene_tris = n_scene_tris
        n = len(self.tri_ids)
        self.prog = np.full(n, -1, np.int64) if prog is None else np.asarray(prog, np.int64)
        self.scale = self.L if scale is None else geo.columns(np.asarray(scale, np.float32).reshape(-1, 3))
        self.shading = shading
        # per scene triangle: its row here, -1 if it does not emit (camera-path hits)
        self.slot = np.full(n_scene_tris, -1, np.int64)
        self.slot[self.tri_ids] = np.arange(len(self.tri_ids))

    def power(self) -> np.ndarray:
        sides = np.where(self.two_sided, 2.0, 1.0)
        return np.pi * self.area * sides * np.maximum(geo.luminance(self.L.astype(np.float64)), 0)

    def sample(self, k, u1, u2):
        """Uniform points on triangles k: p, n, L, two_sided, 1 / area (a batch of
        triangle_point, for callers outside the emitters)."""
        p = geo.vectors(len(k))
        _points_k(self.p0, self.e1, self.e2, np.asarray(k, np.int64), np.asarray(u1, np.float32),
                  np.asarray(u2, np.float32), p)
        return p, geo.rows(self.ng, k), geo.rows(self.L, k), self.two_sided[k], 1.0 / self.area[k]

    def scatter_select(self, select: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_scene_tris, np.float64)
        out[self.tri_ids] = select
        return out
