"""Rendering across machines with Dask (dask.distributed): the client.

A frame's render plan (core.render.Plan) is cut into chunks of consecutive batches
(core.cluster_chunks). Batch b draws from its own random streams (seed, b) whatever process
renders it, so chunk k gives the same film sums on any worker (core.cluster_worker); the
client merges the chunks' films in chunk order. The image is therefore bit for bit that of
the same chunks rendered one after another in one process (`render_serially`): the same
settings on a cluster of the same worker threads give the same image, on another count
the same up to rounding (the chunks are cut per thread), and it is a sample of the render
core.render.render makes (whose films are added batch by batch).

The client sends the core Scene once: pickled, scattered to the workers, and kept there
by its token; each worker builds its PreparedScene (its Embree scene) once per frame.
Chunks go only to workers that passed a probe (they can import the renderer, with the
client's core version) and hold the Dask resource it grants (RESOURCE, one per thread);
a worker that joins later is probed as it appears. Chunks are issued as they are needed,
a few per worker thread ahead of the merge; with a time limit, issuing stops at the
deadline and the image holds exactly the chunks that were issued, all of them finished. A
worker lost mid-chunk costs that chunk: Dask gives it to another worker. When no worker
that can render is left for WORKERS_SECONDS, the frame fails, saying so.

What a worker needs: Python >= 3.11 with the project installed from a checkout of the same
version as the client (`pip install '.[dask]'`: numpy, numba, embreex, dask.distributed; no
Blender, no bpy), and its kernels compiled once (its first chunk after an install
compiles them).

Addresses: `tcp://host:port` (or `host:port`) of a running scheduler, or `local:N`, a
LocalCluster of N single-threaded worker processes on this machine, started on first use
and kept for the process's later renders."""
from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Callable, Optional

from . import cluster_task, data_passes
from .cluster_chunks import _Merge, _check, _job_blob, _result, chunk_ranges, render_serially  # noqa: F401
from .cluster_worker import CORE, ClusterError, CoreVersionError, core_version  # noqa: F401
from .film import estimate_bytes as film_bytes
from .render import Progress, RenderResult, RenderSettings, available_memory, film_count, film_window
from .scene import Scene, SceneError, ThinLensCamera

LOCAL = "local:"
RESOURCE = cluster_task.RESOURCE
CONNECT_SECONDS = 5.0         # for a scheduler to answer
WORKERS_SECONDS = 10.0        # for a cluster to have a worker that can render
START_SECONDS = 120.0         # for a local cluster's workers to start (Python, the imports; two busy cores)
PROBE_SECONDS = 30.0          # for the workers to answer the probe (they import the renderer)
REFRESH = 2.0                 # seconds between the looks for workers that joined or left
AHEAD = 2                     # chunks issued per worker thread beyond those running
POLL = 0.1                    # seconds between the checks of cancel while chunks render
CHUNK_SECONDS = 0.25          # at least, for a chunk of a time-limited frame
# the client's parent packages of its renderer and their folders (none for `core`): a worker
# on this machine imports the renderer under the client's own name (core.cluster_task)
PACKAGES = tuple((name, tuple(getattr(sys.modules.get(name), "__path__", ())))
                 for name in (CORE.rsplit(".", k)[0] for k in range(CORE.count("."), 0, -1)))


def parse_address(text: str) -> str:
    """The scheduler address `text` names, normalised; ValueError saying what is wrong."""
    text = str(text).strip()
    if text.startswith(LOCAL):
        n = text[len(LOCAL):]
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"a local cluster is local:N with N >= 1 worker processes, got {text!r}")
        return f"{LOCAL}{int(n)}"
    if "://" not in text:
        text = "tcp://" + text
    rest = text.split("://", 1)[1]
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"a Dask scheduler address is tcp://HOST:PORT or local:N, got {text!r}")
    return text


def _distributed():
    try:
        import distributed
    except ImportError as e:
        raise ClusterError(f"rendering on a Dask cluster needs the 'distributed' package ({e}); install the "
                           "project with its 'dask' extra, from its checkout: pip install '.[dask]'") from None
    return distributed


class _ByValue:
    """A function of core.cluster_task that travels as its code: it unpickles, on the
    scheduler and the workers, by cloudpickle.loads (which they all have) into the function,
    so nothing there imports the client's package (Dask pickles a task by reference otherwise)."""

    def __init__(self, fn):
        import cloudpickle          # a dependency of distributed
        cloudpickle.register_pickle_by_value(cluster_task)
        try:
            self.blob = cloudpickle.dumps(fn)
        finally:
            cloudpickle.unregister_pickle_by_value(cluster_task)
        self.fn = fn
        self.__name__ = fn.__name__

    def __call__(self, *args, **kwargs):
        return self.fn(*args, **kwargs)

    def __reduce__(self):
        import cloudpickle
        return cloudpickle.loads, (self.blob,)


class _LocalCluster:
    """A scheduler in this process and N single-threaded Dask workers, each a Python of its
    own started as core.workers starts its workers (this interpreter with its own standard
    library and this process's packages: inside Blender, multiprocessing's children would
    get Blender's standard library, which another build of Python cannot load). The workers
    leave their session (Ctrl-C is this process's to answer) and stop when the scheduler
    has been gone for DEATH_SECONDS."""

    DEATH_SECONDS = 20

    def __init__(self, distributed, n: int):
        from . import workers
        self.scheduler = distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None,
                                                  silence_logs=40)
        # Dask's profiler samples every worker thread's stack 100 times a second, holding the
        # GIL the chunk needs: a render runs ~7% faster without it
        env = dict(os.environ, DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED="False")
        self.procs = []
        for k in range(n):
            argv = [self.scheduler.scheduler_address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                    "--name", f"duality-local-{k}", "--death-timeout", str(self.DEATH_SECONDS)]
            # cwd "/": a `core` in this process's folder must not shadow the renderer it was given
            proc = subprocess.Popen([sys.executable, "-S", "-c", workers._BOOT], stdin=subprocess.PIPE, env=env,
                                    cwd="/", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                    start_new_session=True)
            proc.stdin.write(workers.boot("cluster_worker", "run_dask_worker", argv))
            proc.stdin.close()
            self.procs.append(proc)

    @property
    def scheduler_address(self) -> str:
        return self.scheduler.scheduler_address

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
        self.scheduler.close()


class Cluster:
    """A client of a Dask scheduler, or of a LocalCluster this process started; which of
    its workers can render (`refresh`)."""

    def __init__(self, address: str):
        distributed = _distributed()
        self.address = parse_address(address)
        self.local = None
        self.probe, self.grant, self.chunk = (_ByValue(cluster_task.probe), _ByValue(cluster_task.grant),
                                              _ByValue(cluster_task.chunk))
        self.good = {}              # worker address -> threads, probed and granted the resource
        self.bad = {}               # worker address -> why it renders nothing
        try:
            if self.address.startswith(LOCAL):
                self.local = _LocalCluster(distributed, int(self.address[len(LOCAL):]))
                self.client = distributed.Client(self.local.scheduler_address, set_as_default=False)
            else:
                self.client = distributed.Client(self.address, timeout=CONNECT_SECONDS, set_as_default=False)
        except (OSError, TimeoutError) as e:
            self.close()
            raise ClusterError(f"no Dask scheduler answers at {self.address} within {CONNECT_SECONDS:g} s ({e})") from None

    @property
    def alive(self) -> bool:
        return getattr(self, "client", None) is not None and self.client.status == "running"

    def close(self) -> None:
        for part in (getattr(self, "client", None), self.local):
            if part is not None:
                try:
                    part.close()
                except Exception:       # noqa: BLE001 - already gone
                    pass

    def wait_for_workers(self) -> None:
        """At least one worker (all of a local cluster's, which are on their way), within
        WORKERS_SECONDS (a local cluster's workers: START_SECONDS)."""
        n = len(self.local.procs) if self.local is not None else 1
        limit = START_SECONDS if self.local is not None else WORKERS_SECONDS
        try:
            self.client.wait_for_workers(n, timeout=limit)
        except (TimeoutError, OSError):
            raise ClusterError(f"the Dask scheduler at {self.address} has no worker "
                               f"(fewer than {n} joined within {limit:g} s)") from None

    def refresh(self) -> list:
        """Probe the workers not seen before, grant the resource to those that can render;
        forget the ones that left. Returns a warning for each new one that cannot."""
        threads = self.client.nthreads()
        for known in (self.good, self.bad):     # a worker back at an address is probed again
            for gone in set(known) - set(threads):
                del known[gone]
        new = sorted(set(threads) - set(self.good) - set(self.bad))
        if not new:
            return []
        warnings = []
        for worker, answer in self._run(self.probe, new, CORE, PACKAGES).items():
            problem = self._problem(answer)
            if problem is None:
                self.good[worker] = threads[worker]
            else:
                self.bad[worker] = problem
                warnings.append(f"Dask worker {worker} {problem}; it renders nothing")
        for worker, answer in self._run(self.grant, [w for w in new if w in self.good]).items():
            if isinstance(answer, BaseException):
                self.bad[worker] = f"took no resource ({type(answer).__name__}: {answer})"
                self.good.pop(worker, None)
        return warnings

    def _run(self, fn, workers, *args) -> dict:
        """fn(*args) on each of `workers`, {worker: answer or exception}, within PROBE_SECONDS."""
        if not workers:
            return {}
        try:
            return self.client.sync(self.client._run, fn, *args, workers=workers, wait=True, nanny=False,
                                    on_error="return", callback_timeout=PROBE_SECONDS)
        except (TimeoutError, OSError) as e:
            raise ClusterError(f"the Dask workers at {self.address} did not answer within "
                               f"{PROBE_SECONDS:g} s ({type(e).__name__}: {e})") from None

    @staticmethod
    def _problem(answer):
        if isinstance(answer, BaseException):
            return f"failed the probe ({type(answer).__name__}: {answer})"
        status, what = answer
        if status != "ok":
            return what
        if what != core_version():
            return (f"has Duality core {what}, this client {core_version()} (install the same version "
                    "of the project there)")
        return None

    def usable_workers(self):
        """({worker address: threads} that render, [a warning naming each other worker, every
        render]); ClusterError when there is none."""
        self.wait_for_workers()
        self.refresh()
        warnings = [f"Dask worker {w} {p}; it renders nothing" for w, p in sorted(self.bad.items())]
        if not self.good:
            why = "; ".join(f"{w} {p}" for w, p in sorted(self.bad.items()))
            raise ClusterError(f"no worker of the Dask scheduler at {self.address} can render: {why}")
        return dict(self.good), warnings


_CLUSTERS: dict = {}
_CLUSTERS_LOCK = threading.Lock()


def connect(address: str) -> Cluster:
    """The cluster at `address`, connected once per process (later renders reuse it)."""
    address = parse_address(address)
    with _CLUSTERS_LOCK:
        cluster = _CLUSTERS.get(address)
        if cluster is None or not cluster.alive:
            cluster = _CLUSTERS[address] = Cluster(address)
            # at exit, before distributed's own handlers (registered earlier, run later): a
            # client whose scheduler they stopped first spends 30 s trying to reconnect
            atexit.unregister(disconnect)
            atexit.register(disconnect)
        return cluster


def disconnect() -> None:
    """Close every client and stop the local clusters this process started."""
    with _CLUSTERS_LOCK:
        clusters = list(_CLUSTERS.values())
        _CLUSTERS.clear()
    for c in clusters:
        c.close()


_ORDER = iter(range(1 << 62))               # submission order: earlier frames' chunks run first


def _window(settings: RenderSettings, slots: int, width: int, height: int, lens: bool) -> int:
    """Chunks a frame may have out beyond the merge: a few per worker thread (one with a
    time limit: the deadline then stops the image near it), fewer where the films they
    return would not fit in memory (each is a whole film, held until its turn to merge)."""
    want = slots * (1 if settings.time_limit else 1 + AHEAD)
    channels = sum(data_passes.CHANNELS[n] for n in settings.data_names())
    one = film_bytes(width, height, film_count(settings, lens), bool(settings.alpha), channels)
    free = available_memory()
    if free is None:
        return want
    return max(1, min(want, int(free // max(one, 1)) - 2))


@dataclass
class Job:
    """One frame on a cluster: its scene scattered, its first chunks issued. `collect`
    issues the rest as chunks finish and merges them into the frame's RenderResult."""
    cluster: Cluster
    scene: Scene
    settings: RenderSettings
    chunks: Optional[int] = None            # chunks of the frame (default: CHUNKS_PER_SLOT per worker thread)
    warnings: list = field(default_factory=list)

    def __post_init__(self):
        self.plan = _check(self.scene, self.settings)
        self.workers, found = self.cluster.usable_workers()
        self.warnings.extend(found)
        self.slots = sum(self.workers.values())
        self._cut_plan()
        cam = self.scene.camera
        x0, y0, x1, y1 = film_window(cam)
        self.window = _window(self.settings, self.slots, x1 - x0, y1 - y0, isinstance(cam, ThinLensCamera))
        self.token = uuid.uuid4().hex
        self.priority = -next(_ORDER)
        self.scene_future = self.cluster.client.scatter(
            pickle.dumps(self.scene, protocol=pickle.HIGHEST_PROTOCOL), workers=list(self.workers), broadcast=True, hash=False)
        self.job_blob = _job_blob(self.settings, self.plan)
        self.pending = {}                   # chunk -> future
        self.finished = threading.Event()   # set as a chunk's future finishes
        self.issued = self.merged = 0
        self.t0 = self.t_turn = time.perf_counter()
        self._issue()

    def _cut_plan(self) -> None:
        # a time-limited frame's chunks are cut as they are issued (see _next_range): the
        # deadline can stop only what has not been issued
        limited = bool(self.settings.time_limit) and not self.chunks
        self.ranges = [] if limited else chunk_ranges(self.plan, self.slots, bool(self.settings.time_limit), self.chunks)
        self.unit = self.plan.chunks or 1       # batches per pass (or 1: batches of whole passes)
        self.size = 1 if limited else 0         # passes in the next chunk of a time-limited frame
        self.cut = 0                            # batches cut into chunks so far

    def _finished(self, _future) -> None:
        self.finished.set()

    def _next_range(self):
        """The batches of the next chunk, or None when all are issued."""
        if not self.size:
            return self.ranges[self.issued] if self.issued < len(self.ranges) else None
        if self.cut >= len(self.plan):
            return None
        a = self.cut
        self.cut = min(len(self.plan), a + self.size * self.unit)
        self.ranges.append((a, self.cut))
        return a, self.cut

    def _learn(self, k: int, seconds: float) -> None:
        """A time-limited frame's chunks last about a tenth of the limit (at least CHUNK_SECONDS):
        short enough that the deadline stops the image near it, long enough to be worth a task."""
        if self.size:
            a, b = self.ranges[k]
            per_pass = seconds / max(1.0, (b - a) / self.unit)
            self.size = max(1, int(max(CHUNK_SECONDS, self.settings.time_limit / 10) / max(per_pass, 1e-6)))

    def _issue(self) -> None:
        """Issue chunks while fewer than `window` are out beyond the merge."""
        while self.issued - self.merged < self.window:
            r = self._next_range()
            if r is None:
                return
            k = self.issued
            a, b = r
            self.pending[k] = self.cluster.client.submit(
                self.cluster.chunk, CORE, PACKAGES, core_version(), self.token, self.scene_future, self.job_blob,
                k, a, b, key=f"duality-chunk-{self.token}-{k}", pure=False, priority=self.priority,
                resources={RESOURCE: 1})
            self.pending[k].add_done_callback(self._finished)
            self.issued += 1

    def _deadline_passed(self) -> bool:
        """The time limit counts from the frame's turn (`collect`): a frame issued ahead
        only had its first chunks run before it."""
        limit = self.settings.time_limit
        return bool(limit) and time.perf_counter() - self.t_turn >= limit

    def cancel(self) -> None:
        futures = list(self.pending.values()) + [self.scene_future]
        self.pending.clear()
        try:
            self.cluster.client.cancel(futures)
        except Exception:               # noqa: BLE001 - the scheduler is gone: nothing runs
            pass

    def collect(self, progress: Optional[Callable[[Progress], None]] = None,
                cancel: Optional[Callable[[], bool]] = None) -> RenderResult:
        """Issue and merge the frame's chunks until all are in, the deadline, or cancel.
        The frame's time (stats, progress, the deadline) counts from here."""
        merge = _Merge()
        cancelled = False
        self.t_turn = time.perf_counter()
        self.watch = _Watch(self.cluster)
        try:
            while self.pending:
                if cancel is not None and cancel():
                    cancelled = True
                    break
                for k in self._wait():
                    result = self._result(k)
                    self._learn(k, result["seconds"])
                    if merge.add(result) and progress is not None:
                        self._progress(merge, progress)
                self.merged = merge.next
                self.warnings.extend(self.watch.look())
                if not self._deadline_passed():
                    self._issue()
        except BaseException:
            self.cancel()
            raise
        self.cancel()                   # the chunks not needed, and the scene in the workers' memory
        wall = time.perf_counter() - self.t_turn
        out = _result(merge, self.settings, self.scene, wall, self.slots, merge.workers(), cancelled)
        out.stats["issued_ahead_seconds"] = self.t_turn - self.t0
        out.warnings[:0] = [w for w in self.warnings if w not in out.warnings]
        return out

    def _wait(self) -> list:
        """The chunks that finished, waiting at most POLL seconds for one (woken by the
        futures' callbacks: no polling, which would take a core from the workers here)."""
        done = [k for k, f in self.pending.items() if f.done()]
        if not done:
            self.finished.wait(POLL)
            self.finished.clear()
            done = [k for k, f in self.pending.items() if f.done()]
        return done

    def _result(self, k: int) -> dict:
        future = self.pending.pop(k)
        try:
            out = future.result()
        except Exception as e:          # noqa: BLE001 - a chunk Dask could not run ends the frame
            if "cancelled" in type(e).__name__.lower():     # not by us: its input is gone
                raise ClusterError(f"chunk {k} was lost: every worker that held the frame's scene left the "
                                   f"Dask scheduler at {self.cluster.address} ({e})") from None
            raise ClusterError(f"chunk {k} failed on the cluster at "
                               f"{self.cluster.address}: {type(e).__name__}: {e}") from None
        if out["error"] is not None:
            raise (SceneError if out["scene_error"] else ClusterError)(out["error"])
        return out

    def _progress(self, merge: _Merge, progress) -> None:
        film = merge.film
        rays, embree = merge.traced()
        progress(Progress(film.samples, self.plan.total, film.samples / self.plan.n_pix,
                          time.perf_counter() - self.t_turn, film, sum(rays.values()), embree))


class _Watch:
    """Every REFRESH seconds while a frame renders: probe the workers that joined, and end
    the frame when no worker that can render has been there for WORKERS_SECONDS (its chunks
    would wait for one for ever)."""

    def __init__(self, cluster: Cluster):
        self.cluster = cluster
        self.last = time.perf_counter()
        self.alone_since = None

    def look(self) -> list:
        now = time.perf_counter()
        if now - self.last < REFRESH:
            return []
        self.last = now
        warnings = self.cluster.refresh()
        if self.cluster.good:
            self.alone_since = None
        elif self.alone_since is None:
            self.alone_since = now
        elif now - self.alone_since >= WORKERS_SECONDS:
            raise ClusterError(f"every worker that could render left the Dask scheduler at {self.cluster.address} "
                               f"(none for {WORKERS_SECONDS:g} s): the frame's chunks cannot be rendered")
        return warnings


def render(scene: Scene, settings: Optional[RenderSettings], address: str,
           progress: Optional[Callable[[Progress], None]] = None,
           cancel: Optional[Callable[[], bool]] = None) -> RenderResult:
    """core.render.render's counterpart on the Dask cluster at `address`: the same
    settings, progress and cancel, the same RenderResult (stats["parallel"] == "dask")."""
    settings = settings or RenderSettings()
    return Job(connect(address), scene, settings).collect(progress, cancel)
