"""Vector helpers on structure-of-arrays batches: (N, 3) float32 arrays, one row a vector,
stored column-major (Fortran order: x, y and z each one contiguous run).

In C order numpy walks an (N, 3) array element-strided whenever it reads one component,
broadcasts an (N,) column or reduces over axis 1. Measured on 131k vectors, column-major
makes reading one component 4.5x faster, a broadcast column 5x and a dot product 1.4x.
Column-major batches keep numpy's indexing (a[:, 0], a[i], a * s[:, None]) while every
component is a flat array, and embreex reads them as they are (it takes strided buffers).
The helpers below make and keep that layout: `vectors`, `stack3`, `full_vectors` and
`outer` make batches, `rows` and `put_rows` gather and scatter them, `scale`, `dot` and
`max3` work per component. An operation on two batches of different layouts is still
right, only slower, so a C-order input (a user's array) is never an error."""
from __future__ import annotations

import numpy as np

from .kernels import offset_bounds, offset_rows

def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    p = a * b
    return p[:, 0] + p[:, 1] + p[:, 2]


def dotc(a: np.ndarray, c) -> np.ndarray:
    """a . c for a constant 3-vector c (float64 c promotes, as a @ c would)."""
    return a[:, 0] * c[0] + a[:, 1] * c[1] + a[:, 2] * c[2]


def vectors(n: int, dtype=np.float32) -> np.ndarray:
    """An uninitialised (n, 3) batch, column-major."""
    return np.empty((3, n), dtype).T


def columns(a, dtype=np.float32) -> np.ndarray:
    """`a` as an (N, 3) column-major batch of `dtype` (no copy when it is one)."""
    a = np.asarray(a, dtype)
    if a.ndim == 2 and not a.flags.f_contiguous:
        a = np.asfortranarray(a)
    return a


def kernel_batch(a, dtype=np.float32) -> np.ndarray:
    """`a` (n, k) laid out as the walk's batches, which the compiled kernels are compiled
    for: column-major with two rows at least (numba types a one-row array as C-ordered, a
    second signature to compile); rows past n are zeros."""
    a = np.asarray(a, dtype)
    if len(a) >= 2 and a.flags.f_contiguous:
        return a
    out = np.zeros((a.shape[1], max(len(a), 2)), dtype).T
    out[:len(a)] = a
    return out


def zero_vectors(n: int, dtype=np.float32) -> np.ndarray:
    return np.zeros((3, n), dtype).T


def full_vectors(n: int, v, dtype=np.float32) -> np.ndarray:
    """n copies of the 3-vector v, column-major (np.tile and np.broadcast_to make C order
    or stride 0)."""
    out = np.empty((3, n), dtype)
    out[:] = np.asarray(v)[:, None]
    return out.T


def outer(s, v, dtype=None) -> np.ndarray:
    """s[:, None] * v for an (N,) s and a 3-vector v, column-major (numpy makes that
    product C order); computed in the dtype numpy would use (default)."""
    s, v = np.asarray(s), np.asarray(v)
    dtype = np.result_type(s, v) if dtype is None else dtype
    out = np.empty((3, len(s)), dtype)
    for c in range(3):
        np.multiply(s, v[c], out=out[c], dtype=dtype)
    return out.T


def stack3(x, y, z, dtype=np.float32) -> np.ndarray:
    """The batch with columns x, y, z (column-major; scalars broadcast)."""
    n = max(np.size(x), np.size(y), np.size(z))
    out = np.empty((3, n), dtype)
    out[0], out[1], out[2] = x, y, z
    return out.T


def _column_major(a: np.ndarray) -> bool:
    # each component one contiguous run: column-major batches and their first rows (a
    # one-row table is both C and F contiguous: its gathers are column-major batches too)
    return a.ndim == 2 and (a.flags.f_contiguous or (a.strides[0] == a.itemsize and a.shape[1] > 1))


def rows(a: np.ndarray, idx) -> np.ndarray:
    """a[idx] for integer row indices, in a's layout (np.take is ~5x faster than fancy
    indexing; on a column-major batch it gathers the three contiguous components)."""
    if _column_major(a):
        return np.take(a.T, idx, axis=1).T
    return np.take(a, idx, axis=0)


def put_rows(dst: np.ndarray, idx, src) -> None:
    """dst[idx] = src for (N, 3) float32 arrays and integer row indices."""
    if _column_major(dst):
        dst.T[:, idx] = np.asarray(src).T
        return
    dst[idx] = src


def max3(a: np.ndarray) -> np.ndarray:
    """a.max(axis=1) of an (N, 3) array (the reduction over a short axis is ~30x slower)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def scale(a: np.ndarray, s: np.ndarray, dtype=np.float32) -> np.ndarray:
    """a * s[:, None] in `dtype`, one component at a time, column-major."""
    out = np.empty(a.shape[::-1], dtype).T
    s = np.asarray(s, dtype)
    for c in range(a.shape[1]):
        np.multiply(a[:, c], s, out=out[:, c])
    return out


def where3(mask: np.ndarray, a, b, dtype=np.float32) -> np.ndarray:
    """np.where(mask[:, None], a, b) for (N, 3) batches, 3-vectors or scalars, as a
    column-major batch whatever the inputs' layouts."""
    n = len(mask)
    out = np.empty((3, n), dtype)
    a2, b2 = np.asarray(a), np.asarray(b)
    for c in range(3):
        ac = a2[..., c] if a2.ndim else a2
        bc = b2[..., c] if b2.ndim else b2
        out[c] = np.where(mask, ac, bc)
    return out.T


def norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(dot(a, a))


def normalize(a: np.ndarray) -> np.ndarray:
    n = norm(a)
    n = np.where(n > 0, n, 1)
    out = vectors(len(a), np.result_type(a.dtype, n.dtype))
    for c in range(3):
        np.divide(a[:, c], n, out=out[:, c])
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.ndim != 2 or b.ndim != 2:
        return np.cross(a, b)
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return stack3(ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx, np.result_type(a.dtype, b.dtype))


def frame(n: np.ndarray):
    """Orthonormal tangents (t, b) for unit normals n, branch-free (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + n[:, 2])
    bxy = n[:, 0] * n[:, 1] * a
    t = stack3(1.0 + sign * n[:, 0] * n[:, 0] * a, sign * bxy, -sign * n[:, 0], n.dtype)
    b = stack3(bxy, sign + n[:, 1] * n[:, 1] * a, -n[:, 1], n.dtype)
    return t, b


def to_world(local: np.ndarray, n: np.ndarray) -> np.ndarray:
    """local[:, 0] t + local[:, 1] b + local[:, 2] n with frame(n)'s tangents, per component."""
    nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
    sign = np.where(nz >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + nz)
    bxy = nx * ny * a
    lx, ly, lz = local[:, 0], local[:, 1], local[:, 2]
    out = vectors(len(n), np.result_type(local.dtype, n.dtype))
    out[:, 0] = lx * (1.0 + sign * nx * nx * a) + ly * bxy + lz * nx
    out[:, 1] = lx * (sign * bxy) + ly * (sign + ny * ny * a) + lz * ny
    out[:, 2] = lx * (-sign * nx) + ly * (-ny) + lz * nz
    return out


def reflect(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror direction of w (pointing away from the surface) about n."""
    return scale(n, 2.0 * dot(w, n), np.result_type(w.dtype, n.dtype)) - w


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=rgb.dtype)


def area_density(pdf_solid_angle, cos_at_target, dist2):
    """Convert a solid-angle density at one vertex into an area density at the next."""
    return pdf_solid_angle * np.abs(cos_at_target) / dist2


# --- ray offsets: the rule of core.kernels over rows


def offset_bound(p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """How far off its surface a float32 point p may lie along the unit normal n, as Embree
    sees it (core.kernels.offset_bound), for rows of p and n."""
    p, n = np.asarray(p, np.float32), np.asarray(n, np.float32)
    out = np.empty(len(p), np.float32)
    offset_bounds(p, n, out)
    return out


def offset_rays(p: np.ndarray, n: np.ndarray, d: np.ndarray, floor=None) -> np.ndarray:
    """Origins of rays leaving surface points p along directions d, moved off the surface
    as the walk's are (core.kernels.offset_rows; floor: the bound of each point's
    triangle, PreparedScene.tri_bound)."""
    out = vectors(len(p))
    offset_rows(p, n, d, _NO_FLOOR if floor is None else np.asarray(floor, np.float32), out)
    return out


_NO_FLOOR = np.zeros(0, np.float32)
