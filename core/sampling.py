"""Random numbers and warps from the unit square.

A path's first decisions take stratified values (Sampler: Owen-scrambled Sobol points per
pixel, keyed by the seed, the pixel, the sample index and the decision); the rest come
from a PCG64 stream per batch keyed by (seed, batch). Neither depends on the thread count
or the scheduling order, so neither does the image."""
from __future__ import annotations

import numpy as np

from .geometry import stack3
from .kernels import njit


def batch_rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *map(int, key)])))


def uniform(rng, n: int, k: int | None = None, group: int | None = None, layout=None, rows=None) -> np.ndarray:
    """n float32 uniforms in [0, 1), or an (n, k) batch of them stored column-major (each
    dimension one contiguous run, as the vector batches: see core.geometry). rng is a
    numpy Generator or a Sampler; a Sampler given a group (and the column layout, and the
    rows of its batch the values are for: None, all) draws stratified values."""
    if isinstance(rng, Sampler):
        if group is not None and k is not None:
            return rng.draw(n, k, group, layout or BSDF, rows)
        rng = rng.rng
    if k is None:
        return rng.random(n, dtype=np.float32)
    return rng.random((k, n), dtype=np.float32).T


# --- the stratified sampler
#
# Each decision of a path (the film point, the lens point, the BSDF sample at camera vertex
# 3, the light chosen from it...) is one "group": one or two "patterns" of up to four
# dimensions. A pixel's samples 0, 1, 2, ... take the points of a 4-D Sobol sequence in each
# pattern, Owen-scrambled (Burley, "Practical Hash-based Owen Scrambling", 2020): the sample
# index is shuffled by a nested uniform scramble keyed by (seed, pixel, group, pattern),
# which keeps every power-of-two prefix a permutation of the first points, then each
# coordinate is scrambled by its own key. Any prefix of 2^m samples of a pixel is
# stratified into 2^m intervals in each dimension and is a (0, m, 2)-net in Sobol
# dimensions 0 and 1 (the pair a warp reads). Groups and patterns are independent
# randomisations of each other, so every sample is still a uniform point of the path
# space: the estimator is unbiased and its error falls faster.

def _direction_numbers(degree, poly, m, bits=32):
    """Sobol direction numbers v_1..v_bits (as 32-bit integers) of a primitive polynomial of
    `degree` with interior coefficients `poly` and initial odd numbers m (Joe & Kuo's
    recurrence)."""
    v = [0] * (bits + 1)
    for i in range(1, degree + 1):
        v[i] = m[i - 1] << (bits - i)
    for i in range(degree + 1, bits + 1):
        x = v[i - degree] ^ (v[i - degree] >> degree)
        for k in range(1, degree):
            if (poly >> (degree - 1 - k)) & 1:
                x ^= v[i - k]
        v[i] = x
    return v[1:]


# the first four Sobol dimensions: van der Corput, then x + 1, x² + x + 1, x³ + x + 1
SOBOL = np.array([[1 << (31 - i) for i in range(32)],
                  _direction_numbers(1, 0, [1]),
                  _direction_numbers(2, 1, [1, 3]),
                  _direction_numbers(3, 1, [1, 3, 1])], np.uint32)

M32 = 0xFFFFFFFF
U32 = np.uint32         # the scrambles are arithmetic modulo 2^32: 32-bit lanes, 8 per AVX2 vector


@njit(inline="always")
def _hash(x):
    """A 32-bit integer hash with full avalanche (Wellons' lowbias32)."""
    x ^= x >> U32(16)
    x = U32(x * U32(0x7FEB352D))
    x ^= x >> U32(15)
    x = U32(x * U32(0x846CA68B))
    return x ^ (x >> U32(16))


@njit(inline="always")
def _reverse_bits(x):
    x = ((x >> U32(1)) & U32(0x55555555)) | U32((x & U32(0x55555555)) << U32(1))
    x = ((x >> U32(2)) & U32(0x33333333)) | U32((x & U32(0x33333333)) << U32(2))
    x = ((x >> U32(4)) & U32(0x0F0F0F0F)) | U32((x & U32(0x0F0F0F0F)) << U32(4))
    x = ((x >> U32(8)) & U32(0x00FF00FF)) | U32((x & U32(0x00FF00FF)) << U32(8))
    return U32((x >> U32(16)) | U32(x << U32(16)))


def _rev(x, bits):
    return int(format(x, f"0{bits}b")[::-1], 2)


def _reversed_tables(v):
    """Entry [b, x]: reverse(sobol(reverse(j))) for the index j whose byte b is x and whose
    other bytes are 0. The scrambles work on bit-reversed numbers, and XOR commutes with
    the reversal, so four lookups of these take an index from one scramble to the next
    with no reversal in between."""
    t = np.zeros((4, 256), np.uint32)
    for b in range(4):
        for x in range(256):
            i = _rev(x, 8) << 8 * (3 - b)           # reverse(j) for j = x << 8b
            acc = 0
            for k in range(32):
                if i >> k & 1:
                    acc ^= int(v[k])
            t[b, x] = _rev(acc, 32)
    return t


SOBOL_REVERSED = np.stack([_reversed_tables(v) for v in SOBOL])


@njit(inline="always")
def _permute(x, seed):
    """A permutation of 32-bit x in which each bit depends only on the bits below it (the
    Laine-Karras form with Burley's constants). Applied to bit-reversed numbers it is a
    nested uniform (Owen) scramble: each bit flipped by a hash of the bits above it."""
    x = U32(x + seed)
    x ^= U32(x * U32(0x6C50B47C))
    x ^= U32(x * U32(0xB82F1E52))
    x ^= U32(x * U32(0xC7AFE638))
    x ^= U32(x * U32(0x8D22F6E6))
    return x


@njit
def _row_words(pixel, index, ph, irev):
    """Once per batch, per row: its pixel hashed (ph) and its sample index bit-reversed."""
    for row in range(len(pixel)):
        px = np.int64(pixel[row])
        ph[row] = _hash(U32(px & M32)) ^ _hash(U32(((px >> 32) + 0x68E31DA4) & M32))
        irev[row] = _reverse_bits(U32(np.int64(index[row]) & M32))


@njit
def _sobol_rows(ph, irev, rows, seeds, pattern, dim, out):
    """out[c, r] = coordinate dim[c] of the Owen-scrambled Sobol point that row rows[r]
    (its words from _row_words) takes in pattern[c] of the call (seeds: one per pattern):
    the index shuffled by a nested uniform scramble keyed by the pixel and the pattern, its
    Sobol coordinate scrambled by a key of its own. The loops are straight-line 32-bit
    arithmetic and table reads, which LLVM vectorises."""
    n = len(rows)
    keys, js = np.empty((len(seeds), n), np.uint32), np.empty((len(seeds), n), np.uint32)
    for p in range(len(seeds)):
        seed = U32(seeds[p])
        for r in range(n):
            key = _hash(seed ^ ph[rows[r]])
            keys[p, r] = key
            js[p, r] = _permute(irev[rows[r]], key)
    for c in range(len(dim)):
        d = dim[c]
        t0, t1, t2, t3 = SOBOL_REVERSED[d, 0], SOBOL_REVERSED[d, 1], SOBOL_REVERSED[d, 2], SOBOL_REVERSED[d, 3]
        kp, jp = keys[pattern[c]], js[pattern[c]]
        salt = U32(d + 1)
        for r in range(n):
            j = jp[r]
            x = t0[j & U32(255)] ^ t1[(j >> U32(8)) & U32(255)] ^ t2[(j >> U32(16)) & U32(255)] ^ t3[j >> U32(24)]
            y = _reverse_bits(_permute(x, _hash(U32(kp[r] + salt))))
            out[c, r] = np.float32(y >> U32(8)) * np.float32(1.0 / (1 << 24))


# Column layouts of the calls: (pattern, Sobol dimension) per column. Two-dimensional
# warps take dimensions 0 and 1, the pair with the best joint stratification.
PAIR = ((0, 0), (0, 1))
BSDF = ((0, 0), (0, 1), (0, 2), (0, 3))          # direction (2), lobe, Russian roulette
PICK_POINT = ((0, 2), (0, 0), (0, 1))            # emitter choice, then the point on it
EMISSION = PICK_POINT + ((1, 0), (1, 1))         # ... then the direction leaving it

# Groups: the camera's film and lens points, then per camera vertex j >= 1 its BSDF sample
# and its next-event sample; light paths: emission, per light vertex its BSDF sample and
# its lens point (t = 1).
FILM, LENS = 0, 1
# Vertices past QMC_DEPTH draw the batch's PCG64 uniforms: on the Cornell box stratifying
# vertices 1-2 already gave all the variance that 1-8 did (1.72x less than independent
# numbers at 32 spp), and rough_glass gained a little more with 1-3
QMC_DEPTH = 3


def camera_bsdf(j):
    return 2 + 2 * j if j <= QMC_DEPTH else None


def camera_nee(j):
    return 3 + 2 * j if j <= QMC_DEPTH else None


EMIT = 1000            # a light walk samples BSDFs from vertex 1 on: light_bsdf(0) is never drawn


def light_bsdf(j):
    return 1000 + 2 * j if j <= QMC_DEPTH else None


def light_lens(j):
    return 1001 + 2 * j if j <= QMC_DEPTH else None


class Sampler:
    """The uniforms of one batch of paths: row i is sample index[i] of pixel pixel[i].
    uniform() with a group draws that group's stratified values; without one (or past
    QMC_DEPTH), the batch's PCG64 stream."""

    def __init__(self, seed: int, pixel: np.ndarray, index: np.ndarray, rng: np.random.Generator):
        self.seed = int(seed) & M32
        n = len(pixel)
        self.ph, self.irev = np.empty(n, np.uint32), np.empty(n, np.uint32)
        _row_words(np.ascontiguousarray(pixel, np.int64), np.ascontiguousarray(index, np.int64), self.ph, self.irev)
        self.rng = rng

    def draw(self, n, k, group, layout, rows):
        rows = np.arange(n) if rows is None else np.ascontiguousarray(rows, np.intp)
        layout = layout[:k]
        patterns = max(p for p, _ in layout) + 1
        seeds = np.empty(patterns, np.int64)
        _pattern_seeds(self.seed, group, seeds)
        out = np.empty((k, n), np.float32)
        _sobol_rows(self.ph, self.irev, rows, seeds, np.array([p for p, _ in layout], np.int64),
                    np.array([d for _, d in layout], np.int64), out)
        return out.T


@njit
def _pattern_seeds(seed, group, out):
    """The key of each pattern p of a group: the seed, the group and p hashed in turn."""
    for p in range(len(out)):
        h = _hash(U32(seed) ^ U32(0x5BD1E995))
        for v in (group, p):
            h = _hash(U32((h ^ U32(v)) * U32(0x9E3779B1)))
        out[p] = h


def cosine_hemisphere(u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Local direction around +z with density cos(theta)/pi."""
    r = np.sqrt(u1)
    phi = np.float32(2 * np.pi) * u2
    z = np.sqrt(np.maximum(0.0, 1.0 - u1))
    return stack3(r * np.cos(phi), r * np.sin(phi), z)
