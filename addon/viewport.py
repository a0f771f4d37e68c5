"""The rendered viewport: one ViewSession per 3D view in Rendered shading.

Blender calls the engine's view_update (in its main thread, where Blender's data may be
read) after each change and view_draw at each redraw. view_update sorts the depsgraph's
updates (view_updates.sort_updates), exports again only what they ask for, and restarts
the render loop (progressive.Progressive) with the new scene; view_draw follows the
view's matrices (a view or camera move restarts the render with the new camera, nothing
exported) and draws the latest frame (display.py). The session ends when Blender frees
the engine (the view leaves Rendered shading), when a file is loaded, at quit, or when the
add-on is disabled (stop_all)."""
from __future__ import annotations

import atexit
import traceback
import weakref

import numpy as np

from . import progressive
from .properties import settings_dict
from .view_camera import project, region_camera, render_region, view_clip
from .view_updates import sort_updates

_SESSIONS = weakref.WeakSet()


def stop_all(wait: float = 0.0) -> None:
    """End every viewport render (a file is loaded, the add-on is disabled, Blender quits),
    waiting up to `wait` seconds for each loop to end."""
    for session in list(_SESSIONS):
        session.stop(wait)


atexit.register(stop_all, 2.0)      # before Python's own end: no render thread outlives it


def pause_scene(paused: bool, scene_name: str) -> None:
    """Viewport > Pause of scene `scene_name`: its viewport renders hold after their current
    pass, or go on (another scene's views keep their own setting)."""
    for session in list(_SESSIONS):
        if session.scene_name == scene_name:
            session.loop.pause(paused)


def pixel_size(context, scene) -> int:
    """Render pixels per screen pixel: the scene's Viewport Pixel Size, AUTO following the
    interface scale (Preferences > Interface > Resolution Scale, as Cycles)."""
    value = getattr(scene.render, "preview_pixel_size", "AUTO")
    if value != "AUTO":
        return max(1, int(value))
    system = getattr(getattr(context, "preferences", None), "system", None)
    return max(1, int(round(getattr(system, "pixel_size", 1.0))))


def view_border(context, scene):
    """The view's render region as fractions (min_x, min_y, max_x, max_y) of it, y up:
    in camera view the scene's Render Region within the camera frame, in a free view the
    view's own (View > Render Region); the whole view without one."""
    rv3d, space = context.region_data, getattr(context, "space_data", None)
    whole = (0.0, 0.0, 1.0, 1.0)
    if getattr(rv3d, "view_perspective", "") == "CAMERA":
        r = scene.render
        if not r.use_border or scene.camera is None:
            return whole
        cam = scene.camera
        m = np.array(cam.matrix_world, np.float64)
        corners = np.array([list(v) + [1.0] for v in cam.data.view_frame(scene=scene)]) @ m.T
        frame = project(rv3d.view_matrix, rv3d.window_matrix, corners[:, :3])
        lo, hi = frame.min(axis=0), frame.max(axis=0)
        return (lo[0] + r.border_min_x * (hi[0] - lo[0]), lo[1] + r.border_min_y * (hi[1] - lo[1]),
                lo[0] + r.border_max_x * (hi[0] - lo[0]), lo[1] + r.border_max_y * (hi[1] - lo[1]))
    if space is not None and getattr(space, "use_render_border", False):
        return (space.render_border_min_x, space.render_border_min_y, space.render_border_max_x, space.render_border_max_y)
    return whole


def view_settings(scene):
    """The core RenderSettings of the viewport's passes: the scene's, with the viewport's
    integrator, MIS heuristic and path length."""
    from ._core import core_import
    RenderSettings = core_import("render", "RenderSettings")
    props = scene.duality
    values = settings_dict(props)
    values.update(integrator=props.viewport_integrator.lower(), max_length=int(props.viewport_max_length),
                  mis=props.viewport_mis.lower(), spp=1, technique_films=False)
    settings = RenderSettings(**values, alpha=bool(getattr(scene.render, "film_transparent", False)))
    settings.validate()
    return settings


def export_key(depsgraph) -> tuple:
    """What of a scene update changes the export though it names no object or data-block:
    the objects shown (hidden ones leave the depsgraph), the world, Film > Transparent."""
    scene = depsgraph.scene
    world = scene.world.as_pointer() if scene.world is not None else 0
    shown = tuple(sorted(obj.name for obj in depsgraph.objects))
    return shown, world, bool(getattr(scene.render, "film_transparent", False))


def settings_key(scene) -> tuple:
    """What of the scene's settings the viewport render depends on."""
    props = scene.duality
    return (tuple(sorted(view_settings(scene).__dict__.items())), int(props.viewport_samples),
            props.viewport_show, props.viewport_technique_s,
            props.viewport_technique_t, props.viewport_unweighted, int(props.viewport_start_resolution))


def _redraw_of(engine):
    """The session's redraw(tag): tags the engine's view for a redraw; False once Blender
    has freed the engine (the session holds no reference that would keep it)."""
    ref = weakref.ref(engine)

    def redraw(tag: bool) -> bool:
        e = ref()
        if e is None:
            return False
        if tag:
            e.tag_redraw()
        else:
            e.is_preview            # raises ReferenceError once Blender freed the engine
        return True
    return redraw


def view_update(engine, context, depsgraph) -> None:
    """The engine's view_update: start the session or pass it the update. A scene that
    cannot be rendered is said in the view's header, never raised into Blender's redraw."""
    from .engine import dependency_problem
    problem = dependency_problem()
    if problem is not None:
        engine.update_stats("", f"Duality cannot render: {problem}")
        return
    session = getattr(engine, "_view_session", None)
    try:
        if session is None:
            session = engine._view_session = ViewSession(_redraw_of(engine))
            # Blender invalidates the engine before it drops it, so __del__ cannot reach the
            # session: the loop ends when the engine's Python object goes, paused or not
            weakref.finalize(engine, session.loop.stop)
        session.error = None
        session.update(depsgraph, context)
    except Exception as exc:      # noqa: BLE001 - the header says it; the view goes on
        if session is not None:
            session.error = _message(exc)
        engine.update_stats("", f"Duality: {_message(exc)}")


def view_draw(engine, context, depsgraph) -> None:
    """The engine's view_draw: follow the view, draw the latest frame, say how far it is."""
    from .display import Display
    session = getattr(engine, "_view_session", None)
    if session is None:
        return
    scene = depsgraph.scene
    try:
        session.draw_view(context, depsgraph)
    except Exception as exc:      # noqa: BLE001
        session.error = _message(exc)
    try:
        if getattr(engine, "_display", None) is None:
            engine._display = Display()
        engine._display.draw(engine, context, scene, session.loop.frame)
        engine.update_stats("", session.header(scene))
    except Exception as exc:      # noqa: BLE001 - a redraw must never raise into Blender
        traceback.print_exc()
        engine.update_stats("", f"Duality: {_message(exc)}")


def _message(exc) -> str:
    if type(exc).__name__ == "SceneError":
        return str(exc)
    return f"internal error {type(exc).__name__}: {exc}"


class ViewSession:
    """The scene a rendered viewport shows, kept between updates, and its render loop.
    `redraw(tag)` tags the view for redrawing (when `tag`) and says whether it still exists."""

    def __init__(self, redraw, warn=print):
        from .export.images import ImageStore
        from .export.meshes import MeshStore
        self.store = MeshStore()
        self.images = ImageStore()
        self.warn = warn
        self.exported = None          # export.ExportResult of the last export
        self.camera = None            # the view's core camera (full resolution)
        self.view_key = None
        self.settings_key = None
        self.export_key = None
        self.exports = []             # meshes_read of each export (tests: what was read again)
        self.images_read = []         # ... and images_read
        self.scene_name = None        # the scene the view shows
        self.loop = progressive.Progressive(redraw)
        self.warnings = []
        self.error = None
        _SESSIONS.add(self)

    def header(self, scene) -> str:
        """The line in the view's header: the sample count, what is shown, problems."""
        loop, frame = self.loop, self.loop.frame
        error = self.error or loop.error
        if error:
            return f"Duality: {error}"
        props = scene.duality
        label = f"Duality {props.viewport_integrator}"
        if frame is None:
            return f"{label} | Preparing"
        if props.viewport_pause:
            label += " | Paused"
        total = int(props.viewport_samples)
        spp = f"Sample {frame.spp:.0f}/{total}" if frame.level == 1 and total else (
            f"Sample {frame.spp:.0f}" if frame.level == 1 else f"Resolution 1/{frame.level}")
        parts = [label, spp] + ([frame.note] if frame.note else [])
        warnings = self.warnings + [w for w in loop.warnings if w not in self.warnings]
        if len(warnings) == 1 and loop.warnings:
            parts.append(warnings[0])                  # e.g. "scene has no light ..."
        elif warnings:
            parts.append(f"{len(warnings)} warnings (console)")
        return " | ".join(parts)

    # ------------------------------------------------------------------ from Blender
    def update(self, depsgraph, context=None, camera=None) -> None:
        """view_update: export what changed and restart. `camera`: the view's core camera
        (else read from the context)."""
        scene = depsgraph.scene
        self.scene_name = scene.name
        if camera is None and context is not None:
            camera = self._camera(context, scene)[0]
        if camera is not None:
            self.camera = camera
        self.loop.pause(scene.duality.viewport_pause)
        if self.exported is None:
            self._export(depsgraph)
        else:
            changes = sort_updates(depsgraph.updates)
            for name in changes.geometry + self._users(depsgraph, changes.meshes):
                self.store.forget(name)
            for name in changes.images:
                self.images.forget(name)
            if changes.export or changes.settings and export_key(depsgraph) != self.export_key:
                self._export(depsgraph)
            elif not (changes.settings and settings_key(scene) != self.settings_key):
                return
        self._restart(context, scene)

    def draw_view(self, context, depsgraph) -> None:
        """view_draw: a moved view restarts the render from its new camera, changed settings
        with them (nothing is exported; a changed Film > Transparent, set from a script
        without an update, is)."""
        scene = depsgraph.scene
        camera, key = self._camera(context, scene)
        if key != self.view_key or settings_key(scene) != self.settings_key:
            self.camera = camera
            if self.exported is None or export_key(depsgraph) != self.export_key:
                self._export(depsgraph)
            self._restart(context, scene)

    def stop(self, wait: float = 0.0) -> None:
        self.loop.stop(wait)

    # ------------------------------------------------------------------ inside
    def _camera(self, context, scene):
        region, rv3d = context.region, context.region_data
        size = pixel_size(context, scene)
        width, height = max(1, region.width // size), max(1, region.height // size)
        crop = render_region(view_border(context, scene), width, height)
        key = (tuple(map(tuple, rv3d.view_matrix)), tuple(map(tuple, rv3d.window_matrix)), width, height, size, crop)
        return region_camera(rv3d, width, height, crop, view_clip(context, scene)), key

    def _users(self, depsgraph, meshes) -> list:
        """The objects whose geometry is one of the data-blocks named in `meshes`."""
        if not meshes:
            return []
        names = set(meshes)
        return [obj.name for obj in depsgraph.objects
                if getattr(getattr(obj.original, "data", None), "name", None) in names]

    def _export(self, depsgraph) -> None:
        from .export import export_scene
        if self.camera is None:
            raise RuntimeError("the viewport has no view to render from")
        self.exported = None          # until this export succeeds: the next update exports again
        import bpy
        self.images.forget_released(bpy.data.images.get)
        images = self.images if self.loop.reuse else None
        exported = export_scene(depsgraph, view=self.camera, store=self.store, images=images, warn=None)
        new = [w for w in exported.warnings if w not in self.warnings]
        for w in new:
            self.warn(w)
        self.warnings = list(exported.warnings)
        self.exported = exported
        self.export_key = export_key(depsgraph)
        self.exports.append(list(exported.stats.get("meshes_read", [])))
        self.images_read.append(list(exported.stats.get("images_read", [])))
        del self.images_read[:-100]
        del self.exports[:-100]

    def _restart(self, context, scene) -> None:
        if self.exported is None or self.camera is None:
            return
        props = scene.duality
        self.settings_key = settings_key(scene)
        if context is not None:
            self.view_key = self._camera(context, scene)[1]
        show = props.viewport_show.lower()
        job = progressive.Job(
            scene=self.exported.scene, camera=self.camera, settings=view_settings(scene), show=show,
            technique=(int(props.viewport_technique_s), int(props.viewport_technique_t)),
            unweighted=bool(props.viewport_unweighted), samples=int(props.viewport_samples),
            start_resolution=int(props.viewport_start_resolution))
        self.loop.restart(job)
