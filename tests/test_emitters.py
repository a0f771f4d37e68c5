"""Emitters: sphere, spot, sun and environment lights.

  * chi-square of every new sampling routine against its own pdf(): the cone a sphere
    subtends (next-event), the spot's emission cone, the sun's cone, the environment image
    (next-event and light-path directions), the disk the environment's light paths start
    from, and the starts of sphere-light and sun light paths (sphere surface and cosine
    directions; disk and cone; seen to fail with u^1.1 in the cosine sampler, 9.9e-140, and
    r ~ u^0.45 on the disk); bins aligned with where the densities are piecewise constant, expected counts
    integrated from pdf() by the midpoint rule, p > 0.01 after Bonferroni over all tests;
    the sampler's returned density equals pdf() for the same direction;
  * PT = LT = BPT on a small diffuse box for each light (stat_utils.assert_agree, standard
    errors measured from independent seeds);
  * the sun on a plane: radiance E cos(theta) albedo / pi (angle 0 and > 0);
  * the environment: an image of constant colour renders as the constant environment, and
    a single diffuse plane facing up under a constant sky has radiance albedo x L.
"""
import copy

import numpy as np
import pytest
from scipy import stats

from core.canonical import quads
from core.emitters import Emitters, infinite, sphere
from core.geometry import frame
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.scene import (Diffuse, Environment, Material, Mesh, PinholeCamera, PointLight, SphereLight, SpotLight,
                        SunLight, Scene)
from stat_utils import assert_agree, assert_value, runs

N_CHI2 = 15                 # chi-square tests in this file (Bonferroni)
ALPHA = 0.01 / N_CHI2


def chi2_cone(w, pdf_fn, axis, cos_max, n_theta=12, n_phi=16, sub=6):
    """Chi-square p-value of unit directions w against density pdf_fn (solid angle) on
    (theta, phi) bins around axis for theta in [0, acos(cos_max)]."""
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    t, b = frame(axis[None])
    t, b = t[0], b[0]
    w = w.astype(np.float64)
    th = np.arccos(np.clip(w @ axis, -1, 1))
    ph = np.mod(np.arctan2(w @ b, w @ t), 2 * np.pi)
    tmax = np.arccos(np.clip(cos_max, -1, 1))
    assert np.all(th <= tmax + 1e-6), "a sample lies outside the distribution's support"
    it = np.minimum((th / tmax * n_theta).astype(int), n_theta - 1)
    ip = np.minimum((ph / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    obs = np.bincount(it * n_phi + ip, minlength=n_theta * n_phi).astype(float)
    # expected: midpoint rule of pdf sin(theta) on a sub-grid of every bin
    gt = (np.arange(n_theta * sub) + 0.5) / (n_theta * sub) * tmax
    gp = (np.arange(n_phi * sub) + 0.5) / (n_phi * sub) * 2 * np.pi
    T, P = np.meshgrid(gt, gp, indexing="ij")
    d = (np.sin(T)[..., None] * (np.cos(P)[..., None] * t + np.sin(P)[..., None] * b) + np.cos(T)[..., None] * axis)
    dens = pdf_fn(d.reshape(-1, 3).astype(np.float32)).reshape(T.shape) * np.sin(T)
    cell = (tmax / (n_theta * sub)) * (2 * np.pi / (n_phi * sub))
    exp = (dens * cell).reshape(n_theta, sub, n_phi, sub).sum(axis=(1, 3)).reshape(-1) * len(w)
    assert abs(exp.sum() / len(w) - 1) < 2e-2, f"pdf integrates to {exp.sum() / len(w):.4f}, not 1"
    keep = exp > 5
    obs_k, exp_k = obs[keep], exp[keep]
    assert obs[~keep].sum() <= max(20, 3 * exp[~keep].sum() + 10), "samples where pdf() is ~0"
    exp_k = exp_k * obs_k.sum() / exp_k.sum()
    return stats.chisquare(obs_k, exp_k).pvalue


def rng(seed=0):
    return np.random.default_rng(seed)


# ------------------------------------------------------------------ sampling routines

@pytest.mark.parametrize("dist", [0.5, 3.0], ids=["near", "far"])
def test_sphere_cone_sampling(dist):
    c, r = np.array([0.2, -0.1, 0.4]), 0.4
    x0 = c + np.array([0.3, dist, -0.2]) / np.linalg.norm([0.3, dist, -0.2]) * (r + dist)
    n = 100_000
    x = np.tile(x0, (n, 1)).astype(np.float32)
    u = rng(1).random((n, 2), dtype=np.float32)
    y, nrm, pw = sphere.sample_cone(x, np.tile(c, (n, 1)), np.full(n, r), u[:, 0], u[:, 1])
    # on the sphere, on the side facing x
    np.testing.assert_allclose(np.linalg.norm(y - c, axis=1), r, rtol=1e-5)
    assert np.all(np.einsum("ij,ij->i", nrm, x - y) > -1e-5)
    w = (y - x) / np.linalg.norm(y - x, axis=1, keepdims=True)
    d2 = np.sum((c - x0) ** 2)
    cos_max = np.sqrt(1 - r * r / d2)
    pdf_fn = lambda d: np.where(d.astype(np.float64) @ ((c - x0) / np.sqrt(d2)) >= cos_max,
                                sphere.cone_pdf(np.tile(x0, (len(d), 1)), np.tile(c, (len(d), 1)), np.full(len(d), r)), 0)
    np.testing.assert_allclose(pw, pdf_fn(w), rtol=1e-6)
    p = chi2_cone(w, pdf_fn, c - x0, cos_max)
    assert p > ALPHA, f"sphere cone sampling: chi-square p = {p:.2g}"


def _emitters(lights, radius=5.0):
    return Emitters(lights=lights, center=(0, 0, 0), radius=radius)


def test_sphere_nee_density_matches_sampling():
    """sample_direct's pdf_nee is the area density nee_density() gives for the same point
    (the number s = 0 uses when a camera path hits that point)."""
    em = _emitters([SphereLight((0, 1, 0), 0.3, (1, 1, 1)), SphereLight((1, 0, 0), 0.1, (3, 3, 3))])
    n = 20000
    x = rng(2).normal(size=(n, 3)).astype(np.float32) * 0.3 + np.array([0, -1, 0], np.float32)
    rec = em.sample_direct(x, rng(3).random((n, 3), dtype=np.float32))
    np.testing.assert_allclose(em.nee_density(rec, x), rec.pdf_nee, rtol=1e-4)
    # solid-angle density x (d² / cos) recovers the cone pdf times the selection (the light
    # tree's pmf at x: no normal given)
    from core.emitters import light_tree
    v = rec.p.astype(np.float64) - x
    d2 = np.sum(v * v, 1)
    cosy = np.abs(np.sum(v * rec.n, 1)) / np.sqrt(d2)
    pw = sphere.cone_pdf(x, em.pos[rec.light], em.rad[rec.light])
    pick = light_tree.pmf_many(em.tree, x, None, rec.light)
    np.testing.assert_allclose(rec.pdf_nee * d2 / cosy, pick * pw, rtol=1e-3)


def test_spot_emission_cone_sampling():
    axis = np.array([0.3, -1.0, 0.2])
    spot = SpotLight((0, 0, 0), axis, np.radians(50), 0.3, intensity=(1, 1, 1))
    em = _emitters([spot])
    n = 100_000
    rec, d, pdf = em.sample_emission(rng(4).random((n, 5), dtype=np.float32))
    cos_o = np.cos(np.radians(25))
    from core.emitters import pdf_dir
    one = lambda w: pdf_dir(_rep(rec, len(w)), w)
    np.testing.assert_allclose(pdf, one(d), rtol=1e-6)
    p = chi2_cone(d, one, axis, cos_o)
    assert p > ALPHA, f"spot emission sampling: chi-square p = {p:.2g}"


def _rep(rec, n):
    from core.emitters import take
    return take(rec, np.zeros(n, np.int64))


def test_spot_mask_and_power():
    """Cycles' mask: 1 on the axis and inside the blend-free core, 0 outside the cone,
    smoothstep in between; the selection power is the masked integral."""
    spot = SpotLight((0, 0, 0), (0, 0, -1), np.radians(60), 0.5, intensity=(2, 2, 2))
    em = _emitters([spot, SpotLight((0, 0, 0), (0, 0, -1), np.pi, 0.0, intensity=(2, 2, 2))])
    rec = em.sample_position(np.array([[0.0, 0.5, 0.5]], np.float32))
    from core.emitters import spot_mask
    th = np.radians([0, 10, 20, 29, 31, 90])
    w = np.stack([np.sin(th), 0 * th, -np.cos(th)], 1).astype(np.float32)
    m = spot_mask(_rep(rec, len(w)), w)
    assert m[0] == pytest.approx(1) and m[4] == 0 and m[5] == 0 and 0 < m[3] < m[2] <= m[1] <= 1
    # power ratio = integral of the masks (numerical check on a fine grid)
    c = np.linspace(np.cos(np.radians(30)), 1, 200001)
    k = 1 / ((1 - np.cos(np.radians(30))) * 0.5)
    x = np.clip((c - np.cos(np.radians(30))) * k, 0, 1)
    frac = np.trapz(x * x * (3 - 2 * x), c) / 1.0       # vs the hemisphere spot: integral 1
    assert em.select[0] / em.select[1] == pytest.approx(frac, rel=1e-3)


@pytest.mark.parametrize("angle", [np.radians(2.0), np.radians(40.0)])
def test_sun_cone_sampling(angle):
    w_sun = np.array([0.3, 0.2, 1.0])
    sun = infinite.Sun(w_sun, (1, 1, 1), angle)
    n = 100_000
    u = rng(5).random((n, 2), dtype=np.float32)
    w, pw = sun.sample(u[:, 0], u[:, 1])
    np.testing.assert_allclose(pw, sun.pdf(w), rtol=1e-6)
    p = chi2_cone(w, sun.pdf, w_sun, np.cos(angle / 2))
    assert p > ALPHA, f"sun cone sampling ({np.degrees(angle):.0f} deg): chi-square p = {p:.2g}"
    # irradiance at normal incidence: integral of L cos over the cone equals E
    cos = w.astype(np.float64) @ (w_sun / np.linalg.norm(w_sun))
    E = np.mean(sun.eval(w)[:, 0] * cos / pw)
    assert E == pytest.approx(1.0, rel=3e-3)


def sky_image(H=8, W=16, seed=7):
    img = rng(seed).random((H, W, 3)).astype(np.float32) ** 3 * 4
    img[1, 3] = (40, 30, 20)            # a bright sun-like pixel
    return img


def _env_chi2(w, env, n_theta=16, n_phi=32, sub=4):
    """Bins aligned with the image's rows/columns (2 x 2 bins per pixel): the density is
    constant in (u, v) within a bin, so the midpoint rule on pdf sin(theta) is exact."""
    w = w.astype(np.float64)
    th = np.arccos(np.clip(w[:, 2], -1, 1))
    ph = np.mod(np.arctan2(w[:, 1], w[:, 0]), 2 * np.pi)
    it = np.minimum((th / np.pi * n_theta).astype(int), n_theta - 1)
    ip = np.minimum((ph / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    obs = np.bincount(it * n_phi + ip, minlength=n_theta * n_phi).astype(float)
    gt = (np.arange(n_theta * sub) + 0.5) / (n_theta * sub) * np.pi
    gp = (np.arange(n_phi * sub) + 0.5) / (n_phi * sub) * 2 * np.pi
    T, P = np.meshgrid(gt, gp, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    dens = env.pdf(d.astype(np.float32)).reshape(T.shape) * np.sin(T)
    cell = (np.pi / (n_theta * sub)) * (2 * np.pi / (n_phi * sub))
    exp = (dens * cell).reshape(n_theta, sub, n_phi, sub).sum(axis=(1, 3)).reshape(-1) * len(w)
    assert abs(exp.sum() / len(w) - 1) < 1e-3, f"environment pdf integrates to {exp.sum() / len(w)}"
    keep = exp > 5
    assert obs[~keep].sum() <= 3 * exp[~keep].sum() + 10
    return stats.chisquare(obs[keep], exp[keep] * obs[keep].sum() / exp[keep].sum()).pvalue


def test_environment_image_sampling_and_mapping():
    img = sky_image()
    env = infinite.Environment((1, 0.5, 0.25), 2.0, img)
    n = 200_000
    u = rng(8).random((n, 2), dtype=np.float32)
    w, pw = env.sample(u[:, 0], u[:, 1])
    np.testing.assert_allclose(pw, env.pdf(w), rtol=1e-4)
    p = _env_chi2(w, env)
    assert p > ALPHA, f"environment importance sampling: chi-square p = {p:.2g}"
    # density on the image proportional to luminance x sin(theta of the row centre)
    from core.geometry import luminance
    H, W = img.shape[:2]
    th = np.arccos(np.clip(w[:, 2].astype(np.float64), -1, 1))
    row = np.minimum((th / np.pi * H).astype(int), H - 1)
    ratio = pw * np.sin(th) / (luminance(env.eval(w).astype(np.float64)) * np.sin(np.pi * (row + 0.5) / H))
    ok = np.sin(th) > 1e-3
    np.testing.assert_allclose(ratio[ok], ratio[ok][0], rtol=1e-3)
    # Blender's mapping: u = 0.5 is +X, u = 0.25 is +Y, u = 0 is -X, the top row is +Z
    H, W = img.shape[:2]
    scale = np.array([1, 0.5, 0.25]) * 2
    look = lambda v: env.eval(np.array([v], np.float32))[0]
    np.testing.assert_allclose(look([1, 0, 0]), img[H // 2, W // 2] * scale, rtol=1e-6)
    np.testing.assert_allclose(look([0, 1, 1e-3]), img[H // 2 - 1, W // 4] * scale, rtol=1e-6)
    np.testing.assert_allclose(look([-1, 0, 1e-3]), img[H // 2 - 1, 0] * scale, rtol=1e-6)
    np.testing.assert_allclose(look([0, -1, 1e-3]), img[H // 2 - 1, 3 * W // 4] * scale, rtol=1e-6)
    np.testing.assert_allclose(look([0, 0.01, 1]), img[0, W // 4] * scale, rtol=1e-6)
    # the power integral: sum of luminance x pixel solid angle
    th = np.pi * np.arange(H + 1) / H
    dom = (2 * np.pi / W) * (np.cos(th[:-1]) - np.cos(th[1:]))
    lum = luminance(img.astype(np.float64) * scale)
    assert env.luminance_integral() == pytest.approx(float((lum * dom[:, None]).sum()), rel=1e-9)


def test_environment_emission_sampling():
    """Light paths from the environment: directions by the image, origins uniform on the
    disk of the bounding sphere facing the direction, planar density 1 / (pi R²)."""
    R = 3.0
    env = Environment((1, 1, 1), 1.0, sky_image())
    em = Emitters(lights=[env], center=(1, 2, 3), radius=R)
    n = 200_000
    rec, d, pdf = em.sample_emission(rng(9).random((n, 5), dtype=np.float32))
    assert np.all(rec.inf)
    np.testing.assert_allclose(pdf, 1 / (np.pi * R * R), rtol=1e-6)
    np.testing.assert_allclose(d, -rec.n, atol=1e-7)
    envobj = em.rows[0]["obj"]
    np.testing.assert_allclose(rec.pdf_origin, envobj.pdf(rec.n), rtol=1e-4)
    p = _env_chi2(rec.n, envobj)
    assert p > ALPHA, f"environment emission directions: chi-square p = {p:.2g}"
    # origins: outside the bounding sphere, on the disk facing the direction
    q = rec.p.astype(np.float64) - np.array([1, 2, 3])
    along = np.sum(q * rec.n, 1)
    assert np.all(along >= R * 0.999)
    perp = q - along[:, None] * rec.n
    r2 = np.sum(perp * perp, 1) / R ** 2
    assert np.all(r2 <= 1 + 1e-4)
    ang = np.arctan2(*(np.stack([np.sum(perp * frame(rec.n.astype(np.float64))[k], 1) for k in (1, 0)])))
    b = np.minimum((r2 * 8).astype(int), 7) * 8 + np.minimum(((ang + np.pi) / (2 * np.pi) * 8).astype(int), 7)
    p = stats.chisquare(np.bincount(b, minlength=64)).pvalue
    assert p > ALPHA, f"environment emission origins not uniform on the disk: p = {p:.2g}"


def _uniform_p(a, b, na, nb):
    """Chi-square p of points uniform on [0, 1)^2 in na x nb equal bins."""
    ia = np.minimum((np.asarray(a) * na).astype(int), na - 1)
    ib = np.minimum((np.asarray(b) * nb).astype(int), nb - 1)
    return stats.chisquare(np.bincount(ia * nb + ib, minlength=na * nb)).pvalue


def test_sphere_and_sun_emission_sampling():
    """Light paths from a sphere light start uniformly on its surface (cos(polar) and
    azimuth uniform), leave cosine-distributed about the normal (cos^2 and azimuth uniform)
    with pdf_dir = cos / pi and pdf_origin = 1 / (4 pi r^2); a sun's start on the disk of the
    bounding sphere facing it (r^2 and angle uniform, planar density 1 / (pi R^2)) with
    directions from the sun's cone (its own sampler, chi-squared above) pointing away from it."""
    c, r = np.array([0.5, -1.0, 2.0]), 0.7
    em = Emitters(lights=[SphereLight(tuple(c), r, (1, 1, 1))], center=(0, 0, 0), radius=5.0)
    n = 100_000
    rec, d, pdf = em.sample_emission(rng(21).random((n, 5), dtype=np.float32))
    q = (rec.p.astype(np.float64) - c) / r
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(rec.n, q, atol=1e-5)
    np.testing.assert_allclose(rec.pdf_origin, 1 / (4 * np.pi * r * r), rtol=1e-5)
    p1 = _uniform_p((q[:, 2] + 1) / 2, (np.arctan2(q[:, 1], q[:, 0]) + np.pi) / (2 * np.pi), 10, 12)
    cos = np.einsum("ij,ij->i", d.astype(np.float64), rec.n)
    assert cos.min() > -1e-6
    np.testing.assert_allclose(pdf, np.maximum(cos, 0) / np.pi, rtol=1e-4, atol=1e-6)
    t, b = frame(rec.n.astype(np.float64))
    az = np.arctan2(np.einsum("ij,ij->i", d, b), np.einsum("ij,ij->i", d, t))
    p2 = _uniform_p(np.clip(cos, 0, 1) ** 2, (az + np.pi) / (2 * np.pi), 10, 12)

    R = 3.0
    w_sun = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    em = Emitters(lights=[SunLight(tuple(w_sun), (2, 2, 2), np.radians(20))], center=(1, 2, 3), radius=R)
    rec, d, pdf = em.sample_emission(rng(22).random((n, 5), dtype=np.float32))
    assert np.all(rec.inf)
    np.testing.assert_allclose(d, -rec.n, atol=1e-7)
    np.testing.assert_allclose(pdf, 1 / (np.pi * R * R), rtol=1e-6)
    sun = em.rows[0]["obj"]
    np.testing.assert_allclose(rec.pdf_origin, sun.pdf(rec.n), rtol=1e-4)
    assert np.all(rec.n.astype(np.float64) @ w_sun >= np.cos(np.radians(10)) - 1e-6)
    o = rec.p.astype(np.float64) - np.array([1, 2, 3])
    along = np.sum(o * rec.n, 1)
    assert np.all(along >= R * 0.999)                  # in front of the bounding sphere
    perp = o - along[:, None] * rec.n
    t, b = frame(rec.n.astype(np.float64))
    r2 = np.sum(perp * perp, 1) / R ** 2
    assert r2.max() <= 1 + 1e-4
    ang = np.arctan2(np.sum(perp * b, 1), np.sum(perp * t, 1))
    p3 = _uniform_p(np.clip(r2, 0, 1 - 1e-12), (ang + np.pi) / (2 * np.pi), 8, 8)
    p4 = chi2_cone(rec.n, sun.pdf, w_sun, np.cos(np.radians(10)))
    for name, p in (("sphere positions", p1), ("sphere directions", p2), ("sun origins", p3), ("sun directions", p4)):
        assert p > ALPHA, f"{name}: chi-square p = {p:.2g}"


# ------------------------------------------------------------------ renders

W = H = 12
MAXLEN = 4
SEEDS = range(10)


def box(lights, open_top=False, albedo=0.6):
    s = 2.0
    q = [[[-s, -s, -s], [s, -s, -s], [s, -s, s], [-s, -s, s]],
         [[-s, -s, s], [s, -s, s], [s, s, s], [-s, s, s]],
         [[-s, -s, -s], [-s, -s, s], [-s, s, s], [-s, s, -s]],
         [[s, -s, -s], [s, s, -s], [s, s, s], [s, -s, s]]]
    if not open_top:
        q += [[[-s, s, -s], [-s, s, s], [s, s, s], [s, s, -s]],
              [[-s, -s, -s], [-s, s, -s], [s, s, -s], [s, -s, -s]]]
    p, i = quads(q)
    cam = PinholeCamera((0, 0.3, -1.9), (0, 0, 0.5), (0, 1, 0), W, H, np.radians(80))
    return Scene([Mesh(p, i, 0, name="box")], [Material("wall", Diffuse((albedo,) * 3))], lights, cam)


LIGHTS = {
    "sphere": (lambda: [SphereLight((0.3, 1.0, 0.8), 0.35, (4, 4, 4))], False),
    "spot": (lambda: [SpotLight((0, 1.6, 0.5), (0.2, -1, 0.1), np.radians(70), 0.4, intensity=(6, 6, 6))], False),
    "spot_sphere": (lambda: [SpotLight((0, 1.4, 0.5), (0.3, -1, 0.2), np.radians(80), 0.3, radius=0.25,
                                       radiance=(25, 25, 25))], False),
    "sun_delta": (lambda: [SunLight((0.4, 1, -0.3), (3, 3, 3), 0.0)], True),
    "sun_cone": (lambda: [SunLight((0.4, 1, -0.3), (3, 3, 3), np.radians(30))], True),
    "environment": (lambda: [Environment((0.5, 0.7, 1.0), 1.5, sky_image())], True),
    "mixed": (lambda: [SphereLight((-1, 1.2, 1), 0.2, (8, 8, 8)), SunLight((0.2, 1, 0.4), (1, 1, 1), np.radians(10)),
                       Environment((0.2, 0.3, 0.4), 1.0)], True),
}


@pytest.mark.parametrize("name", list(LIGHTS))
def test_pt_lt_bpt_agree(name):
    make, open_top = LIGHTS[name]
    scene = box(make(), open_top)
    imgs = {}
    for integ, spp in (("pt", 8), ("lt", 16), ("bpt", 8)):
        imgs[integ], res = runs(scene, SEEDS, integrator=integ, spp=spp, max_length=MAXLEN)
        assert res.stats["dropped_nonfinite"] == 0, (name, integ)
    assert imgs["pt"].mean() > 1e-3, f"{name}: the box is black"
    assert_agree(imgs["lt"], imgs["pt"], f"{name}: lt vs pt", grid=4)
    assert_agree(imgs["bpt"], imgs["pt"], f"{name}: bpt vs pt", grid=4)


def plane_scene(lights, albedo=0.5, size=1.5):
    """A square plane filling an 8 x 8 view from above (small, so that light tracing from
    the bounding disk lands in view often)."""
    p, i = quads([[[-size, 0, -size], [-size, 0, size], [size, 0, size], [size, 0, -size]]])
    cam = PinholeCamera((0, 3, 0.1), (0, 0, 0), (0, 0, 1), 8, 8, np.radians(30))
    return Scene([Mesh(p, i, 0, name="plane")], [Material("plane", Diffuse((albedo,) * 3))], lights, cam)


@pytest.mark.parametrize("angle", [0.0, np.radians(25)], ids=["delta", "cone"])
def test_sun_irradiance_on_plane(angle):
    """One bounce: L = E cos(theta) albedo / pi, from every integrator."""
    theta = np.radians(50)
    E, albedo = 2.0, 0.5
    sun = SunLight((np.sin(theta), np.cos(theta), 0), (E, E, E), angle)
    scene = plane_scene([sun], albedo)
    expected = E * np.cos(theta) * albedo / np.pi
    # sample counts that resolve the tolerances (3 standard errors at ~60% of them, with
    # room for the spread of a standard error measured from 6 seeds: BPT's cone sun gave
    # 0.4-1.2% at 64 spp over three seed sets, 0.2-0.4% at 256; LT 3.2% at 768 once).
    # Light tracing's standard error needs more seeds: from 6 its spread made a mean 3.8
    # estimated standard errors off in one seed set of 0..5, within 2.1 in five sets of 16
    for integ, spp, seeds in (("pt", 32, 6), ("lt", 768, 16), ("bpt", 256, 6)):
        imgs, _ = runs(scene, range(seeds), integrator=integ, spp=spp, max_length=3)
        check_value(imgs, expected, f"sun ({integ})", rel_tol=0.01 if integ != "lt" else 0.03)


def check_value(imgs, expected, what, rel_tol):
    if np.ptp(imgs.reshape(len(imgs), -1).mean(1)) == 0:     # a noiseless estimator (PT's sun NEE)
        assert imgs.mean() == pytest.approx(expected, rel=1e-4), what
    else:
        assert_value(imgs, expected, what, rel_tol)


def test_constant_sky_on_a_plane():
    """A diffuse plane under a constant sky sees the upper hemisphere: L = albedo x L_env."""
    albedo, L = 0.5, 1.3
    scene = plane_scene([Environment((L, L, L), 1.0)], albedo)
    # light tracing finds the camera from a sky only by chance: it needs many samples
    for integ, spp in (("pt", 192), ("bpt", 96), ("lt", 8192)):
        imgs, _ = runs(scene, range(6), integrator=integ, spp=spp, max_length=3)
        check_value(imgs, albedo * L, f"sky on a plane ({integ})", rel_tol=0.01 if integ != "lt" else 0.03)


def test_constant_image_equals_constant_environment():
    img = np.ones((4, 8, 3), np.float32)
    a = box([Environment((0.4, 0.6, 0.9), 2.0, img)], True)
    b = box([Environment((0.4, 0.6, 0.9), 2.0)], True)
    for integ in ("pt", "bpt"):
        ia, _ = runs(a, SEEDS, integrator=integ, spp=8, max_length=MAXLEN)
        ib, _ = runs(b, SEEDS, integrator=integ, spp=8, max_length=MAXLEN)
        assert_agree(ia, ib, f"constant image vs constant colour ({integ})", grid=4)


def test_selection_by_power_across_kinds():
    """Point, sphere, spot, sun and environment in one list: selection proportional to
    power (sun: E pi R², environment: pi R² x integral of L, sphere: 4 pi² r² L)."""
    R = 2.0
    lights = [SphereLight((0, 0, 0), 0.5, (1, 1, 1)), SunLight((0, 0, 1), (2, 2, 2), 0.0),
              Environment((0.5, 0.5, 0.5), 1.0), SpotLight((0, 0, 0), (0, 0, -1), np.pi, 0.0, intensity=(1, 1, 1))]
    em = Emitters(lights=lights, center=(0, 0, 0), radius=R)
    P = np.array([4 * np.pi ** 2 * 0.25, 2 * np.pi * R * R, np.pi * R * R * 4 * np.pi * 0.5, 2 * np.pi])
    np.testing.assert_allclose(em.select, P / P.sum(), rtol=1e-3)
    n = 200_000
    rec = em.sample_position(rng(10).random((n, 3), dtype=np.float32))
    counts = np.bincount(rec.light, minlength=4)
    assert stats.chisquare(counts, em.select * n).pvalue > ALPHA


def test_lights_without_geometry():
    """No meshes at all: a sphere light in front of a sky. PT sees exactly the sphere's
    radiance plus the sky behind it (lights block nothing, as in Cycles) and the sky's
    elsewhere; LT and BPT agree with it."""
    cam = PinholeCamera((0, 0, -3), (0, 0, 0), (0, 1, 0), 8, 8, np.radians(40))
    scene = Scene([], [], [SphereLight((0, 0, 0), 0.5, (2, 2, 2)), Environment((0.1, 0.1, 0.1), 1.0)], cam)
    r = render(copy.deepcopy(scene), RenderSettings(integrator="pt", spp=4, max_length=3))
    np.testing.assert_allclose(r.image[4, 4], 2.0 + 0.1, rtol=1e-6)
    np.testing.assert_allclose(r.image[0, 0], 0.1, rtol=1e-6)
    pt, _ = runs(scene, range(6), integrator="pt", spp=4, max_length=3)
    bpt, _ = runs(scene, range(6), integrator="bpt", spp=16, max_length=3)
    assert_agree(bpt, pt, "no geometry: bpt vs pt", grid=2)


# ------------------------------------------------------------------ Veach's MIS scene

def veach_mis_scene(W=96, H=64, power=100.0):
    """Light-transport doc section 8 (the geometry of blend_scenes/build.py, Y up): four
    GGX plates (Blender roughness 0.05, 0.1, 0.2, 0.4 from the back), four sphere lights of
    equal power, radii 0.0333, 0.1, 0.3, 0.9, a dark diffuse backdrop."""
    from core.scene import Glossy
    cam_p, line = np.array([0.0, 2.0, 15.0]), np.zeros(3)
    lights = [SphereLight((x, 0, 0), r, (power / (4 * np.pi ** 2 * r * r),) * 3, f"light_r{r}")
              for x, r in zip((-3.75, -1.25, 1.25, 3.75), (0.0333, 0.1, 0.3, 0.9))]
    mats, meshes = [], []
    for i, (c, rough) in enumerate(zip(((0.0, -0.85, 3.9), (0.0, -1.45, 5.3), (0.0, -2.0, 6.75), (0.0, -2.5, 8.25)),
                                       (0.05, 0.1, 0.2, 0.4))):
        c = np.array(c)
        n = (cam_p - c) / np.linalg.norm(cam_p - c) + (line - c) / np.linalg.norm(line - c)
        n /= np.linalg.norm(n)          # mirrors the line of lights into the camera
        tx = np.array([1.0, 0, 0])
        tz = np.cross(tx, n)
        tz /= np.linalg.norm(tz)
        cs = [c - 4 * tx - tz, c + 4 * tx - tz, c + 4 * tx + tz, c - 4 * tx + tz]
        if np.dot(np.cross(cs[1] - cs[0], cs[2] - cs[0]), n) < 0:
            cs.reverse()
        mats.append(Material(f"plate{i}", Glossy((0.7, 0.7, 0.7), rough)))
        meshes.append(Mesh(*quads([cs]), i, name=f"plate{i}"))
    mats.append(Material("dark", Diffuse((0.1, 0.1, 0.1))))
    meshes.append(Mesh(*quads([[(-12, -4, -6), (-12, -4, 20), (12, -4, 20), (12, -4, -6)],
                               [(-12, -4, -6), (12, -4, -6), (12, 10, -6), (-12, 10, -6)]]), 4, name="backdrop"))
    cam = PinholeCamera(tuple(cam_p), (0, -2, 2.5), (0, 1, 0), W, H, np.radians(41), fov_axis="x")
    return Scene(meshes, mats, lights, cam)


def _plate_map(scene):
    """Which plate (0-3, 4: backdrop or nothing) each pixel centre sees; crop to the plates."""
    prep = PreparedScene(copy.deepcopy(scene))
    cam = prep.camera
    pix = np.arange(cam.n_pixels)
    o, d, _ = cam.sample_rays(pix, np.full((len(pix), 2), 0.5, np.float32))
    tri, *_ = prep.accel.intersect(o, d)
    plate = np.where(tri >= 0, np.minimum(tri // 2, 4), 4).reshape(cam.height, cam.width)
    ys, xs = np.nonzero(plate < 4)
    crop = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
    return crop, plate[crop[1]:crop[3], crop[0]:crop[2]]


def test_veach_mis_scene():
    """Direct light on the plates (path length 2) three ways from one path-tracing render:
    light sampling only (unweighted s = 1 film), BSDF sampling only (unweighted s = 0) and
    MIS (power heuristic, the weighted sum). All three agree in mean on every plate; at
    equal samples, against a long MIS reference, MIS has a lower RMSE than the worse
    technique on every plate and at most 1.25x the better one's. (Where one technique is
    nearly ideal MIS only matches it, and the theory promises no more. Measured over four
    sets of 24 seeds: on plate 0, where BSDF sampling is nearly ideal, the ratio was
    0.89-1.02 and moved by at most 0.07 between seed halves; elsewhere 0.28-0.91; the
    largest over any half set 1.09. Uniform weights give 2.4 on plate 0, 3.1 on plate 3.)"""
    pytest.importorskip("core.bsdfs.conductor")
    scene = veach_mis_scene()
    scene.camera.crop, plate = _plate_map(scene)

    def est(seed, spp):
        r = render(copy.deepcopy(scene), RenderSettings(integrator="pt", spp=spp, max_length=2, mis="power", seed=seed,
                                                        technique_films=True, technique_max_length=2))
        return [r.unweighted[(1, 2)], r.unweighted[(0, 3)], r.techniques[(1, 2)] + r.techniques[(0, 3)]]

    long = [est(1000 + s, 64) for s in range(8)]
    ref = np.mean([e[2] for e in long], axis=0).astype(np.float64)
    E = [est(s, 4) for s in range(24)]
    names = ("light sampling", "BSDF sampling", "MIS")
    imgs = [np.stack([e[k] for e in E]).astype(np.float64) for k in range(3)]
    for p in range(4):
        m = plate == p
        assert m.sum() > 50
        mse = np.array([((im[:, m] - ref[m]) ** 2).mean(axis=(1, 2)) for im in imgs])     # (3, seeds)
        rmse = np.sqrt(mse.mean(axis=1))
        worse, better = (0, 1) if rmse[0] > rmse[1] else (1, 0)
        assert rmse[2] < rmse[worse], (
            f"plate {p}: RMSE light {rmse[0]:.4g}, BSDF {rmse[1]:.4g}, MIS {rmse[2]:.4g}: MIS is worse than {names[worse]}")
        assert rmse[2] <= 1.25 * rmse[better], (
            f"plate {p}: MIS RMSE {rmse[2]:.4g} is {rmse[2] / rmse[better]:.2f}x {names[better]}'s {rmse[better]:.4g}")
        # means from the long renders: at 4 spp a tiny light found by BSDF sampling is a
        # rare, huge sample, and a few seeds' means are far from normal. Paired per seed
        # (the three films of one render), Student t at 1e-3 over the 8 comparisons.
        means = [np.array([e[k][m].mean() for e in long], np.float64) for k in range(3)]
        bound = stats.t.ppf(1 - 1e-3 / 16, len(long) - 1)
        for k in (0, 1):
            d = means[k] - means[2]
            z = d.mean() / (d.std(ddof=1) / np.sqrt(len(d)))
            assert abs(z) < bound, (f"plate {p}: {names[k]} mean {means[k].mean():.4g} vs MIS {means[2].mean():.4g} "
                                    f"({z:.1f} SE, bound {bound:.1f})")


def test_environment_rotation():
    """`rotation` maps world directions into the image's frame: eval and pdf of the
    rotated sky at w are the unrotated sky's at R w; samples follow the rotated pdf."""
    c, s_ = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    img = sky_image()
    a = infinite.Environment((1, 1, 1), 1.0, img, R)
    b = infinite.Environment((1, 1, 1), 1.0, img)
    w = rng(11).normal(size=(1000, 3))
    w = (w / np.linalg.norm(w, axis=1, keepdims=True)).astype(np.float32)
    np.testing.assert_allclose(a.eval(w), b.eval((w.astype(np.float64) @ R.T).astype(np.float32)), rtol=1e-5)
    np.testing.assert_allclose(a.pdf(w), b.pdf((w.astype(np.float64) @ R.T).astype(np.float32)), rtol=1e-4)
    u = rng(12).random((50_000, 2), dtype=np.float32)
    ws, pw = a.sample(u[:, 0], u[:, 1])
    np.testing.assert_allclose(pw, a.pdf(ws), rtol=1e-6)
    # in the image frame the samples are the unrotated distribution's
    p = _env_chi2((ws.astype(np.float64) @ R.T), b)
    assert p > ALPHA, f"rotated environment sampling: chi-square p = {p:.2g}"


def test_spot_has_the_point_lights_intensity_inside_its_cone():
    """The mask does not concentrate power: inside the blend-free core a spot lights a
    plane exactly as a point light of the same intensity (direct light, PT's NEE); outside
    the cone it is dark."""
    I = (3.0, 3.0, 3.0)
    point = plane_scene([PointLight((0, 1.0, 0), I)])
    spot = plane_scene([SpotLight((0, 1.0, 0), (0, -1, 0), np.radians(120), 0.1, intensity=I)])
    narrow = plane_scene([SpotLight((0, 1.0, 0), (0, -1, 0), np.radians(10), 0.0, intensity=I)])
    kw = dict(integrator="pt", spp=4, max_length=2)
    a = render(point, RenderSettings(**kw)).image
    b = render(spot, RenderSettings(**kw)).image
    c = render(narrow, RenderSettings(**kw)).image
    np.testing.assert_allclose(b[2:6, 2:6], a[2:6, 2:6], rtol=1e-5)
    assert a.mean() > 0.05
    # a 10-degree cone lights a disk of radius tan(5 deg) ~ 0.087 around the axis only
    assert c[0, 0].max() == 0 and c.mean() < 0.2 * a.mean()
