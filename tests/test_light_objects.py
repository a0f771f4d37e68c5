"""Light objects as Cycles has them: rectangles, disks, spheres and spots block no ray (a ray
that meets one collects its emission and goes on), and a light hidden from the camera
(Blender's Ray Visibility > Camera, off by default for lights) is left out of the paths of
one edge only: it still lights the scene and shows in reflections.

Tolerances: image or region means within 3 standard errors measured over independent seeds
(stat_utils.assert_value / assert_agree)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from core.canonical import quads
from core.render import RenderSettings, render
from core.scene import Diffuse, DiskLight, Material, Mesh, Mirror, PinholeCamera, PointLight, RectLight, Scene, SphereLight
from stat_utils import assert_agree, assert_value, runs

RHO = 0.5


def floor_under_lights():
    """A diffuse floor (y = 0) lit by a point light 4 m above; between them a rectangle
    and a disk facing up (they emit away from the floor) and a sphere light, all of which
    a blocking light would shadow. The camera looks straight down at the floor through all
    three, which are hidden from it."""
    floor = quads([[[-3, 0, -3], [-3, 0, 3], [3, 0, 3], [3, 0, -3]]])
    # the view covers the floor exactly (tan(fov / 2) = 3 / 6), so light paths land in it
    cam = PinholeCamera((0, 6.0, 0.0), (0, 0, 0), (0, 0, 1), 16, 16, 2 * np.arctan(0.5))
    lights = [PointLight((0, 4.0, 0), (20.0,) * 3, "key"),
              RectLight((-0.5, 3.0, -0.5), (0, 0, 1.0), (1.0, 0, 0), (3.0,) * 3, "up_rect", camera_visible=False),
              DiskLight((0, 2.0, 0), (0, 1, 0), 0.4, (3.0,) * 3, "up_disk", camera_visible=False),
              SphereLight((0, 1.0, 0), 0.1, (5.0,) * 3, "ball", camera_visible=False)]
    return Scene([Mesh(*floor, 0, name="floor")], [Material("floor", Diffuse((RHO,) * 3))], lights, cam)


def floor_radiance_expected(scene, sub=16):
    """Mean L over the image of the floor below the lights: (rho / pi) (E_point + E_sphere),
    averaged over sub x sub points in every pixel (the box filter)."""
    cam = scene.camera
    m = cam.width * sub
    half = 6.0 * np.tan(0.5 * cam.fov)
    c = ((np.arange(m) + 0.5) / m * 2 - 1) * half
    x, z = np.meshgrid(c, c)
    d2 = x ** 2 + z ** 2 + 4.0 ** 2
    e_point = 20.0 * 4.0 / d2 ** 1.5
    # a uniform sphere above the horizon: E = pi L (r / D)^2 cos(angle to its centre)
    D2 = x ** 2 + z ** 2 + 1.0
    e_sphere = np.pi * 5.0 * 0.1 ** 2 / D2 / np.sqrt(D2)
    return RHO / np.pi * (e_point + e_sphere)


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_lights_block_nothing(integrator):
    """The floor under a rectangle, a disk and a sphere light gets the point light's full
    irradiance plus the sphere's (analytic); a light that blocked rays would shadow it."""
    scene = floor_under_lights()
    expected = floor_radiance_expected(scene).mean()
    spp = {"pt": 16, "lt": 96, "bpt": 8}[integrator]
    imgs, _ = runs(scene, range(8), integrator=integrator, spp=spp, max_length=2)
    assert_value(imgs, expected, f"{integrator}: floor under the lights", rel_tol=0.02)


def wall_behind_light(camera_visible, mirror=False, fov=40.0, key=True):
    """A diffuse wall (z = 0) lit by a point light (`key`), and a 1 m square light between
    the wall and the camera, facing the camera (it sends nothing onto the wall). With
    `mirror`, a mirror floor under the panel shows the camera the panel's reflection."""
    wall = quads([[[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]]])
    meshes = [Mesh(*wall, 0, name="wall")]
    mats = [Material("wall", Diffuse((RHO,) * 3)), Material("mirror", Mirror((1.0,) * 3))]
    if mirror:
        floor = quads([[[-3, -1.0, 0], [-3, -1.0, 6], [3, -1.0, 6], [3, -1.0, 0]]])
        meshes.append(Mesh(*floor, 1, name="mirror"))
    cam = PinholeCamera((0, 0, 5.0), (0, 0, 0), (0, 1, 0), 24, 24, np.radians(fov))
    lights = [PointLight((0.0, 0.0, 4.0), (30.0,) * 3, "key")] if key else []
    lights.append(RectLight((-0.5, -0.5, 2.0), (1.0, 0, 0), (0, 1.0, 0), (4.0,) * 3, "panel", camera_visible=camera_visible))
    return Scene(meshes, mats, lights, cam)


def _light_pixels(scene, half_size=0.4):
    """Pixels whose footprint lies within |x|, |y| < half_size on the panel's plane (3 m
    from the camera; the panel spans 0.5)."""
    cam = scene.camera
    n = cam.width
    half = 3.0 * np.tan(0.5 * cam.fov)
    c = (np.arange(n) + 0.5) / n * 2 - 1
    x, y = np.meshgrid(c * half, -c * half)
    return (np.abs(x) < half_size) & (np.abs(y) < half_size)


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_hidden_light_shows_what_is_behind_it(integrator):
    """Hidden from the camera, the panel in front of the wall leaves the image as if it were
    not there (it emits away from the wall); visible, it adds its radiance on top of the
    wall behind it (PT and BPT: that path has one edge, which light tracing joins too)."""
    # sample counts that resolve the 2% bound below: at 16 spp light tracing's 3 standard
    # errors were 6.6% (it reaches the panel's pixels only by chance), BPT's 2.2% at 4 spp
    spp = {"pt": 8, "lt": 1024, "bpt": 16}[integrator]
    hidden, _ = runs(wall_behind_light(False), range(8), integrator=integrator, spp=spp, max_length=2)
    none = wall_behind_light(False)
    none.lights = none.lights[:1]
    bare, _ = runs(none, range(8, 16), integrator=integrator, spp=spp, max_length=2)
    assert_agree(hidden, bare, f"{integrator}: hidden panel vs no panel", grid=4)
    shown, _ = runs(wall_behind_light(True), range(16, 24), integrator=integrator, spp=spp, max_length=2)
    inside = _light_pixels(wall_behind_light(True))
    assert inside.sum() >= 16
    diff = (shown - hidden)[:, inside].mean(axis=(1, 2))
    mean, se = diff.mean(), diff.std(ddof=1) / np.sqrt(len(diff))
    assert 3 * se <= 0.02 * 4.0, f"{integrator}: too few samples to resolve 2%: 3 standard errors are {3 * se:.3g}"
    assert abs(mean - 4.0) < 3 * se + 1e-6 and abs(mean - 4.0) < 0.02 * 4.0, \
        f"{integrator}: a visible panel adds {mean:.4f} (se {se:.2g}) over the wall, expected its radiance 4"


def test_hidden_light_still_shows_in_a_mirror():
    """Camera visibility concerns the first edge only: the panel hidden from the camera
    still shows in a mirror (paths of two edges), so outside the panel's direct view the
    image with the hidden panel equals the one with the visible panel, its reflection
    included; PT and BPT agree on it. (No point light here: its caustic through the mirror
    is a path PT cannot sample. Light tracing cannot join a mirror to the camera.)"""
    hidden = wall_behind_light(False, mirror=True, fov=75.0, key=False)
    pt, _ = runs(hidden, range(8), integrator="pt", spp=16, max_length=3)
    bpt, _ = runs(hidden, range(8, 16), integrator="bpt", spp=8, max_length=3)
    assert_agree(bpt, pt, "mirror scene, hidden panel: bpt vs pt", grid=4)
    shown, _ = runs(wall_behind_light(True, mirror=True, fov=75.0, key=False), range(24, 32), integrator="pt", spp=16, max_length=3)
    outside = ~_light_pixels(hidden, half_size=0.6)
    reflection = shown.mean(0).max(-1) > 3.0
    assert (reflection & outside).sum() >= 8, "the mirror must show the panel"
    assert (pt.mean(0).max(-1)[_light_pixels(hidden)] < 1e-6).all(), "the wall behind the hidden panel is dark here"
    assert_agree(pt, shown, "outside the direct view, hidden vs visible panel", grid=4, mask=outside)


def sky_over_floor(camera_visible):
    """A diffuse floor under a constant sky and an 8-degree sun, the camera looking at the
    horizon: half the image is sky (and the sun's disc in it)."""
    from core.scene import Environment, SunLight
    floor = quads([[[-50, 0, -50], [-50, 0, 50], [50, 0, 50], [50, 0, -50]]])
    cam = PinholeCamera((0, 1.0, 0), (0, 1.0, -5.0), (0, 1, 0), 16, 16, np.radians(50))
    lights = [Environment((0.4, 0.5, 0.6), 1.0, camera_visible=camera_visible),
              SunLight((0, 0.25, -1.0), (3.0,) * 3, np.radians(8), "sun", camera_visible=camera_visible)]
    return Scene([Mesh(*floor, 0, name="floor")], [Material("floor", Diffuse((RHO,) * 3))], lights, cam)


@pytest.mark.parametrize("integrator", ["pt", "bpt", "lt"])
def test_hidden_sky_and_sun_still_light_the_floor(integrator):
    """A sky and a sun hidden from the camera leave the sky black in the image, sun disc
    included, and light the floor exactly as when they are shown."""
    spp = {"pt": 8, "lt": 16, "bpt": 4}[integrator]
    hidden, _ = runs(sky_over_floor(False), range(8), integrator=integrator, spp=spp, max_length=2)
    shown, _ = runs(sky_over_floor(True), range(8, 16), integrator=integrator, spp=spp, max_length=2)
    sky = np.zeros((16, 16), bool)
    sky[:7] = True                                     # above the horizon (row 8)
    assert hidden[:, sky].max() == 0.0
    assert shown[:, sky].mean() > 0.3                  # light tracing too: light paths from infinity (s = 1, t = 1)
    floor = np.zeros((16, 16), bool)
    floor[10:] = True
    assert_agree(hidden, shown, f"{integrator}: floor under hidden vs shown sky", grid=4, mask=floor)


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_alpha_is_coverage(integrator):
    """With settings.alpha the render estimates each pixel's coverage: the share of its
    area whose camera ray hits geometry (a transparent film's alpha; lights and the sky are
    not coverage). A wall covering the left 5.5 of 12 columns: 1, 0 and 0.5 in the column
    it halves, within 3 binomial standard errors; light tracing gets it too."""
    wall = quads([[[-5, -5, 0], [-0.25, -5, 0], [-0.25, 5, 0], [-5, 5, 0]]])
    half = 3.0                                         # the view's half width at z = 0
    cam = PinholeCamera((0, 0, 3.0), (0, 0, 0), (0, 1, 0), 12, 12, 2 * np.arctan(half / 3.0))
    lights = [PointLight((0, 0, 2.0), (5.0,) * 3), RectLight((0.5, -0.5, 1.0), (1.0, 0, 0), (0, 1.0, 0), (2.0,) * 3)]
    scene = Scene([Mesh(*wall, 0, name="wall")], [Material("wall", Diffuse((0.5,) * 3))], lights, cam)
    spp = 64
    r = render(copy.deepcopy(scene), RenderSettings(integrator=integrator, spp=spp, max_length=2, alpha=True, seed=3))
    x_edges = np.linspace(-half, half, 13)
    expected = np.clip((-0.25 - x_edges[:-1]) / (x_edges[1] - x_edges[0]), 0, 1)     # per column
    se = np.sqrt(expected * (1 - expected) / (spp * 12))                              # a column's 12 pixels
    col = r.alpha.mean(axis=0)
    assert r.alpha.shape == (12, 12) and r.image.shape == (12, 12, 3)
    assert np.all(np.abs(col - expected) <= 3 * se + 1e-9), (col, expected)
    assert np.all(r.alpha[:, expected == 1] == 1) and np.all(r.alpha[:, expected == 0] == 0)
    assert render(copy.deepcopy(scene), RenderSettings(integrator=integrator, spp=1, max_length=2)).alpha is None
