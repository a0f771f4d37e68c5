"""Speed benchmark (issue 2): the Cornell box at 256x256, 64 spp, paths up to 8 edges, with
PT and BPT (technique films off). Prints samples/s, rays/s and the share of wall time spent
inside Embree, for worker processes (the default) and, as the baseline of the same run,
worker threads. Figures only: nothing here is asserted.

The workers are started (and their start-up timed) before the measured renders: a Python
session, or a Blender, pays that once; renders after the first reuse them.

    .venv/bin/python bench/benchmark.py [--spp 64] [--size 256] [--threads 0] [--parallel processes,threads]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from core.canonical import cornell_box  # noqa: E402
from core.prepared import PreparedScene  # noqa: E402
from core.render import RenderSettings, render  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--max-length", type=int, default=8)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--integrators", default="pt,bpt")
    ap.add_argument("--parallel", default="processes,threads", help="worker kinds to measure, in order")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args(argv)
    scene = PreparedScene(cornell_box(args.size, args.size))
    modes = args.parallel.split(",")
    print(f"Cornell box {args.size}x{args.size}, {args.spp} spp, max length {args.max_length}")
    if "processes" in modes:
        t0 = time.perf_counter()
        warm = render(scene, RenderSettings(integrator="pt", spp=1, threads=args.threads, parallel="processes"))
        print(f"worker start-up (once per session): {time.perf_counter() - t0:.2f} s"
              + (f"; {warm.warnings}" if warm.warnings else ""))
    print(f"{'integrator':>10} {'workers':>10} {'wall s':>8} {'Msamples/s':>11} {'Mrays/s':>8} {'embree share':>13}")
    rows = {}
    for name in args.integrators.split(","):
        for mode in modes:
            r = render(scene, RenderSettings(integrator=name, spp=args.spp, max_length=args.max_length,
                                             threads=args.threads, seed=1, parallel=mode))
            s = r.stats
            rows[f"{name}/{mode}"] = s
            print(f"{name:>10} {s['threads']} {s['parallel']:>8} {s['wall_seconds']:8.2f} "
                  f"{s['samples_per_second'] / 1e6:11.3f} {s['rays_per_second'] / 1e6:8.2f} {s['embree_share']:12.0%}")
    for mode in modes:
        if f"pt/{mode}" in rows and f"bpt/{mode}" in rows:
            ratio = rows[f"bpt/{mode}"]["samples_per_second"] / rows[f"pt/{mode}"]["samples_per_second"]
            print(f"BPT / PT samples per second ({mode}): {ratio:.2f}")
    if len(modes) > 1:
        for name in args.integrators.split(","):
            a, b = rows[f"{name}/{modes[0]}"], rows[f"{name}/{modes[1]}"]
            print(f"{name} {modes[0]} / {modes[1]}: {a['samples_per_second'] / b['samples_per_second']:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
