"""`duality render --dask`: a real scheduler and real workers on this machine, one of them
killed mid-render; Ctrl-C; an address nobody answers; animations (`--frames`) with frames
issued ahead; the add-on's Dask Scheduler field. Everything a test starts it stops, by
process id."""
from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import OpenImageIO as oiio

if importlib.util.find_spec("bpy") is None:
    pytest.skip("the bpy module is not installed", allow_module_level=True)
distributed = pytest.importorskip("distributed")

from test_cli import assert_clean_failure  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from dask_processes import free_port, start_cluster, stop  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
CORNELL = os.path.join(REPO, "blend_scenes", "cornell_box.blend")


def env():
    return dict(os.environ, PYTHONPATH=REPO)


@pytest.fixture
def scheduler():
    """A scheduler and two workers, processes of their own (tests/dask_processes.py):
    (address, {worker pid: process}, a client of the test's)."""
    address, procs = start_cluster(2)
    try:
        client = distributed.Client(address, timeout=60, set_as_default=False)
        client.wait_for_workers(2, timeout=120)
        yield address, {p.pid: p for p in procs[1:]}, client
        client.close()
    finally:
        stop(procs)


def start(*cmd):
    return subprocess.Popen(list(cmd), cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def wait_while_rendering(render, condition, limit=300):
    """Until condition(), the render still running."""
    t0 = time.monotonic()
    while not condition():
        assert render.poll() is None and time.monotonic() - t0 < limit, render.communicate()
        time.sleep(0.05)


def cli(*args, timeout=600):
    return subprocess.run([PY, "-m", "addon.cli", *args], cwd=REPO, env=env(), capture_output=True, text=True,
                          timeout=timeout)


def metadata(path) -> dict:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return {a.name: a.value for a in inp.spec().extra_attribs}
    finally:
        inp.close()


def combined(path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    names = list(buf.spec().channelnames)
    idx = [names.index(f"ViewLayer.Combined.{c}") for c in "RGB"]
    return buf.get_pixels(oiio.FLOAT)[:, :, idx]


def cluster_render(address, samples, out):
    """`duality render` of the Cornell box on the cluster, 48x48 PT, in the background."""
    return start(PY, "-m", "addon.cli", "render", CORNELL, "--dask", address, "--integrator", "pt",
                 "--samples", str(samples), "--resolution", "48x48", "-o", str(out))


def test_a_worker_killed_mid_render_costs_its_chunk_not_the_frame(scheduler, tmp_path):
    address, workers, client = scheduler
    out = tmp_path / "out.exr"
    render = cluster_render(address, 2400, out)
    try:
        by_pid = {pid: addr for addr, pid in client.run(os.getpid).items()}
        victim = next(iter(workers))
        wait_while_rendering(render, lambda: client.processing().get(by_pid[victim]))   # it holds a chunk
        os.kill(victim, signal.SIGKILL)
        so, se = render.communicate(timeout=600)
    finally:
        stop([render])
    assert render.returncode == 0, so + se
    meta = metadata(out)
    assert meta["duality.ViewLayer.samples"] == str(48 * 48 * 2400), meta
    assert meta["duality.ViewLayer.spp"] == "2400"
    image = combined(out)
    assert np.isfinite(image).all() and image.mean() > 0
    assert workers[victim].wait(30) == -signal.SIGKILL


def test_ctrl_c_during_a_cluster_render_cancels_and_writes_nothing(scheduler, tmp_path):
    address, _, client = scheduler
    out = tmp_path / "out.exr"
    render = cluster_render(address, 100000, out)
    try:
        wait_while_rendering(render, lambda: any(client.processing().values()))
        render.send_signal(signal.SIGINT)
        so, se = render.communicate(timeout=120)
    finally:
        stop([render])
    assert render.returncode == 130, so + se
    assert se.strip().splitlines()[-1] == "duality render: interrupted", se
    assert not out.exists() and not [n for n in os.listdir(tmp_path) if ".tmp-" in n]
    # the chunks were given up, and the workers stopped rendering them (Dask does not stop a
    # running task it cancels: the chunk asks between batches)
    def executing():
        return sum(client.run(lambda dask_worker: len(dask_worker.state.executing)).values())
    t0 = time.monotonic()
    while executing() and time.monotonic() - t0 < 60:
        time.sleep(0.2)
    assert executing() == 0


def test_an_address_nobody_answers_fails_with_one_clear_line(tmp_path):
    port = free_port()
    r = cli("render", CORNELL, "--dask", f"127.0.0.1:{port}", "-o", str(tmp_path / "o.exr"), timeout=120)
    assert_clean_failure(r, 1, f"tcp://127.0.0.1:{port}", "no Dask scheduler answers")
    assert not (tmp_path / "o.exr").exists()


def test_a_malformed_address_is_a_usage_error(tmp_path):
    r = cli("render", CORNELL, "--dask", "local:zero", "-o", str(tmp_path / "o.exr"))
    assert_clean_failure(r, 2, "local:N")


ANIMATED = """
import bpy, sys
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
import addon; addon.register()
bpy.context.scene.duality.use_animated_seed = True
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[2])
"""


@pytest.fixture(scope="module")
def animated(tmp_path_factory):
    """The Cornell box with Animated Seed on: each frame its own noise."""
    path = tmp_path_factory.mktemp("anim") / "animated.blend"
    r = subprocess.run([PY, "-c", ANIMATED + "import os; os._exit(0)\n", CORNELL, str(path)], cwd=REPO, env=env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and path.exists(), r.stdout + r.stderr
    return path


def test_frames_on_a_cluster_are_the_frames_rendered_one_by_one(animated, tmp_path):
    common = ("--dask", "local:2", "--integrator", "bpt", "--samples", "8", "--resolution", "24x24")
    # --workers processes: a local-only setting, which must not make the frames issued ahead
    # look like other renders
    r = cli("render", str(animated), *common, "--workers", "processes", "--frames", "1..3",
            "-o", str(tmp_path / "f_##.exr"), "--stats", str(tmp_path / "s.json"))
    assert r.returncode == 0, r.stdout + r.stderr
    files = [tmp_path / f"f_{f:02d}.exr" for f in (1, 2, 3)]
    assert all(f.exists() for f in files) and all((tmp_path / f"s{f:04d}.json").exists() for f in (1, 2, 3))
    for f in (1, 2, 3):         # issued while the frame before rendered, then taken by its render
        stats = json.loads((tmp_path / f"s{f:04d}.json").read_text())["engine_stats"]
        assert stats["issued_ahead"] is True, stats
    images = [combined(f) for f in files]
    assert not np.array_equal(images[0], images[1]), "Animated Seed: each frame its own noise"
    for f in files:
        assert metadata(f)["duality.ViewLayer.samples"] == str(24 * 24 * 8)
    # frame 2 was exported and issued while frame 1 rendered: the same as frame 2 alone
    alone = cli("render", str(animated), *common, "--frames", "2", "-o", str(tmp_path / "alone.exr"))
    assert alone.returncode == 0, alone.stdout + alone.stderr
    assert np.array_equal(combined(tmp_path / "alone0002.exr"), images[1])


def test_frames_render_here_too(tmp_path):
    r = cli("render", CORNELL, "--integrator", "pt", "--samples", "2", "--resolution", "8x8", "--frames", "4..5",
            "-o", str(tmp_path / "x.png"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(os.listdir(tmp_path)) == ["x0004.png", "x0005.png"]


FIELD = """
import bpy, sys, os
sys.path.insert(0, sys.argv[2])
import addon; addon.register()
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
scene = bpy.context.scene
scene.render.engine = "DUALITY"
scene.render.resolution_x = scene.render.resolution_y = 16
scene.render.resolution_percentage = 100
scene.duality.samples = 4
scene.duality.dask_scheduler = sys.argv[3]
bpy.ops.render.render()
import addon.engine as e
rec = e.LAST_RENDER
print("RESULT", rec["ok"], rec["error"], rec["stats"].get("parallel"), rec["stats"].get("samples"), flush=True)
os._exit(0)
"""


def test_the_add_on_renders_through_the_dask_scheduler_field(scheduler):
    address, _, _ = scheduler
    r = subprocess.run([PY, "-c", FIELD, CORNELL, REPO, address], cwd=REPO, env=env(), capture_output=True,
                       text=True, timeout=300)
    assert "RESULT True None dask 1024" in r.stdout, r.stdout + r.stderr
