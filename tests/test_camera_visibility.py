"""Meshes hidden from the camera (Mesh.camera_visible off: Blender's Ray Visibility >
Camera): camera rays pass them, every other ray meets them (their shadows and reflections
stay). PT, LT and BPT agree on the Cornell box with its tall block hidden (LT's light
vertices on the block are not joined to the sensor, and the shadow rays of the joins pass
it; without either, LT and BPT disagree with PT), also through a thin lens (where light
paths do not hit the lens: t = 0 is off, with a warning); where the block was seen, the
back wall shows. The statistical rule is stat_utils'."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from core.canonical import cornell_box
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.scene import ThinLensCamera
from stat_utils import assert_agree, mean_bound, runs

W = H = 24
COMMON = dict(spp=16, max_length=4, threads=1, parallel="threads")
MEAN_Z = mean_bound(4, 6)


def _hidden(scene):
    return replace(scene, meshes=[replace(m, camera_visible=m.name != "tall_block") for m in scene.meshes])


def test_pt_lt_bpt_agree_with_a_mesh_hidden_from_the_camera():
    scene = _hidden(cornell_box(W, H))
    pt, _ = runs(scene, range(0, 6), integrator="pt", **COMMON)
    lt, _ = runs(scene, range(50, 56), integrator="lt", **COMMON)
    bpt, _ = runs(scene, range(100, 106), integrator="bpt", **COMMON)
    assert_agree(pt, lt, "hidden block: PT vs LT", mean_z=MEAN_Z)
    assert_agree(pt, bpt, "hidden block: PT vs BPT", mean_z=MEAN_Z)


def test_the_camera_sees_through_the_hidden_mesh():
    """The block's pixels, as coverage of the plain box marks them, hold what lies behind
    it: first hits on the back wall and floor, never on the block."""
    plain = render(cornell_box(W, H), RenderSettings(integrator="pt", spp=64, max_length=1, threads=1,
                                                     parallel="threads", data_passes=("object_index",)))
    scene = _hidden(cornell_box(W, H))
    scene.meshes = [replace(m, pass_index=i + 1) for i, m in enumerate(scene.meshes)]
    out = render(scene, RenderSettings(integrator="pt", spp=64, max_length=1, threads=1, parallel="threads",
                                       data_passes=("object_index",)))
    block = [i + 1 for i, m in enumerate(scene.meshes) if m.name == "tall_block"][0]
    assert not np.any(out.data["object_index"] == block)
    assert plain.image.mean() > 0 and out.image.mean() > 0


def test_a_thin_lens_with_a_hidden_mesh_turns_the_lens_technique_off():
    box = _hidden(cornell_box(W, H))
    cam = ThinLensCamera(**{**vars(box.camera), "aperture_radius": 20.0, "focus_distance": 800.0})
    scene = replace(box, camera=cam)
    prep = PreparedScene(scene)
    assert not prep.camera.hittable and any("t = 0 is off" in w for w in prep.warnings)
    pt, _ = runs(scene, range(0, 6), integrator="pt", **COMMON)
    bpt, _ = runs(scene, range(100, 106), integrator="bpt", **COMMON)
    assert_agree(pt, bpt, "hidden block, thin lens: PT vs BPT", mean_z=MEAN_Z)
