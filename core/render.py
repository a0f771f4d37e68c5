"""render(scene, settings) -> RenderResult: batching, threads, progress, cancel, statistics.

Samples are numbered pass-major (sample i is pixel i % P of pass i // P, P = crop pixels)
and cut into fixed batches; batch b draws from its own random stream (seed, b) and the film
adds batches in order, so the same seed gives the same image with any thread count. Batches
run in worker processes (core.workers: one GIL each) or in worker threads (the compiled
kernels, Embree and numpy release the GIL: on two cores threads render 5-15% slower than
processes, which take seconds to start); both give the same image."""
from __future__ import annotations

import os
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FuturesTimeout
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from . import workers
from . import data_passes, film as film_mod
from .denoise import check as check_denoiser, denoise
from .film import BatchSums, Film, batch_sums
from .integrators import bpt, lt, pt
from .paths import BALANCE, POWER, UNIFORM
from .prepared import PreparedScene
from .sampling import Sampler, batch_rng
from .scene import Scene, SceneError, ThinLensCamera

INTEGRATORS = {"pt": pt, "lt": lt, "bpt": bpt}
POLL = workers.POLL  # seconds between the checks of cancel while a batch is awaited


@dataclass
class RenderSettings:
    integrator: str = "bpt"            # 'pt', 'lt' or 'bpt'
    spp: int = 16                      # samples per pixel
    max_length: int = 8                # longest path, in edges
    rr_start: int = 3                  # Russian roulette from this many edges on
    mis: str = BALANCE                 # 'balance', 'power' (beta = 2) or 'uniform'
    seed: int = 0
    threads: int = 0                   # 0: all cores
    technique_films: bool = False      # per-(s,t) films ...
    technique_max_length: int = 4      # ... for path lengths up to this
    technique_unweighted: bool = True  # ... and their unweighted versions
    time_limit: float = 0.0            # seconds, 0 = none; stops at a pass boundary
    alpha: bool = False                # estimate coverage: the share of camera rays that hit geometry
    data_passes: tuple = ()            # names of core.data_passes.CHANNELS to write (depth, normal...)
    denoise: bool = False              # denoise Combined (core.denoise; the noisy image is kept)
    light_sampling: str = "tree"       # next-event estimation picks a light by the light tree
                                       # (its estimated contribution at the shading point) or by "power"
    sampling_pattern: str = "sobol"    # a pixel's samples stratified by Owen-scrambled Sobol points
                                       # (core.sampling.Sampler), or "random": independent uniforms
    batch_size: int = 1 << 17          # samples per batch (see below)
    parallel: str = "auto"             # 'processes', 'threads', or 'auto': processes where
                                       # they are available and the render outweighs their
                                       # start-up (see _Runner); the environment variable
                                       # DUALITY_PARALLEL=processes|threads overrides 'auto'
                                       # (render farms, tests of the binary)

    # Worker processes render as fast with 2^15 samples per batch as with 2^17 (within 3%,
    # the Cornell box); threads share the GIL, which every numpy call takes and drops, and
    # there 2^17 renders PT ~1.3x and BPT ~1.3x faster than 2^15. So batches are large, for
    # the renders that fall back to threads. A BPT batch of the Cornell box takes ~0.7 s on
    # one core, which bounds how often progress is seen (cancel is asked every POLL s meanwhile).

    def validate(self) -> None:
        self.integrator = str(self.integrator).lower()
        self.mis = str(self.mis).lower()
        self.parallel = str(self.parallel).lower()
        if self.parallel == "auto":
            forced = os.environ.get("DUALITY_PARALLEL", "").strip().lower()
            if forced not in ("", "auto", "processes", "threads"):
                raise SceneError(f"environment: DUALITY_PARALLEL must be processes, threads or auto, got {forced!r}")
            self.parallel = forced or "auto"
        if self.parallel not in ("auto", "processes", "threads"):
            raise SceneError(f"render settings: parallel must be auto, processes or threads, got {self.parallel!r}")
        if self.integrator not in INTEGRATORS:
            raise SceneError(f"render settings: integrator must be one of pt, lt, bpt, got {self.integrator!r}")
        self.light_sampling = str(self.light_sampling).lower()
        if self.light_sampling not in ("tree", "power"):
            raise SceneError(f"render settings: light_sampling must be tree or power, got {self.light_sampling!r}")
        self.sampling_pattern = str(self.sampling_pattern).lower()
        if self.sampling_pattern not in ("sobol", "random"):
            raise SceneError(f"render settings: sampling_pattern must be sobol or random, got {self.sampling_pattern!r}")
        if self.mis not in (BALANCE, POWER, UNIFORM):
            raise SceneError(f"render settings: mis must be balance, power or uniform, got {self.mis!r}")
        for name, lo in (("spp", 1), ("max_length", 1), ("rr_start", 0), ("batch_size", 1), ("technique_max_length", 1)):
            if int(getattr(self, name)) < lo:
                raise SceneError(f"render settings: {name} must be >= {lo}, got {getattr(self, name)!r}")
        if self.threads < 0 or self.time_limit < 0:
            raise SceneError("render settings: threads and time_limit must not be negative")
        try:
            self.data_passes = data_passes.check(self.data_passes)
        except ValueError as e:
            raise SceneError(f"render settings: {e}") from None
        self.denoise = bool(self.denoise)

    def data_names(self) -> tuple:
        """The data passes the render computes: those asked for, and the denoiser's guides."""
        return data_passes.check(tuple(self.data_passes) + (data_passes.DENOISING if self.denoise else ()))


@dataclass
class Progress:
    samples_done: int
    samples_total: int
    spp_done: float
    elapsed: float
    film: Film
    rays: int = 0                  # rays traced so far (camera + light + shadow)
    embree_seconds: float = 0.0    # thread-seconds inside Embree so far


@dataclass
class RenderResult:
    image: np.ndarray                              # (H, W, 3) float32, top row first (crop size)
    spp: float                                     # samples per pixel rendered
    techniques: dict = field(default_factory=dict) # (s, t) -> weighted image
    unweighted: dict = field(default_factory=dict) # (s, t) -> unweighted image
    stats: dict = field(default_factory=dict)
    crop: tuple = (0, 0, 0, 0)                     # (x0, y0, x1, y1) within the full frame
    alpha: Optional[np.ndarray] = None             # (H, W) float32 coverage, with settings.alpha
    data: dict = field(default_factory=dict)       # data pass name -> (H, W, channels) float32
    noisy: Optional[np.ndarray] = None             # Combined before denoising (with settings.denoise)
    cancelled: bool = False
    warnings: list = field(default_factory=list)


def technique_list(max_length: int, integrator: str = "bpt", lens: bool = False):
    """The techniques (s, t) an integrator uses for path lengths 1..max_length (with a
    hittable lens BPT adds t = 0: the light path hits the lens)."""
    out = []
    for k in range(1, max_length + 1):
        for s in range(0, k + 2 if lens and integrator == "bpt" else k + 1):
            t = k + 1 - s
            if integrator == "pt" and s > 1 or integrator == "lt" and t != 1:
                continue
            out.append((s, t))
    return out


MEMORY_ADVICE = ("turn off technique_films or technique_unweighted, lower technique_max_length, "
                 "or render a smaller resolution")


def film_count(settings: RenderSettings, lens: bool = False) -> int:
    """How many images the films of a render hold: Combined, and per technique one
    weighted and (with technique_unweighted) one unweighted."""
    if not settings.technique_films:
        return 1
    n = len(technique_list(int(settings.technique_max_length), str(settings.integrator).lower(), lens))
    return 1 + n * (2 if settings.technique_unweighted else 1)


def estimate_bytes(settings: RenderSettings, width: int, height: int, lens: bool = False) -> int:
    """Memory the films of a width x height render take (core.film.estimate_bytes)."""
    channels = sum(data_passes.CHANNELS[n] for n in settings.data_names()) + (3 if settings.denoise else 0)
    return film_mod.estimate_bytes(width, height, film_count(settings, lens), bool(settings.alpha), channels)


def available_memory() -> Optional[int]:
    """Bytes this machine can still give (MemAvailable; free pages where there is no
    /proc/meminfo); None when it does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def film_window(camera) -> tuple:
    """(x0, y0, x1, y1): the pixels of a scene camera's frame the films hold (its crop)."""
    x0, y0, x1, y1 = camera.crop if camera.crop is not None else (0, 0, camera.width, camera.height)
    return int(x0), int(y0), int(x1), int(y1)


def _check_film_memory(settings: RenderSettings, camera) -> None:
    """Refuse, before the scene is built, a render whose films do not fit in memory."""
    if camera is None:
        return                      # the scene's validation says what is missing
    x0, y0, x1, y1 = film_window(camera)
    w, h = x1 - x0, y1 - y0
    lens = isinstance(camera, ThinLensCamera)
    if w > 0 and h > 0:
        check_memory(estimate_bytes(settings, w, h, lens),
                     f"the films of a {w}x{h} render ({film_count(settings, lens)} images)", MEMORY_ADVICE)


def _gb(n: float) -> str:
    return f"{n / 2 ** 30:.1f} GB"


def check_memory(needed: int, what: str, advice: str) -> None:
    """SceneError, before anything is allocated, when `what` needs more memory than is available."""
    free = available_memory()
    if free is not None and needed > free:
        raise SceneError(f"not enough memory: {what} need about {_gb(needed)}, {_gb(free)} is available; {advice}")


class Plan:
    """Batches as (first sample, count), computed from the batch number, so the plan takes
    the same few bytes at any spp (it is sent to every worker). A batch never straddles a
    pass unless it holds whole passes, so stopping at a pass boundary is always possible."""

    def __init__(self, n_pix: int, spp: int, batch: int):
        self.n_pix, self.spp = int(n_pix), int(spp)
        self.total = self.n_pix * self.spp
        if self.n_pix >= batch:         # each pass cut into `chunks` batches of `step` pixels
            self.chunks = -(-self.n_pix // batch)
            self.step = -(-self.n_pix // self.chunks)
            self.per = 0
            self.length = self.spp * self.chunks
        else:                           # each batch holds whole passes
            self.chunks = self.step = 0
            self.per = max(1, batch // self.n_pix) * self.n_pix
            self.length = -(-self.total // self.per)

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, b: int):
        b = int(b)
        if not 0 <= b < self.length:
            raise IndexError(f"batch {b} is not in a plan of {self.length}")
        if self.per:
            a = b * self.per
            return a, min(self.per, self.total - a)
        p, c = divmod(b, self.chunks)
        a = c * self.step
        return p * self.n_pix + a, min(self.step, self.n_pix - a)


def render_batch_sums(prep: PreparedScene, settings: RenderSettings, plan, films, b: int) -> BatchSums:
    """Render batch b of `plan` and reduce it to film sums; films = (techniques with a
    weighted film, techniques with an unweighted film). Threads and processes both call this."""
    first, count = plan[b]
    n_pix = prep.camera.n_pixels
    rng = batch_rng(settings.seed, b)
    sample = np.arange(first, first + count)
    pixel = sample % n_pix
    if settings.sampling_pattern == "sobol":
        rng = Sampler(settings.seed, pixel, sample // n_pix, rng)
    prep.emitters.sampling = settings.light_sampling
    items = INTEGRATORS[settings.integrator].render_batch(prep, settings, pixel, rng)
    coverage = data = None
    names = settings.data_names()
    if settings.alpha or names:
        # the data passes' camera paths, from a stream of their own (light tracing has none)
        data = data_passes.sample(prep, pixel, sample < n_pix, names, batch_rng(settings.seed, b, 1))
        coverage = (pixel, data.coverage) if settings.alpha else None
    return batch_sums(n_pix, count, items, films[0], films[1], coverage, data if names else None)


def prepare(scene: Scene, cancel: Optional[Callable[[], bool]] = None) -> Optional[PreparedScene]:
    """PreparedScene(scene), asking `cancel` every POLL s while it builds (in a thread of
    its own); None when cancelled (the build is left to end on its own, and dropped). The
    build lets this thread run at least every few tenths of a second: Embree takes meshes
    in as geometries of accel.CHUNK triangles and builds its BVH without the GIL."""
    if cancel is None:
        return PreparedScene(scene)
    box = {}

    def build():
        try:
            box["prep"] = PreparedScene(scene)
        except BaseException as e:  # noqa: BLE001 - raised in the caller
            box["error"] = e

    thread = threading.Thread(target=build, name="duality-prepare", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(POLL)
        if thread.is_alive() and cancel():
            return None
    if "error" in box:
        raise box["error"]
    return box["prep"]


def render(scene, settings: Optional[RenderSettings] = None,
           progress: Optional[Callable[[Progress], None]] = None,
           cancel: Optional[Callable[[], bool]] = None) -> RenderResult:
    """Render `scene` (a Scene or PreparedScene). `progress` is called after every batch
    (in order); `cancel` is polled while batches render (every POLL seconds, from the
    calling thread) and stops the render, within about that long, when it is true."""
    settings = settings or RenderSettings()
    settings.validate()
    if settings.denoise:
        check_denoiser()
    _check_film_memory(settings, scene.scene.camera if isinstance(scene, PreparedScene) else scene.camera)
    t_start = time.perf_counter()
    prep = scene if isinstance(scene, PreparedScene) else PreparedScene(scene)
    t_prep = time.perf_counter() - t_start
    cam = prep.camera
    n_pix = cam.n_pixels
    lens = getattr(cam, "hittable", False)
    techniques = technique_list(settings.technique_max_length, settings.integrator, lens) if settings.technique_films else []
    film = Film(cam.crop_width, cam.crop_height, techniques, settings.technique_unweighted, settings.data_names())
    films = (tuple(film.weighted), tuple(film.unweighted))
    plan = Plan(n_pix, int(settings.spp), int(settings.batch_size))
    threads, cores = worker_count(settings.threads)
    warnings = list(prep.warnings)
    t_render = time.perf_counter()
    runner = _Runner(prep, settings, plan, films, threads, warnings)
    cancelled = False
    if not prep.emitters.empty:
        with runner:
            cancelled = _film_batches(runner, film, progress, cancel, t_render)
    else:
        film.samples = n_pix * settings.spp
    stats = _stats(settings, prep, film, runner, time.perf_counter() - t_render, t_prep)
    stats.update(threads_requested=int(settings.threads), threads_capped=threads < (settings.threads or 0), cores=cores)
    return finished_result(film, settings, stats, cam.crop, cancelled, warnings)


def finished_result(film: Film, settings: RenderSettings, stats: dict, crop, cancelled: bool, warnings) -> RenderResult:
    """The RenderResult of a film whose samples are all in (here, or merged from a cluster)."""
    image, noisy, data = _finished_images(film, settings)
    return RenderResult(
        image=image, noisy=noisy, data=data,
        spp=film.samples / film.n,
        techniques={st: film.image(a) for st, a in film.weighted.items()},
        unweighted={st: film.image(a) for st, a in film.unweighted.items()},
        stats=stats, crop=crop, cancelled=cancelled, warnings=warnings,
        alpha=film.alpha_image() if settings.alpha else None)


def worker_count(requested: int):
    """(threads or workers to render with, cores): 0 asks for all cores; more than the cores
    would only share them, so the count is capped there."""
    cores = os.cpu_count() or 1
    return min(int(requested) or cores, cores), cores


def _film_batches(runner, film: Film, progress, cancel, t_render: float) -> bool:
    """Render the plan's batches (at most threads + 1 ahead) and film them in order, until
    the plan ends, the time limit passes at a pass boundary, or cancel. True if cancelled.
    However it ends (also by an exception, or Ctrl-C), batches still out are given up."""
    plan, settings, threads = runner.plan, runner.settings, runner.threads
    n_pix = film.n
    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="duality-batch")
    pending = {}
    nxt = 0
    try:
        for b in range(len(plan)):
            while nxt < len(plan) and nxt < b + threads + 1:
                pending[nxt] = pool.submit(runner, nxt)
                nxt += 1
            sums = _wait(pending.pop(b), cancel)
            if sums is None:
                return True
            film.add(sums)
            elapsed = time.perf_counter() - t_render
            if progress is not None:
                progress(Progress(film.samples, n_pix * settings.spp, film.samples / n_pix, elapsed, film,
                                  *runner.traced()))
            if cancel is not None and cancel():
                return True
            if settings.time_limit and elapsed >= settings.time_limit and film.samples % n_pix == 0:
                return False
        return False
    finally:
        runner.abort()
        pool.shutdown(wait=False, cancel_futures=True)


def _wait(future, cancel):
    """The future's result, polling cancel every POLL s meanwhile; None when cancelled."""
    while True:
        try:
            return future.result(timeout=POLL)
        except FuturesTimeout:
            if cancel is not None and cancel():
                return None


def _stats(settings, prep, film, runner, wall: float, t_prep: float) -> dict:
    n_pix, threads = film.n, runner.threads
    counts = runner.counts()
    rays, embree = runner.traced()
    return {
        "integrator": settings.integrator,
        "wall_seconds": wall,
        "prepare_seconds": t_prep,
        "samples": film.samples,
        "spp": film.samples / n_pix,
        "samples_per_second": film.samples / wall if wall > 0 else 0.0,
        "camera_rays": counts["camera"],
        "light_rays": counts["light"],
        "shadow_rays": counts["shadow"],
        "rays": rays,
        "rays_per_second": rays / wall if wall > 0 else 0.0,
        "embree_seconds": embree,
        "embree_share": embree / (wall * threads) if wall > 0 else 0.0,
        "threads": threads,
        "parallel": "processes" if runner.used_processes else "threads",
        "triangles": prep.n_triangles,
        "dropped_nonfinite": film.dropped,
    }


class _Runner:
    """Renders batch b (`runner(b)` -> BatchSums) in the worker processes once they hold the
    render, else in this process's threads, and counts the rays and Embree time of both.
    As a context manager it starts the workers (core.workers) and releases them after.

    'auto' starts them only when the render is long enough to pay for it: once each thread
    has rendered a batch and one more is done (a thread's first batch also loads the
    kernels), when the rest would take more than WORTH times what the workers need to
    start and build the scene (a 1M-triangle scene takes seconds to build; a short render of
    it is faster in threads). Until they are ready, threads render.

    A worker that stops answering for STALL_FACTOR times the median batch time (at least
    STALL_FLOOR seconds; STALL_FIRST before any batch is back) is killed and its batch
    rendered here: batch b is the same sums wherever it renders, so the image is too.
    `abort()` (the render has ended) makes every wait on the workers give up."""

    WORTH = 4.0
    START_SECONDS = 2.5         # new workers' start on two cores: Python, imports, kernels
    STALL_FACTOR = 10.0
    STALL_FLOOR = 5.0
    STALL_FIRST = 60.0
    LOAD_SECONDS = 60.0         # at least, for the workers to build the scene (see _load_limit)
    QUICK_BUILD = 0.25          # seconds: a scene the started workers take at once (see __enter__)

    def __init__(self, prep, settings, plan, films, threads, warnings):
        self.prep, self.settings, self.plan, self.films = prep, settings, plan, films
        self.threads, self.warnings = threads, warnings
        self.accel = prep.accel
        self.counts0, self.embree0 = dict(self.accel.counts), self.accel.seconds
        self.remote_counts = dict.fromkeys(self.counts0, 0)
        self.remote_embree = 0.0
        self.lock = threading.Lock()
        self.pool = None            # the leased workers, once they hold this render
        self.leased = None
        self.loader = None
        self.considered = False     # 'auto' has weighed starting the workers (once)
        self.local_done = 0         # batches rendered in this process
        self.done = False           # the render has ended (a late loader releases the lease)
        self.used_processes = False
        self.times = deque(maxlen=64)   # seconds of the last batches (the stall limit)
        self._ended = threading.Event()
        self.wanted = self._processes_wanted()
        self.wait_load = False      # batches wait for the workers' load (see _pool)

    def __enter__(self):
        # 'auto' with workers started ahead and ready (core.workers.prestart) and a scene
        # they build at once: they render from the first batch, as with 'processes'
        ready = workers.running(self.threads) and getattr(self.prep, "build_seconds", 0.0) <= self.QUICK_BUILD
        if self.wanted and (self.settings.parallel == "processes" or ready):
            self.wait_load = True
            self._start_loader()        # batches wait for it (see _pool), cancel does not
        return self

    def __exit__(self, *exc):
        self.abort()
        with self.lock:
            self.done = True
            leased, self.leased, self.pool = self.leased, None, None
        if leased is not None:
            workers.release(leased, self.stall_limit())

    def abort(self) -> None:
        self._ended.set()

    def aborted(self) -> bool:
        return self._ended.is_set()

    def stall_limit(self) -> float:
        """Seconds a worker may take over a batch before it counts as stalled."""
        with self.lock:
            times = sorted(self.times)
        if not times:
            return self.STALL_FIRST
        return max(self.STALL_FLOOR, self.STALL_FACTOR * times[len(times) // 2])

    def _load_limit(self) -> float:
        return max(self.LOAD_SECONDS, self.STALL_FACTOR * getattr(self.prep, "build_seconds", 0.0))

    def _processes_wanted(self) -> bool:
        s = self.settings
        if s.parallel == "threads" or self.threads < 2 or not workers.available():
            return False
        return s.parallel == "processes" or len(self.plan) > 1

    def _start_loader(self):
        self.loader = threading.Thread(target=self._load, name="duality-workers", daemon=True)
        self.loader.start()

    def _load(self):
        try:
            leased = workers.lease(self.threads, self.aborted)
        except workers.Abandoned:
            return
        except workers.WorkerError as e:
            if self.settings.parallel == "processes":
                self.warnings.append(f"render workers: {e}; rendering with threads")
            return
        except Exception as e:      # noqa: BLE001 - whatever fails, threads render
            self.warnings.append(f"render workers: {e}; rendering with threads")
            return
        try:
            for e in leased.load(self.prep.scene, self.settings, self.plan, self.films, self.aborted, self._load_limit):
                self.warnings.append(f"render workers: {e}; the others and this process go on")
            ok = True
        except workers.Abandoned:
            ok = False
        except Exception as e:      # noqa: BLE001
            self.warnings.append(f"render workers: {e}; rendering with threads")
            ok = False
        with self.lock:
            late = self.done
            if not late:
                self.leased = leased
                self.pool = leased if ok else None
        if late:                    # the render ended while the workers loaded it
            workers.release(leased, self._load_limit())

    def _consider(self, batch_seconds: float) -> None:
        """In 'auto', once the kernels are loaded: start the workers if the rest of the
        render is long enough to pay for them (batch_seconds: a batch's time with every
        thread rendering)."""
        rest = batch_seconds * (len(self.plan) - self.local_done) / self.threads
        cost = getattr(self.prep, "build_seconds", 0.0) + (0.0 if workers.running(self.threads) else self.START_SECONDS)
        if rest > self.WORTH * cost:
            self._start_loader()

    def _pool(self):
        """The workers that hold the render, if any; with 'processes' (or workers started
        ahead) after their load."""
        loader = self.loader
        if self.wait_load and loader is not None:
            while loader.is_alive():
                loader.join(workers.POLL)
                if self.aborted():
                    raise workers.Abandoned()
        return self.pool

    def __call__(self, b: int) -> BatchSums:
        if self.aborted():
            raise workers.Abandoned()
        pool = self._pool()
        if pool is not None:
            sums = self._remote(pool, b)
            if sums is not None:
                return sums
        return self._local(b)

    def _remote(self, pool, b: int) -> Optional[BatchSums]:
        """Batch b from a worker; None when it is to render here (no worker free after
        some failed, or this one failed: it has left the pool)."""
        t0 = time.perf_counter()
        try:
            out = pool.run(b, self.aborted, self.stall_limit)
        except workers.WorkerError as e:
            with self.lock:
                if not pool.workers and self.pool is pool:
                    self.pool = None
                rest = "the render goes on in threads" if not pool.workers else "the others and this process go on"
                self.warnings.append(f"render workers: {e}; {rest}")
            return None
        if out is None:
            return None
        sums, rays, seconds = out
        with self.lock:
            self.times.append(time.perf_counter() - t0)
            self.used_processes = True
            for k, n in rays.items():
                self.remote_counts[k] += n
            self.remote_embree += seconds
        return sums

    def _local(self, b: int) -> BatchSums:
        t0 = time.perf_counter()
        sums = render_batch_sums(self.prep, self.settings, self.plan, self.films, b)
        seconds = time.perf_counter() - t0
        with self.lock:
            self.times.append(seconds)
            self.local_done += 1
            start = (self.wanted and not self.considered and self.local_done > self.threads
                     and self.loader is None and not self.done)
            self.considered = self.considered or start
        if start:
            self._consider(seconds)
        return sums

    def counts(self) -> dict:
        """Rays traced by kind in this render so far."""
        return {k: self.accel.counts[k] - self.counts0[k] + self.remote_counts[k] for k in self.counts0}

    def traced(self):
        """(rays, Embree thread-seconds) of this render so far."""
        return sum(self.counts().values()), self.accel.seconds - self.embree0 + self.remote_embree


def _finished_images(film: Film, settings: RenderSettings):
    """(Combined, the noisy Combined or None, the data passes) of a finished film: Combined
    denoised with settings.denoise (its albedo and normal guides), the guides kept as
    passes where they were asked for."""
    image = film.image(film.combined)
    data = {name: film.data_image(name) for name in film.data}
    noisy = None
    if settings.denoise and film.samples:
        noisy = image
        image = denoise(image, data["denoising_albedo"], data["denoising_normal"])
    return image, noisy, {k: v for k, v in data.items() if k in settings.data_passes}


def warm_kernels(integrators) -> tuple:
    """Load the compiled kernels of `integrators` (from the disk cache; after an install or
    an upgrade, compile them) by rendering a few pixels of a built-in scene with each:
    loading takes ~1 s, which a worker started ahead of its render, or the rendered
    viewport before its first frame, spends before it is asked for one. Returns the
    integrators it rendered (a failure is left to the render's own batches to report)."""
    done = []
    try:
        from dataclasses import replace
        from .canonical import cornell_box
        box = cornell_box(4, 4)
        # looking up at the light through a clipping camera: the kernels of rays that cross a
        # light and of clipping load too
        scene = replace(box, camera=replace(box.camera, position=(278, 273, 280), look_at=(278, 548, 280),
                                            up=(0, 0, 1), fov=np.radians(60.0), clip_start=1.0, clip_end=1e4))
        for integrator in integrators:
            render(scene, RenderSettings(integrator=integrator, spp=1, threads=1, parallel="threads"))
            done.append(integrator)
    except Exception:               # noqa: BLE001
        pass
    return tuple(done)
