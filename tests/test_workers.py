"""Worker processes (core.workers) render the same image as threads, bit for bit, and a
render goes on in threads, with a warning, when workers cannot start or die."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from core import workers
from core.canonical import cornell_box
from core.prepared import PreparedScene
from core.render import RenderSettings, render

pytestmark = pytest.mark.skipif(not workers.available(), reason="worker processes need POSIX")


@pytest.fixture(scope="module")
def box():
    return PreparedScene(cornell_box(40, 30))


def _render(scene, integrator, **kw):
    # 4 passes of 1200 pixels in batches of 1200: several batches per worker
    base = dict(integrator=integrator, spp=4, seed=7, batch_size=1200, max_length=5,
                technique_films=True, technique_max_length=3, alpha=True)
    base.update(kw)
    return render(scene, RenderSettings(**base))


def _same(a, b):
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.alpha, b.alpha)
    assert a.techniques.keys() == b.techniques.keys() and a.unweighted.keys() == b.unweighted.keys()
    for st in a.techniques:
        assert np.array_equal(a.techniques[st], b.techniques[st]), st
    for st in a.unweighted:
        assert np.array_equal(a.unweighted[st], b.unweighted[st]), st
    for k in ("camera_rays", "light_rays", "shadow_rays", "samples"):
        assert a.stats[k] == b.stats[k], k


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_processes_render_the_threads_image_bit_for_bit(box, integrator):
    one = _render(box, integrator, threads=1)
    threads = _render(box, integrator, threads=2, parallel="threads")
    procs = _render(box, integrator, threads=2, parallel="processes")
    auto = _render(box, integrator, threads=2, parallel="auto")   # hands over from threads to processes
    assert one.stats["parallel"] == threads.stats["parallel"] == "threads"
    assert procs.stats["parallel"] == "processes", procs.warnings
    assert not procs.warnings and not auto.warnings
    assert procs.stats["embree_seconds"] > 0
    for r in (threads, procs, auto):
        _same(one, r)


def test_workers_that_cannot_start_leave_the_render_to_threads(box, monkeypatch):
    workers.shutdown()
    monkeypatch.setattr(workers.sys, "executable", "/nonexistent/python3")
    r = _render(box, "pt", threads=2, parallel="processes")
    monkeypatch.undo()
    assert r.stats["parallel"] == "threads"
    assert any("render workers" in w and "cannot start" in w for w in r.warnings), r.warnings
    _same(_render(box, "pt", threads=1), r)


def test_a_worker_that_dies_mid_render_leaves_the_rest_to_threads(box):
    killed = []

    def kill_one(p):
        pool = workers._POOL
        if not killed and pool is not None and pool.workers:
            pool.workers[0].proc.kill()
            killed.append(True)

    # enough batches that many are still to come when the first one is filmed (at most
    # threads + 1 run ahead), however fast each renders: the dead worker is asked again
    r = render(box, RenderSettings(integrator="bpt", spp=16, seed=7, batch_size=1200, max_length=5,
                                   threads=2, parallel="processes"), progress=kill_one)
    assert killed
    assert not r.cancelled and r.spp == 16
    assert any("exited" in w for w in r.warnings), r.warnings
    ref = render(box, RenderSettings(integrator="bpt", spp=16, seed=7, batch_size=1200, max_length=5, threads=1))
    assert np.array_equal(ref.image, r.image)
    # the next render starts new workers
    again = _render(box, "pt", threads=2, parallel="processes")
    assert again.stats["parallel"] == "processes" and not again.warnings


def test_an_error_in_a_worker_is_raised_in_the_parent(box):
    """An exception in a worker reaches the caller as itself (here: a batch the plan does not
    have), and the worker goes on serving."""
    settings = RenderSettings(integrator="pt", spp=1)
    pool = workers.lease(2)
    try:
        pool.load(box.scene, settings, [(0, 100)], ((), ()))
        with pytest.raises(IndexError):
            pool.run(5)
        sums, rays, seconds = pool.run(0)
        assert sums.samples == 100 and rays["camera"] >= 100   # primary rays and their bounces
    finally:
        workers.release(pool)


def test_workers_start_where_the_core_comes_from_an_editable_install(tmp_path):
    """A Python started elsewhere (the `duality` console script, or Blender) may import the
    core through the editable install's path hook, which a worker (started without site)
    lacks: the worker must still find it."""
    code = ("import core, sys; from core.canonical import cornell_box; "
            "from core.render import RenderSettings, render; "
            "r = render(cornell_box(16, 16), RenderSettings(spp=8, batch_size=512, parallel='processes')); "
            "print('PARALLEL', r.stats['parallel'], r.warnings)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if subprocess.run([sys.executable, "-c", "import core"], cwd=str(tmp_path), env=env).returncode:
        pytest.skip("the project is not installed in this Python (pip install -e .)")
    r = subprocess.run([sys.executable, "-c", code], cwd=str(tmp_path), env=env, capture_output=True,
                       text=True, timeout=120)
    assert "PARALLEL processes []" in r.stdout, r.stdout + r.stderr


def test_cancel_with_workers_stops_at_the_next_batch_and_the_workers_serve_the_next_render(box):
    seen = []
    r = render(box, RenderSettings(integrator="pt", spp=64, seed=7, batch_size=1200, threads=2,
                                   parallel="processes"),
               progress=lambda p: seen.append(p.samples_done), cancel=lambda: len(seen) >= 2)
    assert r.cancelled and r.stats["parallel"] == "processes"
    assert len(seen) == 2 and r.spp == 2 * 1200 / (40 * 30)        # two batches, none after
    again = _render(box, "pt", threads=2, parallel="processes")
    assert again.stats["parallel"] == "processes" and not again.warnings
    _same(_render(box, "pt", threads=1), again)


def test_auto_keeps_a_short_render_of_a_costly_scene_in_threads():
    """'auto' starts workers only when the rest of the render outweighs their start-up and
    scene build (a big scene's short render is faster in threads); otherwise they take over."""
    prep = PreparedScene(cornell_box(40, 30))
    prep.build_seconds = 1e6                   # as if the scene took ages to build
    r = _render(prep, "pt", threads=2, parallel="auto")
    assert r.stats["parallel"] == "threads" and not r.warnings
    prep.build_seconds = 0.0
    _render(prep, "pt", threads=2, parallel="processes")     # a pool is running: no start-up to pay
    r2 = render(prep, RenderSettings(integrator="pt", spp=32, seed=7, batch_size=1200, threads=2, parallel="auto"))
    assert r2.stats["parallel"] == "processes", r2.warnings


def test_duality_parallel_overrides_auto_and_says_what_is_wrong(box, monkeypatch):
    monkeypatch.setenv("DUALITY_PARALLEL", "threads")
    r = _render(box, "pt", threads=2, spp=32)
    assert r.stats["parallel"] == "threads"
    monkeypatch.setenv("DUALITY_PARALLEL", "processes")
    assert _render(box, "pt", threads=2, spp=2).stats["parallel"] == "processes"
    assert _render(box, "pt", threads=2, spp=2, parallel="threads").stats["parallel"] == "threads"  # explicit wins
    monkeypatch.setenv("DUALITY_PARALLEL", "fibres")
    from core.scene import SceneError
    with pytest.raises(SceneError, match="DUALITY_PARALLEL"):
        _render(box, "pt", threads=2)
