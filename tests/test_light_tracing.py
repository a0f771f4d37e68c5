"""Light-tracing normalisation and crop windows.

Statistical method (all tolerances come from measured variance, none is hand-tuned):
an estimator is rendered R times with independent seeds (disjoint seed ranges for the two
sides of every comparison, since equal seeds with different sample counts share the first
random numbers); the spread of the R images gives the standard error of their mean. Two
estimators agree when
  * the mean over the compared region (all pixels and channels) differs by less than
    3 standard errors of the difference (sqrt(se_a^2 + se_b^2)), and
  * every per-channel block mean differs by less than the Student-t quantile at
    1 - ALPHA / (2 n) with Welch's degrees of freedom, n the number of block statistics
    (Bonferroni: the family-wise false-alarm rate is ALPHA = 1e-3 per comparison).
The images are tiny (24 x 24 Cornell box, max length 8), so the file runs in seconds.

Breakages seen to fail (each patched into a scratch copy of core/):
  * the film dividing by 1 instead of samples per pixel (LT 4x / 16x too bright):
    test_lt_brightness_independent_of_spp;
  * the film keeping only the last batch's sample count (Film.add with `=` for `+=`):
    the spp test, through its multi-batch renders (batch_size 200 and 1000);
  * the pinhole using the full frame's area as the film area under a crop (crop LT 3x
    too dark, BPT's t = 1 share likewise, PT unaffected): test_crop_equals_crop_of_full[lt],
    [bpt];
  * importance() reporting full-frame pixels under a crop (LT splats shifted):
    test_crop_equals_crop_of_full[lt], [bpt];
  * sample_rays ignoring the crop origin (camera rays through the top-left corner):
    test_crop_equals_crop_of_full[pt], [bpt]."""
import numpy as np
import pytest
from scipy import stats

from core.canonical import cornell_box
from core.prepared import PreparedScene
from core.render import RenderSettings, render

W = H = 24
ALPHA = 1e-3
CROP = (6, 2, 22, 14)          # 16 x 12 pixels, off-centre, holds part of the light


@pytest.fixture(scope="module")
def full_scene():
    return PreparedScene(cornell_box(W, H))


@pytest.fixture(scope="module")
def crop_scene():
    scene = cornell_box(W, H)
    scene.camera.crop = CROP
    return PreparedScene(scene)


def renders(prep, seeds, **settings):
    """Images (R, H, W, 3), float64, one per seed."""
    out = []
    for seed in seeds:
        res = render(prep, RenderSettings(seed=int(seed), **settings))
        assert res.spp == settings["spp"]
        out.append(res.image.astype(np.float64))
    return np.stack(out)


def block_means(images, b):
    """Per-channel means of b x b pixel blocks: (R, n_blocks * 3)."""
    R, h, w, c = images.shape
    x = images[:, : h // b * b, : w // b * b].reshape(R, h // b, b, w // b, b, c)
    return x.mean(axis=(2, 4)).reshape(R, -1)


def welch(a, b):
    """z of mean(a) - mean(b) per column, Welch's degrees of freedom, se of the difference."""
    va, vb = a.var(axis=0, ddof=1) / len(a), b.var(axis=0, ddof=1) / len(b)
    se2 = va + vb
    z = (a.mean(0) - b.mean(0)) / np.sqrt(np.maximum(se2, 1e-300))
    dof = se2 ** 2 / np.maximum(va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1), 1e-300)
    return z, dof, np.sqrt(se2)


def assert_agree(a, b, what, block):
    """Region mean within 3 standard errors; block means within the Bonferroni t bound."""
    ma, mb = a.reshape(len(a), -1).mean(1, keepdims=True), b.reshape(len(b), -1).mean(1, keepdims=True)
    z, _, se = welch(ma, mb)
    assert abs(z[0]) < 3, (f"{what}: means {ma.mean():.5g} vs {mb.mean():.5g} differ by "
                           f"{z[0]:.2f} standard errors (se {se[0]:.3g})")
    ba, bb = block_means(a, block), block_means(b, block)
    live = (ba.mean(0) + bb.mean(0)) > 0
    zb, dof, _ = welch(ba[:, live], bb[:, live])
    crit = stats.t.ppf(1 - ALPHA / (2 * live.sum()), np.maximum(dof, 1))
    worst = int(np.argmax(np.abs(zb) / crit))
    assert np.all(np.abs(zb) < crit), (
        f"{what}: block statistic {worst} differs by {zb[worst]:.2f} standard errors "
        f"(bound {crit[worst]:.2f}): {ba[:, live][:, worst].mean():.5g} vs {bb[:, live][:, worst].mean():.5g}")
    return float(z[0]), float(np.max(np.abs(zb)))


def test_lt_brightness_independent_of_spp(full_scene):
    """Light tracing at 1, 4 and 16 spp estimates the same image.

    64 renders at 1 spp, 32 at 4 spp, 16 at 16 spp (seed ranges 1000+, 2000+, 3000+);
    each pair agrees by the module's rule: image mean within 3 measured standard errors of
    the difference (se ~0.4% of the mean here), 6 x 6-pixel block means (48 statistics)
    within the Bonferroni-corrected t bound. The renders use different batchings (one
    batch; 12 batches of a third of a pass, batch_size 200; one pass per batch,
    batch_size 1000), so normalising by the batch instead of the whole render fails too."""
    runs = {
        1: renders(full_scene, range(1000, 1064), integrator="lt", spp=1),
        4: renders(full_scene, range(2000, 2032), integrator="lt", spp=4, batch_size=200),
        16: renders(full_scene, range(3000, 3016), integrator="lt", spp=16, batch_size=1000),
    }
    assert runs[16].mean() > 0.05
    for a, b in ((1, 4), (1, 16), (4, 16)):
        assert_agree(runs[a], runs[b], f"LT {a} spp vs {b} spp", block=6)


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_crop_equals_crop_of_full(full_scene, crop_scene, integrator):
    """A render with crop window CROP equals the same window of a full render.

    24 full renders (seeds 100+) and 24 crop renders (seeds 500+) at 8 spp; the window's
    mean agrees within 3 measured standard errors of the difference, its 4 x 4-pixel block
    means (12 blocks x 3 channels) within the Bonferroni-corrected t bound. For LT this
    checks that the crop window's W_e (normalised to the window) and the splat
    normalisation (light paths = crop pixels x spp) fit together; for PT the primary rays'
    crop offset; BPT needs both, and its MIS weights use the crop's pdf_dir."""
    x0, y0, x1, y1 = CROP
    full = renders(full_scene, range(100, 124), integrator=integrator, spp=8)[:, y0:y1, x0:x1]
    crop = renders(crop_scene, range(500, 524), integrator=integrator, spp=8)
    assert crop.shape[1:3] == (y1 - y0, x1 - x0)
    assert full.mean() > 0.05
    assert_agree(crop, full, f"{integrator}: crop vs crop of full", block=4)
