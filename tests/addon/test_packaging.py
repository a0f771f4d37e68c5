"""`duality package`: the zip installs as a Blender >= 4.2 extension and as a 3.4 legacy add-on,
carries the add-on, the renderer and the wheels, and its dependency loader works without
Blender's help (the Blender 3.4 / Debian case)."""
from __future__ import annotations

import ast
import glob
import os
import subprocess
import sys
import tomllib
import zipfile

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
SYSTEM_PY = "/usr/bin/python3"          # Debian's Blender runs on this interpreter


def run(args, **kw):
    env = dict(os.environ, PYTHONPATH=REPO)
    env.update(kw.pop("env", {}))
    return subprocess.run(args, cwd=kw.pop("cwd", REPO), env=env, capture_output=True, text=True,
                          timeout=kw.pop("timeout", 600), **kw)


def built_zip(tmp_path_factory) -> str:
    """Build the zip once per test session (the wheels come from pip's cache after the first run)."""
    out = tmp_path_factory.getbasetemp() / "duality_package"
    found = glob.glob(str(out / "duality-*-py311-*.zip"))
    if found:
        return found[0]
    r = run([PY, "-m", "addon.cli", "package", "--output", str(out), "--blender-python", "3.11"])
    assert r.returncode == 0, f"duality package failed:\n{r.stdout}\n{r.stderr}"
    path = r.stdout.strip().splitlines()[-1]
    assert os.path.isfile(path), r.stdout
    return path


@pytest.fixture(scope="module")
def zip_path(tmp_path_factory):
    return built_zip(tmp_path_factory)


@pytest.fixture(scope="module")
def unpacked(zip_path, tmp_path_factory):
    d = tmp_path_factory.mktemp("unpacked")
    with zipfile.ZipFile(zip_path) as z:
        z.extractall(d)
    return str(d / "duality")


def test_layout_one_folder_with_manifest_bl_info_core_and_wheels(zip_path):
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
        assert z.testzip() is None
        # One top-level folder: a legacy install unpacks it as the module `duality`, and
        # Blender >= 4.2 accepts a manifest inside a single folder.
        assert {n.split("/")[0] for n in names} == {"duality"}
        assert "duality/__init__.py" in names and "duality/blender_manifest.toml" in names
        assert "duality/deps.py" in names and "duality/engine.py" in names
        # the renderer, every module of the repository's core/
        core = {os.path.relpath(p, os.path.join(REPO, "core")).replace(os.sep, "/")
                for p in glob.glob(os.path.join(REPO, "core", "**", "*.py"), recursive=True)}
        assert core and {f"duality/core/{c}" for c in core} <= set(names)
        # repository tools and caches stay out
        assert "duality/cli.py" not in names and "duality/packaging.py" not in names
        assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]

        info = None
        for node in ast.parse(z.read("duality/__init__.py")).body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "bl_info" for t in node.targets):
                info = ast.literal_eval(node.value)
        assert info, "__init__.py has no bl_info (Blender 3.4 needs it)"
        assert info["name"] == "Duality" and tuple(info["blender"]) <= (3, 4, 0)

        m = tomllib.loads(z.read("duality/blender_manifest.toml").decode())
        with open(os.path.join(REPO, "pyproject.toml"), "rb") as f:
            version = tomllib.load(f)["project"]["version"]
        assert m["schema_version"] == "1.0.0" and m["id"] == "duality" and m["type"] == "add-on"
        assert m["version"] == version and m["blender_version_min"] == "4.2.0"
        assert m["platforms"] == ["linux-x64"] and m["license"] and m["maintainer"] and m["tagline"]
        listed = [w.removeprefix("./") for w in m["wheels"]]
        assert all(f"duality/{w}" in names for w in listed)
        dists = sorted(os.path.basename(w).split("-")[0].lower() for w in listed)
        assert dists == ["embreex", "openimageio"]
        assert all("-cp311-" in w and "x86_64" in w for w in listed)
        # numpy ships for Pythons without it, but is not listed: a listed wheel would shadow
        # the numpy that official Blender builds bring.
        fallback = [n for n in names if n.startswith("duality/fallback_wheels/")]
        assert len(fallback) == 1 and "numpy-1.26.4-cp311" in fallback[0]


def test_blenders_own_validator_accepts_the_zip(zip_path):
    """Blender 5.0's extension tool (shipped in the bpy wheel) validates the manifest and wheels."""
    import sysconfig
    tools = glob.glob(os.path.join(sysconfig.get_paths()["purelib"], "bpy", "*", "scripts",
                                   "addons_core", "bl_pkg", "cli", "blender_ext.py"))
    if not tools:
        pytest.skip("this bpy build has no addons_core/bl_pkg/cli/blender_ext.py")
    r = run([PY, tools[0], "validate", zip_path])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Success" in r.stdout or "success" in r.stdout.lower(), r.stdout


def test_installs_as_extension_in_bpy_and_registers_the_engine(zip_path, tmp_path):
    """The Blender >= 4.2 path, with the bpy module: Install from Disk, wheels installed by
    Blender, the engine registered from the extension's own vendored core, which is the
    extension's subpackage (no top-level `core` that another add-on's would clash with), and
    renders in worker processes (which import it under that name too)."""
    env = {k: str(tmp_path / k.lower()) for k in
           ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_RESOURCES", "BLENDER_USER_DATAFILES")}
    script = f"""
import bpy, sys, os, addon_utils
if not hasattr(bpy.ops.extensions, "package_install_files"):
    print("NO-EXTENSIONS"); sys.exit(0)
bpy.ops.extensions.package_install_files(filepath={zip_path!r}, repo="user_default", enable_on_install=True)
mod = sys.modules.get("bl_ext.user_default.duality")
print("MODULE", mod is not None)
print("ENABLED", "bl_ext.user_default.duality" in bpy.context.preferences.addons)
bpy.context.scene.render.engine = "DUALITY"     # TypeError unless the engine is registered
print("ENGINE", bpy.context.scene.render.engine == "DUALITY")
print("CORE", sys.modules["bl_ext.user_default.duality.core.render"].__file__)
print("TOPLEVEL", sorted(m for m in sys.modules if m == "core" or m.startswith("core.")))
print("DEPS", getattr(sys.modules.get("bl_ext.user_default.duality.deps"), "MESSAGE", "no deps module"))
s = bpy.context.scene
s.duality.samples, s.duality.threads, s.duality.parallel = 1, 2, "PROCESSES"
s.render.resolution_x = s.render.resolution_y = 8
bpy.ops.render.render()
rec = sys.modules["bl_ext.user_default.duality.engine"].LAST_RENDER
print("RENDER", rec["ok"], rec["error"], rec["stats"].get("parallel"), rec["warnings"])
"""
    r = run([PY, "-c", script], cwd=str(tmp_path), env=dict(env, PYTHONPATH="", DUALITY_PARALLEL="processes"),
            timeout=300)
    out = r.stdout + r.stderr
    if "NO-EXTENSIONS" in out:
        pytest.skip("this bpy has no extensions operators")
    assert r.returncode == 0, out
    assert "MODULE True" in out and "ENABLED True" in out and "ENGINE True" in out, out
    core_file = [l for l in out.splitlines() if l.startswith("CORE ")][0][5:]
    assert str(tmp_path) in core_file, f"core imported from outside the extension: {core_file}"
    assert "TOPLEVEL []" in out, out
    assert "DEPS None" in out, out
    render = [l for l in out.splitlines() if l.startswith("RENDER ")][0]
    assert render.startswith("RENDER True None processes"), out
    assert "render workers" not in render, out          # the workers started (no fallback)
    # Blender installed the listed wheels into the extensions' site-packages
    site = glob.glob(str(tmp_path / "blender_user_resources" / "extensions" / ".local" / "lib" /
                         "python3.*" / "site-packages"))
    assert site and {"embreex", "OpenImageIO"} <= set(os.listdir(site[0])), out


def test_deps_unpack_bundled_wheels_on_a_bare_python(unpacked):
    """Blender 3.4's case without Blender: Debian's Python with no site-packages at all (-S) gets
    numpy, embreex and OpenImageIO from the bundled wheels, and the vendored core imports."""
    if not os.path.exists(SYSTEM_PY):
        pytest.skip(f"no {SYSTEM_PY}")
    ver = run([SYSTEM_PY, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"]).stdout.strip()
    if ver != "3.11":
        pytest.skip(f"{SYSTEM_PY} is Python {ver}; the zip bundles wheels for 3.11")
    code = f"""
import sys
sys.path.insert(0, {os.path.dirname(unpacked)!r})
from duality import deps
assert deps.ensure() is None, deps.MESSAGE
import numpy, embreex, OpenImageIO, importlib
render = importlib.import_module("duality.core.render")     # the add-on's own subpackage
assert render.__file__.startswith({unpacked!r}), render.__file__
assert numpy.__file__.startswith({unpacked!r}), numpy.__file__
assert "core" not in sys.modules and {unpacked!r} not in sys.path   # no top-level `core`
print("OK", numpy.__version__, OpenImageIO.VERSION_STRING)
"""
    # duality/__init__ imports bpy, so load deps.py as a plain module of a namespace stub
    code = code.replace("from duality import deps",
                        "import importlib.util as u; s = u.spec_from_file_location('deps', "
                        f"{os.path.join(unpacked, 'deps.py')!r}); deps = u.module_from_spec(s); "
                        "s.loader.exec_module(deps)")
    env = {"PYTHONPATH": "", "XDG_CACHE_HOME": os.path.join(unpacked, "..", "cache")}
    r = run([SYSTEM_PY, "-S", "-I", "-c", code], cwd="/", env=env)
    assert r.returncode == 0 and "OK 1.26.4" in r.stdout, r.stdout + r.stderr
    # the second time, the unpacked wheels are reused
    r = run([SYSTEM_PY, "-S", "-I", "-c", code], cwd="/", env=env)
    assert r.returncode == 0, r.stdout + r.stderr


def test_deps_names_what_is_missing_and_never_raises(tmp_path):
    """No wheels bundled and nothing installed: one message naming each module and why."""
    if not os.path.exists(SYSTEM_PY):
        pytest.skip(f"no {SYSTEM_PY}")
    d = tmp_path / "addon"
    d.mkdir()
    (d / "deps.py").write_text(open(os.path.join(REPO, "addon", "deps.py")).read())
    code = ("import sys; sys.path.insert(0, %r); import deps; m = deps.ensure(); print(m); print(deps.WARNING)"
            % str(d))
    r = run([SYSTEM_PY, "-S", "-I", "-c", code], cwd="/", env={"PYTHONPATH": ""})
    assert r.returncode == 0, r.stderr
    msg, warning = r.stdout.strip().splitlines()
    assert msg.startswith("Duality cannot render:") and "numpy" in msg and "embreex" in msg, msg
    assert "no wheel" in msg
    # Blender writes the render's files itself: without OpenImageIO the add-on still renders
    assert "OpenImageIO" not in msg and "OpenImageIO" in warning
    assert "Traceback" not in r.stdout + r.stderr


def test_wheel_matching():
    sys.path.insert(0, REPO)
    from addon import deps
    assert deps.wheel_matches("embreex-4.4.0.post1-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl", "cp311")
    assert not deps.wheel_matches("embreex-4.4.0.post1-cp313-cp313-manylinux_2_28_x86_64.whl", "cp311")
    assert not deps.wheel_matches("numpy-1.26.4-cp311-cp311-macosx_11_0_arm64.whl", "cp311")
    assert deps.wheel_matches("jsmin-3.0.1-py3-none-any.whl", "cp311")
    assert not deps.wheel_matches("not-a-wheel.zip", "cp311")


def test_package_errors_are_clear(tmp_path):
    r = run([PY, "-m", "addon.cli", "package", "--blender-python", "2.7"])
    assert r.returncode == 2 and "invalid choice" in r.stderr and "Traceback" not in r.stderr
    r = run([PY, "-m", "addon.cli", "package", "--offline", "--wheel-cache", str(tmp_path / "empty"),
             "--output", str(tmp_path)])
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "--offline" in r.stderr and "embreex" in r.stderr
