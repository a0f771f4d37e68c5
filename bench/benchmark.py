"""Speed benchmark: the Cornell box at 256x256, 64 spp, paths up to 8 edges, with
PT and BPT (technique films off). Prints samples/s, rays/s and the share of wall time spent
inside Embree, for worker processes (the default) and, as the baseline of the same run,
worker threads. Figures only: nothing here is asserted.

First a session's first render (the workers start inside it), then the workers are warmed
(a full batch each) before the measured renders: a Python session, or a Blender, pays that
once; renders after the first reuse them.

Last, one thread each, Duality's path tracer against `bare_walk`: the least numpy a diffuse
path tracer with next-event estimation needs, a reference for the Embree share a walk of
whole-batch numpy passes reaches (Duality's hot steps are compiled kernels: core/kernels.py).

    .venv/bin/python bench/benchmark.py [--spp 64] [--size 256] [--threads 0] [--parallel processes,threads]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from core.canonical import cornell_box  # noqa: E402
from core.geometry import dot, full_vectors, max3, offset_bound, rows, scale, to_world, zero_vectors  # noqa: E402
from core.prepared import PreparedScene  # noqa: E402
from core.render import RenderSettings, render  # noqa: E402
from core.sampling import batch_rng, cosine_hemisphere, uniform  # noqa: E402


def bare_walk(prep: PreparedScene, n: int, batches: int, max_length: int):
    """Calibration, not a renderer: the least numpy a wavefront path tracer with next-event
    estimation does per bounce in a diffuse scene lit by emissive triangles (hit point,
    normal, albedo, one light point, a shadow ray, a cosine-sampled bounce, Russian
    roulette; no MIS, no s = 0, no vertex records, no light crossings, no film), in numpy
    alone. Returns (samples/s, share of its time in Embree)."""
    acc, cam, lt = prep.accel, prep.camera, prep.emitters.tris
    inv_pi, n_lt = np.float32(1 / np.pi), len(lt.area)
    e0, t0 = acc.seconds, time.perf_counter()
    for b in range(batches):
        rng = batch_rng(1, b)
        pix = np.arange(n) % cam.n_pixels
        o, d, _ = cam.sample_rays(pix, uniform(rng, n, 2))
        beta = full_vectors(n, (1.0, 1.0, 1.0))
        radiance = zero_vectors(n)
        idx = np.arange(n)
        for depth in range(max_length):
            tri, t, _, _ = acc.intersect(o, d)
            h = np.flatnonzero(tri >= 0)
            if len(h) < len(idx):
                idx, o, d, beta, tri, t = idx[h], rows(o, h), rows(d, h), rows(beta, h), tri[h], t[h]
            tri = tri.astype(np.intp)
            p = o + scale(d, t)
            ng = rows(prep.ng, tri)
            nrm = scale(ng, (dot(d, ng) < 0) * np.float32(2) - np.float32(1))
            beta = beta * rows(prep.mat_color, prep.tri_mat[tri])
            u = uniform(rng, len(idx), 6).T
            k = np.minimum((u[0] * n_lt).astype(np.intp), n_lt - 1)
            y, ny, le, _, inv_area = lt.sample(k, u[1], u[2])       # the renderer's own light point
            po = p + scale(nrm, offset_bound(p, nrm))
            seg = y - po
            d2 = dot(seg, seg)
            dist = np.sqrt(d2)
            w = scale(seg, 1 / dist)
            g = np.maximum(dot(w, nrm), 0) * np.maximum(-dot(w, ny), 0) / d2 * inv_pi * (n_lt / inv_area).astype(np.float32)
            vis = acc.visible(po, w, dist)
            radiance[idx] += scale(beta * le, g * vis)
            o, d = po, to_world(cosine_hemisphere(u[3], u[4]), nrm)
            if depth >= 2:
                q = np.minimum(max3(beta), 1)
                keep = np.flatnonzero(u[5] < q)
                idx, o, d, beta = idx[keep], rows(o, keep), rows(d, keep), scale(rows(beta, keep), 1 / q[keep])
    wall = time.perf_counter() - t0
    return n * batches / wall, (acc.seconds - e0) / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--max-length", type=int, default=8)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--integrators", default="pt,bpt")
    ap.add_argument("--parallel", default="processes,threads", help="worker kinds to measure, in order")
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--no-calibration", action="store_true", help="skip the one-thread bare-walk comparison")
    args = ap.parse_args(argv)
    scene = PreparedScene(cornell_box(args.size, args.size))
    modes = args.parallel.split(",")
    print(f"Cornell box {args.size}x{args.size}, {args.spp} spp, max length {args.max_length}")
    first = args.integrators.split(",")[0]
    if modes[0] == "processes":
        # a session's first render, as an artist's first F12: the workers start inside it
        s = render(scene, RenderSettings(integrator=first, spp=args.spp, max_length=args.max_length,
                                         threads=args.threads, seed=1, parallel="processes")).stats
        print(f"session's first render ({first}, workers starting): {s['wall_seconds']:.2f} s, "
              f"{s['samples_per_second'] / 1e6:.3f} M samples/s, {s['embree_share']:.1%} in Embree")
    # warm-up, as a session's first render: a full batch of each integrator on every
    # worker (process or thread), which loads (after a code change, compiles) the kernels
    # it uses (core/kernels.py) and grows the memory to a batch's size. A single 1-spp batch
    # warmed one worker only: the other paid its start in the measured render (~3 points)
    t0 = time.perf_counter()
    workers = args.threads or min(2, os.cpu_count() or 1)
    warm_spp = -(-workers * RenderSettings().batch_size // scene.camera.n_pixels)
    warnings = []
    for mode in modes:
        for name in args.integrators.split(","):
            warm = render(scene, RenderSettings(integrator=name, spp=warm_spp, max_length=args.max_length,
                                                threads=args.threads, parallel=mode))
            warnings += warm.warnings
    print(f"warm-up (a full batch per worker and integrator): {time.perf_counter() - t0:.2f} s"
          + (f"; {warnings}" if warnings else ""))
    print(f"{'integrator':>10} {'workers':>10} {'wall s':>8} {'Msamples/s':>11} {'Mrays/s':>8} {'embree share':>13}")
    rows = {}
    for name in args.integrators.split(","):
        for mode in modes:
            r = render(scene, RenderSettings(integrator=name, spp=args.spp, max_length=args.max_length,
                                             threads=args.threads, seed=1, parallel=mode))
            s = r.stats
            rows[f"{name}/{mode}"] = s
            print(f"{name:>10} {s['threads']} {s['parallel']:>8} {s['wall_seconds']:8.2f} "
                  f"{s['samples_per_second'] / 1e6:11.3f} {s['rays_per_second'] / 1e6:8.2f} {s['embree_share']:12.1%}")
    for mode in modes:
        if f"pt/{mode}" in rows and f"bpt/{mode}" in rows:
            ratio = rows[f"bpt/{mode}"]["samples_per_second"] / rows[f"pt/{mode}"]["samples_per_second"]
            print(f"BPT / PT samples per second ({mode}): {ratio:.2f}")
    if len(modes) > 1:
        for name in args.integrators.split(","):
            a, b = rows[f"{name}/{modes[0]}"], rows[f"{name}/{modes[1]}"]
            print(f"{name} {modes[0]} / {modes[1]}: {a['samples_per_second'] / b['samples_per_second']:.2f}x")
    if not args.no_calibration:
        # one thread each: Duality's path tracer against the bare walk (see bare_walk)
        n, batches = 131072, 8
        r = render(scene, RenderSettings(integrator="pt", spp=max(1, n * batches // scene.camera.n_pixels),
                                         max_length=args.max_length, threads=1, seed=1, parallel="threads"))
        bare_walk(scene, n, 1, args.max_length)          # warm-up
        rate, share = bare_walk(scene, n, batches, args.max_length)
        s = r.stats
        print(f"one thread: Duality PT {s['samples_per_second'] / 1e6:.3f} M samples/s, {s['embree_share']:.1%} in Embree; "
              f"bare diffuse walk {rate / 1e6:.3f} M samples/s, {share:.1%} in Embree")
        rows["calibration"] = {"pt_one_thread": s, "bare_walk_samples_per_second": rate, "bare_walk_embree_share": share}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
