"""Rendering on a Dask cluster (core.cluster): the merged chunks are the serial render's bit
for bit and a sample of the local render's; chunks cover the plan once; a time limit stops
issuing at a pass boundary; workers that cannot render are named and given nothing."""
from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from core import cluster, cluster_chunks, cluster_worker
from core.canonical import cornell_box
from core.render import Plan, RenderSettings, render
from dask_processes import start_cluster, stop
from stat_utils import assert_agree, assert_identical

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def local():
    """A cluster of two single-threaded worker processes, for the file."""
    c = cluster.connect("local:2")
    yield c
    cluster.disconnect()


def box(size=24):
    return cornell_box(size, size)


def settings(**kw):
    kw.setdefault("batch_size", 1 << 10)
    return RenderSettings(**kw)


def assert_same(a, b):
    assert a.spp == b.spp
    assert_identical(a, b)


def test_a_cluster_render_is_the_serial_render_of_its_chunks_bit_for_bit(local):
    s = dict(integrator="bpt", spp=6, technique_films=True, technique_max_length=3, alpha=True,
             data_passes=("depth", "normal", "position"), seed=5)
    out = cluster.Job(local, box(), settings(**s), chunks=5).collect()
    ref = cluster.render_serially(box(), settings(**s), chunks=5)
    assert out.stats["chunks"] == 5 and out.stats["parallel"] == "dask" and out.stats["workers"] == 2
    assert out.stats["samples"] == 24 * 24 * 6 and out.stats["rays"] > 0
    assert not out.cancelled
    assert_same(out, ref)
    # the one-sample passes hold each pixel's first sample, wherever its chunk ran
    here = render(box(), settings(**s))
    for name in ("depth", "position"):
        assert np.array_equal(out.data[name], here.data[name]), name
    # the chunks' order decides the sums, not which worker ran which: another run, the same
    assert_same(cluster.Job(local, box(), settings(**s), chunks=5).collect(), ref)


def test_a_cluster_render_agrees_with_a_local_render(local):
    seeds = range(8)
    on = np.stack([cluster.Job(local, box(), settings(integrator="pt", spp=4, seed=s)).collect().image
                   for s in seeds]).astype(np.float64)
    here = np.stack([render(box(), settings(integrator="pt", spp=4, seed=100 + s)).image
                     for s in seeds]).astype(np.float64)
    assert_agree(on, here, "cluster vs local PT")


@pytest.mark.parametrize("n_pix,spp,batch", [(576, 40, 1 << 10), (576, 7, 200), (100, 1, 1 << 10), (4096, 3, 1000)])
@pytest.mark.parametrize("whole", [False, True])
def test_chunks_cover_the_plan_once(n_pix, spp, batch, whole):
    plan = Plan(n_pix, spp, batch)
    for slots in (1, 2, 5):
        ranges = cluster.chunk_ranges(plan, slots, whole)
        assert ranges[0][0] == 0 and ranges[-1][1] == len(plan)
        assert all(a < b for a, b in ranges) and all(b == c for (_, b), (c, _) in zip(ranges, ranges[1:]))
        assert len(ranges) <= cluster_chunks.CHUNKS_PER_SLOT * slots
        if whole:       # each chunk ends at a pass boundary
            for a, b in ranges:
                first, count = plan[b - 1]
                assert (first + count) % n_pix == 0


def test_a_time_limit_stops_issuing_chunks_and_keeps_whole_passes(local):
    s = settings(integrator="pt", spp=20000, time_limit=1.0, batch_size=1 << 9)
    job = cluster.Job(local, box(16), s)
    out = job.collect()
    n = 16 * 16
    assert 0 < out.stats["samples"] < n * 20000
    assert out.stats["samples"] % n == 0, "the image stops at a pass boundary"
    merged = job.ranges[:out.stats["chunks"]]
    assert out.stats["samples"] == sum(job.plan[b][1] for a, z in merged for b in range(a, z))
    assert out.stats["chunks"] == job.issued == len(job.ranges)
    assert np.isfinite(out.image).all() and out.image.mean() > 0


def test_cancel_gives_up_the_chunks(local):
    s = settings(integrator="pt", spp=20000, batch_size=1 << 9)
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3
    job = cluster.Job(local, box(16), s)
    out = job.collect(cancel=cancel)
    assert out.cancelled and out.stats["samples"] < 16 * 16 * 20000
    assert job.pending == {}


def test_progress_comes_as_chunks_merge(local):
    seen = []
    cluster.Job(local, box(), settings(integrator="pt", spp=8), chunks=4).collect(progress=seen.append)
    assert len(seen) >= 1 and seen[-1].samples_done == seen[-1].samples_total == 24 * 24 * 8
    assert [p.samples_done for p in seen] == sorted(p.samples_done for p in seen)


def test_a_worker_with_other_core_sources_is_named_and_renders_nothing():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=40) as lc:
        c = cluster.Cluster(lc.scheduler_address)
        try:
            odd = sorted(c.client.nthreads())[0]
            c.client.run(lambda: setattr(__import__("core.cluster_worker").cluster_worker, "core_version",
                                         lambda: "0ther"), workers=[odd])
            out = cluster.Job(c, box(), settings(integrator="pt", spp=4)).collect()
            assert any(odd in w and "0ther" in w for w in out.warnings), out.warnings
            assert out.stats["workers"] == 1 and out.stats["samples"] == 24 * 24 * 4
            c.client.run(lambda: setattr(__import__("core.cluster_worker").cluster_worker, "core_version",
                                         lambda: "0ther"))
            with pytest.raises(cluster.ClusterError, match="can render.*0ther"):
                cluster.Job(cluster.Cluster(lc.scheduler_address), box(), settings(integrator="pt", spp=4))
        finally:
            c.close()


def test_a_chunk_for_other_core_sources_is_refused_before_it_is_read():
    # the job's bytes are no pickle: the version is checked before them
    with pytest.raises(cluster.CoreVersionError, match="0ther"):
        cluster_worker.render_chunk(cluster.CORE, "0ther", "t", b"", b"not a pickle", 0, 0, 1)


def coreless_worker(address):
    """A worker whose Python has no `core` (sys.modules[name] = None makes importing it fail)."""
    boot = "import sys; sys.modules['core'] = None; from distributed.cli.dask_worker import main; sys.exit(main())"
    return subprocess.Popen([sys.executable, "-c", boot, address, "--nthreads", "1", "--no-nanny", "--name",
                             "coreless"], cwd="/", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, PYTHONPATH=""))


@pytest.mark.parametrize("joins", ["before", "during"])
def test_a_worker_that_cannot_import_the_core_is_named_and_renders_nothing(joins):
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None, silence_logs=40) as lc:
        c = cluster.Cluster(lc.scheduler_address)
        bad = coreless_worker(lc.scheduler_address) if joins == "before" else None
        try:
            if bad is not None:
                c.client.wait_for_workers(2, timeout=60)
            # long enough for the watch to see a worker join (it looks every REFRESH s)
            job = cluster.Job(c, box(), settings(integrator="pt", spp=4 if bad else 3000))
            if bad is None:
                bad = coreless_worker(lc.scheduler_address)
                c.client.wait_for_workers(2, timeout=60)
            out = job.collect()
            named = [w for w in out.warnings if "cannot import the Duality core" in w]
            assert len(named) == 1 and "tcp://" in named[0], out.warnings
            assert out.stats["workers"] == 1 and out.stats["samples"] == out.stats["spp"] * 24 * 24
            assert out.stats["spp"] == (4 if joins == "before" else 3000)
        finally:
            c.close()
            bad.kill()
            bad.wait(30)


def test_a_frame_whose_workers_are_all_gone_fails_saying_so(monkeypatch):
    monkeypatch.setattr(cluster, "WORKERS_SECONDS", 1.0)
    monkeypatch.setattr(cluster, "REFRESH", 0.2)
    address, procs = start_cluster(1)
    c = cluster.Cluster(address)
    try:
        job = cluster.Job(c, box(), settings(integrator="pt", spp=100000))
        procs[1].kill()
        with pytest.raises(cluster.ClusterError, match="left the Dask scheduler"):
            job.collect()
        assert job.pending == {}
    finally:
        c.close()
        stop(procs)


def test_an_address_nobody_answers_is_a_clear_error():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]           # nothing listens once it is closed
    with pytest.raises(cluster.ClusterError, match=f"no Dask scheduler answers at tcp://127.0.0.1:{port}"):
        cluster.connect(f"127.0.0.1:{port}")


@pytest.mark.parametrize("text", ["", "local:0", "local:x", "tcp://host", "host:99999", "tcp://:8786"])
def test_bad_addresses_say_what_an_address_is(text):
    with pytest.raises(ValueError, match="tcp://HOST:PORT|local:N"):
        cluster.parse_address(text)


def test_a_client_holding_the_core_under_another_name_renders(tmp_path):
    """The add-on vendors the renderer as `<add-on>.core`: what it sends must read back on a
    worker that has it as `core`, and what the worker sends back must read on the client."""
    pkg = tmp_path / "vendor_addon"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    os.symlink(os.path.join(REPO, "core"), pkg / "core")
    script = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import vendor_addon.core.cluster as c\n"
        "from vendor_addon.core.canonical import cornell_box\n"
        "from vendor_addon.core.render import RenderSettings\n"
        "# as on another machine: the client's files are not where the worker looks\n"
        "c.PACKAGES = (('vendor_addon', ('/nonexistent/vendor_addon',)),)\n"
        "if __name__ == '__main__':\n"
        "    out = c.render(cornell_box(16, 16), RenderSettings(integrator='pt', spp=2, batch_size=256), sys.argv[2])\n"
        "    assert 'core' not in sys.modules, 'the client imported a top-level core'\n"
        "    print('SAMPLES', out.stats['samples'], out.image.mean() > 0)\n"
        "    c.disconnect()\n")
    # the scheduler and the worker run elsewhere, with only `core`: nothing there can import vendor_addon
    address, procs = start_cluster(1)
    try:
        r = subprocess.run([sys.executable, "-c", script, str(tmp_path), address], cwd=str(tmp_path),
                           capture_output=True, text=True, timeout=300, env=dict(os.environ, PYTHONPATH=""))
    finally:
        stop(procs)
    assert r.returncode == 0 and "SAMPLES 512 True" in r.stdout, r.stdout + r.stderr


def test_chunks_merge_in_their_order_whatever_order_they_come_back_in():
    s = settings(integrator="bpt", spp=12, technique_films=True, technique_max_length=2)
    scene = box()
    plan = cluster_chunks._check(scene, s)
    blob, job = cluster_worker.pickle.dumps(scene), cluster_chunks._job_blob(s, plan)
    results = [cluster_worker.render_chunk(cluster.CORE, cluster.core_version(), "order", blob, job, k, a, b)
               for k, (a, b) in enumerate(cluster.chunk_ranges(plan, 1, False, chunks=6))]
    cluster_worker._PREPARED.pop("order", None)
    in_order, shuffled = cluster_chunks._Merge(), cluster_chunks._Merge()
    for r in results:
        in_order.add(copy.deepcopy(r))
    for r in results[::-1]:
        shuffled.add(copy.deepcopy(r))
    assert shuffled.next == in_order.next == 6
    assert np.array_equal(in_order.film.combined, shuffled.film.combined)
    for st in in_order.film.weighted:
        assert np.array_equal(in_order.film.weighted[st], shuffled.film.weighted[st])
