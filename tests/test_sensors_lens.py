"""Thin-lens and orthographic cameras.

Thin lens:
  * ray sampling: lens points uniform on the disk (chi-square on r², phi bins), each ray
    passes through its pixel's jittered point on the focus plane (chi-square of the
    sub-pixel position), generate()'s density = pdf_dir_at() = W_e pi r² cos;
  * W_e integrates to 1 over lens area x directions (Monte Carlo, 3 standard errors);
  * the focus plane is sharp: every lens point sees a focus-plane point in one pixel, the
    pinhole's;
  * PT = LT = BPT on a box lit by an area light, and the unweighted t = 0 film (a light path
    hits the lens) agrees with path tracing for the same path length, as does every other
    unweighted film of that length (BPT at 256 spp: the t = 0 film's se is ~5%; seen to
    fail with the lens 20% smaller for hits than for sampling, 4.3 se, and with the t = 1
    lens-point density 20% off, 10 se);
  * a t = 0 row whose value is not finite is left out and counted (no film sees it).
Orthographic:
  * rays are parallel to the axis and start on the film rectangle (ortho_scale wide);
    connect() projects along the axis into the pixel raster() names;
  * PT = LT = BPT (t = 1 by projection, t = 0 impossible).
Chi-square tests use p > 0.01 with Bonferroni over the file's tests.
"""
import copy

import numpy as np
import pytest
from scipy import stats

from core.canonical import box_walls, quads
from core.integrators.techniques import hit_lens
from core.paths import light_subpath
from core.prepared import PreparedScene
from core.render import RenderSettings, prepare, render
from core.sampling import batch_rng
from core.scene import (Diffuse, Material, Mesh, OrthographicCamera, RectLight, Scene, SceneError,
                        ThinLensCamera)
from core.sensors import Orthographic, ThinLens
from stat_utils import assert_agree, mean_bound, runs

ALPHA = 0.01 / 3


def lens_cam(**kw):
    args = dict(position=(0.1, 0.2, -1.8), look_at=(0, 0, 1), up=(0, 1, 0), width=12, height=10,
                fov=np.radians(60), aperture_radius=0.3, focus_distance=2.5)
    args.update(kw)
    return ThinLensCamera(**args)


def test_validation_names_the_camera():
    with pytest.raises(SceneError, match="camera 'eye'.*aperture_radius"):
        lens_cam(aperture_radius=0, name="eye").validate()
    with pytest.raises(SceneError, match="camera 'eye'.*focus_distance"):
        lens_cam(focus_distance=-1, name="eye").validate()
    with pytest.raises(SceneError, match="camera 'o'.*ortho_scale"):
        OrthographicCamera((0, 0, 0), (0, 0, 1), name="o", ortho_scale=0).validate()


def test_thin_lens_ray_sampling():
    cam = ThinLens(lens_cam())
    rng = np.random.default_rng(1)
    n = 60000
    pixel = rng.integers(0, cam.n_pixels, n)
    o, d, z, pdf_pos, pdf_d = cam.generate(pixel, rng)
    np.testing.assert_array_equal(o, z)
    np.testing.assert_allclose(pdf_pos, 1 / (np.pi * 0.3 ** 2))
    we, pix, cos = cam.importance_at(z, d)
    np.testing.assert_array_equal(pix, pixel)          # every ray lands in its pixel
    np.testing.assert_allclose(pdf_d, cam.pdf_dir_at(z, d), rtol=1e-6)
    np.testing.assert_allclose(pdf_d, we * cam.lens_area * cos, rtol=1e-5)
    np.testing.assert_allclose(pdf_d, 1 / (cam.area * cos.astype(np.float64) ** 3), rtol=1e-4)
    # lens points uniform on the disk
    q = (z - cam.position).astype(np.float64)
    r2 = (q @ cam.right) ** 2 + (q @ cam.up) ** 2
    assert np.allclose(q @ cam.forward, 0, atol=1e-6) and r2.max() <= 0.09 * (1 + 1e-5)
    phi = np.arctan2(q @ cam.up, q @ cam.right)
    b = np.minimum((r2 / 0.09 * 6).astype(int), 5) * 8 + np.minimum(((phi + np.pi) / (2 * np.pi) * 8).astype(int), 7)
    p1 = stats.chisquare(np.bincount(b, minlength=48)).pvalue
    # the focus-plane point is uniform within the pixel (the jitter)
    cos_z = d.astype(np.float64) @ cam.forward
    F = z + (cam.focus / cos_z)[:, None] * d
    rx, ry = cam.raster(F)
    fx = rx - (cam.crop[0] + pixel % cam.crop_width)
    fy = ry - (cam.crop[1] + pixel // cam.crop_width)
    assert fx.min() > -1e-4 and fx.max() < 1 + 1e-4 and fy.min() > -1e-4 and fy.max() < 1 + 1e-4
    b = np.clip((fx * 6).astype(int), 0, 5) * 6 + np.clip((fy * 6).astype(int), 0, 5)
    p2 = stats.chisquare(np.bincount(b, minlength=36)).pvalue
    assert min(p1, p2) > ALPHA, f"thin-lens sampling chi-square p = {p1:.2g}, {p2:.2g}"


def test_thin_lens_importance_integrates_to_one():
    cam = ThinLens(lens_cam())
    rng = np.random.default_rng(2)
    n = 400_000
    z = cam.lens_point(rng.random((n, 2), dtype=np.float32))
    # directions uniform in the forward hemisphere: density 1 / (2 pi)
    u = rng.random((n, 2))
    c = u[:, 0]
    s = np.sqrt(1 - c * c)
    ph = 2 * np.pi * u[:, 1]
    d = (s * np.cos(ph))[:, None] * cam.right + (s * np.sin(ph))[:, None] * cam.up + c[:, None] * cam.forward
    we, _, cos = cam.importance_at(z, d.astype(np.float32))
    x = we * np.maximum(cos, 0) * cam.lens_area * 2 * np.pi
    m, se = x.mean(), x.std() / np.sqrt(n)
    assert abs(m - 1) < 3 * se + 1e-3, f"integral of W_e cos over lens x directions = {m:.4f} (se {se:.2g})"


def test_focus_plane_is_sharp():
    cam = ThinLens(lens_cam())
    rng = np.random.default_rng(3)
    # points on the focus plane inside the view, at pixel centres (away from pixel edges)
    px, py = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    x = cam.center_x - cam.half_w + px.ravel() * cam.pixel_w
    y = cam.center_y + cam.half_h - py.ravel() * cam.pixel_h
    P = cam.position + cam.focus * (x[:, None] * cam.right + y[:, None] * cam.up + cam.forward)
    want = (py.ravel().astype(int)) * cam.width + px.ravel().astype(int)
    for _ in range(20):
        z = cam.lens_point(rng.random((len(P), 2), dtype=np.float32))
        d = (P - z)
        d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        _, pixel, _ = cam.importance_at(z, d)
        np.testing.assert_array_equal(pixel, want)
        # continuous: the ray's image point is P's pinhole raster position, whatever the lens point
        q, _ = cam._focus_direction(z, d)
        rx, ry = cam.raster(cam.position + q)
        np.testing.assert_allclose(rx, px.ravel(), atol=2e-3)
        np.testing.assert_allclose(ry, py.ravel(), atol=2e-3)
    # and a point off the focus plane spreads over several pixels (the test can fail)
    Q = cam.position + 0.5 * cam.focus * cam.forward
    z = cam.lens_point(rng.random((500, 2), dtype=np.float32))
    d = (Q - z) / np.linalg.norm(Q - z, axis=1, keepdims=True)
    assert len(set(cam.importance_at(z, d.astype(np.float32))[1].tolist())) > 3


def box_scene(cam):
    s = 2.0
    walls = box_walls(s)
    block = quads([[[-0.5, -2, 0.3], [0.5, -2, 0.3], [0.5, -0.8, 0.3], [-0.5, -0.8, 0.3]],
                   [[-0.5, -0.8, 0.3], [0.5, -0.8, 0.3], [0.5, -0.8, 1.3], [-0.5, -0.8, 1.3]]])
    light = RectLight((-0.6, 1.95, -0.2), (1.2, 0, 0), (0, 0, 1.0), (8, 8, 8), "light")   # facing down
    mats = [Material("wall", Diffuse((0.6, 0.6, 0.6))), Material("block", Diffuse((0.3, 0.5, 0.7)))]
    return Scene([Mesh(*walls, 0, name="walls"), Mesh(*block, 1, name="block")], mats, [light], cam)


SEEDS = range(10)


def test_thin_lens_integrators_agree():
    scene = box_scene(lens_cam(aperture_radius=0.25, focus_distance=2.0))
    pt, _ = runs(scene, SEEDS, integrator="pt", spp=8, max_length=3)
    lt, _ = runs(scene, SEEDS, integrator="lt", spp=16, max_length=3)
    bpt, res = runs(scene, SEEDS, integrator="bpt", spp=8, max_length=3)
    assert res.stats["dropped_nonfinite"] == 0
    assert_agree(lt, pt, "thin lens: lt vs pt", grid=2)
    assert_agree(bpt, pt, "thin lens: bpt vs pt", grid=2)


def test_thin_lens_t0_film():
    """Light paths that hit the lens (t = 0) estimate all light of their length: their
    unweighted film agrees with path tracing's image of that length, as does every other
    technique's of that length (t = 1 connects to a lens point), and with a lens the
    weighted films (t = 0 included) still sum to the combined image."""
    scene = box_scene(lens_cam(aperture_radius=0.6, focus_distance=2.0, width=6, height=5))
    k = 2
    pt_k, t0, unw = [], [], {}
    for seed in SEEDS:
        r = render(copy.deepcopy(scene), RenderSettings(integrator="pt", spp=32, max_length=k, seed=seed,
                                                        technique_films=True, technique_max_length=k))
        pt_k.append(sum(img for (s, t), img in r.techniques.items() if s + t - 1 == k).astype(np.float64))
        b = render(copy.deepcopy(scene), RenderSettings(integrator="bpt", spp=1024, max_length=k, seed=seed,
                                                        technique_films=True, technique_max_length=k))
        assert (k + 1, 0) in b.unweighted and (2, 0) in b.techniques
        total = sum(img.astype(np.float64) for img in b.techniques.values())
        np.testing.assert_allclose(total, b.image, rtol=1e-4, atol=1e-6 * max(b.image.max(), 1e-12))
        t0.append(b.unweighted[(k + 1, 0)].astype(np.float64))
        for st, img in b.unweighted.items():
            if sum(st) - 1 == k:
                unw.setdefault(st, []).append(img.astype(np.float64))
    assert np.stack(t0).mean() > 0
    # five mean comparisons over len(SEEDS) seeds: Student t, not 3 sigma (a lens hit is a
    # rare event, so the t = 0 means are far from normal at these counts)
    z = mean_bound(5, len(SEEDS))
    assert_agree(np.stack(t0), np.stack(pt_k), "unweighted t = 0 film vs pt, length 2", grid=1, mean_z=z)
    # every technique of that length, each on its own (the lens is a hittable surface: all of
    # (0,3), (1,2), (2,1), (3,0) sample every length-2 path of this diffuse box)
    assert sorted(unw) == [(0, 3), (1, 2), (2, 1), (3, 0)]
    for st, v in unw.items():
        assert_agree(np.stack(v), np.stack(pt_k), f"thin lens: unweighted {st} vs pt, length 2", grid=1, mean_z=z)



def test_t0_rows_that_are_not_finite_are_dropped_and_counted():
    """A lens crossing whose throughput is not finite reaches no film: technique t = 0's
    kernel (core.lens_hits) leaves that row out and counts it, as the connection kernels
    count theirs, and keeps every other row as it was."""
    scene = prepare(box_scene(lens_cam(aperture_radius=0.6, focus_distance=2.0, width=6, height=5)))
    light = light_subpath(scene, 20000, batch_rng(1, 0), 4, 3, "balance")
    before = dict(hit_lens(scene, light, 3, "balance"))
    s = min(before)
    c = before[s]
    assert len(c.sample) >= 2 and c.dropped == 0
    hit = next(h for h in light.lens_hits if h[0] == s - 1)
    hit[3][list(hit[1]).index(c.sample[0])] = np.nan         # that path's throughput at the lens
    after = dict(hit_lens(scene, light, 3, "balance"))[s]
    assert after.dropped == 1 and np.isfinite(after.value).all() and np.isfinite(after.weight).all()
    np.testing.assert_array_equal(after.sample, c.sample[1:])
    np.testing.assert_array_equal(after.value, c.value[1:])
    np.testing.assert_array_equal(after.weight, c.weight[1:])

def ortho_cam(**kw):
    args = dict(position=(0.2, 0.1, -1.9), look_at=(0.2, 0.1, 1), up=(0, 1, 0), width=10, height=8,
                ortho_scale=3.0)
    args.update(kw)
    return OrthographicCamera(**args)


def test_orthographic_rays_and_projection():
    cam = Orthographic(ortho_cam())
    rng = np.random.default_rng(4)
    n = 5000
    pixel = rng.integers(0, cam.n_pixels, n)
    o, d, z, pdf_pos, pdf_d = cam.generate(pixel, rng)
    np.testing.assert_allclose(d, np.broadcast_to(cam.forward, d.shape), atol=1e-7)
    q = (o - cam.position).astype(np.float64)
    assert np.allclose(q @ cam.forward, 0, atol=1e-6)
    assert np.abs(q @ cam.right).max() <= 1.5 + 1e-5 and np.abs(q @ cam.up).max() <= 1.5 * 8 / 10 + 1e-5
    np.testing.assert_allclose(pdf_d, 1 / cam.area)
    assert cam.area == pytest.approx(3.0 * 2.4)
    # a point in front projects to the pixel its ray came from, at any depth
    y = o + (rng.random(n) * 3 + 0.1)[:, None].astype(np.float32) * d
    c = cam.connect(y, rng)
    np.testing.assert_array_equal(c["pixel"], pixel)
    np.testing.assert_allclose(c["z"], o, atol=1e-5)
    np.testing.assert_allclose(c["we"], 1 / cam.area)
    # behind the film plane: nothing
    assert np.all(cam.connect(o - d, rng)["pixel"] == -1)
    assert not cam.hittable


def test_orthographic_integrators_agree():
    scene = box_scene(ortho_cam())
    pt, _ = runs(scene, SEEDS, integrator="pt", spp=8, max_length=3)
    lt, _ = runs(scene, SEEDS, integrator="lt", spp=16, max_length=3)
    bpt, res = runs(scene, SEEDS, integrator="bpt", spp=8, max_length=3)
    assert res.stats["dropped_nonfinite"] == 0
    assert_agree(lt, pt, "ortho: lt vs pt", grid=2)
    assert_agree(bpt, pt, "ortho: bpt vs pt", grid=2)
