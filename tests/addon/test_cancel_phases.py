"""Esc in every phase of a render (export, acceleration build, sampling, writing the
passes), as cancel_requested turning true or a KeyboardInterrupt raised from it, with
Blender writing a PNG or a multilayer EXR: answered within a second, and Blender ends the
render cleanly. Each output format renders in a subprocess of its own, so that a crash
of Blender (it used to segfault writing the EXR of a render cancelled before sampling) is
a failing test, not the end of pytest."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("bpy")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))

PHASES = {"export": "Exporting scene", "build": "Building acceleration structure",
          "sampling": "| Sample ", "writing": "Writing passes"}

SCRIPT = r"""
import json, os, sys, time
sys.path[:0] = [ROOT, HERE]
import bpy
import addon
addon.register()
import bpy_scenes as S
from addon import engine

fmt, out_dir = sys.argv[1], sys.argv[2]
S.empty_scene(32, 32, samples=64)
S.open_box("AREA_SQUARE")
sc = bpy.context.scene
sc.render.resolution_x = sc.render.resolution_y = 32
d = sc.duality
d.samples, d.technique_passes, d.technique_max_length, d.technique_unweighted = 64, True, 2, True
for phase, marker in PHASES.items():
    for how in ("flag", "interrupt"):
        path = os.path.join(out_dir, f"{phase}_{how}." + fmt.lower())
        if fmt == "EXR":
            S.set_exr_output(sc, path)
        else:
            sc.render.image_settings.file_format = "PNG"
            sc.render.filepath = path
            sc.render.use_file_extension = False
        state = {}

        def cancel_requested(eng):
            status = engine.LAST_RENDER.get("status") or [""]
            if marker not in status[-1] and "t" not in state:
                return False
            state.setdefault("t", time.perf_counter())
            state.setdefault("phase", status[-1])
            if how == "interrupt":
                raise KeyboardInterrupt
            return True

        engine.cancel_requested = cancel_requested
        bpy.ops.render.render(write_still=True)
        rec = engine.LAST_RENDER
        res = rec["result"]
        print("RESULT " + json.dumps({
            "phase": phase, "how": how, "asked_in": state.get("phase"),
            "answered": time.perf_counter() - state["t"] if "t" in state else None,
            "ok": rec["ok"], "cancelled": rec["cancelled"], "error": rec["error"],
            "spp": res.spp if res is not None else None, "file": os.path.exists(path)}), flush=True)
addon.unregister()
"""


@pytest.mark.parametrize("fmt", ["PNG", "EXR"])
def test_cancel_in_every_phase_is_answered_within_a_second(fmt, tmp_path):
    code = f"ROOT, HERE, PHASES = {ROOT!r}, {HERE!r}, {PHASES!r}\n" + SCRIPT
    env = dict(os.environ, PYTHONPATH=ROOT, DUALITY_PARALLEL="threads")
    r = subprocess.run([sys.executable, "-c", code, fmt, str(tmp_path)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"Blender ended with {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    results = [json.loads(line[7:]) for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(results) == 2 * len(PHASES), r.stdout + r.stderr
    for res in results:
        where = f"{res['phase']} ({res['how']})"
        assert res["asked_in"] is not None and PHASES[res["phase"]] in res["asked_in"], where
        assert res["cancelled"] and res["error"] is None, (where, res)
        assert res["answered"] < 1.5, (where, res)   # 1 s asked, measured 0.01-0.02 s: the rest is headroom for a loaded machine
        assert res["file"], where                   # Blender wrote the (partial or black) image
        if res["phase"] in ("export", "build"):
            assert res["spp"] is None, where        # stopped before any sampling
        elif res["how"] == "flag":
            assert res["ok"] and 0 < res["spp"] <= 64, (where, res)
