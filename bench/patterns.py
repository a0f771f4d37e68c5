"""The sampling pattern: Owen-scrambled Sobol points (the default) against independent
random numbers, on the .blend files of blend_scenes/. Prints figures, asserts nothing;
docs/performance.md explains the method.

    .venv/bin/python bench/patterns.py                          # PT and BPT, every scene (~15 min)
    .venv/bin/python bench/patterns.py --scenes cornell_box --integrators pt

Each scene is exported once by the add-on (bench/peers.py's export: the same packages the
side-by-side benchmark renders), then rendered in this process at the side-by-side
benchmark's samples per pixel and path length, 256 pixels across, with two seeds per
pattern, the patterns alternating (random, sobol, random, sobol). A pattern's variance
is the relative MSE between its two renders, halved (bench/peer_metrics.noise_rel_mse:
no reference needed, no bias in it); the figure is the random pattern's variance over
Sobol's, at equal samples, beside the ratio of their render times (medians of the two
runs), and their product: the gain in efficiency, 1 / (variance x seconds).
"""
from __future__ import annotations

import argparse
import os
import pickle
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)
sys.path.insert(0, REPO)

import numpy as np  # noqa: E402

import peer_metrics as M  # noqa: E402
from peers import SCENES, export  # noqa: E402

PATTERNS = ("random", "sobol")
SEEDS = (11, 12)


def _render(scene, integrator, spp, max_length, seed, pattern, threads):
    from core.render import RenderSettings, render
    settings = RenderSettings(integrator=integrator, spp=spp, max_length=max_length, seed=seed, threads=threads,
                              sampling_pattern=pattern, parallel="threads", technique_films=False)
    t = time.perf_counter()
    result = render(scene, settings)
    return np.asarray(result.image, np.float64)[..., :3], time.perf_counter() - t


def measure(name, integrator, width, threads):
    spp, max_length, _ = SCENES[name]
    folder = export(name, width)[0]
    with open(os.path.join(folder, "scene.pkl"), "rb") as f:
        scene = pickle.load(f)
    _render(scene, integrator, 1, max_length, 1, "sobol", threads)      # kernels loaded, scene built once
    images = {p: [] for p in PATTERNS}
    seconds = {p: [] for p in PATTERNS}
    for seed in SEEDS:
        for p in PATTERNS:
            im, s = _render(scene, integrator, spp, max_length, seed, p, threads)
            images[p].append(im)
            seconds[p].append(s)
    ref = np.mean(images["random"] + images["sobol"], axis=0)
    var = {p: M.noise_rel_mse(images[p][0], images[p][1], ref) for p in PATTERNS}
    sec = {p: statistics.median(seconds[p]) for p in PATTERNS}
    return spp, var, sec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", help="comma-separated subset of: " + ", ".join(SCENES))
    ap.add_argument("--integrators", default="pt,bpt", help="comma-separated: pt, bpt")
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    scenes = args.scenes.split(",") if args.scenes else list(SCENES)
    print("| scene | integrator | spp | variance random / sobol | time sobol / random | efficiency gain |")
    print("|---|---|---|---|---|---|")
    for name in scenes:
        for integrator in args.integrators.split(","):
            spp, var, sec = measure(name, integrator, args.width, args.threads)
            v = var["random"] / var["sobol"] if var["sobol"] > 0 else float("inf")
            t = sec["sobol"] / sec["random"]
            print(f"| {name} | {integrator} | {spp} | {v:.2f} | {t:.3f} | {v / t:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
