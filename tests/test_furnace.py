"""Furnace: inside a closed diffuse sphere of albedo 0.5 lit by a point
light of intensity pi at its centre, or by walls emitting 0.5, the radiance is 1 everywhere:
L = rho I / (pi R^2) / (1 - rho) and L = Le / (1 - rho). PT, LT and BPT each give image and
per-block means within 3 measured standard errors (from independent seeds) and 2% of 1.
Paths up to 24 edges: the truncated series misses 0.5^24 of the light.

Under the world: a convex diffuse sphere of albedo a under a uniform sky of radiance 1 has
radiance a; light paths there start on the disk of the scene's bounding sphere."""
import numpy as np
import pytest

from core.canonical import furnace, uv_sphere
from core.scene import Diffuse, Environment, Material, Mesh, OrthographicCamera, PinholeCamera, Scene
from stat_utils import assert_agree, assert_value, blocks, mean_se, runs

SEEDS = range(10)
SPP = {"pt": 8, "lt": 192, "bpt": 8}    # light tracing is noisier per sample here, and cheaper


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
@pytest.mark.parametrize("emitting_walls", [False, True], ids=["point_light", "emitting_walls"])
def test_furnace_converges_to_one(integrator, emitting_walls):
    scene = furnace(16, 16, emitting_walls=emitting_walls)
    images, res = runs(scene, SEEDS, integrator=integrator, spp=SPP[integrator], max_length=24, rr_start=2)
    assert res.stats["dropped_nonfinite"] == 0
    mean, se = assert_value(images, 1.0, f"{integrator} furnace", rel_tol=0.02)
    # every part of the image, not just its mean
    b = blocks(images, grid=4)
    m, s = mean_se(b)
    assert np.all(np.abs(m - 1) < 0.02 + 4.0 * s), f"{integrator}: block means {m.min():.4f}..{m.max():.4f}"


# --- a diffuse sphere under the world: light paths that start at infinity
ALBEDO = 0.8


def sky_sphere(camera: str, image=None) -> Scene:
    """A flat-shaded UV sphere of albedo 0.8 under a world of radiance 1 (or an image),
    every pixel on the sphere. A convex sphere sees only sky over each point's hemisphere:
    under the uniform world its radiance is exactly the albedo, in one bounce. The camera
    close to the sphere keeps the scene's bounding disk, from which light paths at
    infinity start, not much larger than the sphere's shadow."""
    pts, idx, _ = uv_sphere((0, 0, 0), 1.0, 48, 24)
    if camera == "ortho":
        cam = OrthographicCamera((0, 0, 1.1), (0, 0, 0), (0, 1, 0), 8, 8, ortho_scale=1.2)
    else:
        cam = PinholeCamera((0, 0, 2.2), (0, 0, 0), (0, 1, 0), 8, 8, 2 * np.arctan(0.3))
    mat = Material("white", Diffuse((ALBEDO,) * 3))
    return Scene([Mesh(pts, idx, 0, name="sphere")], [mat], [Environment((1, 1, 1), 1.0, image)], cam)


# light tracing meets the camera only from the sphere's front: it needs the most samples
SKY_SPP = {"pt": 128, "lt": 12288, "bpt": 96}


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
@pytest.mark.parametrize("camera", ["pinhole", "ortho"])
def test_sphere_under_uniform_world_is_its_albedo(integrator, camera):
    """L = albedo on the sphere, from every integrator: light paths from the world's disk
    (their area density, the disk covering the scene, the t = 1 splat) carry no bias. A
    1% bound: a 2% error (a disk 1% wider than its density says) fails."""
    images, res = runs(sky_sphere(camera), range(6), integrator=integrator, spp=SKY_SPP[integrator], max_length=3)
    assert res.stats["dropped_nonfinite"] == 0
    assert_value(images, ALBEDO, f"{integrator} sphere under the world ({camera})", rel_tol=0.01)


def gradient_sky(H=16, W=32):
    """A sky brighter towards +Z and towards one side, with a bright patch: importance
    sampling by luminance x sin theta is far from uniform."""
    th = (np.arange(H) + 0.5) / H * np.pi
    ph = (np.arange(W) + 0.5) / W * 2 * np.pi
    T, P = np.meshgrid(th, ph, indexing="ij")
    lum = 0.2 + 1.5 * np.cos(T / 2) ** 4 * (1.2 + np.cos(P))
    img = np.stack([lum, 0.8 * lum, 0.6 * lum + 0.1], -1).astype(np.float32)
    img[3, 5:7] = (30, 25, 20)
    return img


def test_sphere_under_image_world_pt_lt_bpt_agree():
    scene = sky_sphere("ortho", gradient_sky())
    imgs = {}
    for integ in ("pt", "lt", "bpt"):
        imgs[integ], res = runs(scene, range(6), integrator=integ, spp=SKY_SPP[integ], max_length=3)
        assert res.stats["dropped_nonfinite"] == 0
    assert_agree(imgs["lt"], imgs["pt"], "image world: lt vs pt", grid=4)
    assert_agree(imgs["bpt"], imgs["pt"], "image world: bpt vs pt", grid=4)
