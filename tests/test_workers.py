"""Worker processes (core.workers) render the same image as threads, bit for bit, and a
render goes on in threads, with a warning, when workers cannot start or die."""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest

from core import workers
from core.canonical import cornell_box
from core.prepared import PreparedScene
from core.render import Plan, RenderSettings, _Runner, render
from stat_utils import assert_identical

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
    assert_identical(a, b)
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


def test_auto_weighs_the_workers_on_a_batch_after_the_kernels_loaded(monkeypatch):
    """A thread's first batch also loads the kernels (the first render of a process: the
    better part of a second), which would make any render look long: 'auto' weighs the
    workers once, on the first batch after every thread has rendered one, counting only
    the batches still to come."""
    prep = PreparedScene(cornell_box(40, 30))
    prep.build_seconds = 0.0
    workers.shutdown()
    seen = []
    monkeypatch.setattr(_Runner, "_consider", lambda self, seconds: seen.append((self.local_done, seconds)))
    r = _render(prep, "pt", threads=2, spp=16, parallel="auto", technique_films=False)
    assert r.stats["parallel"] == "threads"
    assert len(seen) == 1 and seen[0][0] == 3, seen        # 2 threads: the third batch decides


def test_workers_started_ahead_render_a_short_render_from_its_first_batch():
    """prestart (the CLI calls it before it opens the .blend, the engine before it exports)
    starts the pool in the background; 'auto' then hands the render to it at once, even
    one too short to pay for starting workers, with the threads' image."""
    prep = PreparedScene(cornell_box(40, 30))
    prep.build_seconds = 0.0
    threads = _render(prep, "pt", threads=2, parallel="threads")
    workers.shutdown()
    short = _render(prep, "pt", threads=2, spp=2)            # two tiny batches: not worth a start
    assert short.stats["parallel"] == "threads"
    workers.prestart(2)
    assert workers.pending(2)
    deadline = time.monotonic() + 600     # a guard against a hang: a busy machine loads slowly
    while not workers.running(2) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert workers.running(2)
    workers.prestart(2)                                      # a second call starts nothing more
    pool = workers._POOL
    assert [w.warmed for w in pool.workers] == [("pt", "bpt")] * 2    # kernels loaded before ready
    ahead = _render(prep, "pt", threads=2)
    assert ahead.stats["parallel"] == "processes" and not ahead.warnings
    assert workers._POOL is pool
    _same(threads, ahead)
    workers.shutdown()                                       # a pool a render starts loads nothing ahead
    _render(prep, "pt", threads=2, parallel="processes")
    assert [w.warmed for w in workers._POOL.workers] == [()] * 2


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


def _stop_first_worker(stopped):
    """A progress callback that SIGSTOPs one worker (once), as a hung process would be."""
    def progress(p):
        pool = workers._POOL
        if not stopped and pool is not None and pool.workers:
            w = pool.workers[0]
            os.kill(w.proc.pid, signal.SIGSTOP)
            stopped.append(w)
    return progress


def test_a_stopped_worker_is_killed_and_its_batches_render_elsewhere_to_the_same_image(box, monkeypatch):
    settings = dict(integrator="bpt", spp=12, seed=3, batch_size=1200, max_length=5)
    # the workers' first BPT batches first: a worker stopped in its first batch of an
    # integrator is given FIRST_BATCH_SECONDS (its kernels may be compiling), not the stall limit
    render(box, RenderSettings(**dict(settings, spp=2), threads=2, parallel="processes"))
    monkeypatch.setattr(_Runner, "STALL_FLOOR", 1.0)
    monkeypatch.setattr(_Runner, "STALL_FACTOR", 4.0)
    stopped = []
    r = render(box, RenderSettings(**settings, threads=2, parallel="processes"), progress=_stop_first_worker(stopped))
    assert stopped
    w = stopped[0]
    try:
        assert w.proc.wait(timeout=5) == -signal.SIGKILL      # killed, not left stopped
    finally:
        if w.proc.poll() is None:
            os.kill(w.proc.pid, signal.SIGKILL)
    assert not r.cancelled and r.stats["samples"] == 12 * 40 * 30
    assert any("stopped answering" in m for m in r.warnings), r.warnings
    ref = render(box, RenderSettings(**settings, threads=1))
    assert np.array_equal(ref.image, r.image)
    again = _render(box, "pt", threads=2, parallel="processes")
    assert again.stats["parallel"] == "processes" and not again.warnings


def test_cancel_while_a_worker_is_stopped_is_answered_within_a_second(box):
    stopped = []
    stop = _stop_first_worker(stopped)
    asked = {}

    def cancel():
        if stopped and "t" not in asked:
            asked["t"] = time.perf_counter()      # the first time cancel is asked after the stop
        return "t" in asked and time.perf_counter() - asked["t"] > 0.3

    # default stall limits (seconds): the render waits on the stopped worker when cancel comes
    r = render(box, RenderSettings(integrator="pt", spp=400, seed=3, batch_size=1200, threads=2, parallel="processes"),
               progress=stop, cancel=cancel)
    answered = time.perf_counter() - asked["t"] - 0.3
    try:
        assert r.cancelled and 0 < r.spp < 400
        assert answered < 1.5, answered   # 1 s asked; headroom for a loaded machine
    finally:
        os.kill(stopped[0].proc.pid, signal.SIGKILL)
    again = _render(box, "pt", threads=2, parallel="processes")     # the pool starts afresh
    assert again.stats["parallel"] == "processes" and not again.warnings
    _same(_render(box, "pt", threads=1), again)


def test_workers_exit_quietly_when_the_parent_goes_mid_render(tmp_path):
    """A parent killed while its workers render (0.2 s after the first batch is filmed, the
    next ones take ~0.5 s each): they find the socket closed when they answer, and exit
    without a traceback (their stderr is the parent's)."""
    code = ("import os, signal, threading; from core.canonical import cornell_box; "
            "from core.render import RenderSettings, render\n"
            "def progress(p):\n"
            "    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGKILL)).start()\n"
            "render(cornell_box(64, 64), RenderSettings(spp=4096, batch_size=32768, max_length=8, "
            "parallel='processes'), progress=progress)\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    # stderr is a pipe the workers inherit: it is at its end only once they have exited
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert r.stderr == "", r.stderr


def test_the_plan_is_the_same_few_bytes_at_any_spp():
    """Batch k is computed from k: what is sent to the workers does not grow with spp."""
    small, huge = Plan(256, 4, 100), Plan(256, 2 ** 31 - 1, 100)
    assert len(pickle.dumps(small)) < 200 and len(pickle.dumps(huge)) < 200
    assert len(huge) == (2 ** 31 - 1) * 3 and huge[len(huge) - 1] == (256 * (2 ** 31 - 1) - 84, 84)
    tracemalloc.start()
    try:
        render(cornell_box(16, 16), RenderSettings(spp=10 ** 9, time_limit=0.01, batch_size=256, threads=1))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2 ** 20, peak      # the list plan took 1.3 GB here


def test_a_render_of_2_31_spp_with_a_time_limit_stops_with_a_partial_image(box):
    r = render(box, RenderSettings(integrator="pt", spp=2 ** 31 - 1, time_limit=0.2, seed=1, batch_size=2400,
                                   threads=2, parallel="processes"))
    assert not r.cancelled and 1 <= r.spp < 1000 and r.spp == int(r.spp)
    assert r.stats["samples"] == r.spp * 40 * 30
    assert np.isfinite(r.image).all() and r.image.max() > 0


def test_more_threads_than_cores_are_capped_and_the_stats_say_so(box):
    cores = os.cpu_count() or 1
    r = _render(box, "pt", threads=cores + 3, parallel="threads")
    assert r.stats["threads"] == cores and r.stats["threads_requested"] == cores + 3
    assert r.stats["threads_capped"] and r.stats["cores"] == cores
    assert not _render(box, "pt", threads=1).stats["threads_capped"]


def test_a_worker_stopped_between_renders_is_dropped_when_the_next_one_loads(box, monkeypatch):
    _render(box, "pt", threads=2, parallel="processes")          # the pool is running
    while workers._SETTLING.is_set():                              # and has answered its unload
        time.sleep(0.05)
    w = workers._POOL.workers[0]
    os.kill(w.proc.pid, signal.SIGSTOP)
    monkeypatch.setattr(_Runner, "LOAD_SECONDS", 1.0)
    try:
        r = _render(box, "pt", threads=2, parallel="processes")
        assert w.proc.wait(timeout=5) == -signal.SIGKILL
    finally:
        if w.proc.poll() is None:
            os.kill(w.proc.pid, signal.SIGKILL)
    assert r.stats["parallel"] == "processes"                     # the other worker rendered
    assert any("stopped answering" in m and "the others" in m for m in r.warnings), r.warnings
    _same(_render(box, "pt", threads=1), r)


def test_no_worker_is_handed_out_once_the_lease_ends(box):
    """release() talks to the workers alone: a batch thread that comes after settle() gives
    up (Abandoned) instead of sending on the same socket; the next lease hands them out again."""
    pool = workers.lease(1)
    try:
        assert pool.settle(1.0)
        with pytest.raises(workers.Abandoned):
            pool.run(0)
    finally:
        workers.release(pool)
    again = workers.lease(1, abort=lambda: False)
    try:
        assert again is pool and not again.closing
    finally:
        workers.release(again)


def test_a_workers_first_batch_after_a_load_may_take_the_kernels_compile_time():
    limit = workers._first_batch_limit(lambda: 5.0)
    assert limit() == workers.FIRST_BATCH_SECONDS >= 60.0
    assert workers._first_batch_limit(lambda: 600.0)() == 600.0
    assert workers._first_batch_limit(None) is None
