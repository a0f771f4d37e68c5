"""The Duality RenderEngine: depsgraph -> export -> core.render -> Blender render result.

One render path serves F12, `bpy.ops.render.render()` in the bpy module and `blender -b`:
Blender calls `DualityRenderEngine.render(depsgraph)` once per view layer, which calls
`render_depsgraph(engine, depsgraph)`. Reuse (the CLI): set `scene.render.engine = 'DUALITY'`
and the `scene.duality` settings, run `bpy.ops.render.render(write_still=True)` (Blender
writes the multilayer EXR with every pass), then read `LAST_RENDER`:

    LAST_RENDER = {
        "ok": bool, "cancelled": bool, "error": str | None, "warnings": [str],
        "view_layer": str, "size": (w, h) rendered, "frame": (W, H), "crop": (x0, y0, x1, y1) | None,
        "passes": [pass names], "settings": {RenderSettings fields},
        "stats": core stats (wall_seconds, samples, spp, rays, rays_per_second,
                 embree_seconds, ...) + export_seconds, prepare_seconds, total_seconds,
        "result": core.render.RenderResult (None on error),
        "status": [the last 100 update_stats lines], "image_updates": progressive updates shown,
        "export": addon.export.ExportResult (the core Scene, film window, export stats),
    }

`settings_from_scene(scene)` gives the core RenderSettings the engine would use; the
core is imported lazily so the add-on registers (and says what is missing) without it.
"""
from __future__ import annotations

import os
import sys
import threading
import time
import traceback

import bpy

from . import frames, passes as passes_mod
from .batching import BATCH_SIZE, small_render
from ._core import PACKAGE as CORE_PACKAGE, core_import, core_module
from .properties import settings_dict

UPDATE_INTERVAL = 0.5         # seconds between progressive image updates

LAST_RENDER: dict = {}
# The material / world / light previews Duality rendered: their count and the last one's size.
PREVIEWS = {"count": 0, "size": None}

# Set from outside Blender's UI to cancel as Esc does: the `duality render` Ctrl-C handler.
CANCEL = threading.Event()
# Set by `duality render`, which prints the render's warnings (LAST_RENDER["warnings"]) on
# stderr itself: reported to Blender too, each would also print on stdout.
CALLER_PRINTS_WARNINGS = threading.Event()


def dependency_problem():
    """None when the core and its native modules import; else a message naming what is
    missing (deps.ensure's account, which says why, when it has one)."""
    problem = name = None
    for module in ("numpy", "embreex", f"{CORE_PACKAGE}.render"):
        try:
            if module.startswith(CORE_PACKAGE + "."):
                core_module(module[len(CORE_PACKAGE) + 1:])
            else:
                __import__(module)
        except ImportError as exc:
            name = getattr(exc, "name", None) or module
            problem = f"Python module '{name}' cannot be imported ({exc})"
        except Exception as exc:       # a native library that fails to load raises other errors
            name = module
            problem = f"Python module '{module}' failed to load ({type(exc).__name__}: {exc})"
        if problem:
            break
    if problem is None:
        return None
    try:
        from . import deps
        # deps.ensure (at register) also says why, e.g. no bundled wheel for this Python
        if deps.MESSAGE and name.split(".")[0] in deps.MESSAGE:
            return deps.MESSAGE.replace("Duality cannot render: ", "", 1).rstrip(".")
    except ImportError:
        pass
    return problem


def cancel_requested(engine) -> bool:
    """Whether the user pressed Esc: the one place the engine asks Blender (tests replace
    it; Python cannot override RNA functions such as test_break on the engine class), and
    CANCEL, which the command line sets on Ctrl-C."""
    return CANCEL.is_set() or engine.test_break()


def _workers(stats) -> str:
    n = stats.get("threads", 1)
    if stats.get("parallel") == "dask":
        return f" | Dask: {stats.get('workers', 0)} workers, {n} threads"
    return f" | {n} {stats.get('parallel', 'threads')}" if n > 1 else ""


def _status(engine, text):
    """update_stats, also kept in LAST_RENDER["status"] (the last 100 lines) for tools and tests."""
    engine.update_stats("", text)
    lines = LAST_RENDER.setdefault("status", [])
    lines.append(text)
    del lines[:-100]


def settings_from_scene(scene, view_layer=None):
    RenderSettings = core_import("render", "RenderSettings")
    # Film > Transparent: Combined's alpha is the coverage the core estimates
    data = passes_mod.core_data_passes(passes_mod.data_passes(view_layer, scene.duality))
    return RenderSettings(**settings_dict(scene.duality), batch_size=BATCH_SIZE,
                          alpha=bool(getattr(scene.render, "film_transparent", False)), data_passes=data)


def prestart_workers(parallel: str, threads: int, samples: int = None, integrators=("pt", "bpt")) -> None:
    """Start the render workers (core.workers.prestart) while the scene is read and
    exported, unless the render is to use threads or is small (`samples`, camera samples
    in all: addon.batching.small_render; 'auto' may still hand it to workers once the first
    batch is done); the render decides whether it uses them. DUALITY_PARALLEL
    overrides `parallel`, as in the core. The workers load the kernels of `integrators`."""
    forced = os.environ.get("DUALITY_PARALLEL", "").strip().lower()
    if (forced or str(parallel).lower()) == "threads":
        return
    if samples is not None and small_render(samples):
        return
    count, _ = core_import("render", "worker_count")(threads)
    core_import("workers", "prestart")(count, tuple(integrators))


def _camera_samples(scene, settings) -> int:
    """Pixels x samples of the render the scene's settings ask for (the border ignored)."""
    r = scene.render
    scale = r.resolution_percentage / 100.0
    return int(r.resolution_x * scale) * int(r.resolution_y * scale) * int(settings.spp)


def _write(render_pass, image, alpha=None):
    """Write an (H, W, 3) top-row-first image into a pass (Blender's rows run bottom-up);
    a fourth channel gets `alpha` (H, W), or 1."""
    import numpy as np
    h, w, _ = image.shape
    ch = render_pass.channels
    data = np.ones((h, w, ch), np.float32)
    data[:, :, :min(ch, 3)] = image[::-1, :, :min(ch, 3)]
    if alpha is not None and ch >= 4:
        data[:, :, 3] = alpha[::-1]
    try:
        render_pass.rect.foreach_set(data.ravel())
    except (AttributeError, TypeError):
        try:                                       # Blender 3.x: one row per pixel
            render_pass.rect.foreach_set(data.reshape(-1, ch))
        except (AttributeError, TypeError):        # a list: ~100x slower (0.05 s for 256x256)
            render_pass.rect = data.reshape(-1, ch).tolist()


def _hms(seconds):
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 3600:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 \
        else f"{seconds // 60:02d}:{seconds % 60:02d}"


def _rate(rays_per_second):
    return f"{rays_per_second / 1e6:.2f} Mrays/s" if rays_per_second >= 1e5 else f"{rays_per_second / 1e3:.1f} krays/s"


class _Progress:
    """The core's progress callback: stats line, progress bar, and the image every 0.5 s."""

    def __init__(self, engine, result, settings):
        self.engine, self.result, self.settings = engine, result, settings
        self.label = f"Duality {settings.integrator.upper()}"
        self.last_image = 0.0
        self.spp_total = settings.spp

    def __call__(self, p):
        eng = self.engine
        frac = p.samples_done / p.samples_total if p.samples_total else 1.0
        eng.update_progress(min(frac, 1.0))
        rate = p.rays / p.elapsed if p.elapsed > 0 else 0.0
        remaining = p.elapsed / frac * (1 - frac) if frac > 0 else 0.0
        if self.settings.time_limit:
            remaining = min(remaining, max(self.settings.time_limit - p.elapsed, 0.0))
        _status(eng, f"{self.label} | Sample {p.spp_done:.0f}/{self.spp_total} | {_rate(rate)} | "
                     f"Remaining {_hms(remaining)}")
        now = time.perf_counter()
        if now - self.last_image >= UPDATE_INTERVAL and frac < 1.0:
            self.last_image = now
            combined = self.result.layers[0].passes.get(passes_mod.COMBINED)
            if combined is not None:
                _write(combined, p.film.image(p.film.combined), p.film.alpha_image() if self.settings.alpha else None)
                eng.update_result(self.result)
                LAST_RENDER["image_updates"] += 1


def render_depsgraph(engine, depsgraph):
    """Render one view layer of `depsgraph` into Blender's render result. Never raises:
    problems go to engine.report and LAST_RENDER["error"]; Esc (cancel_requested) and a
    KeyboardInterrupt end it as a cancel. However it ends, it leaves Blender a result it
    can write (see _Layer.close)."""
    # numpy and the core are imported in _Layer, not at module level, so that the add-on
    # registers without them (Debian's Blender has no numpy unless python3-numpy is installed)
    record = {"ok": False, "cancelled": False, "error": None, "warnings": [], "view_layer": depsgraph.view_layer.name,
              "size": None, "frame": None, "crop": None, "passes": [], "settings": {}, "stats": {}, "result": None, "export": None,
              "status": [], "image_updates": 0}
    LAST_RENDER.clear()
    LAST_RENDER.update(record)
    layer = _Layer(engine, depsgraph)
    try:
        problem = dependency_problem()
        if problem is not None:
            layer.fail(f"Duality cannot render: {problem}. Reinstall the add-on package for this Blender's Python.")
            return
        layer.run()
    except KeyboardInterrupt:
        LAST_RENDER["cancelled"] = True
    except Exception as exc:        # noqa: BLE001 - sorted in _Layer.failed
        layer.failed(exc)
    finally:
        layer.close()


class _Cancelled(Exception):
    """Esc before the sampling started (export, memory check or the acceleration build)."""


class _Layer:
    """One view layer's render, phase by phase: export, memory check, acceleration build,
    sampling, writing the passes. Each phase asks cancel_requested (during the long ones
    every ~0.1 s)."""

    def __init__(self, engine, depsgraph):
        self.engine, self.depsgraph = engine, depsgraph
        self.scene = depsgraph.scene
        self.view_layer = depsgraph.view_layer.name
        self.t_start = time.perf_counter()
        self.result = None          # Blender's render result, between begin_result and end_result
        self.ended = False
        self.tech_passes = []
        self.data_passes = []

    def cancel(self) -> bool:
        return cancel_requested(self.engine)

    def warn(self, msg) -> None:
        if not CALLER_PRINTS_WARNINGS.is_set():
            self.engine.report({"WARNING"}, msg)

    def fail(self, msg) -> None:
        LAST_RENDER["error"] = msg
        self.engine.report({"ERROR"}, msg)

    def failed(self, exc) -> None:
        SceneError = core_import("scene", "SceneError")
        if isinstance(exc, _Cancelled) or type(exc).__name__ == "ExportCancelled":
            LAST_RENDER["cancelled"] = True
        elif isinstance(exc, SceneError):
            self.fail(f"Duality: {exc}")
        else:                       # a bug must end the render cleanly, not hang Blender
            traceback.print_exc()
            self.fail(f"Duality: internal error {type(exc).__name__}: {exc}")

    def run(self) -> None:
        view_layer = self.depsgraph.view_layer
        settings = settings_from_scene(self.scene, view_layer)
        self.data_passes = passes_mod.data_passes(view_layer, self.scene.duality)
        LAST_RENDER["settings"] = dict(vars(settings))
        address = self.scene.duality.dask_scheduler.strip()
        if not address:
            prestart_workers(settings.parallel, settings.threads, _camera_samples(self.scene, settings),
                             (str(settings.integrator).lower(),))
        exported, job = self._prefetched(address, settings)
        ahead = job is not None             # issued while the frame before rendered
        lens = type(exported.scene.camera).__name__ == "ThinLensCamera"
        self.tech_passes = passes_mod.render_passes(self.scene.duality, lens)
        check_memory(settings, *exported.film.size, len(self.tech_passes), lens)
        if address:
            prepare_seconds = 0.0           # the workers build the scene
            job = job or self._cluster_job(address, exported.scene, settings)
            if frames.ISSUING.is_set():     # `duality render --frames`: issued now, rendered next
                frames.keep(self.scene, self.view_layer, address, exported, job, settings)
                LAST_RENDER.update(ok=True, issued=True)
                return
        else:
            t_prep = time.perf_counter()
            prep = self._prepare(exported.scene)
            prepare_seconds = time.perf_counter() - t_prep
        self._begin(exported)
        progress = _Progress(self.engine, self.result, settings)
        out = job.collect(progress, self.cancel) if address else self._sample(prep, settings, progress)
        cancelled = self._write(out) or out.cancelled
        self._stamp(out, settings)
        self._end()
        stats = dict(out.stats)
        stats.update(exported.stats)
        stats["prepare_seconds"] = prepare_seconds
        stats["total_seconds"] = time.perf_counter() - self.t_start
        if address:
            stats["issued_ahead"] = ahead
        LAST_RENDER.update(ok=True, cancelled=cancelled, stats=stats, result=out)
        self._report(out, stats, settings, cancelled)

    def _prepare(self, scene):
        prepare = core_import("render", "prepare")
        _status(self.engine, "Duality | Building acceleration structure")
        prep = prepare(scene, self.cancel)
        if prep is None or self.cancel():
            raise _Cancelled()
        for w in prep.warnings:
            self.warn(w)
            LAST_RENDER["warnings"].append(w)
        return prep

    def _prefetched(self, address, settings):
        """(the exported scene, its cluster job or None): the frame's job when `duality
        render --frames` issued it ahead (addon.frames) for these settings, else a new export."""
        ahead = frames.take(self.scene, self.view_layer, address, settings) if address and not frames.ISSUING.is_set() else None
        if ahead is None:
            return self._export(), None
        LAST_RENDER["warnings"] = list(ahead.exported.warnings)
        LAST_RENDER["export"] = ahead.exported
        for w in ahead.exported.warnings:
            self.warn(w)
        return ahead.exported, ahead.job

    def _cluster_job(self, address, scene, settings):
        from . import deps
        problem = deps.provide_cluster()
        if problem is not None:
            raise core_import("scene", "SceneError")(problem)
        _status(self.engine, f"Duality | Sending the scene to the Dask cluster at {address}")
        return core_import("cluster", "Job")(core_import("cluster", "connect")(address), scene, settings)

    def _export(self):
        from .export import export_scene
        _status(self.engine, "Duality | Exporting scene")
        eng = self.engine
        res_x, res_y = getattr(eng, "resolution_x", 0), getattr(eng, "resolution_y", 0)
        exported = export_scene(self.depsgraph, camera=getattr(eng, "camera_override", None),
                                resolution=(res_x, res_y) if res_x > 0 and res_y > 0 else None,
                                cancel=self.cancel, warn=self.warn)
        LAST_RENDER["warnings"] = list(exported.warnings)
        LAST_RENDER["export"] = exported         # the core Scene as exported (tests, debugging)
        if self.cancel():
            raise _Cancelled()
        return exported

    def _add_passes(self) -> None:
        for dp in self.data_passes:
            self.engine.add_pass(dp.name, len(dp.channels), dp.channels, layer=self.view_layer)
        for tp in self.tech_passes:
            self.engine.add_pass(tp.name, 3, "RGB", layer=self.view_layer)

    def _begin(self, exported) -> None:
        SceneError = core_import("scene", "SceneError")
        self._add_passes()
        width, height = exported.film.size
        self.result = self.engine.begin_result(0, 0, width, height, layer=self.view_layer)
        r = self.result
        if (r.resolution_x, r.resolution_y) != (width, height):
            raise SceneError(f"render window mismatch: Blender's result is {r.resolution_x}x{r.resolution_y}, "
                             f"the exported camera window {width}x{height} (border {exported.film.crop})")
        LAST_RENDER.update(size=(width, height), frame=(exported.film.width, exported.film.height),
                           crop=exported.film.crop, passes=[passes_mod.COMBINED] + [p.name for p in self.data_passes] +
                           [p.name for p in self.tech_passes])

    def _sample(self, prep, settings, progress):
        core_render = core_import("render", "render")
        return core_render(prep, settings, progress=progress, cancel=self.cancel)

    def _write(self, out) -> bool:
        """Write the passes into the result, Combined first; True when cancel came before
        the last (the rest stay black)."""
        import numpy as np
        _status(self.engine, "Duality | Writing passes")
        layer = self.result.layers[0]
        _write(layer.passes[passes_mod.COMBINED], out.image, out.alpha)
        for dp in self.data_passes:
            img = out.noisy if dp.core == passes_mod.NOISY else out.data.get(dp.core)
            rp = layer.passes.get(dp.name)
            if rp is not None and img is not None:
                _write(rp, img, out.alpha)
        for tp in self.tech_passes:
            if self.cancel():
                return True
            images = out.unweighted if tp.unweighted else out.techniques
            img = images.get((tp.s, tp.t))
            rp = layer.passes.get(tp.name)
            if rp is not None:
                _write(rp, img if img is not None else np.zeros_like(out.image))
        return False

    def _stamp(self, out, settings) -> None:
        """The render's figures in the file's metadata, as Cycles writes its own
        (duality.<view layer>.samples ...): an EXR says how many samples it holds."""
        get_result = getattr(self.engine, "get_result", None)
        result = get_result() if get_result is not None else None
        if result is None or not hasattr(result, "stamp_data_add_field"):
            return
        prefix = f"duality.{self.view_layer}."
        fields = {"samples": out.stats.get("samples", 0), "spp": f"{out.spp:g}", "integrator": settings.integrator,
                  "seed": settings.seed, "render_time": f"{out.stats.get('wall_seconds', 0.0):.3f}"}
        if out.stats.get("parallel") == "dask":
            fields.update(dask_workers=out.stats.get("workers", 0), dask_chunks=out.stats.get("chunks", 0))
        for name, value in fields.items():
            result.stamp_data_add_field(prefix + name, str(value))

    def _end(self) -> None:
        result, self.result = self.result, None
        self.ended = True
        # never end_result(cancel=True): Blender 5.0 then crashes writing a multilayer EXR
        self.engine.end_result(result)

    def close(self) -> None:
        """End the result Blender has been given, as it is (never end_result(cancel=True):
        Blender 5.0 then crashes, SIGSEGV, writing a multilayer EXR). A cancel before there
        was one ends a 1x1 tile: without any result the EXR writer crashes too, and a whole
        empty result would allocate every pass of the frame. After an error there is none:
        Blender reports it and writes no file."""
        if self.ended:
            return
        try:
            if self.result is None and LAST_RENDER.get("error") is None:
                self.result = self.engine.begin_result(0, 0, 1, 1, layer=self.view_layer)
            if self.result is not None:
                self._end()
        except Exception:               # noqa: BLE001 - nothing more to give Blender
            traceback.print_exc()

    def _report(self, out, stats, settings, cancelled) -> None:
        for w in out.warnings:
            if w not in LAST_RENDER["warnings"]:      # the render's own, e.g. workers that did not start
                self.warn(w)
                LAST_RENDER["warnings"].append(w)
        rate = stats.get("rays_per_second", 0.0)
        _status(self.engine, f"Duality {settings.integrator.upper()} | {'Cancelled' if cancelled else 'Done'} | "
                             f"{out.spp:.0f} spp in {stats['wall_seconds']:.2f} s | {_rate(rate)}"
                             f"{_workers(stats)}")
        self.engine.update_progress(1.0)


def blender_pass_bytes(width: int, height: int, n_technique_passes: int) -> int:
    """Memory Blender's render result takes: 4 bytes per channel, Combined's 4 and each
    technique pass's 3, and one pass-sized buffer _write fills."""
    return 4 * width * height * (4 + 3 * n_technique_passes + 4)


def check_memory(settings, width: int, height: int, n_technique_passes: int, lens: bool) -> None:
    """SceneError when the films (core) and Blender's passes do not fit in the memory available."""
    check, estimate_bytes = core_import("render", "check_memory", "estimate_bytes")
    films = estimate_bytes(settings, width, height, lens)
    passes = blender_pass_bytes(width, height, n_technique_passes)
    check(films + passes, f"{width}x{height} with {n_technique_passes} technique passes "
                          f"(films {films / 2 ** 30:.1f} GB, Blender's passes {passes / 2 ** 30:.1f} GB)",
          "turn off Technique Passes or their Unweighted versions, lower Max Pass Length, or lower the resolution")


def preview_settings(scene):
    """Material, world and light previews: the viewport's integrator and path length, the
    Preview Samples, in threads (a preview never waits for worker processes)."""
    from .viewport import view_settings
    settings = view_settings(scene)
    settings.spp = int(scene.duality.preview_samples)
    settings.parallel = "threads"
    settings.batch_size = 1 << 15                # small previews: several batches, each cancellable
    return settings


def render_preview(engine, depsgraph) -> None:
    """Render a material / world / light preview (Blender's preview scene; the add-on's
    settings come with it). Silent: its warnings are about Blender's preview objects, not
    the user's scene; it never touches LAST_RENDER. Esc or a new preview cancels it."""
    from .export import ExportCancelled, export_scene
    cancel = lambda: cancel_requested(engine)
    try:
        if dependency_problem() is not None:
            return
        prepare, core_render = core_import("render", "prepare", "render")
        res = (engine.resolution_x, engine.resolution_y)
        exported = export_scene(depsgraph, resolution=res if min(res) > 0 else None, cancel=cancel,
                                allow_empty=True)
        width, height = exported.film.size
        if exported.stats["empty"]:              # a black world's preview: nothing there, black
            _preview_result(engine, width, height, None)
            return
        prep = prepare(exported.scene, cancel)
        if prep is None:
            return
        _preview_result(engine, width, height, core_render(prep, preview_settings(depsgraph.scene), cancel=cancel))
    except ExportCancelled:
        pass
    except Exception:               # noqa: BLE001 - a preview must never break Blender's preview job
        traceback.print_exc()


def _preview_result(engine, width, height, out) -> None:
    """Hand a preview's image (the core's render result; None: black) to Blender."""
    import numpy as np
    result = engine.begin_result(0, 0, width, height)
    try:
        image = out.image if out is not None else np.zeros((height, width, 3), np.float32)
        _write(result.layers[0].passes[passes_mod.COMBINED], image, out.alpha if out is not None else None)
        if out is None or not out.cancelled:
            PREVIEWS.update(count=PREVIEWS["count"] + 1, size=(width, height))
    finally:
        engine.end_result(result)


class DualityRenderEngine(bpy.types.RenderEngine):
    bl_idname = "DUALITY"
    bl_label = "Duality"
    bl_use_preview = True                    # material, world and light previews render with Duality
    bl_use_shading_nodes_custom = False      # materials use Blender's standard shader nodes
    bl_use_eevee_viewport = True             # Material Preview in the viewport keeps working

    def render(self, depsgraph):
        if self.is_preview:
            render_preview(self, depsgraph)
        else:
            render_depsgraph(self, depsgraph)

    def view_update(self, context, depsgraph):
        from .viewport import view_update
        view_update(self, context, depsgraph)

    def view_draw(self, context, depsgraph):
        from .viewport import view_draw
        view_draw(self, context, depsgraph)

    def __del__(self):
        try:
            session = getattr(self, "_view_session", None)
        except ReferenceError:         # Blender freed the engine first: the render loop sees it
            return
        if session is not None:
            session.stop()

    def update_render_passes(self, scene=None, renderlayer=None):
        if scene is None or renderlayer is None:
            return
        self.register_pass(scene, renderlayer, passes_mod.COMBINED, 4, "RGBA", "COLOR")
        props = getattr(scene, "duality", None)
        for dp in passes_mod.data_passes(renderlayer, props):
            self.register_pass(scene, renderlayer, dp.name, len(dp.channels), dp.channels, dp.kind)
        for tp in passes_mod.render_passes(props, passes_mod.camera_has_lens(getattr(scene, "camera", None))):
            self.register_pass(scene, renderlayer, tp.name, 3, "RGB", "COLOR")


classes = (DualityRenderEngine,)


@bpy.app.handlers.persistent
def _stop_viewports(*_args):
    """A file is about to load: the rendered viewports of this one end."""
    viewport = sys.modules.get(f"{__package__}.viewport")
    if viewport is not None:
        viewport.stop_all()


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    if _stop_viewports not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_stop_viewports)


def unregister():
    if _stop_viewports in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_stop_viewports)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)


def release():
    """Drop what rendering keeps between renders (the add-on is disabled): the viewport
    renders, the last render's record (its images, the exported scene) and the idle worker
    processes."""
    viewport = sys.modules.get(f"{__package__}.viewport")
    if viewport is not None:
        viewport.stop_all()
    LAST_RENDER.clear()
    frames.drop_all()
    cluster = sys.modules.get(f"{CORE_PACKAGE}.cluster")
    if cluster is not None:             # clients closed, local clusters stopped
        cluster.disconnect()
    workers = sys.modules.get(f"{CORE_PACKAGE}.workers")
    if workers is not None:
        workers.shutdown()
