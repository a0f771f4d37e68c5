"""Speed benchmark (issue 2): the Cornell box at 256x256, 64 spp, paths up to 8 edges, with
PT and BPT (technique films off). Prints samples/s, rays/s and the share of wall time spent
inside Embree. Figures only: nothing here is asserted.

    .venv/bin/python bench/benchmark.py [--spp 64] [--size 256] [--threads 0]
"""
from __future__ import annotations

import argparse
import json
import os
import sys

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
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args(argv)
    scene = PreparedScene(cornell_box(args.size, args.size))
    rows = {}
    print(f"Cornell box {args.size}x{args.size}, {args.spp} spp, max length {args.max_length}")
    print(f"{'integrator':>10} {'wall s':>8} {'Msamples/s':>11} {'Mrays/s':>8} {'embree share':>13}")
    for name in args.integrators.split(","):
        r = render(scene, RenderSettings(integrator=name, spp=args.spp, max_length=args.max_length,
                                         threads=args.threads, seed=1))
        s = r.stats
        rows[name] = s
        print(f"{name:>10} {s['wall_seconds']:8.2f} {s['samples_per_second'] / 1e6:11.3f} "
              f"{s['rays_per_second'] / 1e6:8.2f} {s['embree_share']:12.0%}")
    if "pt" in rows and "bpt" in rows:
        print(f"BPT / PT samples per second: {rows['bpt']['samples_per_second'] / rows['pt']['samples_per_second']:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
