"""Figures of merit for the side-by-side benchmark (numpy only).

relative MSE of an image x against a reference r (H x W x 3 linear radiance):
    mean over pixels and channels of (x - r)^2 / (r^2 + eps),  eps = 1e-2 * mean(r)^2,
the usual per-pixel relative error, with eps keeping black pixels finite (scaled to the
image, so the figure does not depend on the scene's exposure). A reference of finite
samples carries its own variance: rendered as two independent halves a and b, the
per-pixel variance of their mean is (a - b)^2 / 4, which is subtracted (the remainder is
the error against the converged image, in expectation).

efficiency = 1 / (relative MSE x seconds): for an unbiased renderer the MSE falls as
1/time, so this stays put as a render gets longer, and a renderer twice as efficient
reaches the same error in half the time.

Two runs a and b of one renderer with different seeds estimate its own noise without a
reference: E[(a - b)^2] / 2 is a run's variance. `noise_rel_mse` is that, relative as
above; the difference between `rel_mse` and it is the bias against the reference (for a
peer: differences in BSDF models, light models, path-length limits).
"""
from __future__ import annotations

import numpy as np

EPS_SCALE = 1e-2
LUMA = np.array([0.2126, 0.7152, 0.0722])


def _denominator(ref):
    ref = np.asarray(ref, np.float64)
    return ref * ref + EPS_SCALE * max(float(ref.mean()), 1e-12) ** 2


def rel_mse(image, ref, ref_half_a=None, ref_half_b=None) -> float:
    """Relative MSE of `image` against `ref`; with the two halves of the reference (ref
    their mean), the reference's own variance is subtracted."""
    x, r = np.asarray(image, np.float64), np.asarray(ref, np.float64)
    if x.shape != r.shape:
        raise ValueError(f"image {x.shape} and reference {r.shape} differ in shape")
    err = (x - r) ** 2
    if ref_half_a is not None and ref_half_b is not None:
        err = err - (np.asarray(ref_half_a, np.float64) - np.asarray(ref_half_b, np.float64)) ** 2 / 4
    return float(np.mean(err / _denominator(r)))


def noise_rel_mse(run_a, run_b, ref) -> float:
    """One run's relative variance from two independent runs (no reference bias in it)."""
    a, b = np.asarray(run_a, np.float64), np.asarray(run_b, np.float64)
    return float(np.mean((a - b) ** 2 / 2 / _denominator(ref)))


def mean_noise_rel_mse(runs, ref) -> float | None:
    """noise_rel_mse averaged over consecutive pairs of runs; None with fewer than two."""
    if len(runs) < 2:
        return None
    return float(np.mean([noise_rel_mse(runs[i], runs[i + 1], ref) for i in range(len(runs) - 1)]))


def efficiency(rmse: float | None, seconds: float) -> float | None:
    if rmse is None or not np.isfinite(rmse) or seconds <= 0:
        return None
    return float("inf") if rmse <= 0 else 1.0 / (rmse * seconds)


def mean_difference(image, ref) -> float:
    """Relative difference of the image's mean luminance against the reference's (signed)."""
    x, r = np.asarray(image, np.float64) @ LUMA, np.asarray(ref, np.float64) @ LUMA
    return float((x.mean() - r.mean()) / max(r.mean(), 1e-30))


def block_difference(image, ref, block: int = 8) -> float:
    """Mean over block x block tiles of |tile mean - reference tile mean| / reference image
    mean (luminance): where in the image two renderers disagree, less noisy than pixels."""
    x, r = np.asarray(image, np.float64) @ LUMA, np.asarray(ref, np.float64) @ LUMA
    h, w = (s // block * block for s in x.shape)
    if h == 0 or w == 0:
        return float(np.abs(x.mean() - r.mean()) / max(r.mean(), 1e-30))

    def tiles(a):
        return a[:h, :w].reshape(h // block, block, w // block, block).mean((1, 3))

    return float(np.abs(tiles(x) - tiles(r)).mean() / max(r.mean(), 1e-30))


def min_median(values):
    """(min, median) of a list of numbers; (None, None) when empty."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return None, None
    return min(v), float(np.median(v))
