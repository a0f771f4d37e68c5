"""The worker side of rendering on a Dask cluster (core.cluster): a chunk of a frame's
batches rendered into a film of its own, from the scene the client scattered, built once
per worker process. Whatever the client pickled is read only after its core version is
checked; a client that holds the renderer under another package name (the add-on's
vendored `<add-on>.core`) has its names aliased onto this worker's."""
from __future__ import annotations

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
from collections import OrderedDict
from typing import Callable

from .film import Film
from .render import render_batch_sums, technique_list
from .scene import SceneError

CORE = __name__.rpartition(".")[0]      # this renderer's package: "core", or an add-on's "<add-on>.core"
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


_PREPARED: "OrderedDict[str, object]" = OrderedDict()
_PREPARED_LOCK = threading.Lock()


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports of the client's package name (`<add-on>.core.*`) give this worker's `core.*`,
    so that what the client pickled reads back here; the packages above it are empty."""

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.specs = {}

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
            module = importlib.import_module(CORE + spec.name[len(self.prefix):])
            self.specs[spec.name] = module.__spec__   # the import machinery gives it the alias's
            return module
        return None

    def exec_module(self, module):
        spec = self.specs.pop(getattr(module.__spec__, "name", None), None)
        if spec is not None:
            module.__spec__ = spec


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


def render_chunk(prefix: str, version: str, token: str, scene_blob: bytes, job_blob: bytes, index: int,
                 first: int, stop: int) -> dict:
    """Render batches first..stop-1 of the frame into a film of their own. Returns plain
    data (the film's fields, counters), which any client reads whatever its package name.
    The client's core version is checked before anything it pickled is read."""
    if version != core_version():
        raise CoreVersionError(f"worker {worker_name()} has Duality core {core_version()}, the client "
                               f"{version}: install the same version of the project on every worker")
    _alias(prefix)
    settings, plan = pickle.loads(job_blob)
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


def run_dask_worker(argv) -> None:
    """A Dask worker process of a local cluster (core.cluster): `dask worker ARGV`, in a
    Python started as core.workers starts one, so this renderer imports under its own name."""
    sys.argv = ["dask-worker", *argv]
    from distributed.cli.dask_worker import main
    main()
