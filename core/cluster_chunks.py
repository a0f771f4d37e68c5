"""A frame's chunks on a Dask cluster (core.cluster): the runs of batches it is cut into,
and their films merged in chunk order whatever order they come back in, so the image is
bit for bit that of the same chunks rendered one after another here (`render_serially`)."""
from __future__ import annotations

import pickle
import time
import uuid
from typing import Optional

from .cluster_worker import CORE, _PREPARED, core_version, render_chunk
from .film import Film
from .render import (Plan, RenderResult, RenderSettings, _check_film_memory, check_denoiser, film_window,
                     finished_result)
from .scene import Scene

CHUNKS_PER_SLOT = 3           # chunks per worker thread in a frame: few enough that each
                              # film's transfer is small beside its render, enough to balance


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

    def workers(self) -> int:
        """How many workers rendered the chunks merged."""
        return len({worker for worker, _ in self.counters})

    def traced(self):
        """(rays by kind, Embree seconds) over the chunks merged."""
        rays = {}
        for counts, _ in self.counters.values():
            for k, n in counts.items():
                rays[k] = rays.get(k, 0) + n
        return rays, sum(s for _, s in self.counters.values())


def _job_blob(settings: RenderSettings, plan: Plan) -> bytes:
    return pickle.dumps((settings, plan), protocol=pickle.HIGHEST_PROTOCOL)


def _check(scene: Scene, settings: RenderSettings) -> Plan:
    """The render's plan, after the checks core.render makes before it builds anything."""
    settings.validate()
    if settings.denoise:
        check_denoiser()
    scene.validate()
    _check_film_memory(settings, scene.camera)
    x0, y0, x1, y1 = film_window(scene.camera)
    return Plan((x1 - x0) * (y1 - y0), int(settings.spp), int(settings.batch_size))


def render_serially(scene: Scene, settings: RenderSettings, slots: int = 1, chunks: Optional[int] = None) -> RenderResult:
    """The chunks a cluster of `slots` worker threads would render, rendered one after
    another in this process and merged as the cluster merges them: the same image, bit for bit."""
    plan = _check(scene, settings)
    token, blob, job = uuid.uuid4().hex, pickle.dumps(scene), _job_blob(settings, plan)
    merge = _Merge()
    t0 = time.perf_counter()
    try:
        for k, (a, b) in enumerate(chunk_ranges(plan, slots, bool(settings.time_limit), chunks)):
            merge.add(render_chunk(CORE, core_version(), token, blob, job, k, a, b))
    finally:
        _PREPARED.pop(token, None)
    return _result(merge, settings, scene, time.perf_counter() - t0, slots, 1, False)


def _result(merge: _Merge, settings, scene, wall: float, slots: int, n_workers: int, cancelled: bool) -> RenderResult:
    film = merge.film
    window = film_window(scene.camera)
    if film is None:                        # cancelled before any chunk came back
        x0, y0, x1, y1 = window
        film = Film(x1 - x0, y1 - y0, data=settings.data_names())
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
    return finished_result(film, settings, stats, window, cancelled, list(merge.warnings))
