"""Scalar warps from the unit square the emitters sample with (compiled; core.sampling has
the batch warps of the rest of the renderer):

    uniform_sphere(u1, u2)                 z = 1 - 2 u1, phi = 2 pi u2: density 1 / (4 pi)
    cosine_about(nx, ny, nz, u1, u2)       Malley's method (r = sqrt(u1), phi = 2 pi u2)
                                           about unit n: density cos / pi
    cone_about(ax, ay, az, cos_max, u1, u2)  uniform in the cone around unit a (float64):
                                           cos = 1 - u1 (1 - cos_max), density
                                           1 / (2 pi (1 - cos_max))
    to_world(lx, ly, lz, nx, ny, nz)       local (t, b, n) coordinates to world, the frame
                                           of Duff et al. 2017 (geometry.frame)
    cdf_index(cdf, lo, n, x)               the entry a uniform x picks from the CDF
                                           cdf[lo : lo + n] (binary search)

float32 in, float32 out (the emission directions of triangles, spheres and point lights,
as numpy computed them), except cone_about, which works in float64 and rounds once."""
from __future__ import annotations

import numpy as np

from ..kernels import _jit


def _to_world(lx, ly, lz, nx, ny, nz):
    one = np.float32(1.0)     # float32 stays float32, float64 promotes (exactly)
    sign = one if nz >= 0 else -one
    a = -one / (sign + nz)
    bxy = nx * ny * a
    wx = lx * (one + sign * nx * nx * a) + ly * bxy + lz * nx
    wy = lx * (sign * bxy) + ly * (sign + ny * ny * a) + lz * ny
    wz = lx * (-sign * nx) + ly * (-ny) + lz * nz
    return wx, wy, wz


to_world = _jit(_to_world)


def _uniform_sphere(u1, u2):
    z = np.float32(1.0) - np.float32(2.0) * np.float32(u1)
    r = np.sqrt(max(np.float32(0.0), np.float32(1.0) - z * z))
    phi = np.float32(2 * np.pi) * np.float32(u2)
    return r * np.cos(phi), r * np.sin(phi), z


uniform_sphere = _jit(_uniform_sphere)


def _cosine_about(nx, ny, nz, u1, u2):
    """u1 < 1 (the caller clamps it): the direction is never tangent."""
    r = np.sqrt(u1)
    phi = np.float32(2 * np.pi) * u2
    lz = np.sqrt(max(np.float32(0.0), np.float32(1.0) - u1))
    return to_world(r * np.cos(phi), r * np.sin(phi), lz, nx, ny, nz)


cosine_about = _jit(_cosine_about)


def _cone_about(ax, ay, az, cos_max, u1, u2):
    c = 1.0 - np.float64(u1) * (1.0 - cos_max)
    s = np.sqrt(max(0.0, 1.0 - c * c))
    phi = 2 * np.pi * np.float64(u2)
    wx, wy, wz = to_world(s * np.cos(phi), s * np.sin(phi), c, ax, ay, az)
    ox, oy, oz = np.float32(wx), np.float32(wy), np.float32(wz)
    # float32 rounding can put a direction on the rim just outside the cone: pull it
    # towards the axis, so every sample lies where the pdf and the emission are non-zero
    for eps in (1e-7, 1e-6, 1e-5):
        if np.float64(ox) * ax + np.float64(oy) * ay + np.float64(oz) * az >= cos_max:
            break
        vx, vy, vz = wx + eps * ax, wy + eps * ay, wz + eps * az
        inv = 1.0 / np.sqrt(vx * vx + vy * vy + vz * vz)
        ox, oy, oz = np.float32(vx * inv), np.float32(vy * inv), np.float32(vz * inv)
    return ox, oy, oz


cone_about = _jit(_cone_about)


def _cdf_index(cdf, lo, n, x):
    """The number of entries of cdf[lo : lo + n - 1] that are <= x: the index a uniform x
    picks from the normalised CDF cdf[lo : lo + n] (np.searchsorted(side='right'),
    clamped to n - 1)."""
    a, b = lo, lo + n - 1
    while a < b:
        mid = (a + b) // 2
        if cdf[mid] <= x:
            a = mid + 1
        else:
            b = mid
    return a - lo


cdf_index = _jit(_cdf_index)
