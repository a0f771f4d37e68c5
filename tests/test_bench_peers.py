"""The logic of the side-by-side benchmark (bench/peers.py and its helpers): the figures of
merit, the scene package the peers read, and one scene exported to Mitsuba and LuxCore,
rendered at 16 x 16 when their venvs (bench/.peers/, made by `bench/peers.py`) exist,
skipped otherwise. The benchmark itself asserts nothing."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench")
sys.path.insert(0, BENCH)

import peer_metrics as M  # noqa: E402
import peer_scene  # noqa: E402
import peer_setup  # noqa: E402


def _noisy(ref, sigma, rng):
    return ref + rng.normal(0.0, sigma, ref.shape)


def test_rel_mse_is_the_relative_variance_of_an_unbiased_image():
    rng = np.random.default_rng(1)
    ref = np.full((64, 64, 3), 2.0)
    sigma = 0.1
    expected = sigma ** 2 / (4.0 + M.EPS_SCALE * 4.0)
    assert M.rel_mse(_noisy(ref, sigma, rng), ref) == pytest.approx(expected, rel=0.05)


def test_reference_variance_is_subtracted():
    """A noisy reference made of two halves: without the correction its own variance
    inflates the error; with it the error of a perfect image is ~0 (what remains comes from
    dividing by the noisy reference's own square)."""
    rng = np.random.default_rng(2)
    truth = np.full((64, 64, 3), 1.0)
    a, b = _noisy(truth, 0.2, rng), _noisy(truth, 0.2, rng)
    ref = (a + b) / 2
    raw = M.rel_mse(truth, ref)
    assert raw > 0.015
    assert abs(M.rel_mse(truth, ref, a, b)) < 0.15 * raw


def test_efficiency_is_constant_for_an_unbiased_renderer():
    """Four times the time, a quarter of the variance: the same efficiency."""
    rng = np.random.default_rng(3)
    ref = np.full((64, 64, 3), 1.0)
    short = M.rel_mse(_noisy(ref, 0.2, rng), ref)
    long = M.rel_mse(_noisy(ref, 0.1, rng), ref)
    assert M.efficiency(short, 1.0) == pytest.approx(M.efficiency(long, 4.0), rel=0.05)
    assert M.efficiency(None, 1.0) is None and M.efficiency(0.1, 0.0) is None


def test_noise_from_two_runs_ignores_a_bias():
    rng = np.random.default_rng(4)
    ref = np.full((64, 64, 3), 1.0)
    runs = [_noisy(ref * 1.1, 0.1, rng) for _ in range(3)]      # 10% too bright, noise 0.1
    noise = M.mean_noise_rel_mse(runs, ref)
    assert noise == pytest.approx(0.01 / 1.01, rel=0.08)
    assert M.rel_mse(runs[0], ref) > 1.8 * noise                  # the bias is in the full error
    assert M.mean_noise_rel_mse(runs[:1], ref) is None
    assert M.mean_difference(runs[0], ref) == pytest.approx(0.1, abs=0.01)


def test_block_difference_sees_a_shift_that_noise_does_not():
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:64, 0:64]
    ref = np.repeat(((x // 16 + y // 16) % 2 + 0.2)[..., None], 3, -1)
    noisy = _noisy(ref, 0.05, rng)
    shifted = np.roll(ref, 4, axis=1)
    assert M.block_difference(noisy, ref) < 0.02
    assert M.block_difference(shifted, ref) > 0.2
    assert M.min_median([3.0, 1.0, 2.0]) == (1.0, 2.0) and M.min_median([]) == (None, None)


def test_ply_round_trip(tmp_path):
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    idx = np.array([[0, 1, 2], [0, 2, 3]])
    nrm = np.array([[0, 0, 1]] * 4, float)
    path = str(tmp_path / "m.ply")
    peer_scene.write_ply(path, pos, idx, nrm)
    p, i, n = peer_scene.read_ply(path)
    np.testing.assert_array_equal(p, pos)
    np.testing.assert_array_equal(i, idx)
    np.testing.assert_array_equal(n, nrm)
    peer_scene.write_ply(path, pos, idx)
    assert peer_scene.read_ply(path)[2] is None


def test_camera_record_gives_both_fields_of_view():
    from core.scene import PinholeCamera
    cam = PinholeCamera(position=(0, 0, 0), look_at=(0, 0, -1), width=300, height=200, fov=math.radians(60))
    rec = peer_scene.camera_record(cam)
    assert rec["fov_x_deg"] == pytest.approx(60.0)        # 'auto': the larger side
    assert math.tan(math.radians(rec["fov_y_deg"]) / 2) == pytest.approx(math.tan(math.radians(30)) * 2 / 3)
    cam.width, cam.height = 200, 300
    rec = peer_scene.camera_record(cam)
    assert rec["fov_y_deg"] == pytest.approx(60.0)


def test_package_holds_world_space_parts_per_material(tmp_path):
    from core.canonical import cornell_box
    scene = cornell_box(16, 16)
    scene.meshes[0].transform = np.diag([2.0, 1.0, 1.0, 1.0])
    doc = peer_scene.write_package(scene, str(tmp_path), "cornell")
    assert doc["triangles"] == sum(len(m.indices) for m in scene.meshes)
    assert {p["material"] for p in doc["meshes"]} == {0, 1, 2}
    p, _, _ = peer_scene.read_ply(str(tmp_path / doc["meshes"][0]["ply"]))
    assert p[:, 0].max() == pytest.approx(2 * 552.8)        # the floor's transform applied
    assert doc["lights"][0]["type"] == "RectLight" and json.load(open(tmp_path / "scene.json"))["version"] == 1


PEERS = [("mitsuba", "peer_mitsuba.py", "path", "scalar_rgb"), ("luxcore", "peer_luxcore.py", "PATHCPU", None)]


def _peer_render(tmp_path, peer, script, method, variant=None, scene=None, max_length=8):
    """Render a core scene (default: the Cornell box, 16 x 16) with a peer's runner; its
    image, or skip when the peer is not installed."""
    py = peer_setup.venv_python(peer)
    if not os.path.exists(py):
        pytest.skip(f"{peer} is not installed (bench/peers.py installs it into bench/.peers/)")
    from core.canonical import cornell_box
    pkg = tmp_path / "pkg"
    peer_scene.write_package(scene or cornell_box(16, 16), str(pkg), "scene")
    job = {"renderer": peer, "package": str(pkg), "method": method, "variant": variant, "spp": 256,
           "max_length": max_length, "threads": 1, "seed": 1, "width": 16, "height": 16, "out": str(tmp_path / "out")}
    (tmp_path / "job.json").write_text(json.dumps(job))
    r = subprocess.run([py, os.path.join(BENCH, script), str(tmp_path / "job.json")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    stats = json.load(open(tmp_path / "out.json"))
    assert stats["render_seconds"] > 0 and stats["samples"] >= 256 * 256
    return np.load(tmp_path / "out.npy")


def _duality_mean():
    from core.canonical import cornell_box
    from core.render import RenderSettings, render
    img = render(cornell_box(16, 16), RenderSettings(integrator="pt", spp=1024, max_length=8, seed=3, threads=1)).image
    return float(np.mean(img @ M.LUMA))


@pytest.mark.parametrize("peer,script,method,variant", PEERS)
def test_peer_renders_the_exported_cornell_box(tmp_path, peer, script, method, variant):
    """The package's Cornell box (diffuse, one area light) loads in the peer and renders an
    image of the right shape whose mean agrees with Duality's within 5% (measured: 1-2%)."""
    img = _peer_render(tmp_path, peer, script, method, variant)
    assert img.shape == (16, 16, 3) and np.all(np.isfinite(img))
    assert float(np.mean(img @ M.LUMA)) == pytest.approx(_duality_mean(), rel=0.05)


def _point_over_floor():
    """A diffuse floor (albedo 0.5) seen straight down from 1 m through a 10-degree pinhole
    (up +Y: the top row looks towards +Y, the right column towards +X), a point light of
    10 W/sr at (0.3, 0.3, 0.5), low and off-centre so the floor's radiance changes by ~3%
    from pixel to pixel; with direct light only each pixel sees L = 0.5 / pi x I cos / d^2
    at the floor point under its centre. Returns (scene, that (16, 16) image)."""
    from core.scene import Diffuse, Material, Mesh, PinholeCamera, PointLight, Scene
    floor = Mesh(np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]], float),
                 np.array([[0, 1, 2], [0, 2, 3]]), 0, name="floor")
    cam = PinholeCamera(position=(0, 0, 1), look_at=(0, 0, 0), up=(0, 1, 0), width=16, height=16,
                        fov=math.radians(10))
    light = (0.3, 0.3, 0.5)
    scene = Scene([floor], [Material("floor", Diffuse((0.5, 0.5, 0.5)))], [PointLight(position=light, intensity=(10, 10, 10))], cam)
    c = ((np.arange(16) + 0.5) / 8 - 1) * math.tan(math.radians(5))
    x, y = np.meshgrid(c, -c)                  # floor points under the pixel centres (1 m down)
    d2 = (light[0] - x) ** 2 + (light[1] - y) ** 2 + light[2] ** 2
    return scene, 0.5 / math.pi * 10 * light[2] / np.sqrt(d2) / d2


@pytest.mark.parametrize("peer,script,method,variant", PEERS)
def test_peer_sees_the_exported_point_light_pixel_for_pixel(tmp_path, peer, script, method, variant):
    """A point light in W/sr reaches the peer as the same intensity (LuxCore 2.11 divides
    its colour by 4 pi), and the camera maps the same floor point to each pixel: every
    pixel within 1% of the analytic image (one row off is ~3%: LuxCore's film needs its
    screen window moved by a row)."""
    scene, expected = _point_over_floor()
    img = _peer_render(tmp_path, peer, script, method, variant, scene=scene, max_length=2)
    np.testing.assert_allclose(img.mean(-1), expected, rtol=0.01)


BENCH_SCENES = ["glossy_room", "rough_glass", "env_sphere", "many_lights"]


@pytest.mark.parametrize("name", BENCH_SCENES)
def test_benchmark_scene_is_an_artists_file_that_exports_whole(tmp_path, name):
    """The four benchmark .blend files: written by Blender 3.4 (so 3.4 and 5.0 open them),
    saved with Cycles as the engine, Principled materials only; the add-on exports them
    with no warning beyond Cycles' own defaults (clamping, Filter Glossy, the pixel filter,
    which the benchmark's Cycles turns off) and point lights' Soft Falloff."""
    bpy = pytest.importorskip("bpy")
    path = os.path.join(os.path.dirname(BENCH), "blend_scenes", name + ".blend")
    assert os.path.isfile(path), "run blender -b --factory-startup --python blend_scenes/build.py -- --output blend_scenes/"
    bpy.ops.wm.open_mainfile(filepath=path)
    sc = bpy.context.scene
    assert tuple(bpy.data.version[:2]) == (3, 4) and sc.render.engine == "CYCLES"
    kinds = {n.type for m in bpy.data.materials if m.node_tree for n in m.node_tree.nodes} - {"OUTPUT_MATERIAL"}
    assert kinds == {"BSDF_PRINCIPLED"}
    doc = peer_scene.export_blend(path, str(tmp_path), 64, 43)
    assert 0 < doc["triangles"] < 5000 and doc["lights"]
    allowed = ("render: Cycles' Light Paths", "render: pixel filter", "Soft Falloff")
    assert [w for w in doc["duality_warnings"] if not any(a in w for a in allowed)] == []
    if name == "many_lights":
        assert 50 <= len(doc["lights"]) <= 101
    if name == "env_sphere":
        assert doc["lights"][0]["type"] == "Environment" and doc["lights"][0]["image_npy"]


def test_a_peer_that_did_not_install_is_reported_not_run():
    import peers
    args = peers.parse_args(["--quick", "--renderers", "Duality PT,LuxCore PATHCPU,Mitsuba path (llvm),Cycles"])
    status = {"luxcore": {"ok": False, "detail": "pip install failed: no matching distribution"},
              "cycles": {"ok": True, "detail": "bpy 5.0.1"}}
    assert peers.available(args, status) == ["Duality PT", "Cycles"]
    lines = peers.unavailable_lines(status, args.renderer_list)
    assert lines == ["- LuxCore PATHCPU: not installed (pip install failed: no matching distribution)",
                     "- Mitsuba path (llvm): not installed (not set up (run without --no-setup))"]
    rows = [{"scene": "s", "renderer": "LuxCore PATHCPU", "error": "exit 1: boom"}]
    assert "failed: exit 1: boom" in peers.speed_table(rows) and "failed" in peers.summary_table(rows)


def test_mitsuba_hides_emitters_only_when_blender_hides_them_all():
    import peer_mitsuba
    hidden = {"type": "SphereLight", "camera_visible": False}
    seen = {"type": "RectLight", "camera_visible": True}
    dark = {"emission": [0, 0, 0]}
    notes = []
    assert peer_mitsuba.hidden_emitters({"lights": [hidden, hidden], "materials": [dark]}, notes) is True
    assert notes == []
    assert peer_mitsuba.hidden_emitters({"lights": [hidden, seen], "materials": [dark]}, notes) is False
    assert notes and "1 light(s) hidden" in notes[0]
    glowing = {"emission": [1, 1, 1]}
    assert peer_mitsuba.hidden_emitters({"lights": [hidden], "materials": [glowing]}, []) is False
    assert peer_mitsuba.hidden_emitters({"lights": [{"type": "Environment", "camera_visible": True}],
                                         "materials": [dark]}, []) is False
