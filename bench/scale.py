"""Duality at scale: peak memory of a 3840x2160 BPT render with technique passes off, and a
scene of a million triangles beside the Cornell box it is built from. Prints figures,
asserts nothing; docs/performance.md explains the method.

    .venv/bin/python bench/scale.py               # both (~4 min on 2 cores)
    .venv/bin/python bench/scale.py --reps 1      # one run of each

Each render is a `duality render` process of its own; its peak memory is the process
tree's resident memory summed every 20 ms (worker processes count, bench/peers.py's
run_measured). The million-triangle file is made at run time from
blend_scenes/cornell_box.blend: an icosphere of 1,310,720 triangles with a Principled
material set on the box's floor (an artist's subdivided prop), saved in a temporary folder.
Box and million-triangle renders alternate (ABAB) so that machine drift cancels; samples/s
is the renderer's own figure (render time without export and file writing), and the
export time is reported beside it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)

from peers import run_measured  # noqa: E402

PY = sys.executable
BOX = os.path.join(REPO, "blend_scenes", "cornell_box.blend")

MILLION = """
import bpy, sys
bpy.ops.wm.open_mainfile(filepath={box!r})
bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=9, radius=0.25, location=(0.15, -0.1, 0.25))
prop = bpy.context.active_object
prop.name = "Million"
mat = bpy.data.materials.new("Prop")
mat.use_nodes = True
bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
bsdf.inputs["Base Color"].default_value = (0.7, 0.5, 0.3, 1.0)
bsdf.inputs["Roughness"].default_value = 0.4
prop.data.materials.append(mat)
bpy.ops.wm.save_as_mainfile(filepath={out!r})
print("TRIANGLES", sum(len(p.vertices) - 2 for p in prop.data.polygons))
"""


def make_million(folder: str) -> str:
    out = os.path.join(folder, "million.blend")
    r = subprocess.run([PY, "-c", MILLION.format(box=BOX, out=out)], capture_output=True, text=True, timeout=600)
    if r.returncode != 0 or not os.path.exists(out):
        raise SystemExit(f"building the million-triangle scene failed:\n{r.stdout[-2000:]}{r.stderr[-2000:]}")
    tris = [line.split()[1] for line in r.stdout.splitlines() if line.startswith("TRIANGLES")]
    print(f"million.blend: the box plus an icosphere of {tris[0] if tris else '?'} triangles", flush=True)
    return out


def render(blend: str, folder: str, tag: str, args_: list) -> dict:
    """One `duality render` run: its stats JSON plus the tree's peak memory."""
    stats = os.path.join(folder, f"{tag}.json")
    cmd = [PY, "-m", "addon.cli", "render", blend, "--output", os.path.join(folder, f"{tag}.exr"),
           "--stats", stats, *args_]
    env = dict(os.environ, PYTHONPATH=REPO)
    status, rss, tail = run_measured(cmd, env, 3600)
    if status != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({status}):\n{tail}")
    with open(stats) as f:
        doc = json.load(f)
    doc["peak_rss"] = rss
    return doc


def _gb(b):
    return f"{b / 2 ** 30:.2f} GB"


def four_k(folder: str, reps: int) -> None:
    runs = [render(BOX, folder, "4k", ["--integrator", "bpt", "--resolution", "3840x2160", "--samples", "1",
                                        "--no-technique-passes", "--no-unweighted"]) for _ in range(reps)]
    peaks = [r["peak_rss"] for r in runs]
    print(f"3840x2160 BPT, 1 spp, technique passes off, cornell_box.blend: peak memory "
          f"{_gb(min(peaks))} (min) / {_gb(statistics.median(peaks))} (median) over {reps} runs; "
          f"render {statistics.median(r['render_seconds'] for r in runs):.1f} s", flush=True)


def million(folder: str, reps: int) -> None:
    blend = make_million(folder)
    common = ["--integrator", "pt", "--resolution", "256x256", "--samples", "64", "--no-technique-passes"]
    runs = {"cornell_box": [], "million": []}
    for i in range(reps):
        for name, path in (("cornell_box", BOX), ("million", blend)):
            runs[name].append(render(path, folder, f"{name}_{i}", common))
    for name, rs in runs.items():
        sps = [r["samples"] / r["render_seconds"] for r in rs]
        export = [r["total_seconds"] - r["render_seconds"] for r in rs]
        print(f"{name:12s} PT 256x256 64 spp: {statistics.median(sps) / 1e3:7.0f} k samples/s "
              f"(min {min(sps) / 1e3:.0f}k, max {max(sps) / 1e3:.0f}k), export and writing "
              f"{statistics.median(export):5.1f} s, peak memory {_gb(statistics.median(r['peak_rss'] for r in rs))}",
              flush=True)
    box, big = (statistics.median(r["samples"] / r["render_seconds"] for r in runs[n]) for n in runs)
    print(f"million / box samples/s: {big / box:.2f}", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=3, help="runs of each render (default 3)")
    p.add_argument("--only", choices=("4k", "million"), help="one of the two measurements")
    a = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="duality-scale-") as folder:
        if a.only in (None, "4k"):
            four_k(folder, a.reps)
        if a.only in (None, "million"):
            million(folder, a.reps)


if __name__ == "__main__":
    main()
