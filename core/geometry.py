"""Vector helpers on structure-of-arrays batches: (N, 3) float32 arrays, one row a vector.

numpy walks an (N, 3) array row by row whenever an operation cannot treat it as one flat
run: fancy indexing along axis 0, reductions over axis 1, broadcasting an (N,) column.
Each row then costs ~5-40 ns of iterator overhead, 5-30x the flat operation. The helpers
below (`rows`, `put_rows`, `max3`, `scale`, `dot`) do those operations per component or
through np.take instead, which is what the hot loops use."""
from __future__ import annotations

import numpy as np

_V12 = np.dtype((np.void, 12))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    p = a * b
    return p[:, 0] + p[:, 1] + p[:, 2]


def dotc(a: np.ndarray, c) -> np.ndarray:
    """a . c for a constant 3-vector c (float64 c promotes, as a @ c would)."""
    return a[:, 0] * c[0] + a[:, 1] * c[1] + a[:, 2] * c[2]


def rows(a: np.ndarray, idx) -> np.ndarray:
    """a[idx] for integer row indices (np.take is ~5x faster than fancy indexing)."""
    return np.take(a, idx, axis=0)


def put_rows(dst: np.ndarray, idx, src) -> None:
    """dst[idx] = src for (N, 3) float32 arrays and integer row indices."""
    if dst.ndim == 2 and dst.dtype == np.float32 and dst.shape[1] == 3 and dst.flags.c_contiguous:
        s = np.ascontiguousarray(src, np.float32)
        if s.shape == (len(idx), 3):
            dst.view(_V12)[idx, 0] = s.view(_V12)[:, 0]
            return
    dst[idx] = src


def max3(a: np.ndarray) -> np.ndarray:
    """a.max(axis=1) of an (N, 3) array (the reduction over a short axis is ~30x slower)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def scale(a: np.ndarray, s: np.ndarray, dtype=np.float32) -> np.ndarray:
    """a * s[:, None] in `dtype`, one component at a time."""
    out = np.empty(a.shape, dtype)
    s = np.asarray(s, dtype)
    for c in range(a.shape[1]):
        np.multiply(a[:, c], s, out=out[:, c])
    return out


def norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(dot(a, a))


def normalize(a: np.ndarray) -> np.ndarray:
    n = norm(a)
    return a / np.where(n > 0, n, 1)[:, None]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.cross(a, b)


def frame(n: np.ndarray):
    """Orthonormal tangents (t, b) for unit normals n, branch-free (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + n[:, 2])
    bxy = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] * n[:, 0] * a, sign * bxy, -sign * n[:, 0]], axis=1)
    b = np.stack([bxy, sign + n[:, 1] * n[:, 1] * a, -n[:, 1]], axis=1)
    return t, b


def to_world(local: np.ndarray, n: np.ndarray) -> np.ndarray:
    """local[:, 0] t + local[:, 1] b + local[:, 2] n with frame(n)'s tangents, per component."""
    nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
    sign = np.where(nz >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + nz)
    bxy = nx * ny * a
    lx, ly, lz = local[:, 0], local[:, 1], local[:, 2]
    out = np.empty(n.shape, np.result_type(local.dtype, n.dtype))
    out[:, 0] = lx * (1.0 + sign * nx * nx * a) + ly * bxy + lz * nx
    out[:, 1] = lx * (sign * bxy) + ly * (sign + ny * ny * a) + lz * ny
    out[:, 2] = lx * (-sign * nx) + ly * (-ny) + lz * nz
    return out


def reflect(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror direction of w (pointing away from the surface) about n."""
    return 2.0 * dot(w, n)[:, None] * n - w


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=rgb.dtype)


def area_density(pdf_solid_angle, cos_at_target, dist2):
    """Convert a solid-angle density at one vertex into an area density at the next."""
    return pdf_solid_angle * np.abs(cos_at_target) / dist2
