"""render(scene, settings) -> RenderResult: batching, threads, progress, cancel, statistics.

Samples are numbered pass-major (sample i is pixel i % P of pass i // P, P = crop pixels)
and cut into fixed batches; batch b draws from its own random stream (seed, b) and the film
adds batches in order, so the same seed gives the same image with any thread count. Batches
run in worker processes (core.workers: one GIL each) or in worker threads (Embree and numpy
release the GIL, but two threads still reach only ~1.45x one); both give the same image."""
from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from . import workers
from .film import BatchSums, Film, batch_sums
from .integrators import bpt, lt, pt
from .paths import BALANCE, POWER, UNIFORM
from .prepared import PreparedScene
from .sampling import batch_rng
from .scene import Scene, SceneError

INTEGRATORS = {"pt": pt, "lt": lt, "bpt": bpt}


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
    # one core, which bounds how soon cancel and progress are seen.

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
        if self.mis not in (BALANCE, POWER, UNIFORM):
            raise SceneError(f"render settings: mis must be balance, power or uniform, got {self.mis!r}")
        for name, lo in (("spp", 1), ("max_length", 1), ("rr_start", 0), ("batch_size", 1), ("technique_max_length", 1)):
            if int(getattr(self, name)) < lo:
                raise SceneError(f"render settings: {name} must be >= {lo}, got {getattr(self, name)!r}")
        if self.threads < 0 or self.time_limit < 0:
            raise SceneError("render settings: threads and time_limit must not be negative")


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


def _plan(n_pix: int, spp: int, batch: int):
    """Batches as (first sample, count); a batch never straddles a pass unless it holds
    whole passes, so stopping at a pass boundary is always possible."""
    total = n_pix * spp
    if n_pix >= batch:
        chunks = -(-n_pix // batch)
        step = -(-n_pix // chunks)
        out = []
        for p in range(spp):
            for c in range(chunks):
                a = c * step
                out.append((p * n_pix + a, min(step, n_pix - a)))
        return out
    per = max(1, batch // n_pix) * n_pix
    return [(a, min(per, total - a)) for a in range(0, total, per)]


def render_batch_sums(prep: PreparedScene, settings: RenderSettings, plan, films, b: int) -> BatchSums:
    """Render batch b of `plan` and reduce it to film sums; films = (techniques with a
    weighted film, techniques with an unweighted film). Threads and processes both call this."""
    first, count = plan[b]
    n_pix = prep.camera.n_pixels
    rng = batch_rng(settings.seed, b)
    pixel = (np.arange(first, first + count) % n_pix).astype(np.int64)
    items = INTEGRATORS[settings.integrator].render_batch(prep, settings, pixel, rng)
    coverage = _coverage(prep, pixel, batch_rng(settings.seed, b, 1)) if settings.alpha else None
    return batch_sums(n_pix, count, items, films[0], films[1], coverage)


def render(scene, settings: Optional[RenderSettings] = None,
           progress: Optional[Callable[[Progress], None]] = None,
           cancel: Optional[Callable[[], bool]] = None) -> RenderResult:
    """Render `scene` (a Scene or PreparedScene). `progress` is called after every batch
    (in order); `cancel` is polled between batches and stops the render when it is true."""
    settings = settings or RenderSettings()
    settings.validate()
    t_start = time.perf_counter()
    prep = scene if isinstance(scene, PreparedScene) else PreparedScene(scene)
    t_prep = time.perf_counter() - t_start
    cam = prep.camera
    n_pix = cam.n_pixels
    techniques = (technique_list(settings.technique_max_length, settings.integrator, getattr(cam, "hittable", False))
                  if settings.technique_films else [])
    film = Film(cam.crop_width, cam.crop_height, techniques, settings.technique_unweighted)
    films = (tuple(film.weighted), tuple(film.unweighted))
    plan = _plan(n_pix, int(settings.spp), int(settings.batch_size))
    threads = settings.threads or min(2, os.cpu_count() or 1)
    warnings = list(prep.warnings)
    t_render = time.perf_counter()
    runner = _Runner(prep, settings, plan, films, threads, warnings)
    cancelled = False
    if not prep.emitters.empty:
        with runner, ThreadPoolExecutor(max_workers=threads) as pool:
            pending = {}
            nxt = 0
            for b in range(len(plan)):
                while nxt < len(plan) and nxt < b + threads + 1:
                    pending[nxt] = pool.submit(runner, nxt)
                    nxt += 1
                film.add(pending.pop(b).result())
                elapsed = time.perf_counter() - t_render
                if progress is not None:
                    progress(Progress(film.samples, n_pix * settings.spp, film.samples / n_pix, elapsed, film,
                                      *runner.traced()))
                at_pass_end = film.samples % n_pix == 0
                if cancel is not None and cancel():
                    cancelled = True
                elif settings.time_limit and elapsed >= settings.time_limit and at_pass_end:
                    cancelled = False
                else:
                    continue
                for f in pending.values():
                    f.cancel()
                break
    else:
        film.samples = n_pix * settings.spp
    wall = time.perf_counter() - t_render
    counts = runner.counts()
    rays, embree = runner.traced()
    stats = {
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
    return RenderResult(
        image=film.image(film.combined),
        spp=film.samples / n_pix,
        techniques={st: film.image(a) for st, a in film.weighted.items()},
        unweighted={st: film.image(a) for st, a in film.unweighted.items()},
        stats=stats, crop=cam.crop, cancelled=cancelled, warnings=warnings,
        alpha=film.alpha_image() if settings.alpha else None)


class _Runner:
    """Renders batch b (`runner(b)` -> BatchSums) in the worker processes once they hold the
    render, else in this process's threads, and counts the rays and Embree time of both.
    As a context manager it starts the workers (core.workers) and releases them after.

    'auto' starts them only when the render is long enough to pay for it: once the first
    batch is done, when the rest would take more than WORTH times what a worker needs to
    start and build the scene (a 1M-triangle scene takes seconds to build; a short render of
    it is faster in threads). Until they are ready, threads render."""

    WORTH = 4.0
    START_SECONDS = 0.5         # a new worker's imports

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
        self.done = False           # the render has ended (a late loader releases the lease)
        self.used_processes = False
        self.wanted = self._processes_wanted()

    def __enter__(self):
        if self.wanted and self.settings.parallel == "processes":
            self._start_loader()
            self.loader.join()
        return self

    def __exit__(self, *exc):
        with self.lock:
            self.done = True
            leased, self.leased, self.pool = self.leased, None, None
        if leased is not None:
            workers.release(leased)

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
            leased = workers.lease(self.threads)
        except workers.WorkerError as e:
            if self.settings.parallel == "processes":
                self.warnings.append(f"render workers: {e}; rendering with threads")
            return
        except Exception as e:      # noqa: BLE001 - whatever fails, threads render
            self.warnings.append(f"render workers: {e}; rendering with threads")
            return
        try:
            leased.load(self.prep.scene, self.settings, self.plan, self.films)
            ok = True
        except Exception as e:      # noqa: BLE001
            self.warnings.append(f"render workers: {e}; rendering with threads")
            ok = False
        with self.lock:
            late = self.done
            if not late:
                self.leased = leased
                self.pool = leased if ok else None
        if late:                    # the render ended while the workers loaded it
            workers.release(leased)

    def _consider(self, batch_seconds: float) -> None:
        """After the first batch in 'auto': start the workers if the rest of the render
        is long enough to pay for them."""
        rest = batch_seconds * (len(self.plan) - 1) / self.threads
        cost = getattr(self.prep, "build_seconds", 0.0) + (0.0 if workers.running(self.threads) else self.START_SECONDS)
        if rest > self.WORTH * cost:
            self._start_loader()

    def __call__(self, b: int) -> BatchSums:
        pool = self.pool
        if pool is not None:
            try:
                sums, rays, seconds = pool.run(b)
            except workers.WorkerError as e:
                with self.lock:
                    if self.pool is not None:
                        self.pool = None
                        self.warnings.append(f"render workers: {e}; the render goes on in threads")
            else:
                with self.lock:
                    self.used_processes = True
                    for k, n in rays.items():
                        self.remote_counts[k] += n
                    self.remote_embree += seconds
                return sums
        t0 = time.perf_counter()
        sums = render_batch_sums(self.prep, self.settings, self.plan, self.films, b)
        if self.wanted and not self.considered:
            with self.lock:             # the first batch to finish decides
                start = not self.considered and self.loader is None and not self.done
                self.considered = True
            if start:
                self._consider(time.perf_counter() - t0)
        return sums

    def counts(self) -> dict:
        """Rays traced by kind in this render so far."""
        return {k: self.accel.counts[k] - self.counts0[k] + self.remote_counts[k] for k in self.counts0}

    def traced(self):
        """(rays, Embree thread-seconds) of this render so far."""
        return sum(self.counts().values()), self.accel.seconds - self.embree0 + self.remote_embree


def _coverage(prep, pixel, rng):
    """Per camera sample, 1 where a primary ray (its own, from a stream of its own: light
    tracing has none) hits geometry, else 0: the film's alpha, as a transparent film has
    it. Lights and the sky are not coverage."""
    o, d, *_ = prep.camera.generate(pixel, rng)
    tri = prep.accel.intersect(o, d, "camera")[0]
    return pixel, (tri >= 0).astype(np.float64)
