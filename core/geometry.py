"""Vector helpers on structure-of-arrays batches: (N, 3) float32 arrays, one row a vector."""
from __future__ import annotations

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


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
    t, b = frame(n)
    return local[:, 0:1] * t + local[:, 1:2] * b + local[:, 2:3] * n


def reflect(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror direction of w (pointing away from the surface) about n."""
    return 2.0 * dot(w, n)[:, None] * n - w


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=rgb.dtype)


def area_density(pdf_solid_angle, cos_at_target, dist2):
    """Convert a solid-angle density at one vertex into an area density at the next."""
    return pdf_solid_angle * np.abs(cos_at_target) / dist2
