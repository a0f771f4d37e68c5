"""Adjoint BSDFs: refraction and shading normals on light paths.

1. A glass half-space: one refracting plane between a small area light (in air) and a
   diffuse floor; floor and camera are in the glass. The floor's radiance follows from flux
   conservation through the interface: E(r) = I(th1) (1 - F(th1)) sin th1 / (r dr/dth1),
   L = rho E / pi, with r(th1) = a tan th1 + b tan th2 (Snell). PT, LT and BPT each match
   that analytic image. Applying the eta^2 radiance scaling on light paths instead of camera
   paths scales every estimator by (eta_camera_side / eta_light_side)^2 = 2.25 (with camera
   and light in the same medium the swap cancels out, so only this set-up can see it).
2. A closed glass slab between an area light and a diffuse floor: PT = LT = BPT.
3. A low-poly diffuse sphere with smooth shading normals: PT = LT = BPT, which fails without
   Veach's shading-normal correction on light paths.
4. The half-space with the rough dielectric (roughness 0.2, 0.5): PT = LT = BPT;
   the eta^2 in the wrong transport mode, or in both, puts LT 25-38 se off.
Tolerances: stat_utils (3 measured standard errors for means, Bonferroni t for blocks)."""
import numpy as np
import pytest
from scipy import stats as sps

from core.canonical import quads, uv_sphere
from core.prepared import PreparedScene
from core.scene import Diffuse, Glass, Material, Mesh, PinholeCamera, RectLight, Scene
from stat_utils import ALPHA, assert_agree, blocks, mean_se, runs

ETA = 1.5
RHO = 0.8
A_UP, B_DOWN = 2.0, 1.0          # light height above the interface, floor depth below it
LIGHT_SIZE, LIGHT_L = 4.0, 0.25


def half_space_scene(w=24, h=24):
    plane = quads([[[-30, 1, -30], [-30, 1, 30], [30, 1, 30], [30, 1, -30]]])     # normal +y: air above
    floor = quads([[[-30, 0, -30], [-30, 0, 30], [30, 0, 30], [30, 0, -30]]])
    mats = [Material("glass", Glass(ETA)), Material("floor", Diffuse((RHO,) * 3))]
    c = LIGHT_SIZE / 2
    light = RectLight((-c, 1 + A_UP, -c), (LIGHT_SIZE, 0, 0), (0, 0, LIGHT_SIZE), (LIGHT_L,) * 3, "light")
    cam = PinholeCamera((0, 0.7, -1.2), (0, 0, 0.3), (0, 1, 0), w, h, np.radians(60))
    return Scene([Mesh(*plane, 0, name="interface"), Mesh(*floor, 1, name="floor")], mats, [light], cam)


def _fresnel(c1, eta):
    s2 = (1 - c1 * c1) / eta ** 2
    c2 = np.sqrt(1 - s2)
    rs = (c1 - eta * c2) / (c1 + eta * c2)
    rp = (eta * c1 - c2) / (eta * c1 + c2)
    return 0.5 * (rs * rs + rp * rp)


def analytic_half_space(scene, supersample=4, light_grid=32):
    """Per-pixel floor radiance from flux conservation through the interface, the light
    split into light_grid^2 point sources (each the radiance times its area and cosine)."""
    th1 = np.linspace(1e-6, np.radians(89.9), 200001)
    th2 = np.arcsin(np.sin(th1) / ETA)
    r = A_UP * np.tan(th1) + B_DOWN * np.tan(th2)
    drdth = A_UP / np.cos(th1) ** 2 + B_DOWN / np.cos(th2) ** 2 * np.cos(th1) / (ETA * np.cos(th2))
    intensity = LIGHT_L * (LIGHT_SIZE / light_grid) ** 2 * np.cos(th1)
    E = intensity * (1 - _fresnel(np.cos(th1), ETA)) * np.sin(th1) / (r * drdth)
    src = (np.arange(light_grid) + 0.5) / light_grid * LIGHT_SIZE - LIGHT_SIZE / 2
    cam = PreparedScene(scene).camera
    H, W = cam.crop_height, cam.crop_width
    img = np.zeros((H, W))
    offs = (np.arange(supersample) + 0.5) / supersample
    for oy in offs:
        for ox in offs:
            pix = np.arange(H * W)
            u = np.tile([ox, oy], (H * W, 1)).astype(np.float32)
            o, d, _ = cam.sample_rays(pix, u)
            tfloor = -o[:, 1] / d[:, 1]
            p = o + tfloor[:, None] * d
            for sx in src:
                for sz in src:
                    rr = np.hypot(p[:, 0] - sx, p[:, 2] - sz)
                    img += np.interp(rr, r, E).reshape(H, W) * RHO / np.pi
    return np.repeat((img / supersample ** 2)[:, :, None], 3, axis=2)


def assert_matches(images, ref, what, grid=4):
    b, rb = blocks(images, grid), blocks(ref[None], grid)[0]
    m, se = mean_se(b)
    z = (m - rb) / se
    crit = sps.t.ppf(1 - ALPHA / (2 * len(z)), len(images) - 1)
    worst = int(np.argmax(np.abs(z)))
    assert np.all(np.abs(z) < crit), f"{what}: block {worst} is {z[worst]:.1f} standard errors off ({m[worst]:.4g} vs analytic {rb[worst]:.4g})"
    mm = images.reshape(len(images), -1).mean(axis=1)
    zm = (mm.mean() - ref.mean()) / (mm.std(ddof=1) / np.sqrt(len(mm)))
    assert abs(zm) < 3, f"{what}: image mean {mm.mean():.4g} vs analytic {ref.mean():.4g} ({zm:.1f} standard errors)"


@pytest.fixture(scope="module")
def half_space():
    scene = half_space_scene()
    return scene, analytic_half_space(scene)


@pytest.mark.parametrize("integrator,spp", [("pt", 16), ("lt", 16), ("bpt", 8)])
def test_refraction_radiance_scaling_matches_flux_conservation(half_space, integrator, spp):
    scene, ref = half_space
    images, _ = runs(scene, range(12), integrator=integrator, spp=spp, max_length=3)
    assert_matches(images, ref, f"{integrator} half-space")


def slab_scene(w=24, h=24):
    floor = quads([[[-5, 0, -5], [-5, 0, 5], [5, 0, 5], [5, 0, -5]]])
    y0, y1, s = 0.6, 0.9, 1.2
    slab = quads([[[-s, y1, -s], [-s, y1, s], [s, y1, s], [s, y1, -s]],      # top, normal +y
                  [[-s, y0, -s], [s, y0, -s], [s, y0, s], [-s, y0, s]],      # bottom, normal -y
                  [[-s, y0, -s], [-s, y1, -s], [s, y1, -s], [s, y0, -s]],    # sides, outward
                  [[-s, y0, s], [s, y0, s], [s, y1, s], [-s, y1, s]],
                  [[-s, y0, -s], [-s, y0, s], [-s, y1, s], [-s, y1, -s]],
                  [[s, y0, -s], [s, y1, -s], [s, y1, s], [s, y0, s]]])
    mats = [Material("floor", Diffuse((0.8,) * 3)), Material("glass", Glass(ETA))]
    light = RectLight((-0.5, 2.5, -0.5), (1, 0, 0), (0, 0, 1), (6,) * 3, "light")
    cam = PinholeCamera((0, 2.2, -3.0), (0, 0.3, 0), (0, 1, 0), w, h, np.radians(45))
    return Scene([Mesh(*floor, 0, name="floor"), Mesh(*slab, 1, name="slab")], mats, [light], cam)


def direct_view_mask(scene, material, supersample=3):
    """Pixels whose every sub-pixel primary ray hits `material` first: light tracing sees
    those; through glass it cannot (t = 1 needs a non-delta vertex next to the pinhole)."""
    prep = PreparedScene(scene)
    cam = prep.camera
    n = cam.n_pixels
    ok = np.ones(n, bool)
    offs = (np.arange(supersample) + 0.5) / supersample
    for oy in offs:
        for ox in offs:
            o, d, _ = cam.sample_rays(np.arange(n), np.tile([ox, oy], (n, 1)).astype(np.float32))
            tri, _, _, _ = prep.accel.intersect(o, d)
            ok &= (tri >= 0) & (prep.tri_mat[np.maximum(tri, 0)] == material)
    return ok.reshape(cam.crop_height, cam.crop_width)


def test_glass_slab_pt_lt_bpt_agree():
    # PT through glass is heavy-tailed (light hit by chance after two refractions): many
    # short runs give its standard error enough degrees of freedom
    scene = slab_scene()
    pt, _ = runs(scene, range(24), integrator="pt", spp=8, max_length=5)
    lt, _ = runs(scene, range(12), integrator="lt", spp=16, max_length=5)
    bpt, _ = runs(scene, range(24), integrator="bpt", spp=4, max_length=5)
    floor = direct_view_mask(scene, 0)
    assert floor.mean() > 0.3
    assert_agree(lt, pt, "slab lt vs pt (floor seen directly)", grid=4, mask=floor)
    assert_agree(bpt, pt, "slab bpt vs pt", grid=4)


def smooth_sphere_scene(w=24, h=24):
    floor = quads([[[-4, 0, -4], [-4, 0, 4], [4, 0, 4], [4, 0, -4]]])
    sp, si, sn = uv_sphere((0, 1.0, 0), 1.0, 7, 4, smooth=True)      # very coarse, smooth-shaded
    mats = [Material("floor", Diffuse((0.6,) * 3)), Material("ball", Diffuse((0.8, 0.8, 0.8)))]
    light = RectLight((-2.5, 3.5, -1.0), (1.5, 0, 0), (0, 0, 1.5), (10,) * 3, "light")
    cam = PinholeCamera((0.5, 1.6, -4.0), (0, 0.9, 0), (0, 1, 0), w, h, np.radians(40))
    return Scene([Mesh(*floor, 0, name="floor"), Mesh(sp, si, 1, normals=sn, name="ball")], mats, [light], cam)


def test_shading_normals_pt_lt_bpt_agree():
    # light tracing at many samples: the walk's correction only shows in light bounced
    # off the sphere onto the floor (a ~1.5% effect on the image mean)
    scene = smooth_sphere_scene()
    pt, _ = runs(scene, range(12), integrator="pt", spp=48, max_length=4)
    lt, _ = runs(scene, range(12), integrator="lt", spp=256, max_length=4)
    bpt, _ = runs(scene, range(12), integrator="bpt", spp=8, max_length=4)
    assert_agree(lt, pt, "smooth sphere lt vs pt", grid=4)
    assert_agree(bpt, pt, "smooth sphere bpt vs pt", grid=4)


def test_light_walk_throughput_carries_the_shading_normal_factor():
    """A light path's throughput after a bounce on the smooth sphere is
    beta_1 * rho * |wg.ns| |ws.ng| / (|wg.ng| |ws.ns|) (Veach's adjoint factor, wg towards
    the light). Its effect on images is too small to see in the scene above (it moves light
    within a facet), so the walk is checked against the formula directly."""
    from core.paths import light_subpath
    from core.sampling import batch_rng
    prep = PreparedScene(smooth_sphere_scene())
    sub = light_subpath(prep, 60000, batch_rng(3, 0), 4, 99, None)
    on_ball = (sub.length >= 3) & (sub.mat[1] == 1)
    i = np.nonzero(on_ball)[0]
    assert len(i) > 100
    def unit(a, b):
        w = (b - a).astype(np.float64)
        return w / np.linalg.norm(w, axis=1, keepdims=True)
    wg, ws = unit(sub.p[1, i], sub.p[0, i]), unit(sub.p[1, i], sub.p[2, i])
    ns, ng = sub.ns[1, i].astype(np.float64), sub.ng[1, i].astype(np.float64)
    dot = lambda a, b: np.abs(np.sum(a * b, axis=1))
    factor = dot(wg, ns) * dot(ws, ng) / (dot(wg, ng) * dot(ws, ns))
    assert np.ptp(factor) > 0.2, "the scene must exercise shading normals"
    expected = sub.beta[1, i, 0] * 0.8 * factor
    # directions rebuilt from float32 vertices: agreement to ~1e-3, worse at grazing angles
    # (the error grows as 1 / cos), so the elementwise bound leaves cosines below 0.1 out
    steep = (dot(ws, ng) > 0.1) & (dot(wg, ng) > 0.1)
    np.testing.assert_allclose(sub.beta[2, i, 0][steep], expected[steep], rtol=1e-2)
    assert np.median(np.abs(sub.beta[2, i, 0] / expected - 1)) < 1e-4


@pytest.mark.parametrize("roughness", [0.2, 0.5])
def test_rough_refraction_half_space_pt_lt_bpt_agree(roughness):
    """The rough dielectric in the half-space (camera and floor inside the glass, light
    in air), where the eta^2 radiance scaling does not cancel: PT = LT = BPT. With eta^2
    applied in importance mode (or in both) LT and BPT's light-side techniques are off by up
    to 2.25x (seen to fail)."""
    from core.scene import RoughGlass
    scene = half_space_scene(12, 12)
    scene.materials[0] = Material("rough glass", RoughGlass(ETA, (1, 1, 1), roughness))
    imgs = {i: runs(scene, range(12), integrator=i, spp=s, max_length=3)[0] for i, s in (("pt", 16), ("lt", 16), ("bpt", 8))}
    assert imgs["pt"].mean() > 1e-3
    assert_agree(imgs["lt"], imgs["pt"], f"rough half-space {roughness}: lt vs pt", grid=4)
    assert_agree(imgs["bpt"], imgs["pt"], f"rough half-space {roughness}: bpt vs pt", grid=4)
