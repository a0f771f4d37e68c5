"""End to end with the real binary: the packaged zip installed into the system's
`blender` (Debian 12: Blender 3.4 on the system Python, no numpy) with a throw-away user config,
enabled, and a tiny scene rendered by `blender -b FILE.blend -E DUALITY -o OUT -F
OPEN_EXR_MULTILAYER -f 1` into a multilayer EXR holding Combined and every technique pass.

The scene is built by that same Blender: a .blend saved by bpy 5.0 uses a newer file format
that Blender 3.4 cannot read. `.ci/install_blender.sh` installs Debian's blender in CI."""
from __future__ import annotations

import contextlib
import glob
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import kernel_probe

BLENDER = shutil.which("blender")
if BLENDER is None:
    pytest.skip("no `blender` binary on PATH (.ci/install_blender.sh installs Debian's)",
                allow_module_level=True)

import OpenImageIO as oiio  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
CORNELL = os.path.join(REPO, "blend_scenes", "cornell_box.blend")

SETTINGS = dict(integrator="BPT", samples=2, max_length=3, technique_passes=True,
                technique_max_length=3, technique_unweighted=True, seed=1)
# BPT techniques (s, t) with path length s + t - 1 <= 3
TECHNIQUES = [f"s{s}_t{k + 1 - s}" for k in range(1, 4) for s in range(k + 1)]

# Feature checks, not version lists: 4.2+ installs extensions, older Blender legacy add-ons.
INSTALL = """
import sys, bpy, addon_utils
zip_path = {zip!r}
if "package_install_files" in dir(bpy.ops.extensions):
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    module = "bl_ext.user_default.duality"
else:
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    module = "duality"
    addon_utils.enable(module, default_set=True)
bpy.ops.wm.save_userpref()
print("ENABLED", module in bpy.context.preferences.addons)
deps = sys.modules.get(module + ".deps")
print("DEPS", deps.MESSAGE if deps else "no deps module")
"""

SCENE = """
import bpy
scene = bpy.context.scene
for ob in list(bpy.data.objects):
    bpy.data.objects.remove(ob)
bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, 0))
bpy.ops.mesh.primitive_plane_add(size=8.0, location=(0, 0, -0.5))
light = bpy.data.lights.new("Key", "POINT")
light.energy = 300.0
light.shadow_soft_size = 0.0            # radius 0: a delta point light
lo = bpy.data.objects.new("Key", light)
lo.location = (1.5, -2.0, 3.0)
scene.collection.objects.link(lo)
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
cam.location = (3.0, -3.0, 2.5)
cam.rotation_euler = (-cam.location).to_track_quat("-Z", "Y").to_euler()
scene.collection.objects.link(cam)
scene.camera = cam
scene.render.resolution_x = scene.render.resolution_y = 16
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
scene.render.image_settings.color_depth = "32"   # full float, so the passes add up exactly
scene.render.engine = "DUALITY"
for k, v in {settings!r}.items():
    setattr(scene.duality, k, v)
bpy.ops.wm.save_as_mainfile(filepath={path!r})
print("SAVED")
"""


def built_zip(tmp_path_factory, python="3.11") -> str:
    """The zip of `duality package` for a Blender Python version, built once per session
    (test_packaging builds the same 3.11 one)."""
    out = tmp_path_factory.getbasetemp() / "duality_package"
    tag = "py" + python.replace(".", "")
    found = glob.glob(str(out / f"duality-*-{tag}-*.zip"))
    if found:
        return found[0]
    r = subprocess.run([PY, "-m", "addon.cli", "package", "--output", str(out), "--blender-python", python],
                       cwd=REPO, env=dict(os.environ, PYTHONPATH=REPO), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"duality package failed:\n{r.stdout}\n{r.stderr}"
    return r.stdout.strip().splitlines()[-1]


def blender(args, home, timeout=300, **extra_env):
    """Run the binary with a user config inside `home`, so nothing of the machine's is used or touched."""
    env = dict(os.environ, **extra_env)
    for k in ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_RESOURCES", "BLENDER_USER_DATAFILES"):
        env[k] = os.path.join(home, k.lower())
    env["XDG_CACHE_HOME"] = extra_env.get("XDG_CACHE_HOME", os.path.join(home, "cache"))
    env.pop("PYTHONPATH", None)          # Blender's Python must find only what the add-on brings
    env.pop("PYTHONHOME", None)
    # the kernel cache folder this test process's core chose (it sets the variable for its
    # own workers): Blender picks its own unless a test gives one
    if "NUMBA_CACHE_DIR" not in extra_env:
        env.pop("NUMBA_CACHE_DIR", None)
    r = subprocess.run([BLENDER, *args], env=env, capture_output=True, text=True, timeout=timeout)
    return r, r.stdout + r.stderr


def python_version_of_blender(home) -> str:
    r, out = blender(["-b", "--factory-startup", "--python-expr",
                      "import sys; print('PYVER %d.%d' % sys.version_info[:2])"], home)
    return [l.split()[1] for l in out.splitlines() if l.startswith("PYVER ")][0]


def install(zip_path, home) -> str:
    r, out = blender(["-b", "--factory-startup", "--python-expr", INSTALL.format(zip=zip_path)], home)
    assert "ENABLED True" in out, out
    return out


def exr_layers(path) -> dict:
    """{pass name: (H, W, C)} of a Blender multilayer EXR (one part, or one part per pass)."""
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    layers: dict = {}
    try:
        for sub in range(max(1, inp.spec().get_int_attribute("oiio:subimages", 1))):
            assert inp.seek_subimage(sub, 0)
            spec = inp.spec()
            px = np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, "float"))
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            for i, name in enumerate(spec.channelnames):
                bits = name.split(".")
                layers.setdefault(bits[-2] if len(bits) >= 2 else "Combined", []).append(px[:, :, i])
    finally:
        inp.close()
    return {k: np.stack(v, axis=-1) for k, v in layers.items()}


def installed_home(tmp_path_factory) -> str:
    """A user home with the add-on installed from the zip and enabled (conftest's
    blender_home: one for the session)."""
    home = str(tmp_path_factory.mktemp("blender_home"))
    ver = python_version_of_blender(home)
    if ver not in ("3.11", "3.13"):
        pytest.skip(f"{BLENDER} runs Python {ver}; `duality package` targets 3.11 and 3.13")
    out = install(built_zip(tmp_path_factory, ver), home)
    assert "DEPS no deps module" not in out, (
        "the add-on never ran addon/deps.py: addon/__init__.py must `from . import deps` and call "
        f"deps.ensure() before importing the core (it puts the vendored core/ on sys.path and "
        f"unpacks the bundled wheels for Blender 3.4):\n{out}")
    assert "DEPS None" in out, f"the add-on enabled but its dependencies did not load:\n{out}"
    return home


@pytest.fixture(scope="module")
def installed(blender_home):
    """(user home with the add-on enabled, the scene saved by this Blender)."""
    home = blender_home
    scene = os.path.join(home, "e2e.blend")
    r, log = blender(["-b", "--python-expr", SCENE.format(settings=SETTINGS, path=scene)], home)
    assert "SAVED" in log and os.path.isfile(scene), log
    return home, scene


def test_the_render_runs_compiled_kernels_and_only_the_first_compiles(installed, tmp_path):
    """Inside the binary (Debian's Blender 3.4: system Python, numba from the zip): the kernels
    cornell_box.blend's render runs hold compiled signatures, with numba and llvmlite imported
    from the add-on's unpacked wheels; the first render compiles them into the user cache
    (duality/numba), and the next Blender session loads every one from there. First in the
    session's order, it fills the home's cache for the later tests; run after them, it
    starts from an empty cache of its own."""
    home, _ = installed
    root = os.path.join(home, "cache")
    if any(files for _, _, files in os.walk(os.path.join(root, "duality", "numba"))):
        root = str(tmp_path / "cache")
    for cold in (True, False):
        r, log = blender(["-b", CORNELL, "-E", "DUALITY", "--python-expr", kernel_probe.script("duality")],
                         home, timeout=900 if cold else 300, XDG_CACHE_HOME=root)  # cold: minutes on 2 busy cores
        assert r.returncode == 0 and "Traceback" not in log, log
        kernel_probe.check(kernel_probe.report(log), site=os.path.join(home, "blender_user_scripts", "addons", "duality", "_vendor"),
                           cache=os.path.join(root, "duality", "numba"), cold=cold)


def test_render_with_the_real_binary_writes_combined_and_technique_layers(installed):
    home, scene = installed
    out_dir = os.path.join(home, "out")
    r, log = blender(["-b", scene, "-E", "DUALITY", "-o", os.path.join(out_dir, "frame_####"),
                      "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    exr = os.path.join(out_dir, "frame_0001.exr")
    assert r.returncode == 0 and os.path.isfile(exr), log
    assert "Traceback" not in log, log

    layers = exr_layers(exr)
    assert "Combined" in layers, sorted(layers)
    combined = layers["Combined"][..., :3]
    assert combined.shape == (16, 16, 3) and np.isfinite(combined).all() and combined.max() > 0
    missing = [t for t in TECHNIQUES + [t + "_unweighted" for t in TECHNIQUES] if t not in layers]
    assert not missing, f"missing technique layers {missing}; the EXR has {sorted(layers)}"
    # technique_max_length == max_length: the MIS-weighted techniques add up to Combined
    total = sum(layers[t][..., :3] for t in TECHNIQUES)
    np.testing.assert_allclose(total, combined, rtol=1e-3, atol=1e-4 * max(1e-6, combined.max()))


def test_the_real_binary_denoises_with_the_bundled_denoiser(installed):
    """Denoise on, with the Data passes: Open Image Denoise runs from the zip's pyoidn, cffi
    and pycparser wheels (Debian's Python has none of them); the raw image is the Noisy
    Image pass, the guides and Depth are written."""
    home, scene = installed
    out_dir = os.path.join(home, "out_denoised")
    setup = ("import bpy; s = bpy.context.scene; s.duality.denoise = True; s.duality.samples = 4; "
             "vl = s.view_layers[0]; vl.use_pass_z = True; vl.cycles.denoising_store_passes = True")
    r, log = blender(["-b", scene, "--python-expr", setup, "-E", "DUALITY", "-o", os.path.join(out_dir, "frame_####"),
                      "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    exr = os.path.join(out_dir, "frame_0001.exr")
    assert r.returncode == 0 and os.path.isfile(exr) and "Traceback" not in log, log
    assert "pyoidn" not in log, log
    layers = exr_layers(exr)
    for name in ("Noisy Image", "Denoising Albedo", "Denoising Normal", "Depth"):
        assert name in layers, sorted(layers)
    combined, noisy = layers["Combined"][..., :3], layers["Noisy Image"][..., :3]
    assert np.isfinite(combined).all() and combined.max() > 0 and not np.allclose(combined, noisy)


def test_missing_native_dependency_still_enables_and_says_what(installed, tmp_path_factory):
    """A zip without its wheels on a Python without embreex: the add-on enables,
    names what is missing, and a render reports it instead of crashing."""
    first_home, scene = installed
    home = str(tmp_path_factory.mktemp("blender_home_nowheels"))
    full = built_zip(tmp_path_factory, python_version_of_blender(first_home))
    stripped = os.path.join(home, "duality-nowheels.zip")
    with zipfile.ZipFile(full) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if "/wheels/" not in item.filename and "/fallback_wheels/" not in item.filename:
                dst.writestr(item, src.read(item))
    out = install(stripped, home)
    msg = [l for l in out.splitlines() if l.startswith("DEPS ")][0]
    assert "embreex" in msg, out
    assert "Traceback" not in out, out

    r, log = blender(["-b", scene, "-E", "DUALITY", "-o", os.path.join(home, "out", "f_####"),
                      "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    missing = [m for m in ("numpy", "embreex") if m in msg]
    assert "cannot render" in log and any(m in log for m in missing), \
        f"the render did not say what is missing ({missing}):\n{log}"
    assert "Traceback" not in log, log


def test_the_real_binary_renders_in_worker_processes(installed):
    """Worker processes start inside the real binary too (Debian's Blender names an unrelated
    python3.11 as sys.executable: the workers keep their own standard library) and render
    the pixels threads render. DUALITY_PARALLEL forces the mode: this render is too short
    for 'auto' to start workers."""
    home, scene = installed
    grow = "import bpy; s = bpy.context.scene; s.duality.samples = 256"    # 2 batches of 32768
    images = {}
    for mode in ("processes", "threads"):
        out_dir = os.path.join(home, f"out_{mode}")
        r, log = blender(["-b", scene, "--python-expr", grow, "-E", "DUALITY", "-o", os.path.join(out_dir, "frame_####"),
                          "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home, DUALITY_PARALLEL=mode)
        assert r.returncode == 0 and "Traceback" not in log, log
        done = [line for line in log.splitlines() if "| Done |" in line]
        assert done and f"2 {mode}" in done[-1], log
        assert "render workers" not in log, log        # no fall-back warning
        images[mode] = exr_layers(os.path.join(out_dir, "frame_0001.exr"))
    assert images["processes"].keys() == images["threads"].keys()
    for name in images["threads"]:
        assert np.array_equal(images["processes"][name], images["threads"][name]), name


@pytest.mark.parametrize("where", ["scheduler", "local"])
def test_the_real_binary_renders_on_a_dask_cluster(installed, where):
    """Performance > Dask Scheduler inside Debian's Blender: dask.distributed comes from the
    zip's cluster wheels (Debian's Python has none of it). The scene goes to workers of the
    project's own venv (a scheduler's address), or to worker processes Blender starts
    (local:2), which import the add-on's own renderer; the EXR holds every sample."""
    distributed = pytest.importorskip("distributed")
    home, scene = installed
    out_dir = os.path.join(home, f"out_dask_{where}")
    with contextlib.ExitStack() as stack:
        if where == "scheduler":
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=40))
            address = cluster.scheduler_address
        else:
            address = "local:2"
        setup = (f"import bpy; s = bpy.context.scene; s.duality.dask_scheduler = {address!r}; "
                 "s.duality.samples = 8; s.duality.technique_passes = False")
        r, log = blender(["-b", scene, "--python-expr", setup, "-E", "DUALITY", "-o", os.path.join(out_dir, "frame_####"),
                          "-F", "OPEN_EXR_MULTILAYER", "-f", "1"], home)
    exr = os.path.join(out_dir, "frame_0001.exr")
    assert r.returncode == 0 and os.path.isfile(exr) and "Traceback" not in log, log
    done = [line for line in log.splitlines() if "| Done |" in line]
    assert done and "Dask:" in done[-1], log
    inp = oiio.ImageInput.open(exr)
    try:
        meta = {a.name: a.value for a in inp.spec().extra_attribs}
        pixels = inp.spec().width * inp.spec().height
    finally:
        inp.close()
    assert meta["duality.ViewLayer.samples"] == str(pixels * 8) and int(meta["duality.ViewLayer.dask_workers"]) >= 1, meta
    combined = exr_layers(exr)["Combined"][..., :3]
    assert np.isfinite(combined).all() and combined.max() > 0
