"""The stratified sampler (core.sampling.Sampler): every power-of-two prefix of a pixel's
samples is a (0, m, 2)-net in the two dimensions a warp reads and stratified in each
dimension alone; each value is still uniform and the groups, pixels and seeds are
independent randomisations; renders with it agree with independent sampling and are
less noisy."""
import numpy as np
import pytest

from core import sampling
from core.canonical import cornell_box
from core.render import RenderSettings, render
from core.scene import SceneError
from stat_utils import mean_se


def _draw(seed, pixels, spp, k, group, layout):
    """Values of samples 0..spp-1 of each pixel: (pixels, spp, k)."""
    g = np.arange(pixels * spp)
    s = sampling.Sampler(seed, g % pixels, g // pixels, sampling.batch_rng(seed, 0))
    u = s.draw(len(g), k, group, layout, None)
    return u.reshape(spp, pixels, k).transpose(1, 0, 2)


def _cells(x, y, a, m):
    return np.floor(x * 2 ** a).astype(np.int64) * 2 ** (m - a) + np.floor(y * 2 ** (m - a)).astype(np.int64)


@pytest.mark.parametrize("m", [2, 4, 7])
def test_every_power_of_two_prefix_is_a_net(m):
    n = 2 ** m
    u = _draw(3, 20, n, 4, sampling.camera_bsdf(1), sampling.BSDF)
    for p in range(20):
        x = u[p]
        for a in range(m + 1):           # every elementary box of area 2^-m holds one point
            assert len(set(_cells(x[:, 0], x[:, 1], a, m))) == n, (p, a)
        for d in range(4):               # and each dimension alone is stratified
            assert len(set(np.floor(x[:, d] * n).astype(np.int64))) == n, (p, d)
        # a prefix of it too
        h = n // 2
        assert len(set(_cells(x[:h, 0], x[:h, 1], 0, m - 1))) == h


def test_values_are_uniform_and_independent_across_groups_pixels_and_seeds():
    a = _draw(1, 4096, 16, 3, sampling.camera_nee(1), sampling.PICK_POINT).reshape(-1, 3)
    b = _draw(1, 4096, 16, 3, sampling.camera_nee(2), sampling.PICK_POINT).reshape(-1, 3)
    c = _draw(2, 4096, 16, 3, sampling.camera_nee(1), sampling.PICK_POINT).reshape(-1, 3)
    n = len(a)
    assert a.dtype == np.float32 and a.min() >= 0 and a.max() < 1
    for col in range(3):
        hist = np.bincount(np.floor(a[:, col] * 64).astype(int), minlength=64)
        chi2 = ((hist - n / 64) ** 2 / (n / 64)).sum()
        assert chi2 < 63 + 5 * np.sqrt(2 * 63), chi2
    tol = 5 / np.sqrt(n)
    for other in (b, c):                 # another group, another seed
        for col in range(3):
            assert abs(np.corrcoef(a[:, col], other[:, col])[0, 1]) < tol
    # samples of one pixel against the same samples of the next pixel
    per = a.reshape(4096, 16, 3)
    assert abs(np.corrcoef(per[:-1, :, 1].ravel(), per[1:, :, 1].ravel())[0, 1]) < tol
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < tol


def test_rows_draw_their_own_values_whatever_else_is_drawn():
    g = np.arange(1000)
    s = sampling.Sampler(5, g % 100, g // 100, sampling.batch_rng(5, 0))
    every = s.draw(1000, 4, sampling.light_bsdf(2), sampling.BSDF, None)
    rows = np.array([3, 17, 999, 500])
    some = s.draw(len(rows), 4, sampling.light_bsdf(2), sampling.BSDF, rows)
    assert np.array_equal(some, every[rows])
    assert np.array_equal(every, s.draw(1000, 4, sampling.light_bsdf(2), sampling.BSDF, None))


def test_deep_vertices_and_ungrouped_draws_use_the_batch_stream():
    g = np.arange(64)
    s = sampling.Sampler(5, g % 8, g // 8, sampling.batch_rng(5, 0))
    assert sampling.camera_bsdf(sampling.QMC_DEPTH + 1) is None
    plain = sampling.uniform(s, 64, 4, sampling.camera_bsdf(sampling.QMC_DEPTH + 1))
    assert np.array_equal(plain, sampling.uniform(sampling.batch_rng(5, 0), 64, 4))


def _box():
    return cornell_box(24, 24)


@pytest.mark.parametrize("integrator", ["pt", "bpt"])
def test_sobol_and_random_renders_agree_and_sobol_is_less_noisy(integrator):
    scene = _box()
    images = {}
    for pattern in ("random", "sobol"):
        images[pattern] = np.stack([
            np.asarray(render(scene, RenderSettings(integrator=integrator, spp=16, seed=seed, threads=1,
                                                    sampling_pattern=pattern)).image)[..., :3]
            for seed in range(6)])
    # the same expectation: image means within their standard errors
    means = {k: mean_se(v.mean(axis=(1, 2, 3))) for k, v in images.items()}
    (ma, sa), (mb, sb) = means["random"], means["sobol"]
    assert abs(ma - mb) < 4 * np.hypot(sa, sb), means
    # per pixel, less variance across seeds
    var = {k: v.var(axis=0, ddof=1).mean() for k, v in images.items()}
    assert var["sobol"] < 0.85 * var["random"], var


def test_same_seed_same_image_across_thread_counts():
    scene = _box()
    a = render(scene, RenderSettings(integrator="bpt", spp=4, seed=3, threads=1, batch_size=200)).image
    b = render(scene, RenderSettings(integrator="bpt", spp=4, seed=3, threads=2, batch_size=200,
                                     parallel="threads")).image
    assert np.array_equal(np.asarray(a), np.asarray(b))


def test_an_unknown_pattern_is_refused():
    with pytest.raises(SceneError, match="sampling_pattern"):
        RenderSettings(sampling_pattern="halton").validate()
