"""The committed blend_scenes/*.blend files: each opens in the bpy
5.0 module although Blender 3.4 wrote it, renders with Duality and keeps its stored
settings, and renders with each integrator through bpy.ops.render.render at a tiny
resolution with every technique pass present and the MIS-weighted passes summing to
Combined. Plus: build.py itself runs in bpy 5.0 (the committed files come from Blender 3.4,
see blend_scenes/build.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENE_DIR = os.path.join(ROOT, "blend_scenes")
NAMES = ["cornell_box", "glass_caustic", "veach_mis", "lamp_room", "dof_caustic"]
MAX_LENGTH = 3


def _open(name):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SCENE_DIR, name + ".blend"))
    return bpy.context.scene


@pytest.mark.parametrize("name", NAMES)
def test_blend_file_is_committed_in_the_3_4_format_with_duality_settings(duality, name):
    path = os.path.join(SCENE_DIR, name + ".blend")
    assert os.path.isfile(path), f"{path} missing: run blender -b --factory-startup --python blend_scenes/build.py -- --output blend_scenes/"
    sc = _open(name)
    # saved by Blender 3.4 (bpy.data.version: the version that wrote the file), which 3.4
    # and 5.0 both read; a file written by 5.0 would not open in 3.4
    assert tuple(bpy.data.version[:2]) == (3, 4), bpy.data.version
    assert sc.render.engine == "DUALITY"
    d = sc.duality
    assert d.integrator == "BPT" and d.samples >= 16 and d.max_length >= 4 and d.technique_passes
    assert sc.camera is not None
    lights = [o for o in sc.objects if o.type == "LIGHT"]
    assert lights, "every scene is lit by Blender lights"
    if name == "dof_caustic":
        assert sc.camera.data.dof.use_dof and sc.camera.data.dof.aperture_fstop < 2
    if name == "veach_mis":
        radii = sorted(o.data.shadow_soft_size for o in lights)
        np.testing.assert_allclose(radii, [0.0333, 0.1, 0.3, 0.9], rtol=1e-4)
        assert len({o.data.energy for o in lights}) == 1          # equal power


@pytest.mark.parametrize("integrator", ["PT", "LT", "BPT"])
@pytest.mark.parametrize("name", NAMES)
def test_blend_scene_renders_with_every_technique_pass(duality, name, integrator):
    from addon.engine import LAST_RENDER
    from core.imageio import technique_name
    from core.render import technique_list

    sc = _open(name)
    r = sc.render
    aspect = r.resolution_x / r.resolution_y
    r.resolution_y, r.resolution_percentage = 16, 100
    r.resolution_x = int(round(16 * aspect))
    d = sc.duality
    d.integrator, d.samples, d.max_length, d.seed = integrator, 1, MAX_LENGTH, 3
    d.technique_passes, d.technique_max_length, d.technique_unweighted = True, MAX_LENGTH, True
    d.time_limit = 0.0
    layers = S.render_to_exr(sc, name)
    assert LAST_RENDER["ok"], LAST_RENDER.get("error")
    # a thin-lens camera (dof_caustic, once the add-on exports depth of field) is hittable:
    # BPT adds the techniques t = 0
    camera = LAST_RENDER["export"].scene.camera
    lens = type(camera).__name__ == "ThinLensCamera"
    if name == "dof_caustic" and not lens:
        assert any("depth of field" in w for w in LAST_RENDER["warnings"]), LAST_RENDER["warnings"]
    sts = technique_list(MAX_LENGTH, integrator.lower(), lens=lens) if lens else technique_list(MAX_LENGTH, integrator.lower())
    weighted = [technique_name(s, t) for s, t in sts]
    names = weighted + [technique_name(s, t, True) for s, t in sts]
    assert LAST_RENDER["passes"] == ["Combined"] + names
    in_file = {k.split(".")[1] for k in layers}
    assert in_file == {"Combined"} | set(names)
    combined = S.rgb(layers, "ViewLayer", "Combined")
    assert combined.shape == (16, r.resolution_x, 3) and np.isfinite(combined).all()
    assert combined.max() > 0, "black image"
    total = sum(S.rgb(layers, "ViewLayer", n) for n in weighted)
    scale = max(float(combined.mean()), 1e-6)
    np.testing.assert_allclose(total, combined, rtol=1e-4, atol=1e-4 * scale)


def test_build_script_runs_in_bpy_5(duality, tmp_path):
    """build.py uses only API present in 3.4 and 5.0: building the scenes in bpy 5.0 works
    and stores the same settings (the committed files are built by Blender 3.4)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("blend_scenes_build", os.path.join(SCENE_DIR, "build.py"))
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    build.main(["--output", str(tmp_path)])
    for name in NAMES:
        assert (tmp_path / f"{name}.blend").is_file()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "veach_mis.blend"))
    sc = bpy.context.scene
    assert sc.render.engine == "DUALITY" and sc.duality.mis == "POWER"
    assert len([o for o in sc.objects if o.type == "LIGHT"]) == 4


OPEN_IN_BLENDER = """
import sys, bpy
sys.path.insert(0, {repo!r})
import addon
addon.register()
for name in {names!r}:
    bpy.ops.wm.open_mainfile(filepath={dir!r} + "/" + name + ".blend")
    sc = bpy.context.scene
    print("SCENE", name, sc.render.engine, sc.duality.integrator, sc.duality.samples, len(sc.objects),
          "%d.%d" % tuple(bpy.data.version[:2]))
"""


def test_blend_files_open_in_the_blender_binary():
    """The files open in the system's Blender (Debian 12: 3.4) with Duality and its settings."""
    import shutil
    import subprocess
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("no `blender` binary on PATH (.ci/install_blender.sh installs Debian's)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    expr = OPEN_IN_BLENDER.format(repo=ROOT, names=NAMES, dir=SCENE_DIR)
    r = subprocess.run([blender, "-b", "--factory-startup", "--python-expr", expr], env=env,
                       capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    rows = [line.split() for line in out.splitlines() if line.startswith("SCENE ")]
    assert [row[1] for row in rows] == NAMES, out
    for row in rows:
        assert row[2:4] == ["DUALITY", "BPT"] and int(row[4]) >= 16 and int(row[5]) > 0, (row, out)
