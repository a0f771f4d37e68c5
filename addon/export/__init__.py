"""Blender depsgraph -> core.scene.Scene.

`export_scene(depsgraph, ...)` is the one entry point: every instance the render depsgraph
holds (objects, collection / geometry-nodes / particle instances, each with its world
matrix) becomes core meshes or emitters; objects hidden from render are not in a render
depsgraph at all. Unsupported features never raise: they give one warning each (naming
the object, material or node) and the nearest supported behaviour. Bad input that cannot
be rendered (no camera) raises core.scene.SceneError with a message naming the culprit.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from .camera import Film, export_camera, film_from_render
from .lights import export_light
from .materials import MaterialTable
from .meshes import CONVERTED, GeometryCache, object_random
from .report import Warnings
from .settings import camera_clip, collection_settings, object_settings, render_settings
from .images import Images
from .world import export_world
from .._core import core_import


class ExportCancelled(Exception):
    """The cancel callback asked to stop (Esc during export)."""


@dataclass
class ExportResult:
    scene: object                         # core.scene.Scene
    film: Film
    warnings: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)


def _render_warnings(scene, warn):
    r = scene.render
    if getattr(r, "use_motion_blur", False):
        warn("render: motion blur is not supported by the core yet; rendering the current frame instant")
    if getattr(r, "use_multiview", False):
        warn("render: stereoscopy / multi-view is not supported; only the first view is rendered")


def _camera(depsgraph, camera, resolution, view, warnings):
    """(evaluated camera object or None, Film, core camera) of the render or the view."""
    SceneError = core_import("scene", "SceneError")
    scene = depsgraph.scene
    if view is not None:
        return None, Film(int(view.width), int(view.height), None), view
    cam_obj = camera or scene.camera
    if cam_obj is None:
        raise SceneError(f"scene '{scene.name}' has no camera: add one and set it as the scene camera")
    cam_eval = cam_obj.evaluated_get(depsgraph) if hasattr(cam_obj, "evaluated_get") else cam_obj
    film = film_from_render(scene.render, resolution)
    return cam_eval, film, export_camera(cam_eval, scene.render, film, warnings)


def export_scene(depsgraph, camera=None, resolution=None, cancel: Optional[Callable[[], bool]] = None,
                 warn: Optional[Callable[[str], None]] = None, view=None, store=None,
                 allow_empty: bool = False, images=None) -> ExportResult:
    """Export the evaluated scene of `depsgraph`.

    camera: camera object to render from (default: the scene camera; the engine passes its
    camera_override). resolution: (width, height) of the full frame (default: from the
    render settings with the percentage). cancel: polled once per object and between the
    steps of reading a mesh; when it returns True, ExportCancelled is raised. warn: also called with each warning as it arises.
    view: a core camera to render from instead (the rendered viewport's view; camera and
    resolution are then unused). store: a meshes.MeshStore keeping the geometry read from
    one export to the next (stats["meshes_read"] counts what this one read); images: an
    images.ImageStore keeping what was read of each image (stats["images_read"]). allow_empty:
    a scene with no geometry and no light is exported (stats["empty"]: a preview of a black
    world is black) instead of refused."""
    Scene, SceneError, ThinLensCamera = core_import("scene", "Scene", "SceneError", "ThinLensCamera")
    t0 = time.perf_counter()

    def check():
        if cancel is not None and cancel():
            raise ExportCancelled()

    warnings = Warnings(warn)
    scene = depsgraph.scene
    cam_eval, film, sensor = _camera(depsgraph, camera, resolution, view, warnings)
    _render_warnings(scene, warnings)
    view_layer = getattr(depsgraph, "view_layer", None)
    render_settings(scene, view_layer, warnings)
    if view_layer is not None:
        collection_settings(view_layer.layer_collection, warnings)

    read_images = Images(images)
    materials = MaterialTable(warnings, read_images)
    geometry = GeometryCache(materials, warnings, check, store, uv_pass=bool(getattr(view_layer, "use_pass_uv", False)),
                             override=getattr(view_layer, "material_override", None))
    meshes, lights, n_seen = _instances(depsgraph, geometry, warnings, check, view_layer)
    if store is not None:
        store.keep_only(geometry.users)
    lights += export_world(scene.world, warnings, transparent=bool(getattr(scene.render, "film_transparent", False)),
                           images=read_images)
    read_images.finish()
    if cam_eval is not None and isinstance(sensor, ThinLensCamera):      # the others clip
        camera_clip(cam_eval, meshes, warnings)
    warnings.flush()
    if not meshes and not lights and not allow_empty:
        raise SceneError(f"scene '{scene.name}' has nothing to render: no visible geometry and no lights")
    out = Scene(meshes=meshes, materials=materials.materials, lights=lights, camera=sensor,
                transparent_max_bounces=transparent_bounces(scene), mist=mist(scene.world))
    stats = _stats(out, n_seen, geometry.read, read_images.read)
    stats["export_seconds"] = time.perf_counter() - t0
    return ExportResult(out, film, list(warnings), stats)


def _instances(depsgraph, geometry, warnings, check, view_layer):
    """(meshes, lights, instances seen) of the depsgraph's object instances: each mesh-like
    instance through `geometry` (a GeometryCache), each light exported; the objects'
    unhonoured settings named once per object."""
    meshes, lights = [], []
    # Curves, text, surfaces and metaballs: recent Blenders also present their evaluated
    # geometry as a separate MESH instance (whose `original` is the curve object), older
    # ones only the object itself. Both are read; the converted object is kept only when
    # no such mesh instance appeared, so nothing is rendered twice.
    converted, presented, checked = [], set(), set()
    n_seen = 0
    for inst in depsgraph.object_instances:
        n_seen += 1
        check()
        obj = inst.object
        if not getattr(inst, "show_self", True):
            continue          # an instancer whose own geometry is hidden (it shows its instances)
        if obj.type in ("CAMERA", "EMPTY"):
            continue
        if obj.as_pointer() not in checked:      # once per object, not per instance of it
            checked.add(obj.as_pointer())
            object_settings(obj, warnings)
        if obj.type == "LIGHT":
            lights += export_light(obj, inst.matrix_world, warnings)
            continue
        original = obj.original
        if obj.type == "MESH" and original is not None and original.type in CONVERTED:
            presented.add(original.as_pointer())
        hold, seen = is_holdout(inst, view_layer), bool(getattr(obj, "visible_camera", True))
        if obj.type in CONVERTED:
            out = []
            geometry.add_instance(obj, inst.matrix_world, out, object_random(inst), hold, seen)
            converted += [(original.as_pointer(), m) for m in out]
        else:
            geometry.add_instance(obj, inst.matrix_world, meshes, object_random(inst), hold, seen)
    meshes += [m for ptr, m in converted if ptr not in presented]
    return meshes, lights, n_seen


def transparent_bounces(scene) -> int:
    """How many surfaces of alpha a ray passes at most: Cycles' Light Paths > Max Bounces >
    Transparent (8 where the scene has no Cycles settings, Cycles' default)."""
    return max(int(getattr(getattr(scene, "cycles", None), "transparent_max_bounces", 8)), 0)


def is_holdout(inst, view_layer) -> bool:
    """Whether a depsgraph instance is a Holdout: its object's Visibility > Holdout, or a
    Holdout collection of the view layer it is in (Blender's Object.holdout_get, which
    Cycles reads), or the same of the object instancing it."""
    for obj in (inst.object, getattr(inst, "parent", None) if getattr(inst, "is_instance", False) else None):
        if obj is None:
            continue
        original = getattr(obj, "original", None) or obj
        if getattr(original, "is_holdout", False):
            return True
        get = getattr(original, "holdout_get", None)
        if get is not None and view_layer is not None:
            try:
                if get(view_layer=view_layer):
                    return True
            except (TypeError, RuntimeError):
                pass
    return False


MIST_FALLOFF = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}


def mist(world):
    """The Mist pass's ramp from World > Mist Pass (Blender's defaults without a world)."""
    Mist = core_import("scene", "Mist")
    settings = getattr(world, "mist_settings", None)
    if settings is None:
        return Mist()
    return Mist(float(settings.start), float(settings.depth), MIST_FALLOFF.get(settings.falloff, 2.0))


def _stats(scene, n_seen: int, meshes_read, images_read) -> dict:
    return {"instances": n_seen, "mesh_instances": len(scene.meshes),
            "triangles": sum(len(m.indices) for m in scene.meshes), "lights": len(scene.lights),
            "materials": len(scene.materials), "meshes_read": list(meshes_read), "images_read": list(images_read),
            "empty": not scene.meshes and not scene.lights}
