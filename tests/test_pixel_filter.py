"""Pixel filters (core.sensors.filter): Cycles' box, Gaussian and Blackman-Harris profiles;
camera samples drawn from the tabulated profile; film points of light paths spread over
the pixels with that same profile, so PT, LT and BPT estimate the same filtered pixels.

PT = LT = BPT is checked on a 24 x 24 Cornell box (the statistical rule of stat_utils:
independent seeds, image mean within Student's t, 8 x 8 block means within the
Bonferroni-corrected bound) for Blackman-Harris 1.5 px and Gaussian 1.5 px, through a
thin lens too; the edge pixels of a crop window see the light paths that land just
outside it. Breaking the splat weights (each film point to its own pixel alone, weight 1,
under a filter) fails the PT = LT checks."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from core.canonical import cornell_box, quads
from core.render import RenderSettings, render
from core.scene import Black, Material, Mesh, PinholeCamera, PixelFilter, Scene, ThinLensCamera
from core.sensors import filter as pf
from stat_utils import assert_agree, mean_bound, runs

W = H = 24
SEEDS_A, SEEDS_B = range(0, 6), range(100, 106)
MEAN_Z = mean_bound(8, 6)


def _scene(kind, width, lens=False):
    box = cornell_box(W, H)
    cam = replace(box.camera, pixel_filter=PixelFilter(kind, width))
    if lens:
        cam = ThinLensCamera(**{**vars(cam), "aperture_radius": 20.0, "focus_distance": 800.0})
    return replace(box, camera=cam)


@pytest.mark.parametrize("kind, width", [("box", 1.0), ("gaussian", 1.5), ("blackman_harris", 1.5),
                                         ("blackman_harris", 2.0)])
def test_profile_integrates_to_one_and_is_cycles(kind, width):
    t = pf.table(kind, width)
    d = np.linspace(-t.radius, t.radius, 200001)
    g = pf.density(t, d)
    assert np.trapz(g, d) == pytest.approx(1.0, abs=2e-4)
    ref = pf.profile(kind, width, d)
    ref = ref / np.trapz(ref, d)
    assert np.max(np.abs(g - ref)[1:-1]) < 0.01 * ref.max()       # the ends: 0 beyond R
    if kind == "blackman_harris":          # Cycles' window: 1 at the centre, ~0 at +-R
        assert pf.profile(kind, width, np.array([0.0]))[0] == pytest.approx(1.0, abs=1e-4)
        assert pf.profile(kind, width, np.array([t.radius]))[0] == pytest.approx(6e-5, abs=1e-4)
    assert t.unit_box == (kind == "box" and width == 1.0)


def test_camera_offsets_follow_the_profile():
    t = pf.table("blackman_harris", 1.5)
    u = (np.arange(200000) + 0.5) / 200000
    x = np.array([pf.offset(t.cdf, t.radius, v) for v in u[::50]])
    hist, edges = np.histogram(x, bins=30, range=(-t.radius, t.radius), density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    np.testing.assert_allclose(hist, pf.density(t, centres), atol=0.02)


def test_packed_film_points_spread_to_the_pixels_the_filter_covers():
    t = pf.table("blackman_harris", 1.5)
    crop = (0, 0, 8, 6)
    m = pf.margin(t.radius)
    rx, ry = np.array([3.25, 0.1, -0.4]), np.array([2.75, 5.9, 3.0])
    code = np.array([pf.pack(x, y, np.array(crop), m, crop[2] + 2 * m) for x, y in zip(rx, ry)])
    bx, by = pf.unpack(code, crop, m)
    np.testing.assert_allclose(bx, rx, atol=1 / pf.QUANT)
    np.testing.assert_allclose(by, ry, atol=1 / pf.QUANT)
    rows, pix, w = pf.splat_weights(t, code, crop)
    inside = rows == 0
    assert w[inside].sum() == pytest.approx(1.0, abs=2e-3)        # all its pixels are in the window
    assert set(pix[rows == 2] % crop[2]) == {0}                   # left of the window: its edge column
    assert np.all(w > 0)


def _edge(kind, width):
    """A camera facing an emitter of radiance 1 that fills the frame left of a vertical
    edge at raster x0 (not on a pixel boundary): a pixel's expected value is the filter's
    share of its footprint left of the edge, G(x0 - its centre), G the profile's CDF."""
    W, H = 16, 16
    cam = PinholeCamera((0, 0, 0), (0, 0, -1), (0, 1, 0), W, H, np.radians(40), pixel_filter=PixelFilter(kind, width))
    edge = 0.0137                          # the edge's x on the plane z = -1
    # just wider than the frame and its filter's margin: light paths mostly land in view
    pts, idx = quads([[[-0.6, -0.6, -1], [edge, -0.6, -1], [edge, 0.6, -1], [-0.6, 0.6, -1]]])
    scene = Scene([Mesh(pts, idx, 0)], [Material("glow", Black(), emission=(1.0, 1.0, 1.0))], [], cam)
    half_w = np.tan(np.radians(20))
    x0 = (edge + half_w) / (2 * half_w) * W
    t = pf.table(kind, width)
    d = x0 - (np.arange(W) + 0.5)
    expect = np.interp(d, np.linspace(-t.radius, t.radius, pf.N_BINS + 1), t.cdf)
    return scene, expect


@pytest.mark.parametrize("kind, width", [("blackman_harris", 1.5), ("blackman_harris", 3.0), ("gaussian", 3.0),
                                         ("box", 1.0), ("box", 2.0)])
@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_an_edge_is_filtered_as_the_profile_says(kind, width, integrator):
    """Per column, over all rows: the mean within 4 standard errors of G(x0 - centre) (a
    column's samples are independent Bernoulli draws in PT; the LT estimate's spread is
    measured over rows, at least that of a Bernoulli draw of p = 1/2). The wide filters
    differ from the box by up to 0.3 in the columns beside the edge."""
    scene, expect = _edge(kind, width)
    spp = 1024
    img = render(scene, RenderSettings(integrator=integrator, spp=spp, max_length=1, seed=5, threads=1,
                                       parallel="threads")).image[..., 0].astype(np.float64)
    mean = img.mean(0)
    se = np.maximum(img.std(0, ddof=1) / np.sqrt(img.shape[0]), 0.5 / np.sqrt(img.shape[0] * spp))
    z = (mean - expect) / se
    assert np.all(np.abs(z) < 4), (np.round(mean, 4), np.round(expect, 4))


@pytest.mark.parametrize("kind", ["blackman_harris", "gaussian"])
def test_pt_lt_bpt_agree_under_a_filter(kind):
    scene = _scene(kind, 1.5)
    common = dict(spp=16, max_length=4, threads=1, parallel="threads")
    pt, _ = runs(scene, SEEDS_A, integrator="pt", **common)
    lt, _ = runs(scene, SEEDS_B, integrator="lt", **common)
    bpt, _ = runs(scene, range(200, 206), integrator="bpt", **common)
    assert_agree(pt, lt, f"{kind}: PT vs LT", mean_z=MEAN_Z)
    assert_agree(pt, bpt, f"{kind}: PT vs BPT", mean_z=MEAN_Z)


def test_pt_and_bpt_agree_under_a_filter_through_a_thin_lens():
    scene = _scene("blackman_harris", 1.5, lens=True)
    common = dict(spp=16, max_length=4, threads=1, parallel="threads")
    pt, _ = runs(scene, SEEDS_A, integrator="pt", **common)
    bpt, _ = runs(scene, SEEDS_B, integrator="bpt", **common)
    assert_agree(pt, bpt, "thin lens: PT vs BPT", mean_z=MEAN_Z)


def test_a_crop_window_is_the_crop_of_the_filtered_frame():
    full = _scene("blackman_harris", 1.5)
    crop = replace(full, camera=replace(full.camera, crop=(6, 2, 22, 14)))
    common = dict(spp=16, max_length=4, threads=1, parallel="threads", integrator="lt")
    a, _ = runs(full, SEEDS_A, **common)
    b, _ = runs(crop, SEEDS_B, **common)
    assert_agree(a[:, 2:14, 6:22], b, "LT: crop of the frame vs the cropped render", grid=4, mean_z=MEAN_Z)
