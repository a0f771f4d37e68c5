"""Statistical comparison of renders with tolerances from measured standard errors.

An estimator is rendered R times with independent seeds; the spread of the R images gives
the standard error of their mean, per block of pixels. Two estimators agree when every
block mean differs by less than z standard errors of the difference, with z from Student's
t (Welch's degrees of freedom) at a family-wise false-alarm rate ALPHA split over the
blocks (Bonferroni). A whole-image mean is held to Student's t at ALPHA_MEAN (one
comparison; a file of many passes its own bound, mean_bound): from 6 seeds, 3 standard
errors would false-alarm 3% of the time, and renders re-roll every sample whenever the
sampler or a scene changes."""
from __future__ import annotations

import copy

import numpy as np
from scipy import stats

from core.render import RenderSettings, render

ALPHA = 1e-3
ALPHA_MEAN = 1e-2


def _mean_crit(dof) -> float:
    return float(stats.t.ppf(1 - ALPHA_MEAN / 2, max(float(dof), 1.0)))


def runs(scene, seeds, **settings):
    """Independent renders (one per seed): images (R, H, W, 3) and the last result."""
    out, res = [], None
    for seed in seeds:
        res = render(copy.deepcopy(scene), RenderSettings(seed=int(seed), **settings))
        out.append(res.image.astype(np.float64))
    return np.stack(out), res


def blocks(images: np.ndarray, grid: int = 8, mask=None) -> np.ndarray:
    """Per-channel block means on a grid x grid partition: (R, grid*grid*3). With a pixel
    mask (H, W), the means run over masked pixels; blocks with fewer than 4 are dropped."""
    R, H, W, C = images.shape
    by, bx = H // grid, W // grid
    m = np.ones((H, W)) if mask is None else mask.astype(np.float64)
    m = m[: by * grid, : bx * grid].reshape(grid, by, grid, bx)
    x = images[:, : by * grid, : bx * grid].reshape(R, grid, by, grid, bx, C)
    cnt = m.sum(axis=(1, 3))
    sums = (x * m[None, :, :, :, :, None]).sum(axis=(2, 4))
    means = sums / np.maximum(cnt, 1)[None, :, :, None]
    keep = np.repeat((cnt >= 4).reshape(-1), C)
    return means.reshape(R, -1)[:, keep]


def mean_se(samples: np.ndarray):
    """Mean over the first axis and its standard error."""
    R = samples.shape[0]
    return samples.mean(axis=0), samples.std(axis=0, ddof=1) / np.sqrt(R)


def welch(a: np.ndarray, b: np.ndarray):
    """z-scores of mean(a) - mean(b) and Welch's degrees of freedom, per column."""
    ma, sa = mean_se(a)
    mb, sb = mean_se(b)
    se2 = sa ** 2 + sb ** 2
    z = (ma - mb) / np.sqrt(np.maximum(se2, 1e-300))
    dof = se2 ** 2 / np.maximum(sa ** 4 / (len(a) - 1) + sb ** 4 / (len(b) - 1), 1e-300)
    return z, dof, np.sqrt(se2)


def assert_agree(a_images, b_images, what: str, grid: int = 8, mask=None, mean_z: float | None = None):
    """Image (or masked region) mean within mean_z standard errors (default: Student's t at
    ALPHA_MEAN with Welch's degrees of freedom); grid x grid
    block means within the Bonferroni-corrected Student-t bound. Returns the mean z and the
    worst block z. A file making many mean comparisons passes mean_z = mean_bound(...)."""
    ma = blocks(a_images, 1, mask).mean(axis=1, keepdims=True)
    mb = blocks(b_images, 1, mask).mean(axis=1, keepdims=True)
    z, dof, se = welch(ma, mb)
    if mean_z is None:
        mean_z = _mean_crit(dof[0])
    assert abs(z[0]) < mean_z, f"{what}: image means differ by {z[0]:.2f} standard errors ({ma.mean():.5g} vs {mb.mean():.5g}, se {se[0]:.3g})"
    ba, bb = blocks(a_images, grid, mask), blocks(b_images, grid, mask)
    keep = (ba.mean(0) + bb.mean(0)) > 0
    assert keep.any(), f"{what}: both images are black: nothing to compare"
    zb, dofb, seb = welch(ba[:, keep], bb[:, keep])
    n = int(keep.sum())
    crit = stats.t.ppf(1 - ALPHA / (2 * max(n, 1)), np.maximum(dofb, 1))
    worst = int(np.argmax(np.abs(zb) / crit))
    assert np.all(np.abs(zb) < crit), (
        f"{what}: block {worst} differs by {zb[worst]:.2f} standard errors (bound {crit[worst]:.2f}; "
        f"{ba[:, keep][:, worst].mean():.5g} vs {bb[:, keep][:, worst].mean():.5g})")
    return float(z[0]), float(np.max(np.abs(zb)))


def mean_bound(n_checks: int, n_seeds: int, alpha: float = 1e-2) -> float:
    """The z bound for n_checks image-mean comparisons at a family-wise false alarm alpha
    (Bonferroni, two-sided), Student t with the smallest Welch dof (n_seeds - 1)."""
    return float(stats.t.ppf(1 - alpha / (2 * n_checks), n_seeds - 1))


def assert_value(images, expected, what: str, rel_tol: float):
    """Image mean equals an analytic value within Student's t bound (ALPHA_MEAN) of its
    standard error and within rel_tol. The render must resolve rel_tol (3 standard errors
    within it): a noisier one would fail the relative bound by chance however right the
    estimator."""
    m = images.reshape(len(images), -1).mean(axis=1)
    mean, se = m.mean(), m.std(ddof=1) / np.sqrt(len(m))
    assert 3 * se <= rel_tol * abs(expected), \
        f"{what}: too few samples to resolve {rel_tol:.0%}: 3 standard errors are {3 * se / abs(expected):.1%}"
    assert abs(mean - expected) < _mean_crit(len(m) - 1) * se + 1e-12 or abs(mean - expected) < 1e-12, \
        f"{what}: mean {mean:.5f} vs {expected} is {abs(mean - expected) / se:.1f} standard errors off (se {se:.2g})"
    assert abs(mean - expected) <= rel_tol * expected, f"{what}: mean {mean:.5f} vs {expected}: more than {rel_tol:.0%} off"
    return mean, se


def assert_identical(a, b):
    """Two RenderResults hold the same images bit for bit: Combined, alpha, every technique
    (weighted and unweighted) and every data pass."""
    assert np.array_equal(a.image, b.image)
    assert (a.alpha is None) == (b.alpha is None)
    if a.alpha is not None:
        assert np.array_equal(a.alpha, b.alpha)
    assert a.techniques.keys() == b.techniques.keys() and a.unweighted.keys() == b.unweighted.keys()
    for st in a.techniques:
        assert np.array_equal(a.techniques[st], b.techniques[st]), st
    for st in a.unweighted:
        assert np.array_equal(a.unweighted[st], b.unweighted[st]), st
    assert a.data.keys() == b.data.keys()
    for name in a.data:
        assert np.array_equal(a.data[name], b.data[name]), name
