"""Camera clipping: the camera sees what lies between clip start and clip end along its
view axis, as Blender's clip_start / clip_end.

  * primary rays start on the near plane and reach the far one (pinhole, orthographic);
  * connections t = 1 reach only points inside the range, and their shadow rays start on
    the near plane (an occluder nearer than clip start hides nothing);
  * PT = LT = BPT on a box seen through a near occluder, its far part clipped (seen to
    fail with the depth test of t = 1 removed, and with its shadow rays starting at the
    pinhole);
  * the near occluder is invisible, the clipped far part is transparent (alpha);
  * beyond clip end the sky shows, in every technique;
  * a thin lens refuses clipping (a light path reaches its lens through the near region).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

from core.canonical import quads
from core.render import RenderSettings, render
from core.scene import (Diffuse, Environment, Material, Mesh, OrthographicCamera, PinholeCamera, Scene, SceneError,
                        ThinLensCamera)
from core.sensors import Orthographic, Pinhole
from stat_utils import assert_agree, runs
from test_sensors_lens import box_scene

EYE, TARGET = np.array([0.0, 1.5, -1.9]), np.array([0.0, -1.0, 1.5])
AXIS = (TARGET - EYE) / np.linalg.norm(TARGET - EYE)
START, END = 1.5, 4.2


def camera(kind="pinhole", **kw):
    args = dict(position=EYE, look_at=TARGET, width=16, height=12, clip_start=START, clip_end=END)
    args.update(kw)
    if kind == "ortho":
        return OrthographicCamera(ortho_scale=3.5, **args)
    return PinholeCamera(fov=1.2, **args)


def occluded_scene(cam, occluder=True):
    """The lens tests' box, and a grey quad across the whole view 0.3 in front of the camera."""
    scene = box_scene(cam)
    if occluder:
        right = np.cross(AXIS, (0, 1, 0))
        right /= np.linalg.norm(right)
        up = np.cross(right, AXIS)
        c = EYE + 0.3 * AXIS
        corners = [c - right - up, c - right + up, c + right + up, c + right - up]
        scene.meshes.append(Mesh(*quads([corners]), len(scene.materials), name="occluder"))
        scene.materials.append(Material("occluder", Diffuse((0.5, 0.5, 0.5))))
    return scene


@pytest.mark.parametrize("kind", ["pinhole", "ortho"])
def test_rays_span_the_clipping_range(kind):
    cam = (Orthographic if kind == "ortho" else Pinhole)(camera(kind))
    rng = np.random.default_rng(3)
    o, d, *_ = cam.generate(rng.integers(0, cam.n_pixels, 500), rng)
    start, reach = cam.clip_rays(o, d)
    depth = lambda p: (p.astype(np.float64) - o) @ AXIS + ((o - EYE) @ AXIS if kind == "ortho" else 0.0)
    np.testing.assert_allclose(depth(start), START, rtol=1e-5)
    np.testing.assert_allclose(depth(start + d * reach[:, None]), END, rtol=1e-5)
    unclipped = Pinhole(camera(clip_start=0.0, clip_end=np.inf))
    assert unclipped.clip_rays(o, d)[1] is None


@pytest.mark.parametrize("kind", ["pinhole", "ortho"])
def test_connections_reach_only_the_clipping_range(kind):
    cam = (Orthographic if kind == "ortho" else Pinhole)(camera(kind))
    depths = np.array([0.5, 1.4, 1.6, 3.0, 4.1, 4.3, 6.0])
    y = (EYE + depths[:, None] * AXIS).astype(np.float32)
    c = cam.connect(y, np.random.default_rng(0))
    inside = (depths > START) & (depths < END)
    np.testing.assert_array_equal(c["pixel"] >= 0, inside)
    assert np.all(c["we"][~inside] == 0) and np.all(c["we"][inside] > 0)


def test_a_thin_lens_refuses_clipping():
    with pytest.raises(SceneError, match="does not clip"):
        ThinLensCamera(position=EYE, look_at=TARGET, clip_start=0.5).validate()
    with pytest.raises(SceneError, match="clip_start < clip_end"):
        camera(clip_start=2.0, clip_end=1.0).validate()


SEEDS = range(10)


@pytest.mark.parametrize("kind", ["pinhole", "ortho"])
def test_integrators_agree_through_a_near_occluder(kind):
    scene = occluded_scene(camera(kind))
    pt, _ = runs(scene, SEEDS, integrator="pt", spp=16, max_length=3)
    lt, _ = runs(scene, SEEDS, integrator="lt", spp=16, max_length=3)
    bpt, res = runs(scene, SEEDS, integrator="bpt", spp=8, max_length=3)
    assert res.stats["dropped_nonfinite"] == 0
    assert pt.mean() > 0
    assert_agree(lt, pt, f"{kind} clipped: lt vs pt", grid=2)
    assert_agree(bpt, pt, f"{kind} clipped: bpt vs pt", grid=2)


def test_the_near_occluder_is_invisible_and_the_far_part_transparent():
    settings = dict(integrator="pt", spp=64, max_length=3, seed=1, alpha=True)
    seen = render(occluded_scene(camera(width=32, height=24)), RenderSettings(**settings))
    without = render(occluded_scene(camera(width=32, height=24), occluder=False), RenderSettings(**settings))
    unclipped = render(occluded_scene(camera(width=32, height=24, clip_start=0.0, clip_end=np.inf)),
                       RenderSettings(**settings))
    # the occluder still shades the room a little (it is there for light), the view not at all
    assert seen.image.mean() == pytest.approx(without.image.mean(), rel=0.03)
    assert abs(unclipped.image.mean() - seen.image.mean()) > 0.2 * seen.image.mean()
    np.testing.assert_array_equal(unclipped.alpha, 1.0)
    # the floor beyond clip end is a hole around the block (nearer), black inside
    hole = binary_erosion(seen.alpha == 0)      # without the pixels its edge crosses
    assert 0.1 < float(hole.mean()) < 0.9
    assert np.all(seen.image[hole] == 0)


def test_the_sky_shows_beyond_clip_end_in_every_technique():
    """A floor under a white environment, its far part beyond clip end: there the camera
    sees the sky, by PT (the ray leaves the range and escapes), LT and BPT (the connection
    to the sky is tested only up to clip end; seen to fail with its shadow ray unbounded:
    LT's image mean 10 standard errors below PT's)."""
    floor = quads([[[-3, 0, -3], [-3, 0, 3], [3, 0, 3], [3, 0, -3]]])
    cam = PinholeCamera(position=(0, 1, -4), look_at=(0, 1.0, 0), fov=1.0, width=8, height=8, clip_end=5.0)
    scene = Scene([Mesh(*floor, 0, name="floor")], [Material("floor", Diffuse((0.5, 0.5, 0.5)))],
                  [Environment((1, 1, 1), 1.0)], cam)
    pt, _ = runs(scene, SEEDS, integrator="pt", spp=16, max_length=3)
    lt, _ = runs(scene, SEEDS, integrator="lt", spp=128, max_length=3)
    bpt, _ = runs(scene, SEEDS, integrator="bpt", spp=16, max_length=3)
    assert_agree(lt, pt, "sky beyond clip end: lt vs pt", grid=2)
    assert_agree(bpt, pt, "sky beyond clip end: bpt vs pt", grid=2)
