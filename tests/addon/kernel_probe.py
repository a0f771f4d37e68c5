"""Proof, read from inside a Blender process, that its render ran the compiled kernels: a
script (PROBE) that renders the open scene small, in threads of that process (workers would
compile in their own), then reports where numba and llvmlite were imported from, which of
the renderer's kernels hold compiled signatures, how many were loaded from numba's cache or
compiled, and what the cache folder holds; check() asserts on its report."""
from __future__ import annotations

import json

# The modules of compiled kernels, and kernels every render of blend_scenes/cornell_box.blend
# (BPT, pinhole) runs: primary rays, hits to vertices, the BSDF's sample, the walk's next
# rays, next-event estimation, the (s, t >= 2) join, the camera rays that hit the light
# (s = 0), the light paths' starts.
MODULES = ("kernels", "connections", "emitter_hits", "lens_hits", "surfaces", "bsdfs.batch", "emitters.batch",
           "sensors.batch")
USED = ("sensors.batch.ray_rows", "surfaces.surface_hits", "bsdfs.batch.sample_rows", "kernels.extend",
        "connections.nee", "connections.join", "emitter_hits.emitter_hits", "emitters.batch.sample_rows")

PROBE = """
import bpy, sys, os, json
pkg = {package!r}
s = bpy.context.scene
s.render.resolution_percentage = 25
s.duality.samples = 4
s.duality.parallel = "THREADS"
bpy.ops.render.render()
rec = sys.modules[pkg + ".engine"].LAST_RENDER
import numba, llvmlite
from numba.core.registry import CPUDispatcher
ds = {{m + "." + n: d for m in {modules!r} for n, d in vars(sys.modules[pkg + ".core." + m]).items()
      if isinstance(d, CPUDispatcher)}}
folder = os.environ.get("NUMBA_CACHE_DIR", "")
files = [f for _, _, fs in os.walk(folder) for f in fs] if folder else []
print("PROBE " + json.dumps(dict(
    ok=rec["ok"], error=rec["error"], numba=numba.__file__, llvmlite=llvmlite.__file__,
    disable_jit=bool(numba.config.DISABLE_JIT), cache=folder, files=sorted(files),
    signatures={{n: len(d.signatures) for n, d in ds.items()}},
    hits={{n: sum(d.stats.cache_hits.values()) for n, d in ds.items()}},
    misses={{n: sum(d.stats.cache_misses.values()) for n, d in ds.items()}})))
"""


def script(package: str) -> str:
    return PROBE.format(package=package, modules=MODULES)


def report(out: str) -> dict:
    lines = [l for l in out.splitlines() if l.startswith("PROBE ")]
    assert lines, f"the probe printed nothing:\n{out[-4000:]}"
    return json.loads(lines[-1][6:])


def check(probe: dict, site: str, cache: str, cold: bool) -> None:
    """numba and llvmlite from `site` (the add-on's bundle, or Blender's extension packages),
    the kernels the render used compiled (cold: compiled in this process, and cached into
    `cache`; warm: every compiled kernel loaded from there, none compiled)."""
    assert probe["ok"] and probe["error"] is None, probe
    assert probe["numba"].startswith(site) and probe["llvmlite"].startswith(site), probe
    assert not probe["disable_jit"], probe
    assert probe["cache"] == cache, probe
    unused = [k for k in USED if not probe["signatures"].get(k)]
    assert not unused, f"kernels without a compiled signature after the render: {unused}; {probe}"
    compiled = [k for k, n in probe["signatures"].items() if n]
    assert any(f.endswith(".nbc") for f in probe["files"]) and any(f.endswith(".nbi") for f in probe["files"])
    if cold:
        assert all(probe["misses"][k] for k in USED), probe
    else:
        assert all(probe["hits"][k] for k in compiled), probe
        assert not any(probe["misses"].values()), f"compiled again with a warm cache: {probe['misses']}"
