"""A scene saved with another render engine selected, for the pass tests of the bpy module
(test_passes_any_engine) and of Blender 3.4 (test_lifecycle_blender)."""
from __future__ import annotations

import numpy as np

from core.render import technique_list

# Factory settings (EEVEE), a plane lit by an area light, a camera, 8x8 pixels; the engine left
# as it is or set to Cycles. Saved with the add-on enabled, the file also keeps Duality settings
# with every pass on (BPT, 3 edges, unweighted too). Run by Blender: argv ends with
# reset|keep (read the factory settings first), the engine (FACTORY keeps EEVEE) and the path.
BUILD = """
import sys, bpy
reset, engine, path = sys.argv[-3:]
if reset == "reset":                 # the bpy module: its startup file may be a user's
    bpy.ops.wm.read_factory_settings()
scene = bpy.context.scene
for ob in list(bpy.data.objects):
    bpy.data.objects.remove(ob)
bpy.ops.mesh.primitive_plane_add(size=4.0)
light = bpy.data.lights.new("Area", "AREA")
light.energy, light.size = 200.0, 1.0
lo = bpy.data.objects.new("Area", light)
lo.location = (0.0, 0.0, 2.0)
scene.collection.objects.link(lo)
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
cam.location = (2.0, -2.0, 2.0)
cam.rotation_euler = (-cam.location).to_track_quat("-Z", "Y").to_euler()
scene.collection.objects.link(cam)
scene.camera = cam
scene.render.resolution_x = scene.render.resolution_y = 8
scene.render.resolution_percentage = 100
if engine != "FACTORY":
    scene.render.engine = engine
if getattr(scene, "duality", None) is not None:      # saved with the add-on enabled
    d = scene.duality
    d.technique_passes, d.technique_unweighted, d.technique_max_length, d.max_length = True, True, 3, 3
    d.samples = 2
print("SAVED", scene.render.engine)
bpy.ops.wm.save_as_mainfile(filepath=path)
"""


def expected(integrator: str, length: int, unweighted: bool) -> set:
    names = {f"s{s}_t{t}" for s, t in technique_list(length, integrator.lower())}
    return names | ({n + "_unweighted" for n in names} if unweighted else set())


def assert_layers_sum_to_combined(layers: dict, integrator: str, length: int, unweighted: bool):
    assert set(layers) == {"Combined"} | expected(integrator, length, unweighted), sorted(layers)
    combined = layers["Combined"][..., :3]
    assert np.isfinite(combined).all() and combined.max() > 0
    total = sum(layers[n][..., :3] for n in expected(integrator, length, False))
    np.testing.assert_allclose(total, combined, rtol=1e-4, atol=1e-5 * combined.max())
