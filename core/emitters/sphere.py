"""Sphere lights (Blender's point and spot lights with a radius r): uniform outward radiance
L, hit analytically (the Embree scene holds triangles only, and a tessellation would not
match the cone sampling: the sphere is exact both ways). A spot's mask (point.py) applies
to the radiance leaving the sphere.

Next-event estimation from x samples the cone the sphere subtends there: with d² = |c -
x|² and sin² theta_max = r² / d², 1 - cos theta_max = sin² / (1 + cos) (no cancellation),
directions uniform in the cone, pdf_w = 1 / (2 pi (1 - cos theta_max)), and y the near
intersection of the ray with the sphere. MIS sees it as the area density pdf_w |cos
theta_y| / |y - x|², the same number a camera path that hits y computes. From inside the
sphere there is no cone: pdf_w = 0 (the point's radiance is then dropped).

Light paths start at a uniform point of the sphere, 1 / (4 pi r²), and leave it with a
cosine-distributed direction about the outward normal, pdf cos / pi.

Scalar functions (compiled), c = (cx, cy, cz) the centre (float64):
    cone_pdf_at(cx, cy, cz, r, xx, xy, xz) -> pdf_w (float64)
    cone_point(cx, cy, cz, r, xx, xy, xz, u1, u2) -> (y, n: float32 x 6, pdf_w)
    area_point(cx, cy, cz, r, u1, u2) -> (y, n: float32 x 6), density 1 / (4 pi r²)
    hit_distance(cx, cy, cz, r, ox, oy, oz, dx, dy, dz, tmin) -> nearest t > tmin, or inf
The batch functions below run them over rows (tests, and the walk's crossings)."""
from __future__ import annotations

import numpy as np

from .. import geometry as geo      # a module: core.geometry may be mid-import (it imports core.kernels)
from ..kernels import _jit
from .warps import to_world, uniform_sphere


def _one_minus_cos_max(d2, r2):
    """1 - cos(theta_max) of the cone, without cancellation (sin² / (1 + cos))."""
    s2 = min(max(r2 / d2, 0.0), 1.0)
    return s2 / (1 + np.sqrt(1 - s2))


one_minus_cos_max = _jit(_one_minus_cos_max)


def _cone_pdf_at(cx, cy, cz, r, xx, xy, xz):
    vx, vy, vz = cx - np.float64(xx), cy - np.float64(xy), cz - np.float64(xz)
    d2 = vx * vx + vy * vy + vz * vz
    if not d2 > r * r:
        return 0.0
    om = one_minus_cos_max(d2, r * r)
    return 1.0 / (2 * np.pi * max(om, 1e-300)) if om > 0 else 0.0


cone_pdf_at = _jit(_cone_pdf_at)


def _cone_point(cx, cy, cz, r, xx, xy, xz, u1, u2):
    x0, x1, x2 = np.float64(xx), np.float64(xy), np.float64(xz)
    vx, vy, vz = cx - x0, cy - x1, cz - x2
    d2 = vx * vx + vy * vy + vz * vz
    out = d2 > r * r
    dc = np.sqrt(max(d2, 1e-300))
    om = one_minus_cos_max(d2, r * r) if out else 0.0
    one_minus = np.float64(u1) * om
    cos_t = 1 - one_minus
    sin_t = np.sqrt(max(0.0, one_minus * (2 - one_minus)))
    phi = 2 * np.pi * np.float64(u2)
    wx, wy, wz = to_world(sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t, vx / dc, vy / dc, vz / dc)
    # distance to the near intersection of the ray x + t w with the sphere
    t = dc * cos_t - np.sqrt(max(0.0, r * r - d2 * sin_t * sin_t))
    nx, ny, nz = x0 + t * wx - cx, x1 + t * wy - cy, x2 + t * wz - cz
    ln = np.sqrt(nx * nx + ny * ny + nz * nz)
    if not ln > 0:           # x at the centre: any normal
        nx, ny, nz, ln = 0.0, 0.0, 1.0, 1.0
    nx, ny, nz = nx / ln, ny / ln, nz / ln
    pdf = 1.0 / (2 * np.pi * max(om, 1e-300)) if out and om > 0 else 0.0
    # y exactly on the sphere
    return (np.float32(cx + r * nx), np.float32(cy + r * ny), np.float32(cz + r * nz),
            np.float32(nx), np.float32(ny), np.float32(nz), pdf)


cone_point = _jit(_cone_point)


def _area_point(cx, cy, cz, r, u1, u2):
    nx, ny, nz = uniform_sphere(u1, u2)
    return (np.float32(cx + r * np.float64(nx)), np.float32(cy + r * np.float64(ny)), np.float32(cz + r * np.float64(nz)),
            nx, ny, nz)


area_point = _jit(_area_point)


def _hit_distance(cx, cy, cz, r, ox, oy, oz, dx, dy, dz, tmin):
    qx, qy, qz = np.float64(ox) - cx, np.float64(oy) - cy, np.float64(oz) - cz
    b = qx * np.float64(dx) + qy * np.float64(dy) + qz * np.float64(dz)
    disc = b * b - (qx * qx + qy * qy + qz * qz - r * r)
    if not disc >= 0:
        return np.inf
    sq = np.sqrt(disc)
    if -b - sq > tmin:
        return -b - sq
    return -b + sq if -b + sq > tmin else np.inf


hit_distance = _jit(_hit_distance)


# --- batches


def _cone_rows(x, c, r, u1, u2, y, n, pdf):
    for i in range(len(pdf)):
        y[i, 0], y[i, 1], y[i, 2], n[i, 0], n[i, 1], n[i, 2], pdf[i] = cone_point(
            c[i, 0], c[i, 1], c[i, 2], r[i], x[i, 0], x[i, 1], x[i, 2], u1[i], u2[i])


_cone_rows_k = _jit(_cone_rows)


def _cone_pdf_rows(x, c, r, pdf):
    for i in range(len(pdf)):
        pdf[i] = cone_pdf_at(c[i, 0], c[i, 1], c[i, 2], r[i], x[i, 0], x[i, 1], x[i, 2])


_cone_pdf_rows_k = _jit(_cone_pdf_rows)


def _f64(a, shape=None):
    return np.ascontiguousarray(a, np.float64).reshape(shape) if shape else np.ascontiguousarray(a, np.float64)


def sample_cone(x, c, r, u1, u2):
    """Points y on the spheres (centres c (N, 3), radii r) seen from x, uniform in the
    subtended cone: y, the outward normal (float32) and the solid-angle density (0 inside)."""
    n = len(x)
    y, nrm, pdf = geo.vectors(n), geo.vectors(n), np.empty(n)
    _cone_rows_k(_f64(x, (n, 3)), _f64(c, (n, 3)), _f64(np.broadcast_to(r, (n,))),
                 np.ascontiguousarray(u1, np.float32), np.ascontiguousarray(u2, np.float32), y, nrm, pdf)
    return y, nrm, pdf


def cone_pdf(x, c, r):
    """Solid-angle density of the cone sampling from points x (0 inside the sphere)."""
    n = len(x)
    pdf = np.empty(n)
    _cone_pdf_rows_k(_f64(x, (n, 3)), _f64(c, (n, 3)), _f64(np.broadcast_to(r, (n,))), pdf)
    return pdf
