"""Esc while one object of 2M triangles is read (the export asks between the steps of a
mesh, not only between objects) or while Embree takes it in (copy, BVH build): answered
within a second. Blender renders in a subprocess of its own, as in test_cancel_phases."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("bpy")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BOUND = 1.5          # the requirement is 1 s; the margin is for a loaded machine

SCRIPT = r"""
import json, sys, threading, time
sys.path[:0] = [ROOT, HERE]
import bpy
import addon
addon.register()
import bpy_scenes as S
from addon import engine
from addon.export import meshes
from core import accel

S.empty_scene(16, 16, samples=4)
S.camera((0, 0, 4), (0, 0, 0))
S.light("POINT", (0, 0, 2), 100.0)
bpy.ops.mesh.primitive_grid_add(x_subdivisions=1000, y_subdivisions=1000, size=2)   # 2M triangles
bpy.context.active_object.data.shade_smooth()
state = {}


def flag_on(module, name, big=lambda *a: True):
    step = getattr(module, name)

    def flagged(*a, **kw):
        if big(*a):
            state.setdefault("t", time.perf_counter())
        return step(*a, **kw)
    setattr(module, name, flagged)
    return lambda: setattr(module, name, step)


engine.cancel_requested = lambda eng: "t" in state
PHASES = {"mesh export": (meshes, "_get", lambda coll, attr, n, *a: n >= 1_000_000),
          "embree copy": (accel, "TriangleMesh", lambda *a: True),
          "embree build": (accel, "commit", lambda *a: True)}
for phase, (module, name, big) in PHASES.items():
    state.clear()
    undo = flag_on(module, name, big)
    bpy.ops.render.render()
    answered = time.perf_counter() - state["t"] if "t" in state else None
    undo()
    rec = engine.LAST_RENDER
    print("RESULT " + json.dumps({"phase": phase, "answered": answered, "cancelled": rec["cancelled"],
                                  "error": rec["error"], "status": (rec.get("status") or [""])[-1]}), flush=True)
    for t in threading.enumerate():      # a cancelled build ends on its own: not in the next phase's time
        if t.name == "duality-prepare":
            t.join()
addon.unregister()
"""


def test_cancel_inside_a_large_mesh_is_answered_within_a_second():
    code = f"ROOT, HERE = {ROOT!r}, {HERE!r}\n" + SCRIPT
    env = dict(os.environ, PYTHONPATH=ROOT, DUALITY_PARALLEL="threads")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"Blender ended with {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    results = [json.loads(line[7:]) for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(results) == 3, r.stdout + r.stderr
    for res in results:
        assert res["answered"] is not None, res            # the phase was reached
        assert res["cancelled"] and res["error"] is None, res
        assert res["answered"] < BOUND, res


@pytest.mark.parametrize("shading", ["flat", "smooth", "sharp", "textured"])
def test_export_asks_cancel_inside_one_mesh(scene, shading):
    """Cancel is asked while a mesh is read, not only once per instance."""
    import bpy
    import bpy_scenes as S
    from addon.export import export_scene
    S.camera((0, 0, 4), (0, 0, 0))
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2)
    me = bpy.context.active_object.data
    if shading != "flat":
        me.shade_smooth()
    if shading == "sharp":
        me.polygons[0].use_smooth = False
    if shading == "textured":
        image = S.image_from_pixels("t", np.ones((1, 1, 4), np.float32))
        me.materials.append(S.textured_material("m", image))
    calls = []

    def cancel():
        calls.append(1)
        return False
    ex = export_scene(bpy.context.evaluated_depsgraph_get(), cancel=cancel)
    assert len(ex.scene.meshes) == 1
    assert len(calls) >= ex.stats["instances"] + 3, (len(calls), ex.stats["instances"])


def test_face_dots_in_blocks_are_the_whole_arrays(monkeypatch):
    from addon.export import meshes
    rng = np.random.default_rng(2)
    pos, nrm = rng.normal(size=(1000, 3, 3)).astype(np.float32), rng.normal(size=(1000, 3, 3)).astype(np.float32)
    whole = meshes._face_dots(pos, nrm)
    monkeypatch.setattr(meshes, "BLOCK", 7)
    calls = []
    blocks = meshes._face_dots(pos, nrm, lambda: calls.append(1))
    assert len(calls) == 143
    for a, b in zip(whole, blocks):
        np.testing.assert_array_equal(a, b)
