"""Rendering across machines with Dask (dask.distributed).

A frame's render plan (core.render.Plan) is cut into chunks, runs of consecutive batches.
Batch b draws from its own random streams (seed, b) whatever process renders it, so chunk k
gives the same film sums on any worker; the client merges the chunks' films in chunk order.
The image is therefore bit for bit that of the same chunks rendered one after another in one
process (`render_serially`), and a sample of the same render as core.render.render gives
(its films are added batch by batch, these chunk by chunk: the float64 sums differ in their
last bits).

The client sends the core Scene once: pickled, scattered to every worker, and kept there by
its token; each worker builds its PreparedScene (its Embree scene) once per frame. Chunks
are issued as they are needed, a few per worker thread ahead; with a time limit, issuing
stops at the deadline and the image holds exactly the chunks that were issued, all of them
finished. A worker killed mid-chunk costs that chunk: Dask gives it to another worker.

What a worker needs: Python >= 3.11 with the project installed, `pip install
'duality[dask]'` (numpy, numba, embreex, dask.distributed; no Blender, no bpy), the same
core sources as the client (`core_version`: a worker with other sources refuses, naming
both), and its kernels compiled once (the first chunk after an install compiles them).

Addresses: `tcp://host:port` (or `host:port`) of a running scheduler, or `local:N`, a
LocalCluster of N single-threaded worker processes on this machine, started on first use
and kept for the process's later renders."""
from __future__ import annotations

import atexit
import functools
import hashlib
import importlib
import importlib.abc
import importlib.machinery
import os
import pickle
import sys
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Callable, Optional


from . import cluster_task
from .film import Film
from .render import (Plan, Progress, RenderResult, RenderSettings, _check_film_memory, check_denoiser,
                     finished_result, render_batch_sums, technique_list)
from .scene import Scene, SceneError

CORE = __name__.rpartition(".")[0]      # this renderer's package: "core", or an add-on's "<add-on>.core"
LOCAL = "local:"
CONNECT_SECONDS = 5.0         # for a scheduler to answer
WORKERS_SECONDS = 10.0        # for a scheduler that answered to have a worker
CHUNKS_PER_SLOT = 3           # chunks per worker thread in a frame: few enough that each
                              # film's transfer is small beside its render, enough to balance
AHEAD = 2                     # chunks issued per worker thread beyond those running
RETRIES = 2                   # re-runs of a chunk that raised on a worker (a lost worker is Dask's)
POLL = 0.1                    # seconds between the checks of cancel while chunks render
CHUNK_SECONDS = 0.25          # at least, for a chunk of a time-limited frame
KEEP = 3                      # PreparedScenes a worker keeps (the frame, and frames ahead)


class ClusterError(SceneError):
    """The cluster cannot render: no answer, no usable worker, a chunk that failed."""


class CoreVersionError(ClusterError):
    """A worker holds other core sources than the client."""


@functools.lru_cache(maxsize=None)
def core_version() -> str:
    """A stamp of this core's sources: client and workers must render with the same code."""
    root = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for folder, dirs, files in sorted(os.walk(root)):
        dirs.sort()
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(folder, name)
            with open(path, "rb") as f:
                h.update(os.path.relpath(path, root).encode() + b"\0" + f.read())
    return h.hexdigest()[:16]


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


# --------------------------------------------------------------------------- worker side

_PREPARED: "OrderedDict[str, object]" = OrderedDict()
_PREPARED_LOCK = threading.Lock()


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports of the client's package name (`<add-on>.core.*`) give this worker's `core.*`,
    so that what the client pickled reads back here; the packages above it are empty."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def _ours(self, name: str) -> bool:
        return name == self.prefix or name.startswith(self.prefix + ".")

    def find_spec(self, name, path=None, target=None):
        if self._ours(name):
            return importlib.machinery.ModuleSpec(name, self)
        if self.prefix.startswith(name + "."):
            spec = importlib.machinery.ModuleSpec(name, self, is_package=True)
            spec.submodule_search_locations = []
            return spec
        return None

    def create_module(self, spec):
        if self._ours(spec.name):
            return importlib.import_module(CORE + spec.name[len(self.prefix):])
        return None

    def exec_module(self, module):
        pass


def _alias(prefix: str) -> None:
    if prefix == CORE or any(isinstance(f, _Alias) and f.prefix == prefix for f in sys.meta_path):
        return
    sys.meta_path.insert(0, _Alias(prefix))


def _prepared(prefix: str, token: str, scene_blob: bytes):
    """The PreparedScene of the scene `token` names, built once per worker process."""
    from .prepared import PreparedScene
    with _PREPARED_LOCK:            # the worker's threads build a scene once, not once each
        prep = _PREPARED.get(token)
        if prep is None:
            _alias(prefix)
            prep = PreparedScene(pickle.loads(scene_blob))
            _PREPARED[token] = prep
            while len(_PREPARED) > KEEP:
                _PREPARED.popitem(last=False)
        _PREPARED.move_to_end(token)
        return prep


def worker_name() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f"process {os.getpid()}"


_MALLOC_TUNED: list = []


def _tune_malloc() -> None:
    """Dask starts its workers with MALLOC_TRIM_THRESHOLD_ set, which also fixes glibc's
    mmap threshold at 128 KiB: every batch's arrays are then mapped and unmapped afresh, and
    a chunk renders ~20% slower. Put the threshold where glibc's own adjustment takes it
    (32 MiB), once per process, and trim above 128 MiB."""
    if _MALLOC_TUNED or "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return
    _MALLOC_TUNED.append(True)
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 32 << 20)      # M_MMAP_THRESHOLD
        libc.mallopt(-1, 128 << 20)     # M_TRIM_THRESHOLD
    except (OSError, AttributeError):   # not glibc: its allocator is its own
        pass


def _wanted() -> Callable[[], bool]:
    """Whether the task running this chunk is still wanted: Dask does not stop a running
    task it cancels, so the chunk asks between its batches (always True outside a worker)."""
    try:
        from distributed import get_worker
        worker = get_worker()
        key = worker.get_current_task()
    except (ImportError, ValueError):
        return lambda: True

    def wanted() -> bool:
        task = worker.state.tasks.get(key)
        return task is not None and task.state not in ("cancelled", "released", "forgotten")
    return wanted


def render_chunk(prefix: str, token: str, scene_blob: bytes, job_blob: bytes, index: int, first: int, stop: int) -> dict:
    """Render batches first..stop-1 of the frame into a film of their own. Returns plain
    data (the film's fields, counters), which any client reads whatever its package name."""
    _alias(prefix)
    version, settings, plan = pickle.loads(job_blob)
    if version != core_version():
        raise CoreVersionError(f"worker {worker_name()} has Duality core {core_version()}, the client "
                               f"{version}: install the same version of the project on every worker")
    _tune_malloc()
    t0 = time.perf_counter()
    prep = _prepared(prefix, token, scene_blob)
    cam = prep.camera
    if cam.n_pixels != plan.n_pix:
        raise ClusterError(f"chunk {index}: the worker's camera has {cam.n_pixels} pixels, the plan {plan.n_pix}")
    techniques = (technique_list(settings.technique_max_length, settings.integrator, getattr(cam, "hittable", False))
                  if settings.technique_films else [])
    film = Film(cam.crop_width, cam.crop_height, techniques, settings.technique_unweighted, settings.data_names())
    films = (tuple(film.weighted), tuple(film.unweighted))
    prep.emitters.sampling = settings.light_sampling
    wanted = _wanted()
    for b in range(first, stop):
        if not wanted():            # the client cancelled it: the worker is free for the next
            return {"error": "cancelled", "scene_error": False, "index": index}
        if prep.emitters.empty:     # nothing emits: black, as core.render renders it
            film.samples += plan[b][1]
        else:
            film.add(render_batch_sums(prep, settings, plan, films, b))
    return {"error": None, "index": index, "film": vars(film), "seconds": time.perf_counter() - t0,
            "counter": (worker_name(), id(prep)), "rays": dict(prep.accel.counts),
            "embree_seconds": float(prep.accel.seconds), "triangles": int(prep.n_triangles),
            "warnings": list(prep.warnings)}


# --------------------------------------------------------------------------- chunks and merging

def chunk_ranges(plan: Plan, slots: int, whole_passes: bool, chunks: Optional[int] = None) -> list:
    """The batch ranges (first, stop) of a frame's chunks: about CHUNKS_PER_SLOT per worker
    thread (or `chunks`), of whole passes where there are enough passes (always with
    `whole_passes`: a time limit then stops the image at a pass boundary)."""
    want = max(1, int(chunks) if chunks else CHUNKS_PER_SLOT * max(1, slots))
    unit = plan.chunks or 1                     # batches per pass, or 1 when batches hold whole passes
    if not whole_passes and len(plan) // unit < want:
        unit = 1
    units = -(-len(plan) // unit)
    n = min(want, units)
    bounds = [min(len(plan), (k * units // n) * unit) for k in range(n + 1)]
    return [(a, b) for a, b in zip(bounds, bounds[1:]) if b > a]


class _Merge:
    """Chunk results merged into one film in chunk order, whatever order they come back in;
    the rays and Embree seconds counted once per worker's scene (its counters are cumulative)."""

    def __init__(self):
        self.film: Optional[Film] = None
        self.waiting = {}
        self.next = 0
        self.counters = {}
        self.warnings = []
        self.triangles = 0

    def add(self, result: dict) -> bool:
        """Take one chunk's result; True when it (or the ones it released) reached the film."""
        self.waiting[result["index"]] = result
        merged = False
        while self.next in self.waiting:
            self._merge(self.waiting.pop(self.next))
            self.next += 1
            merged = True
        return merged

    def _merge(self, r: dict) -> None:
        film = Film.__new__(Film)
        film.__dict__.update(r["film"])
        if self.film is None:
            self.film = film
        else:
            self.film.merge(film)
        self.counters[r["counter"]] = (r["rays"], r["embree_seconds"])
        self.triangles = r["triangles"]
        for w in r["warnings"]:
            if w not in self.warnings:
                self.warnings.append(w)

    def traced(self):
        """(rays by kind, Embree seconds) over the chunks merged."""
        rays = {}
        for counts, _ in self.counters.values():
            for k, n in counts.items():
                rays[k] = rays.get(k, 0) + n
        return rays, sum(s for _, s in self.counters.values())


def _job_blob(settings: RenderSettings, plan: Plan) -> bytes:
    return pickle.dumps((core_version(), settings, plan), protocol=pickle.HIGHEST_PROTOCOL)


def _check(scene: Scene, settings: RenderSettings) -> Plan:
    """The render's plan, after the checks core.render makes before it builds anything."""
    settings.validate()
    if settings.denoise:
        check_denoiser()
    scene.validate()
    _check_film_memory(settings, scene.camera)
    cam = scene.camera
    x0, y0, x1, y1 = cam.crop if cam.crop is not None else (0, 0, cam.width, cam.height)
    return Plan((int(x1) - int(x0)) * (int(y1) - int(y0)), int(settings.spp), int(settings.batch_size))


def render_serially(scene: Scene, settings: RenderSettings, slots: int = 1, chunks: Optional[int] = None) -> RenderResult:
    """The chunks a cluster of `slots` worker threads would render, rendered one after
    another in this process and merged as the cluster merges them: the same image, bit for bit."""
    plan = _check(scene, settings)
    token, blob, job = uuid.uuid4().hex, pickle.dumps(scene), _job_blob(settings, plan)
    merge = _Merge()
    t0 = time.perf_counter()
    try:
        for k, (a, b) in enumerate(chunk_ranges(plan, slots, bool(settings.time_limit), chunks)):
            merge.add(render_chunk(CORE, token, blob, job, k, a, b))
    finally:
        _PREPARED.pop(token, None)
    return _result(merge, settings, scene, time.perf_counter() - t0, slots, 1, False)


def _result(merge: _Merge, settings, scene, wall: float, slots: int, n_workers: int, cancelled: bool) -> RenderResult:
    film = merge.film
    if film is None:                        # cancelled before any chunk came back
        cam = scene.camera
        x0, y0, x1, y1 = cam.crop if cam.crop is not None else (0, 0, cam.width, cam.height)
        film = Film(int(x1) - int(x0), int(y1) - int(y0), data=settings.data_names())
    rays, embree = merge.traced()
    total = sum(rays.values())
    stats = {
        "integrator": settings.integrator, "wall_seconds": wall, "prepare_seconds": 0.0,
        "samples": film.samples, "spp": film.samples / film.n,
        "samples_per_second": film.samples / wall if wall > 0 else 0.0,
        "camera_rays": rays.get("camera", 0), "light_rays": rays.get("light", 0), "shadow_rays": rays.get("shadow", 0),
        "rays": total, "rays_per_second": total / wall if wall > 0 else 0.0,
        "embree_seconds": embree, "embree_share": embree / (wall * slots) if wall > 0 and slots else 0.0,
        "threads": slots, "parallel": "dask", "workers": n_workers, "chunks": merge.next,
        "triangles": merge.triangles, "dropped_nonfinite": film.dropped,
    }
    crop = scene.camera.crop or (0, 0, scene.camera.width, scene.camera.height)
    return finished_result(film, settings, stats, tuple(crop), cancelled, list(merge.warnings))


# --------------------------------------------------------------------------- the client

def _distributed():
    try:
        import distributed
    except ImportError as e:
        raise ClusterError(f"rendering on a Dask cluster needs the 'distributed' package ({e}); "
                           "install the project with its 'dask' extra: pip install 'duality[dask]'") from None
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

    def __call__(self, *args):
        return self.fn(*args)

    def __reduce__(self):
        import cloudpickle
        return cloudpickle.loads, (self.blob,)


class Cluster:
    """A client of a Dask scheduler, or of a LocalCluster this process started."""

    def __init__(self, address: str):
        distributed = _distributed()
        self.address = parse_address(address)
        self.local = None
        self.probe, self.chunk = _ByValue(cluster_task.probe), _ByValue(cluster_task.chunk)
        try:
            if self.address.startswith(LOCAL):
                n = int(self.address[len(LOCAL):])
                import dask
                # Dask's profiler samples every worker thread's stack 100 times a second,
                # holding the GIL the chunk needs: a render runs ~7% faster without it
                with dask.config.set({"distributed.worker.profile.enabled": False}):
                    self.local = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                          dashboard_address=None, silence_logs=40)
                self.client = distributed.Client(self.local, set_as_default=False)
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

    def usable_workers(self):
        """({worker address: threads} able to render, [warnings naming the others]);
        ClusterError when there is none."""
        try:
            self.client.wait_for_workers(1, timeout=WORKERS_SECONDS)
        except (TimeoutError, OSError):
            raise ClusterError(f"the Dask scheduler at {self.address} has no worker "
                               f"(none joined within {WORKERS_SECONDS:g} s)") from None
        threads = self.client.nthreads()
        answers = self.client.run(self.probe, on_error="return")
        good, warnings = {}, []
        for worker, answer in sorted(answers.items()):
            if isinstance(answer, BaseException):
                answer = ("error", f"{type(answer).__name__}: {answer}")
            status, what = answer
            if status == "ok" and what == core_version():
                good[worker] = threads.get(worker, 1)
            elif status == "ok":
                warnings.append(f"Dask worker {worker} has Duality core {what}, this client {core_version()}: "
                                "it renders nothing (install the same version of the project there)")
            else:
                warnings.append(f"Dask worker {worker}: {what}; it renders nothing")
        if not good:
            raise ClusterError(f"no worker of the Dask scheduler at {self.address} can render: " + "; ".join(warnings))
        return good, warnings


_CLUSTERS: dict = {}
_CLUSTERS_LOCK = threading.Lock()


def connect(address: str) -> Cluster:
    """The cluster at `address`, connected once per process (later renders reuse it)."""
    address = parse_address(address)
    with _CLUSTERS_LOCK:
        cluster = _CLUSTERS.get(address)
        if cluster is None or not cluster.alive:
            cluster = _CLUSTERS[address] = Cluster(address)
        return cluster


@atexit.register
def disconnect() -> None:
    """Close every client and stop the local clusters this process started."""
    with _CLUSTERS_LOCK:
        clusters = list(_CLUSTERS.values())
        _CLUSTERS.clear()
    for c in clusters:
        c.close()


_ORDER = iter(range(1 << 62))               # submission order: earlier frames' chunks run first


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
        self.restrict = list(self.workers) if found else None   # chunks only where they can render
        # a time-limited frame's chunks are cut as they are issued (see _next_range): the
        # deadline can stop only what has not been issued
        limited = bool(self.settings.time_limit) and not self.chunks
        self.ranges = [] if limited else chunk_ranges(self.plan, self.slots, bool(self.settings.time_limit), self.chunks)
        self.unit = self.plan.chunks or 1       # batches per pass (or 1: batches of whole passes)
        self.size = 1 if limited else 0         # passes in the next chunk of a time-limited frame
        self.cut = 0                            # batches cut into chunks so far
        self.token = uuid.uuid4().hex
        self.priority = -next(_ORDER)
        client = self.cluster.client
        self.scene_future = client.scatter(pickle.dumps(self.scene, protocol=pickle.HIGHEST_PROTOCOL),
                                           workers=list(self.workers), broadcast=True, hash=False)
        self.job_blob = _job_blob(self.settings, self.plan)
        self.pending = {}                   # chunk -> future
        self.finished = threading.Event()   # set as a chunk's future finishes
        self.issued = 0
        self.t0 = time.perf_counter()
        self._issue(self.slots * (1 + AHEAD))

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

    def _issue(self, n: int) -> None:
        while n > 0:
            r = self._next_range()
            if r is None:
                return
            k = self.issued
            a, b = r
            self.pending[k] = self.cluster.client.submit(
                self.cluster.chunk, CORE, self.token, self.scene_future, self.job_blob, k, a, b,
                key=f"duality-chunk-{self.token}-{k}", pure=False, retries=RETRIES,
                priority=self.priority, workers=self.restrict)
            self.pending[k].add_done_callback(self._finished)
            self.issued += 1
            n -= 1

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
        merge = _Merge()
        cancelled = False
        self.t_turn = time.perf_counter()
        try:
            while self.pending:
                if cancel is not None and cancel():
                    cancelled = True
                    break
                done = self._wait()
                for k in done:
                    result = self._result(k)
                    self._learn(k, result["seconds"])
                    if merge.add(result) and progress is not None:
                        self._progress(merge, progress)
                if not self._deadline_passed():
                    self._issue(len(done))
        except BaseException:
            self.cancel()
            raise
        self.cancel()                   # the chunks not needed, and the scene in the workers' memory
        wall = time.perf_counter() - self.t0
        out = _result(merge, self.settings, self.scene, wall, self.slots, len(self.workers), cancelled)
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
            raise ClusterError(f"chunk {k} failed on the cluster at "
                               f"{self.cluster.address}: {type(e).__name__}: {e}") from None
        if out["error"] is not None:
            raise (SceneError if out["scene_error"] else ClusterError)(out["error"])
        return out

    def _progress(self, merge: _Merge, progress) -> None:
        film = merge.film
        rays, embree = merge.traced()
        progress(Progress(film.samples, self.plan.total, film.samples / self.plan.n_pix,
                          time.perf_counter() - self.t0, film, sum(rays.values()), embree))


def render(scene: Scene, settings: Optional[RenderSettings], address: str,
           progress: Optional[Callable[[Progress], None]] = None,
           cancel: Optional[Callable[[], bool]] = None) -> RenderResult:
    """core.render.render's counterpart on the Dask cluster at `address`: the same
    settings, progress and cancel, the same RenderResult (stats["parallel"] == "dask")."""
    settings = settings or RenderSettings()
    return Job(connect(address), scene, settings).collect(progress, cancel)
