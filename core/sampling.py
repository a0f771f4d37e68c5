"""Random numbers and warps from the unit square.

Every batch of paths draws from its own PCG64 stream keyed by (seed, pass, batch), so an
image depends only on the seed, never on the thread count or the scheduling order."""
from __future__ import annotations

import numpy as np

from .geometry import stack3


def batch_rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *map(int, key)])))


def uniform(rng: np.random.Generator, n: int, k: int | None = None) -> np.ndarray:
    """n float32 uniforms in [0, 1), or an (n, k) batch of them stored column-major (each
    dimension one contiguous run, as the vector batches: see core.geometry)."""
    if k is None:
        return rng.random(n, dtype=np.float32)
    return rng.random((k, n), dtype=np.float32).T


def cosine_hemisphere(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Local direction around +z with density cos(theta)/pi."""
    r = np.sqrt(u1)
    phi = np.float32(2 * np.pi) * u2
    z = np.sqrt(np.maximum(0.0, 1.0 - u1))
    return stack3(r * np.cos(phi), r * np.sin(phi), z)


def uniform_sphere(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    z = 1.0 - 2.0 * u1
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.float32(2 * np.pi) * u2
    return stack3(r * np.cos(phi), r * np.sin(phi), z)


def uniform_triangle(u1: np.ndarray, u2: np.ndarray):
    """Barycentrics (b1, b2) uniform over a triangle (the weight of vertex 0 is 1-b1-b2)."""
    su = np.sqrt(u1)
    return u2 * su, 1.0 - su


def sample_discrete(cdf: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Indices drawn from a normalised CDF (last entry 1): the number of entries <= u, as
    np.searchsorted(side='right') counts them (for a few entries, by comparisons)."""
    if len(cdf) <= 8:
        u = np.asarray(u, np.float64)
        idx = np.zeros(len(u), np.int64)
        for c in cdf[:-1]:
            idx += u >= c
        return idx
    idx = np.searchsorted(cdf, u, side="right")
    return np.minimum(idx, len(cdf) - 1)
