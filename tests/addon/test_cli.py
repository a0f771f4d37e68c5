"""`duality render` through the bpy module: EXR with every pass, PNG, statistics, settings kept
from the .blend unless given, and clear errors (never a traceback) for bad input."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import OpenImageIO as oiio

# bpy is used only in subprocesses (the CLI is one process per render, like a user's shell).
if importlib.util.find_spec("bpy") is None:
    pytest.skip("the bpy module is not installed", allow_module_level=True)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable

# The tiny scene: a cube on a floor, a point light of radius 0 (a delta light), a camera,
# 16x16 pixels. Settings saved in the file, which the CLI must keep unless told otherwise.
SAVED = dict(integrator="PT", samples=3, seed=7, max_length=3, technique_passes=True,
             technique_max_length=2, technique_unweighted=False)

BUILD = """
import sys, bpy, mathutils
sys.path.insert(0, {repo!r})
import addon
addon.register()

def build(path, camera=True):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, 0))
    bpy.ops.mesh.primitive_plane_add(size=8.0, location=(0, 0, -0.5))
    light = bpy.data.lights.new("Key", "POINT")
    light.energy = 300.0
    light.shadow_soft_size = 0.0
    lo = bpy.data.objects.new("Key", light)
    lo.location = (1.5, -2.0, 3.0)
    scene.collection.objects.link(lo)
    if camera:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        cam.location = (3.0, -3.0, 2.5)
        cam.rotation_euler = (-cam.location).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(cam)
        scene.camera = cam
    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.resolution_percentage = 100
    scene.render.engine = "DUALITY"
    for k, v in {saved!r}.items():
        setattr(scene.duality, k, v)
    bpy.ops.wm.save_as_mainfile(filepath=path)

build({scene!r})
build({nocam!r}, camera=False)
print("BUILT")
"""


def run(*args, cwd=REPO, timeout=300):
    env = dict(os.environ, PYTHONPATH=REPO)
    return subprocess.run([PY, "-m", "addon.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def assert_clean_failure(r, code, *words):
    out = r.stdout + r.stderr
    assert r.returncode == code, out
    assert "Traceback" not in out, out
    for w in words:
        assert w in r.stderr, r.stderr


def exr_layers(path) -> dict:
    """{pass name: (H, W, C) array} of a Blender multilayer EXR: channels 'ViewLayer.Pass.R',
    in one part (Blender 3.4) or one part per pass (Blender 5.0)."""
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    layers: dict = {}
    try:
        parts = max(1, inp.spec().get_int_attribute("oiio:subimages", 1))
        for sub in range(parts):
            assert inp.seek_subimage(sub, 0), inp.geterror()
            spec = inp.spec()
            px = np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, "float"))
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            for i, name in enumerate(spec.channelnames):
                bits = name.split(".")
                layer = bits[-2] if len(bits) >= 2 else "Combined"
                layers.setdefault(layer, []).append(px[:, :, i])
    finally:
        inp.close()
    return {k: np.stack(v, axis=-1) for k, v in layers.items()}


@pytest.fixture(scope="module")
def blends(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_scenes")
    scene, nocam = str(d / "tiny.blend"), str(d / "nocam.blend")
    code = BUILD.format(repo=REPO, saved=SAVED, scene=scene, nocam=nocam)
    r = subprocess.run([PY, "-c", code], cwd=str(d), capture_output=True, text=True, timeout=300)
    assert "BUILT" in r.stdout, r.stdout + r.stderr
    return scene, nocam


def test_help_lists_the_commands_and_options():
    r = run("--help")
    assert r.returncode == 0 and "render" in r.stdout and "package" in r.stdout
    r = run("render", "--help")
    assert r.returncode == 0
    for opt in ("--integrator", "--samples", "--max-length", "--mis", "--seed", "--technique-passes",
                "--technique-max-length", "--unweighted", "--resolution", "--threads", "--workers", "--output",
                "--stats"):
        assert opt in r.stdout, opt
    r = run()
    assert r.returncode == 2 and "render" in r.stderr


def test_the_earlier_option_names_still_set_the_technique_passes():
    """--strategy-passes and --strategy-max-length (the options' names before they were
    called after techniques) set the same settings, and help lists only the new names."""
    from addon.cli import build_parser
    p = build_parser()
    old = p.parse_args(["render", "x.blend", "--strategy-passes", "--strategy-max-length", "3"])
    new = p.parse_args(["render", "x.blend", "--technique-passes", "--technique-max-length", "3"])
    assert (old.technique_passes, old.technique_max_length) == (new.technique_passes, new.technique_max_length) == (True, 3)
    assert p.parse_args(["render", "x.blend", "--no-strategy-passes"]).technique_passes is False
    assert "strategy" not in run("render", "--help").stdout


def test_console_script_is_declared():
    import tomllib
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as f:
        assert tomllib.load(f)["project"]["scripts"]["duality"] == "addon.cli:main"
    exe = os.path.join(os.path.dirname(PY), "duality")
    if os.path.exists(exe):              # installed into the venv (pip install -e .)
        r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "render" in r.stdout


def test_exr_with_every_pass_and_stats_keep_the_saved_settings(blends, tmp_path):
    scene, _ = blends
    out, stats = tmp_path / "out.exr", tmp_path / "stats.json"
    r = run("render", scene, "--output", str(out), "--stats", str(stats), "--threads", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    layers = exr_layers(str(out))
    assert "Combined" in layers, sorted(layers)
    assert layers["Combined"].shape[:2] == (16, 16)
    assert np.isfinite(layers["Combined"]).all() and layers["Combined"][..., :3].max() > 0
    # PT up to 2 edges (saved technique_max_length): techniques with s <= 1 only
    assert {"s0_t2", "s1_t1", "s0_t3", "s1_t2"} <= set(layers), sorted(layers)
    assert not [n for n in layers if n.endswith("_unweighted")]
    assert "s2_t1" not in layers

    doc = json.loads(stats.read_text())
    s = doc["settings"]
    for k, v in SAVED.items():
        assert s[k] == (v.lower() if isinstance(v, str) else v), (k, s)
    assert s["threads"] == 1 and s["resolution"] == [16, 16]
    for k in ("render_seconds", "total_seconds", "samples", "spp", "rays", "rays_per_second", "embree_seconds"):
        assert isinstance(doc[k], (int, float)), (k, doc)
    assert doc["spp"] == SAVED["samples"] and doc["samples"] == 16 * 16 * SAVED["samples"]
    assert doc["rays"] > 0 and doc["rays_per_second"] > 0 and 0 <= doc["embree_seconds"]


def test_png_and_overrides(blends, tmp_path):
    scene, _ = blends
    out, stats = tmp_path / "out.png", tmp_path / "stats.json"
    r = run("render", scene, "--integrator", "bpt", "--samples", "2", "--mis", "power",
            "--max-length", "4", "--resolution", "8x6", "--seed", "3", "--pattern", "random",
            "--output", str(out), "--stats", str(stats))
    assert r.returncode == 0, r.stdout + r.stderr
    spec = oiio.ImageInput.open(str(out)).spec()
    assert (spec.width, spec.height) == (8, 6) and spec.nchannels in (3, 4)
    doc = json.loads(stats.read_text())
    s = doc["settings"]
    assert (s["integrator"], s["samples"], s["mis"], s["max_length"], s["seed"]) == ("bpt", 2, "power", 4, 3)
    assert s["sampling_pattern"] == "random"
    assert s["technique_max_length"] == SAVED["technique_max_length"]      # not given: kept
    assert doc["spp"] == 2 and doc["samples"] == 8 * 6 * 2


def test_workers_processes_and_threads_write_the_same_image(blends, tmp_path):
    """--workers: processes (the default; the first batches may render in threads while the
    workers start) and threads give the same pixels, bit for bit."""
    scene, _ = blends
    images = {}
    for mode in ("processes", "threads"):
        out = tmp_path / f"{mode}.exr"
        r = run("render", scene, "--samples", "16", "--resolution", "64x64", "--threads", "2",
                "--workers", mode, "--output", str(out))     # 2 engine batches of 32768 samples
        assert r.returncode == 0, r.stdout + r.stderr
        assert "render workers" not in r.stderr, r.stderr      # they started (no fallback warning)
        if mode == "threads":
            assert "2 threads" in r.stdout, r.stdout
        images[mode] = exr_layers(str(out))["Combined"]
    assert np.array_equal(images["processes"], images["threads"])
    assert_clean_failure(run("render", scene, "--workers", "fibres"), 2, "invalid choice")


def test_unweighted_passes_on_request(blends, tmp_path):
    scene, _ = blends
    out = os.path.join(os.path.dirname(scene), "uw.exr")       # '//': beside the .blend, as in Blender
    r = run("render", scene, "--integrator", "bpt", "--samples", "1", "--technique-max-length", "2",
            "--unweighted", "--resolution", "8x8", "--output", "//uw.exr", cwd=str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    layers = set(exr_layers(str(out)))
    want = {"s0_t2", "s1_t1", "s0_t3", "s1_t2", "s2_t1"}
    assert want | {n + "_unweighted" for n in want} <= layers, sorted(layers)
    assert "s0_t4" not in layers


def test_user_errors_are_one_clear_line(blends, tmp_path):
    scene, nocam = blends
    assert_clean_failure(run("render", str(tmp_path / "missing.blend")), 1, "no such file")
    text = tmp_path / "notes.blend"
    text.write_text("not a blend file")
    assert_clean_failure(run("render", str(text)), 1, "not a .blend file")
    assert_clean_failure(run("render", scene, "--integrator", "mlt"), 2, "invalid choice")
    assert_clean_failure(run("render", scene, "--samples", "0"), 2, "samples must be between 1 and 2147483647")
    assert_clean_failure(run("render", scene, "--samples", "many"), 2, "samples must be a number")
    assert_clean_failure(run("render", scene, "--resolution", "16by16"), 2, "WIDTHxHEIGHT")
    assert_clean_failure(run("render", scene, "--output", str(tmp_path / "x.jpg")), 1, ".exr", ".png")
    assert_clean_failure(run("render", scene, "--stats", str(tmp_path / "no" / "dir" / "s.json")), 1, "--stats")


def test_blender_errors_are_one_clear_line(blends, tmp_path):
    scene, nocam = blends
    broken = tmp_path / "broken.blend"
    broken.write_bytes(b"BLENDER-v300" + os.urandom(64))
    assert_clean_failure(run("render", str(broken), "--output", str(tmp_path / "b.exr")), 1, "cannot open")
    assert_clean_failure(run("render", nocam, "--output", str(tmp_path / "n.exr")), 1, "no camera")
    assert_clean_failure(run("render", scene, "--scene-name", "Nope", "--output", str(tmp_path / "s.exr")),
                         1, "no scene named 'Nope'")
