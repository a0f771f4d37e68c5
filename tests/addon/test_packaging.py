"""`duality package`: the zip installs as a Blender >= 4.2 extension and as a 3.4 legacy add-on,
carries the add-on, the renderer and the wheels, and its dependency loader works without
Blender's help (the Blender 3.4 / Debian case)."""
from __future__ import annotations

import ast
import glob
import json
import os
import shutil
import stat
import subprocess
import sys
import tomllib
import zipfile

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
SYSTEM_PY = "/usr/bin/python3"          # Debian's Blender runs on this interpreter


def run(args, **kw):
    # without the kernel cache folder this test process's core chose (it sets the variable
    # for its own workers): the child picks its own unless a test gives one
    env = {k: v for k, v in dict(os.environ, PYTHONPATH=REPO).items() if k != "NUMBA_CACHE_DIR"}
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
        assert dists == ["cffi", "embreex", "llvmlite", "numba", "openimageio", "pycparser", "pyoidn"]
        # the compiled ones for Blender's Python, the others for any Python 3
        assert all(("-cp311-" in w or "-py3-none-" in w) and ("x86_64" in w or w.endswith("-any.whl"))
                   for w in listed), listed
        # numpy ships for Pythons without it, but is not listed: a listed wheel would shadow
        # the numpy that official Blender builds bring.
        fallback = [n for n in names if n.startswith("duality/fallback_wheels/")]
        assert len(fallback) == 1 and "numpy-1.26.4-cp311" in fallback[0]
        # the licence the manifest names, as a file
        assert "SPDX:GPL-3.0-or-later" in m["license"]
        text = z.read("duality/LICENSE").decode()
        assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 3, 29 June 2007" in text
        assert text == open(os.path.join(REPO, "LICENSE"), encoding="utf-8").read()
        # the add-on imports the renderer as its own subpackage, never as a top-level `core`
        for name in names:
            if name.endswith(".py") and not name.startswith("duality/core/"):
                tree = ast.parse(z.read(name), name)
                tops = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
                tops += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0]
                assert not [t for t in tops if t and t.split(".")[0] == "core"], name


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


INSTALL_EXTENSION = """
import bpy, sys
if not hasattr(bpy.ops.extensions, "package_install_files"):
    print("NO-EXTENSIONS"); sys.exit(0)
bpy.ops.extensions.package_install_files(filepath={zip!r}, repo="user_default", enable_on_install=True)
print("MODULE", sys.modules.get("bl_ext.user_default.duality") is not None)
print("ENABLED", "bl_ext.user_default.duality" in bpy.context.preferences.addons)
bpy.ops.wm.save_userpref()
print("FOLDER", bpy.utils.extension_path_user("bl_ext.user_default.duality"))
"""


@pytest.fixture(scope="module")
def extension(zip_path, tmp_path_factory):
    """The zip installed (Install from Disk) as an extension of the bpy module into a user
    folder of its own, nothing compiled yet: (folder, environment of its Blender sessions,
    the extension's user folder, the install's output). The tests below share it, so only
    the first render compiles the kernels (the compiled-kernels test, first, checks that)."""
    root = tmp_path_factory.mktemp("extension_home")
    env = {k: str(root / k.lower()) for k in
           ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_RESOURCES", "BLENDER_USER_DATAFILES")}
    env.update(PYTHONPATH="", HOME=str(root), XDG_CACHE_HOME=str(root / "cache"))
    env = {k: v for k, v in dict(os.environ, **env).items() if k != "NUMBA_CACHE_DIR"}
    r = subprocess.run([PY, "-c", INSTALL_EXTENSION.format(zip=zip_path)], cwd=str(root), env=env,
                       capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    if "NO-EXTENSIONS" in out:
        pytest.skip("this bpy has no extensions operators")
    assert r.returncode == 0 and "MODULE True" in out and "ENABLED True" in out, out
    folder = [l for l in out.splitlines() if l.startswith("FOLDER ")][0][7:]
    return root, env, folder, out


def test_extension_renders_with_compiled_kernels_in_the_bpy_module(extension):
    """The bpy 5.0 module with the zip installed as an extension: numba and llvmlite come from
    the wheels Blender installed for it, the kernels cornell_box.blend's render runs hold
    compiled signatures, cached in the extension's own user folder (extension_path_user), and
    a second session loads them all from there."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import kernel_probe
    root, env, folder, _ = extension
    site = os.path.join(str(root), "blender_user_resources", "extensions", ".local", "lib")
    render = (f"import bpy, addon_utils\n"
              f"addon_utils.enable('bl_ext.user_default.duality', default_set=True)\n"
              f"bpy.ops.wm.open_mainfile(filepath={os.path.join(REPO, 'blend_scenes', 'cornell_box.blend')!r})\n"
              + kernel_probe.script("bl_ext.user_default.duality"))
    cached = any(files for _, _, files in os.walk(os.path.join(folder, "numba")))
    for cold in (not cached, False):     # cold unless a test before it rendered
        r = subprocess.run([PY, "-c", render], cwd=str(root), env=env, capture_output=True, text=True,
                           timeout=900 if cold else 300)      # a cold cache compiles: minutes on 2 busy cores
        out = r.stdout + r.stderr
        assert r.returncode == 0 and "Traceback" not in out, out
        kernel_probe.check(kernel_probe.report(out), site=site, cache=os.path.join(folder, "numba"), cold=cold)


def test_installs_as_extension_in_bpy_and_registers_the_engine(extension):
    """The Blender >= 4.2 path, with the bpy module: Install from Disk, wheels installed by
    Blender, the engine registered from the extension's own vendored core, which is the
    extension's subpackage (no top-level `core` that another add-on's would clash with), and
    renders in worker processes (which import it under that name too)."""
    root, env, _, installed = extension
    script = """
import bpy, sys, os, addon_utils
addon_utils.enable("bl_ext.user_default.duality", default_set=True)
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
    r = run([PY, "-c", script], cwd=str(root), env=dict(env, DUALITY_PARALLEL="processes"), timeout=300)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "ENGINE True" in out, out
    core_file = [l for l in out.splitlines() if l.startswith("CORE ")][0][5:]
    assert str(root) in core_file, f"core imported from outside the extension: {core_file}"
    assert "TOPLEVEL []" in out, out
    assert "DEPS None" in out, out
    render = [l for l in out.splitlines() if l.startswith("RENDER ")][0]
    assert render.startswith("RENDER True None processes"), out
    assert "render workers" not in render, out          # the workers started (no fallback)
    # Blender installed the listed wheels into the extensions' site-packages
    site = glob.glob(str(root / "blender_user_resources" / "extensions" / ".local" / "lib" /
                         "python3.*" / "site-packages"))
    assert site and {"embreex", "OpenImageIO", "numba", "llvmlite"} <= set(os.listdir(site[0])), installed


def test_deps_unpack_bundled_wheels_on_a_bare_python(unpacked):
    """Blender 3.4's case without Blender: Debian's Python with no site-packages at all (-S) gets
    numpy, numba, embreex and OpenImageIO from the bundled wheels, and the vendored core imports
    and compiles a kernel into the user cache."""
    if not os.path.exists(SYSTEM_PY):
        pytest.skip(f"no {SYSTEM_PY}")
    ver = run([SYSTEM_PY, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"]).stdout.strip()
    if ver != "3.11":
        pytest.skip(f"{SYSTEM_PY} is Python {ver}; the zip bundles wheels for 3.11")
    cache = os.path.join(os.path.dirname(unpacked), "cache")
    code = f"""
import sys
sys.path.insert(0, {os.path.dirname(unpacked)!r})
from duality import deps
assert deps.ensure() is None, deps.MESSAGE
import numpy, numba, embreex, OpenImageIO, importlib, os
render = importlib.import_module("duality.core.render")     # the add-on's own subpackage
assert render.__file__.startswith({unpacked!r}), render.__file__
assert numpy.__file__.startswith({unpacked!r}), numpy.__file__
assert numba.__file__.startswith({unpacked!r}), numba.__file__
kernels = importlib.import_module("duality.core.kernels")
tri = numpy.empty(1, numpy.intp)
kernels.hit_triangles(numpy.array([2], numpy.int32), numpy.array([0], numpy.int32), numpy.array([5], numpy.int64), tri)
assert tri[0] == 7 and kernels.hit_triangles.signatures
assert os.environ["NUMBA_CACHE_DIR"] == os.path.join({cache!r}, "duality", "numba")
assert os.listdir(os.environ["NUMBA_CACHE_DIR"]), "nothing cached"
assert "core" not in sys.modules and {unpacked!r} not in sys.path   # no top-level `core`
print("OK", numpy.__version__, OpenImageIO.VERSION_STRING)
"""
    # duality/__init__ imports bpy, so load deps.py as a plain module of a namespace stub
    code = code.replace("from duality import deps",
                        "import importlib.util as u; s = u.spec_from_file_location('deps', "
                        f"{os.path.join(unpacked, 'deps.py')!r}); deps = u.module_from_spec(s); "
                        "s.loader.exec_module(deps)")
    env = {"PYTHONPATH": "", "XDG_CACHE_HOME": cache}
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
    (d / "core").mkdir()             # as in the zip: the renderer beside deps.py
    (d / "core" / "cachedir.py").write_text(open(os.path.join(REPO, "core", "cachedir.py")).read())
    code = ("import sys; sys.path.insert(0, %r); import deps; m = deps.ensure(); print(m); print(deps.WARNING)"
            % str(d))
    r = run([SYSTEM_PY, "-S", "-I", "-c", code], cwd="/", env={"PYTHONPATH": "", "XDG_CACHE_HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    msg, warning = r.stdout.strip().splitlines()
    assert msg.startswith("Duality cannot render:") and "numpy" in msg and "embreex" in msg, msg
    assert "numba (the renderer's compiled kernels) is missing" in msg and "llvmlite" in msg, msg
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


# ---- the unpacked wheels' folders: a manifest, verified; private folders only --------------

def _deps(tmp_path, monkeypatch):
    """addon/deps.py as a module of its own (standard library only), with the user cache and
    the temporary folder inside tmp_path, and a small wheel beside a fake add-on folder."""
    import importlib.util
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    spec = importlib.util.spec_from_file_location("deps_under_test", os.path.join(REPO, "addon", "deps.py"))
    deps = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(deps)
    monkeypatch.setattr(deps.tempfile, "tempdir", str(tmp_path))
    addon_dir = tmp_path / "addon"
    addon_dir.mkdir(mode=0o700)
    wheel = tmp_path / "probe-1.0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        z.writestr("probe/__init__.py", "WHO = 'wheel'\n")
        z.writestr("probe/data.txt", "unpacked\n")
        z.writestr("probe-1.0.dist-info/METADATA", "Name: probe\nVersion: 1.0\n")
    return deps, str(addon_dir), str(wheel)


def test_unpacked_wheel_is_verified_and_a_planted_file_is_not_kept(tmp_path, monkeypatch):
    deps, addon_dir, wheel = _deps(tmp_path, monkeypatch)
    target = deps._unpack(wheel, addon_dir)
    assert target.startswith(os.path.join(addon_dir, "_vendor"))
    manifest = json.load(open(os.path.join(target, deps.MANIFEST)))
    assert manifest["wheel"] == os.path.basename(wheel)
    assert {"probe/__init__.py", "probe/data.txt", "probe-1.0.dist-info/METADATA"} <= set(manifest["files"])
    # compiled at unpack time, so importing it adds nothing to the folder
    assert any(f.startswith("probe/__pycache__/") for f in manifest["files"])
    assert deps.verify(target, wheel) is None

    planted = os.path.join(target, "probe", "planted.py")
    with open(planted, "w") as f:
        f.write("raise SystemExit('planted code ran')\n")
    assert "not unpacked" in deps.verify(target, wheel)
    assert deps._unpack(wheel, addon_dir) == target         # unpacked again: the file is gone
    assert not os.path.exists(planted) and deps.verify(target, wheel) is None

    with open(os.path.join(target, "probe", "__init__.py"), "a") as f:
        f.write("WHO = 'planted'\n")
    assert "changed" in deps.verify(target, wheel)
    deps._unpack(wheel, addon_dir)
    assert open(os.path.join(target, "probe", "__init__.py")).read() == "WHO = 'wheel'\n"
    # a change of the same size: its modification time tells, and the hash when thorough
    init = os.path.join(target, "probe", "__init__.py")
    st = os.stat(init)
    with open(init, "w") as f:
        f.write("WHO = 'WHEEL'\n")
    assert "changed" in deps.verify(target, wheel)
    os.utime(init, ns=(st.st_atime_ns, st.st_mtime_ns))     # and its time put back: the hash tells
    assert "changed" in deps.verify(target, wheel, thorough=True)
    os.utime(init)
    deps._unpack(wheel, addon_dir)
    assert open(init).read() == "WHO = 'wheel'\n"
    # the check at each start reads no file's contents
    monkeypatch.setattr(deps, "_sha256", lambda path: pytest.fail(f"{path} was read"))
    assert deps.verify(target, wheel) is None and deps._unpack(wheel, addon_dir) == target
    monkeypatch.undo()

    os.remove(os.path.join(target, "probe", "data.txt"))
    assert "missing" in deps.verify(target, wheel)
    os.remove(os.path.join(target, deps.MANIFEST))
    assert "manifest" in deps.verify(target, wheel)
    deps._unpack(wheel, addon_dir)
    assert deps.verify(target, wheel) is None

    os.symlink("/etc", os.path.join(target, "probe", "linked"))
    assert "symbolic link" in deps.verify(target, wheel)
    os.remove(os.path.join(target, "probe", "linked"))
    os.mkfifo(os.path.join(target, "probe", "pipe"))          # never opened (it would block)
    assert "special files" in deps.verify(target, wheel)


def test_a_wheels_folder_that_leads_elsewhere_is_not_used(tmp_path, monkeypatch):
    deps, addon_dir, wheel = _deps(tmp_path, monkeypatch)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    os.mkdir(os.path.join(addon_dir, "_vendor"), 0o700)
    os.symlink(str(elsewhere), os.path.join(addon_dir, "_vendor", deps.python_tag()))
    target = deps._unpack(wheel, addon_dir)
    assert target.startswith(str(tmp_path / "cache")) and os.listdir(elsewhere) == []
    # an unpacked folder replaced by a link to a copy of itself (manifest and all): unpacked again
    shutil.copytree(target, elsewhere / "copy")
    shutil.rmtree(target)
    os.symlink(str(elsewhere / "copy"), target)
    assert "symbolic link" in deps.verify(target, wheel)
    assert deps._unpack(wheel, addon_dir) == target
    assert not os.path.islink(target) and deps.verify(target, wheel) is None


def test_a_folder_other_users_can_write_is_not_used(tmp_path, monkeypatch):
    deps, addon_dir, wheel = _deps(tmp_path, monkeypatch)
    vendor = os.path.join(addon_dir, "_vendor")
    os.mkdir(vendor)
    os.chmod(vendor, 0o777)
    target = deps._unpack(wheel, addon_dir)
    assert not target.startswith(vendor) and target.startswith(str(tmp_path / "cache"))
    assert os.listdir(vendor) == []

    # the cache below a world-writable folder without the sticky bit: a private temporary one
    os.chmod(vendor, 0o700)
    open_parent = tmp_path / "open"
    open_parent.mkdir()
    os.chmod(open_parent, 0o777)
    monkeypatch.setenv("XDG_CACHE_HOME", str(open_parent / "cache"))
    monkeypatch.setattr(deps, "_vendor_roots", lambda d: [os.path.join(d, "_vendor_open"), str(open_parent / "cache")])
    os.mkdir(os.path.join(addon_dir, "_vendor_open"), 0o700)
    os.chmod(os.path.join(addon_dir, "_vendor_open"), 0o770)      # group-writable: not ours alone
    target = deps._unpack(wheel, addon_dir)
    assert target.startswith(deps._SESSION_ROOT[0]) and deps.verify(target, wheel) is None
    assert stat.S_IMODE(os.stat(deps._SESSION_ROOT[0]).st_mode) == 0o700


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="needs root to give a folder away")
def test_a_folder_of_another_user_is_not_used(tmp_path, monkeypatch):
    deps, addon_dir, wheel = _deps(tmp_path, monkeypatch)
    vendor = os.path.join(addon_dir, "_vendor")
    os.mkdir(vendor, 0o700)
    os.chown(vendor, 65534, 65534)
    target = deps._unpack(wheel, addon_dir)
    assert not target.startswith(vendor)


def test_packaging_refuses_top_level_core_imports_in_the_addon(tmp_path):
    sys.path.insert(0, REPO)
    from addon import packaging
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom core.scene import Mesh\nimport core.render\nfrom . import passes\n")
    assert packaging._absolute_addon_imports(str(bad)) == [2, 3]
