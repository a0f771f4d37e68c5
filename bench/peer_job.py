"""The contract between bench/peers.py and one renderer's run, in its own process (and venv).

A run is `python peer_run_<renderer>.py JOB.json`. The job names the scene package
(bench/peer_scene.py), the method, samples per pixel, max path length (edges), threads,
seed and the output prefix. The run renders once at 1 spp as a warm-up (kernels, worker
processes, JIT caches), then the timed render, and writes `<out>.npy` (H x W x 3 float32,
linear radiance, top row first) and `<out>.json` (render_seconds, samples and whatever
the renderer reports: rays, time inside Embree, notes). Peak memory is measured by the
parent (the process tree's resident set). Needs numpy only.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np


def load_job(argv=None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0]) as f:
        return json.load(f)


def save_result(job: dict, image, stats: dict) -> None:
    img = np.asarray(image, np.float32)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"{job['renderer']}: image has shape {img.shape}, expected (H, W, 3)")
    img = np.nan_to_num(img[:, :, :3], nan=0.0, posinf=0.0, neginf=0.0)
    np.save(job["out"] + ".npy", img)
    with open(job["out"] + ".json", "w") as f:
        json.dump(stats, f, indent=1)


class Timer:
    """with Timer() as t: ...; t.seconds"""

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
        return False
