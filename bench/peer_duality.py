"""Duality renders a scene package's core Scene (bench/peer_scene.py: the add-on's export
of the .blend, pickled): `pt` or `bpt`, through core.render as `duality render` does.

Run in the project's venv with the worktree on PYTHONPATH: `python peer_duality.py JOB.json`.
The timed render includes PreparedScene (the Embree build) and chooses worker processes
or threads as `duality render` does ('auto': processes once the first batch shows the
render outlasts their start, which then falls inside the timed render, as in a session's
first render). The 1-spp warm-up before it loads the compiled kernels. (A warm-up that
started the worker pool first made the timed Cornell box renders slower, not faster:
0.95-1.28 s against 1.44-2.57 s at 128 x 128, 16 spp, threads chosen either way.)
"""
from __future__ import annotations

import os
import pickle
import sys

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


def main(argv=None) -> int:
    job = load_job(argv)
    with open(os.path.join(job["package"], "scene.pkl"), "rb") as f:
        scene = pickle.load(f)
    render(scene, job["method"], 1, job["max_length"], job["threads"], job["seed"] + 1000)     # warm-up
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
