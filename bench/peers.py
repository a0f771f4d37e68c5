"""Side-by-side benchmark: Duality (PT, BPT) against Cycles, LuxCore (PATHCPU, BIDIRCPU)
and Mitsuba 3 (path, ptracer) on the .blend files of blend_scenes/. Prints figures, asserts
nothing; docs/performance.md explains what is measured and how.

    .venv/bin/python bench/peers.py            # the full run (~18 min on 2 cores, +15 the first time)
    .venv/bin/python bench/peers.py --quick    # a smoke run: tiny images, one repetition
    .venv/bin/python bench/peers.py --check    # converged images of each peer against Duality's

The first run installs the peers (bench/peer_setup.py: venvs under bench/.peers/, which
is gitignored, plus Debian's libLLVM for Mitsuba's llvm variant when root). Every scene is
exported once by Duality's add-on (bench/peer_scene.py); each run is a process of its own
(bench/peer_job.py), in ABAB order over the renderers, repeated; the reference per scene
(Duality BPT or Cycles with many samples, SCENES) is cached under bench/.peers/cache/.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)
sys.path.insert(0, REPO)

import numpy as np  # noqa: E402

import peer_metrics as M  # noqa: E402
import peer_setup  # noqa: E402

PEERS_DIR = peer_setup.PEERS_DIR
BLEND_DIR = os.path.join(REPO, "blend_scenes")

# scene: (samples per pixel of a timed run, max path length in edges, reference renderer).
# Samples are fixed per scene, the same for every renderer; fewer where a Duality sample
# is expensive (Principled materials, many lights), so the full run stays
# near a quarter of an hour. The reference is the most converged method at hand: Duality BPT
# where only a bidirectional method finds the light (caustics of small lights seen through
# glass), Cycles (Blender's own models, the fastest here) elsewhere.
SCENES = {
    "cornell_box": (64, 8, "Duality BPT"), "glass_caustic": (32, 64, "Duality BPT"),
    "veach_mis": (32, 8, "Cycles"), "lamp_room": (16, 8, "Duality BPT"), "dof_caustic": (32, 8, "Duality BPT"),
    "glossy_room": (8, 8, "Cycles"), "rough_glass": (8, 8, "Cycles"), "env_sphere": (16, 8, "Cycles"),
    "many_lights": (4, 8, "Cycles"),
}
# renderer: (runner script, peer (venv), method, Mitsuba variant)
RENDERERS = {
    "Duality PT": ("peer_duality.py", "duality", "pt", None),
    "Duality BPT": ("peer_duality.py", "duality", "bpt", None),
    "Cycles": ("peer_cycles.py", "cycles", "path", None),
    "LuxCore PATHCPU": ("peer_luxcore.py", "luxcore", "PATHCPU", None),
    "LuxCore BIDIRCPU": ("peer_luxcore.py", "luxcore", "BIDIRCPU", None),
    "Mitsuba path": ("peer_mitsuba.py", "mitsuba:scalar_rgb", "path", "scalar_rgb"),
    "Mitsuba ptracer": ("peer_mitsuba.py", "mitsuba:scalar_rgb", "ptracer", "scalar_rgb"),
    "Mitsuba path (llvm)": ("peer_mitsuba.py", "mitsuba:llvm_ad_rgb", "path", "llvm_ad_rgb"),
    "Mitsuba ptracer (llvm)": ("peer_mitsuba.py", "mitsuba:llvm_ad_rgb", "ptracer", "llvm_ad_rgb"),
}
CHECK_REFERENCE = "Duality BPT"        # --check compares every peer with Duality


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- one run, measured

def _tree(pid: int) -> list:
    """pid and its descendants (from /proc/PID/task/*/children)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{tid}/children") as f:
                    todo += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def _rss_bytes(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def run_measured(cmd, env, timeout: float):
    """(exit status, peak resident memory of the process tree in bytes, stderr tail): the
    tree's RSS summed every 20 ms (worker processes count), at least the child's own
    ru_maxrss from wait4."""
    # a session of its own, so a timeout or Ctrl-C ends the run's worker processes too
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    peak, done = [0], threading.Event()

    def watch():
        while not done.is_set():
            peak[0] = max(peak[0], sum(_rss_bytes(p) for p in _tree(proc.pid)))
            done.wait(0.02)

    err = []
    reader = threading.Thread(target=lambda: err.append(proc.stderr.read()), daemon=True)
    watcher = threading.Thread(target=watch, daemon=True)
    reader.start(), watcher.start()
    try:
        status, usage = _wait(proc, timeout)
    except BaseException:
        _kill_group(proc)
        raise
    proc.returncode = os.waitstatus_to_exitcode(status)
    done.set()
    watcher.join()
    reader.join(5)
    tail = (err[0] if err else b"").decode(errors="replace").strip().splitlines()[-12:]
    return proc.returncode, max(peak[0], usage.ru_maxrss * 1024), "\n".join(tail)


def _kill_group(proc):
    try:
        os.killpg(proc.pid, 9)
    except OSError:
        pass


def _wait(proc, timeout: float):
    """(wait status, rusage) of the child; after `timeout` seconds its group is killed."""
    t0 = time.monotonic()
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            _kill_group(proc)              # workers it left behind, if any
            return status, usage
        if time.monotonic() - t0 > timeout:
            _kill_group(proc)
            _, status, usage = os.wait4(proc.pid, 0)
            return status, usage
        time.sleep(0.01)


def python_for(peer: str) -> str:
    if peer in ("duality", "cycles"):
        return sys.executable
    return peer_setup.venv_python(peer.split(":")[0])


def render_once(renderer, scene, pkg_dir, spp, max_length, seed, size, threads, out, timeout):
    """Run one renderer once on one scene; its result dict (image, stats, rss) or an error."""
    script, peer, method, variant = RENDERERS[renderer]
    os.makedirs(os.path.dirname(out), exist_ok=True)
    job = {"renderer": renderer, "package": pkg_dir, "blend": os.path.join(BLEND_DIR, scene + ".blend"),
           "method": method, "variant": variant, "spp": int(spp), "max_length": int(max_length),
           "threads": int(threads), "seed": int(seed), "width": size[0], "height": size[1], "out": out}
    with open(out + ".job.json", "w") as f:
        json.dump(job, f)
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""),
               OMP_NUM_THREADS=str(threads))
    status, rss, tail = run_measured([python_for(peer), os.path.join(HERE, script), out + ".job.json"], env, timeout)
    if status != 0 or not os.path.exists(out + ".npy"):
        return {"error": f"exit {status}: {tail.splitlines()[-1] if tail else 'no output'}"}
    with open(out + ".json") as f:
        stats = json.load(f)
    return {"image": np.load(out + ".npy"), "stats": stats, "rss": rss}


# ----------------------------------------------------------------------------- scenes and references

EXPORT = """
import sys, json
sys.path[:0] = [{here!r}, {repo!r}]
import bpy
import peer_scene
bpy.ops.wm.open_mainfile(filepath={blend!r})
r = bpy.context.scene.render
w = {width}
h = max(1, round(w * r.resolution_y / r.resolution_x))
doc = peer_scene.export_blend({blend!r}, {folder!r}, w, h)
print("PACKAGE", json.dumps([doc["camera"]["width"], doc["camera"]["height"], doc["triangles"]]))
"""


def export(scene: str, width: int) -> tuple:
    """(package folder, (width, height), triangles) of `scene` at `width` pixels across (its
    own aspect), exported by the add-on in a bpy process of its own."""
    folder = os.path.join(PEERS_DIR, "packages", f"{scene}_{width}")
    blend = os.path.join(BLEND_DIR, scene + ".blend")
    code = EXPORT.format(here=HERE, repo=REPO, blend=blend, folder=folder, width=width)
    env = dict(os.environ, PYTHONPATH=REPO)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    line = next((l for l in r.stdout.splitlines() if l.startswith("PACKAGE ")), None)
    if r.returncode != 0 or line is None:
        raise RuntimeError(f"export of {scene} failed: {(r.stderr.strip().splitlines() or ['?'])[-1]}")
    w, h, tris = json.loads(line[len("PACKAGE "):])
    return folder, (w, h), tris


def _digest(paths) -> str:
    h = hashlib.sha256()
    for p in sorted(paths):
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def _core_sources():
    for root, _, files in os.walk(os.path.join(REPO, "core")):
        yield from (os.path.join(root, f) for f in files if f.endswith((".py", ".npz")))


def reference(method, scene, pkg_dir, size, spp, max_length, threads):
    """(mean, half a, half b) of renderer `method` at `spp` (two independent halves),
    cached on disk by the package's contents, the settings and, for a Duality reference,
    the core's sources (a peer's reference does not change with them)."""
    pkg_files = [os.path.join(pkg_dir, f) for f in os.listdir(pkg_dir) if f.endswith((".json", ".ply", ".npy"))]
    key = _digest(pkg_files + (list(_core_sources()) if method.startswith("Duality") else []))
    tag = method.replace(" ", "_")
    path = os.path.join(PEERS_DIR, "cache", f"ref_{scene}_{tag}_{size[0]}x{size[1]}_L{max_length}_{spp}_{key}.npz")
    if os.path.exists(path):
        with np.load(path) as z:
            return (z["a"] + z["b"]) / 2, z["a"], z["b"]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    halves = []
    for k, seed in enumerate((9001, 9002)):
        log(f"{scene}: reference half {k + 1}/2 ({method}, {spp // 2} spp)")
        out = os.path.join(PEERS_DIR, "runs", f"{scene}_reference_{k}")
        r = render_once(method, scene, pkg_dir, spp // 2, max_length, seed, size, threads, out, 24 * 3600)
        if "error" in r:
            raise RuntimeError(f"{scene}: reference render failed: {r['error']}")
        halves.append(r["image"])
    np.savez_compressed(path, a=halves[0], b=halves[1])
    return (halves[0] + halves[1]) / 2, halves[0], halves[1]


# ----------------------------------------------------------------------------- the runs

def measure_scene(scene, renderers, args, spp, max_length, ref_method):
    """Every renderer `args.reps` times in ABAB order on one scene; one row per renderer."""
    pkg_dir, size, tris = export(scene, args.width)
    ref_spp = max(spp * args.ref_factor, args.ref_min)
    ref, ref_a, ref_b = reference(ref_method, scene, pkg_dir, size, ref_spp, max_length, args.threads)
    runs = {r: [] for r in renderers}
    os.makedirs(os.path.join(PEERS_DIR, "runs"), exist_ok=True)
    for rep in range(args.reps):
        for name in renderers:             # A B C ... A B C ...: drift of the machine cancels
            out = os.path.join(PEERS_DIR, "runs", f"{scene}_{name.replace(' ', '_').replace('(', '').replace(')', '')}_{rep}")
            res = render_once(name, scene, pkg_dir, spp, max_length, rep + 1, size, args.threads, out, args.timeout)
            log(f"{scene} {size[0]}x{size[1]} {spp} spp: {name} rep {rep + 1}: "
                + (res["error"] if "error" in res else f"{res['stats']['render_seconds']:.2f} s"))
            runs[name].append(res)
    return [dict(row(scene, name, runs[name], ref, ref_a, ref_b, spp, size, tris), reference=ref_method)
            for name in renderers]


def row(scene, name, results, ref, ref_a, ref_b, spp, size, tris) -> dict:
    """The figures of one (scene, renderer) over its repetitions."""
    ok = [r for r in results if "error" not in r]
    base = {"scene": scene, "renderer": name, "spp": spp, "size": list(size), "triangles": tris}
    if not ok:
        return dict(base, error=results[0]["error"] if results else "not run")
    secs = [r["stats"]["render_seconds"] for r in ok]
    med = M.min_median(secs)[1]
    rmse = [M.rel_mse(r["image"], ref, ref_a, ref_b) for r in ok]
    noise = M.mean_noise_rel_mse([r["image"] for r in ok], ref)
    first = ok[0]["stats"]
    rays = [r["stats"]["rays"] / r["stats"]["render_seconds"] for r in ok if r["stats"].get("rays")]
    embree = [r["stats"]["embree_share"] for r in ok if "embree_share" in r["stats"]]
    return dict(base, runs=len(ok), failed=len(results) - len(ok), seconds=M.min_median(secs),
                samples_per_second=M.min_median([r["stats"]["samples"] / r["stats"]["render_seconds"] for r in ok]),
                rays_per_second=M.min_median(rays), embree_share=M.min_median(embree),
                peak_rss=M.min_median([r["rss"] for r in ok]), rel_mse=float(np.median(rmse)), noise_rel_mse=noise,
                efficiency=M.efficiency(float(np.median(rmse)), med), noise_efficiency=M.efficiency(noise, med),
                mean_difference=float(np.median([M.mean_difference(r["image"], ref) for r in ok])),
                block_difference=float(np.median([M.block_difference(r["image"], ref) for r in ok])),
                notes=first.get("notes", []))


# ----------------------------------------------------------------------------- tables

def _si(v, unit=""):
    if v is None:
        return "–"
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(v) >= scale:
            return f"{v / scale:.3g} {prefix}{unit}"
    return f"{v:.3g} {unit}".strip()


def _pair(mm, fmt):
    lo, med = mm
    if lo is None:
        return "–"
    return fmt(med) if abs(lo - med) <= 1e-12 * max(abs(med), 1) else f"{fmt(lo)} / {fmt(med)}"


def _table(columns, rows, cells) -> str:
    """A markdown table: scene and renderer, then `columns`, one row per run (a failed run:
    its error in the first column)."""
    lines = ["| scene | renderer | " + " | ".join(columns) + " |", "|---" * (len(columns) + 2) + "|"]
    for r in rows:
        body = [f"failed: {r['error'][:80]}"] + [""] * (len(columns) - 1) if "error" in r else cells(r)
        lines.append(f"| {r['scene']} | {r['renderer']} | " + " | ".join(body) + " |")
    return "\n".join(lines)


def speed_table(rows) -> str:
    """The markdown table of docs/performance.md (min / median over the repetitions)."""
    return _table(("seconds", "samples/s", "rays/s", "in Embree", "peak RSS", "rel. MSE", "efficiency",
                   "noise efficiency"), rows, lambda r: [
        _pair(r["seconds"], lambda v: f"{v:.2f}"), _pair(r["samples_per_second"], _si),
        _pair(r["rays_per_second"], _si), _pair(r["embree_share"], lambda v: f"{v:.0%}"),
        _pair(r["peak_rss"], lambda v: _si(v, "B")), f"{r['rel_mse']:.3g}", _si(r["efficiency"]),
        _si(r["noise_efficiency"])])


def summary_table(rows) -> str:
    """Scenes by renderers, each cell the median samples/s and the efficiency (README)."""
    names = list(dict.fromkeys(r["renderer"] for r in rows))
    lines = ["| scene | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for scene in dict.fromkeys(r["scene"] for r in rows):
        cells = []
        for name in names:
            r = next((x for x in rows if x["scene"] == scene and x["renderer"] == name), None)
            if r is None or "error" in r:
                cells.append("failed" if r is not None else "–")
            else:
                cells.append(f"{_si(r['samples_per_second'][1])}/s · {_si(r['efficiency'])}")
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def check_table(rows) -> str:
    return _table(("mean difference", "8x8 block difference", "rel. MSE", "noise rel. MSE"), rows, lambda r: [
        f"{r['mean_difference']:+.1%}", f"{r['block_difference']:.1%}", f"{r['rel_mse']:.3g}",
        "–" if r["noise_rel_mse"] is None else f"{r['noise_rel_mse']:.3g}"])


def unavailable_lines(status, wanted) -> list:
    """One line per wanted renderer that cannot run, with the reason setup gave."""
    out = []
    for name in wanted:
        peer = RENDERERS[name][1]
        if peer == "duality":
            continue
        s = status.get(peer, {"ok": False, "detail": "not set up (run without --no-setup)"})
        if not s["ok"]:
            out.append(f"- {name}: not installed ({s['detail'][:160]})")
    return out


# ----------------------------------------------------------------------------- main

MODES = {  # width, spp scale (of SCENES' spp), repetitions, reference spp factor, least reference spp
    "full": (256, 1.0, 3, 8, 256),
    "quick": (48, 1 / 4, 1, 4, 0),
    "check": (64, 4.0, 2, 8, 0),
    "check-quick": (48, 2.0, 2, 8, 0),
}


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: tiny images, few samples, one repetition")
    ap.add_argument("--check", action="store_true", help="agreement of converged images with Duality's reference")
    ap.add_argument("--scenes", help="comma-separated subset of: " + ", ".join(SCENES))
    ap.add_argument("--renderers", help="comma-separated subset of: " + ", ".join(RENDERERS))
    ap.add_argument("--width", type=int, help="image width (height from the scene's aspect)")
    ap.add_argument("--spp", type=int, help="samples per pixel for every scene (default: per scene)")
    ap.add_argument("--reps", type=int, help="repetitions of each run (ABAB order)")
    ap.add_argument("--ref-factor", type=int, help="reference samples = this x a run's")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds before a run is killed")
    ap.add_argument("--json", help="also write every figure to this file")
    ap.add_argument("--no-setup", action="store_true", help="do not install missing peers")
    ap.add_argument("--no-llvm", action="store_true", help="skip Mitsuba's llvm_ad_rgb variant")
    args = ap.parse_args(argv)
    mode = ("check-quick" if args.quick else "check") if args.check else ("quick" if args.quick else "full")
    width, scale, reps, factor, args.ref_min = MODES[mode]
    args.mode = mode
    args.width = args.width or width
    args.reps = args.reps or reps
    args.ref_factor = args.ref_factor or factor
    args.spp_scale = scale
    args.scene_list = args.scenes.split(",") if args.scenes else list(SCENES)
    args.renderer_list = args.renderers.split(",") if args.renderers else list(RENDERERS)
    for s in args.scene_list:
        if s not in SCENES:
            ap.error(f"unknown scene {s!r}")
    for r in args.renderer_list:
        if r not in RENDERERS:
            ap.error(f"unknown renderer {r!r}")
    return args


def available(args, status) -> list:
    out = []
    for name in args.renderer_list:
        peer = RENDERERS[name][1]
        if peer == "duality" or status.get(peer, {}).get("ok"):
            out.append(name)
    return out


def load_status(args) -> dict:
    if not args.no_setup:
        return peer_setup.setup(log, want_llvm=not args.no_llvm)
    path = os.path.join(PEERS_DIR, "status.json")
    status = json.load(open(path)) if os.path.exists(path) else {}
    if args.no_llvm:
        status["mitsuba:llvm_ad_rgb"] = {"ok": False, "detail": "skipped (--no-llvm)"}
    return status


def main(argv=None) -> int:
    args = parse_args(argv)
    status = load_status(args)
    renderers = available(args, status)
    t0 = time.perf_counter()
    rows = []
    for scene in args.scene_list:
        base_spp, max_length, ref_method = SCENES[scene]
        spp = args.spp or max(2, int(round(base_spp * args.spp_scale)))
        if args.check or ref_method not in renderers:
            ref_method = CHECK_REFERENCE
        rows += measure_scene(scene, renderers, args, spp, max_length, ref_method)
    print(f"\n{args.mode} run: {args.width} pixels wide, {args.reps} repetition(s) in ABAB order, "
          f"{args.threads} threads, references at {args.ref_factor}x the samples (at least {args.ref_min}) "
          f"({', '.join(sorted({r['scene'] + ': ' + r['reference'] for r in rows}))}); "
          f"{time.perf_counter() - t0:.0f} s\n")
    if args.check:
        print(check_table(rows))
    else:
        print(speed_table(rows))
        print("\nSummary (samples/s · efficiency, medians):\n")
        print(summary_table(rows))
    missing = unavailable_lines(status, args.renderer_list)
    if missing:
        print("\nNot measured:\n" + "\n".join(missing))
    notes = sorted({f"{r['renderer']}: {n}" for r in rows for n in r.get("notes", [])
                    if not r["renderer"].startswith("Duality")})
    if notes:
        print("\nMapping notes (what the peers render differently):\n" + "\n".join(f"- {n}" for n in notes))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"mode": args.mode, "status": status, "rows": rows}, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
