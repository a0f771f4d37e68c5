"""Duality renders a scene package's core Scene (bench/peer_scene.py: the add-on's export
of the .blend, pickled): `pt` or `bpt`, through core.render as `duality render` does.

Run in the project's venv with the worktree on PYTHONPATH: `python peer_duality.py JOB.json`.
As `duality render` does for a large render, the job starts the worker processes first (core.workers.prestart:
each imports the core and loads its compiled kernels), and the timed render chooses them or
threads as the CLI's does ('auto'). The 1-spp warm-up before it loads this process's
kernels, and the timed render starts once the workers are ready, as `duality render` finds
them after importing bpy and exporting the scene (their start, ~2 s on two cores, is
starting Python and importing the renderer, which no peer's figures include). The timed
render includes PreparedScene (the Embree build) and the workers' load of the scene.
"""
from __future__ import annotations

import os
import pickle
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from peer_job import Timer, load_job, save_result  # noqa: E402


def render(scene, method, spp, max_length, threads, seed):
    from core.render import RenderSettings, render as core_render
    settings = RenderSettings(integrator=method, spp=int(spp), max_length=int(max_length), threads=int(threads),
                              seed=int(seed), technique_films=False)
    with Timer() as t:
        result = core_render(scene, settings)
    return result, t.seconds


def _await_workers(threads: int, limit: float = 900.0) -> None:
    """Until the pool prestart began is ready (kernels compiled on a cold cache: minutes)."""
    from core import render as core_render, workers
    n = core_render.worker_count(threads)[0]
    deadline = time.monotonic() + limit
    while workers.pending(n) and not workers.running(n) and time.monotonic() < deadline:
        time.sleep(0.05)


def main(argv=None) -> int:
    job = load_job(argv)
    from core import render as core_render, workers
    workers.prestart(core_render.worker_count(int(job["threads"]))[0], (job["method"],))
    with open(os.path.join(job["package"], "scene.pkl"), "rb") as f:
        scene = pickle.load(f)
    render(scene, job["method"], 1, job["max_length"], job["threads"], job["seed"] + 1000)     # warm-up
    _await_workers(int(job["threads"]))
    result, seconds = render(scene, job["method"], job["spp"], job["max_length"], job["threads"], job["seed"])
    s = result.stats
    save_result(job, result.image, {
        "render_seconds": seconds, "samples": s["samples"], "rays": s["rays"],
        "embree_share": s["embree_share"], "core_wall_seconds": s["wall_seconds"],
        "prepare_seconds": s["prepare_seconds"], "parallel": s["parallel"],
        "notes": sorted(set(result.warnings))})
    return 0


if __name__ == "__main__":
    sys.exit(main())
