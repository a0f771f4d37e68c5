"""The packaged add-on in the real binary (Debian's Blender 3.4, as test_e2e_blender): installed
the way Preferences > Install does it from a script, enabled, preferences saved, and Blender
quits cleanly (it segfaulted in addon_utils.disable_all); disabling it leaves nothing behind;
another add-on's top-level `core` and Duality's renderer live side by side; and files saved
with EEVEE or Cycles selected render every technique layer with `-E DUALITY`."""
from __future__ import annotations

import os

import pytest

from other_engine_scenes import BUILD, assert_layers_sum_to_combined
from test_e2e_blender import blender, built_zip, exr_layers, python_version_of_blender

# Run as a script file (--python FILE), as users and tools do: the crash at quit needed it
# (Blender empties a --python script's __main__ when the script ends).
INSTALL = """
import sys, bpy, addon_utils
bpy.ops.preferences.addon_install(filepath={zip!r}, overwrite=True)
addon_utils.enable("duality", default_set=True)
bpy.ops.wm.save_userpref()
print("ENABLED", "duality" in bpy.context.preferences.addons)
print("DEPS", sys.modules["duality.deps"].MESSAGE)
"""

CHILDREN = """
def children():
    import os
    me, out = str(os.getpid()), []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[1] == me:
                    out.append(pid)
        except OSError:
            pass
    return out
"""

# Enabled at start-up; render in worker processes, then disable: nothing of the add-on stays;
# enabled again, it renders in worker processes again.
DISABLE = CHILDREN + """
import sys, time, threading, bpy, addon_utils
scene = bpy.context.scene
scene.render.engine = "DUALITY"
scene.duality.samples, scene.duality.threads = 1, 2
scene.render.resolution_x = scene.render.resolution_y = 8
bpy.ops.render.render()
engine = sys.modules["duality.engine"]
print("RENDERED", engine.LAST_RENDER["ok"], engine.LAST_RENDER["stats"].get("parallel"))
print("WORKERS", len(children()))
vendor = [p for p in sys.path if "_vendor" in p]
addon_utils.disable("duality", default_set=False)
for _ in range(50):
    if not children():
        break
    time.sleep(0.1)
print("AFTER workers", len(children()))
print("AFTER settings", hasattr(bpy.types.Scene, "duality"))
print("AFTER engine", "DUALITY" in {e.identifier for e in
      bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items})
print("AFTER panels", [n for n in dir(bpy.types) if n.startswith("DUALITY")])
print("AFTER paths", [p for p in vendor if p in sys.path])
print("AFTER threads", [t.name for t in threading.enumerate() if t is not threading.main_thread()])
print("AFTER record", dict(engine.LAST_RENDER))
addon_utils.enable("duality", default_set=False)      # and again: the workers start as before
scene.render.engine = "DUALITY"
bpy.ops.render.render()
rec = sys.modules["duality.engine"].LAST_RENDER
print("AGAIN", rec["ok"], rec["stats"].get("parallel"), [w for w in rec["warnings"] if "workers" in w])
"""

# Another add-on's top-level package named `core`, imported before and after Duality's renderer.
OTHER_CORE = """
import sys, bpy, addon_utils
sys.path.insert(0, {other!r})
import core
addon_utils.enable("duality", default_set=False)
scene = bpy.context.scene
scene.render.engine = "DUALITY"
scene.duality.samples, scene.duality.parallel = 1, "THREADS"
scene.render.resolution_x = scene.render.resolution_y = 8
bpy.ops.render.render()
rec = sys.modules["duality.engine"].LAST_RENDER
print("RENDERED", rec["ok"], rec["error"])
print("OTHER", sys.modules["core"].WHO)
print("DUALITY", sys.modules["duality.core.render"].__file__)
"""


@pytest.fixture(scope="module")
def zip_path(tmp_path_factory):
    home = str(tmp_path_factory.mktemp("blender_home_version"))
    ver = python_version_of_blender(home)
    if ver not in ("3.11", "3.13"):
        pytest.skip(f"Blender runs Python {ver}; `duality package` targets 3.11 and 3.13")
    return built_zip(tmp_path_factory, ver)


def _script(tmp_path, name, text) -> str:
    path = os.path.join(str(tmp_path), name)
    with open(path, "w") as f:
        f.write(text)
    return path


@pytest.fixture(scope="module")
def home(blender_home):
    """A user config with the add-on installed and enabled (the session's, whose kernels
    the end-to-end tests have compiled already when they run first)."""
    return blender_home


def test_install_enable_save_preferences_and_quit_cleanly_three_times(zip_path, tmp_path):
    fresh = str(tmp_path / "home")
    os.makedirs(fresh)
    script = _script(tmp_path, "install.py", INSTALL.format(zip=zip_path))
    for run in range(3):
        r, out = blender(["-b", "--factory-startup", "--python", script], fresh)
        assert r.returncode == 0, f"run {run + 1}: exit code {r.returncode}\n{out}"
        assert "ENABLED True" in out and "DEPS None" in out and "Traceback" not in out, out
    # start with it enabled (the saved preferences), quit
    r, out = blender(["-b", "--python-expr", "import bpy; print('ENABLED', 'duality' in "
                      "bpy.context.preferences.addons)"], fresh)
    assert r.returncode == 0 and "ENABLED True" in out, (r.returncode, out)


def test_disabling_leaves_nothing_behind(home, tmp_path):
    script = _script(tmp_path, "disable.py", DISABLE)
    r, out = blender(["-b", "--python", script], home, DUALITY_PARALLEL="processes")
    assert r.returncode == 0, (r.returncode, out)
    assert "RENDERED True processes" in out and "WORKERS 2" in out, out
    for line in ("AFTER workers 0", "AFTER settings False", "AFTER engine False", "AFTER panels []",
                 "AFTER paths []", "AFTER threads []", "AFTER record {}", "AGAIN True processes []"):
        assert line in out, f"{line!r} not in:\n{out}"


def test_another_addons_core_package_and_duality_live_side_by_side(home, tmp_path):
    other = tmp_path / "other_addon"
    (other / "core").mkdir(parents=True)
    (other / "core" / "__init__.py").write_text("WHO = 'other add-on'\n")
    script = _script(tmp_path, "other.py", OTHER_CORE.format(other=str(other)))
    r, out = blender(["-b", "--factory-startup", "--python", script], home)
    assert r.returncode == 0, (r.returncode, out)
    assert "RENDERED True None" in out and "OTHER other add-on" in out, out
    assert "DUALITY " + os.path.join(home, "blender_user_scripts", "addons", "duality", "core") in out, out


@pytest.mark.parametrize("engine", ["FACTORY", "CYCLES"])
def test_files_saved_with_another_engine_render_every_technique_layer(home, tmp_path, engine):
    """Saved by Blender 3.4 itself (it cannot read newer files) with EEVEE (the factory default)
    or Cycles selected and the Duality settings kept in the file; rendered with -E DUALITY."""
    blend = str(tmp_path / "saved.blend")
    r, out = blender(["-b", "--python-expr", BUILD, "--", "keep", engine, blend], home)
    assert "SAVED " + ("CYCLES" if engine == "CYCLES" else "BLENDER_EEVEE") in out, out
    r, out = blender(["-b", blend, "-E", "DUALITY", "-o", str(tmp_path / "frame_####"),
                      "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    exr = str(tmp_path / "frame_0001.exr")
    assert r.returncode == 0 and os.path.isfile(exr) and "Traceback" not in out, out
    assert_layers_sum_to_combined(exr_layers(exr), "bpt", 3, True)


def test_file_saved_without_the_addon_renders_the_passes_set_on_the_command_line(home, tmp_path):
    """Saved with Cycles by a Blender without the add-on (no Duality settings in the file); the
    pass settings come from --python-expr before -E DUALITY."""
    blend = str(tmp_path / "plain.blend")
    r, out = blender(["-b", "--factory-startup", "--python-expr", BUILD, "--", "keep", "CYCLES", blend], home)
    assert "SAVED CYCLES" in out, out
    settings = ("import bpy; d = bpy.context.scene.duality; d.integrator = 'PT'; d.technique_passes = True; "
                "d.max_length = d.technique_max_length = 2; d.technique_unweighted = True; d.samples = 2")
    r, out = blender(["-b", blend, "--python-expr", settings, "-E", "DUALITY", "-o", str(tmp_path / "f_####"),
                      "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    exr = str(tmp_path / "f_0001.exr")
    assert r.returncode == 0 and os.path.isfile(exr) and "Traceback" not in out, out
    assert_layers_sum_to_combined(exr_layers(exr), "pt", 2, True)
