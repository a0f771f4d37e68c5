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
