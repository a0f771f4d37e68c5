"""Blender and Cycles settings the core does not honour: one warning each, when set.

Each check reads its property with getattr, so Blender versions without it (light linking
before 4.0, Cycles not registered) simply say nothing. Settings on objects are grouped:
the same setting on many objects is one line naming the first few (report.grouped)."""
from __future__ import annotations

import numpy as np

from .report import grouped, owners

# Object > Visibility > Ray Visibility, beyond Camera (the export honours that one for lights)
RAY_FLAGS = (("visible_diffuse", "diffuse"), ("visible_glossy", "glossy"),
             ("visible_transmission", "transmission"), ("visible_volume_scatter", "volume scatter"))
# View Layer > Filter (Cycles): all on by default
FILTER_FLAGS = (("use_sky", "Environment"), ("use_solid", "Surfaces"), ("use_strand", "Curves"),
                ("use_volumes", "Volumes"), ("use_motion_blur", "Motion Blur"), ("use_ao", "Ambient Occlusion"),
                ("use_grease_pencil", "Grease Pencil"))
NOT_PASSES = ("use_pass_combined", "use_pass_cryptomatte_accurate")     # Combined is written; a setting
CYCLES_PASSES = ("use_pass_volume_direct", "use_pass_volume_indirect", "use_pass_volume_scatter",
                 "use_pass_volume_transmit", "use_pass_volume_majorant", "use_pass_shadow_catcher",
                 "denoising_store_passes", "pass_debug_sample_count", "pass_render_time")


def _off(idblock, flags):
    return [label for attr, label in flags if not getattr(idblock, attr, True)]


def object_settings(obj, warn) -> None:
    """Ray visibility, holdout, shadow catcher, light group and light linking of an object
    (mesh or light) the core renders."""
    off = _off(obj, RAY_FLAGS)
    if obj.type != "LIGHT" and not getattr(obj, "visible_shadow", True):
        off.append("shadow")
    if off:
        what = "lights every surface" if obj.type == "LIGHT" else "is seen by every ray"
        grouped(warn, "object", obj.name, f"ray visibility off ({', '.join(off)}) is not supported by the "
                                          f"core; it {what}")
    if obj.type != "LIGHT":       # lights: the export honours Camera; Holdout / Shadow Catcher do not apply
        if not getattr(obj, "visible_camera", True):
            grouped(warn, "object", obj.name, "'visible to camera' off is not supported yet; the object is shown")
        if getattr(obj, "is_holdout", False):
            grouped(warn, "object", obj.name, "Holdout is not supported by the core; rendered as a normal object")
        if getattr(obj, "is_shadow_catcher", False):
            grouped(warn, "object", obj.name, "Shadow Catcher is not supported by the core; rendered as a normal "
                                              "object")
    if getattr(obj, "lightgroup", ""):
        grouped(warn, "object", obj.name, f"light group '{obj.lightgroup}' is not supported by the core "
                                          f"(no light group passes); its light is in Combined")
    linking = getattr(obj, "light_linking", None)
    for attr, what, does in (("receiver_collection", "light linking", "lights everything"),
                             ("blocker_collection", "shadow linking", "is shadowed by everything")):
        coll = getattr(linking, attr, None)
        if coll is not None:
            grouped(warn, "object", obj.name, f"{what} (collection '{coll.name}') is not supported by the core; "
                                              f"its light {does}")
    for ps in getattr(obj, "particle_systems", ()):
        st = ps.settings
        if st.type == "HAIR" and st.render_type == "PATH":
            grouped(warn, "object", obj.name, f"hair particles '{ps.name}' rendered as strands (Path) are not "
                                              f"supported by the core; not rendered")


def light_settings(obj, warn) -> None:
    """Cast Shadow off (Cycles' own property before 4.0, the light's since)."""
    light = obj.data
    cast = getattr(getattr(light, "cycles", None), "cast_shadow", None)
    if cast is None:
        cast = getattr(light, "use_shadow", True)
    if not cast:
        grouped(warn, "light", obj.name, "Cast Shadow off is not supported by the core; the light casts shadows")


def is_portal(light) -> bool:
    return bool(getattr(getattr(light, "cycles", None), "is_portal", False) or getattr(light, "is_portal", False))


def render_settings(scene, view_layer, warn) -> None:
    """Pixel filter, view layer filter, material override, passes, AOVs, light groups."""
    cyc = getattr(scene, "cycles", None)
    kind = getattr(cyc, "pixel_filter_type", "BOX")
    if kind != "BOX":
        warn(f"render: pixel filter {kind.replace('_', '-').title()} {float(cyc.filter_width):g} px is not "
             f"supported by the core; it filters with a 1-pixel box (Cycles' Box): sharper, with other noise")
    if view_layer is None:
        return
    where = f"view layer '{view_layer.name}'"
    off = _off(view_layer, FILTER_FLAGS)
    if off:
        warn(f"{where}: Filter > {', '.join(off)} off is not supported by the core; rendered as if on")
    override = getattr(view_layer, "material_override", None)
    if override is not None:
        warn(f"{where}: Material Override '{override.name}' is not supported by the core; the objects' own "
             f"materials are rendered")
    passes = [p.identifier[len("use_pass_"):] for p in view_layer.bl_rna.properties
              if p.identifier.startswith("use_pass_") and p.identifier not in NOT_PASSES
              and getattr(view_layer, p.identifier, False)]
    vcyc = getattr(view_layer, "cycles", None)
    passes += [name.replace("use_pass_", "") for name in CYCLES_PASSES if getattr(vcyc, name, False)]
    if passes:
        warn(f"{where}: render passes {', '.join(passes)} are not written by the core (only Combined and its "
             f"strategy passes); they stay empty")
    for what, items in (("shader AOVs", getattr(view_layer, "aovs", ())),
                        ("light groups", getattr(view_layer, "lightgroups", ()))):
        names = [a.name for a in items]
        if names:
            warn(f"{where}: {what} {', '.join(repr(n) for n in names)} are not supported by the core; "
                 f"not written")
    world = scene.world
    if world is not None and getattr(world, "lightgroup", ""):
        warn(f"world '{world.name}': light group '{world.lightgroup}' is not supported by the core; its light "
             f"is in Combined")


def collection_settings(layer_collection, warn) -> None:
    """Holdout and Indirect Only of the view layer's collections (Cycles only)."""
    for child in layer_collection.children:
        if getattr(child, "exclude", False):
            continue
        for attr, label in (("holdout", "Holdout"), ("indirect_only", "Indirect Only")):
            if getattr(child, attr, False):
                warn(f"collection '{child.name}': {label} is not supported by the core; its objects are "
                     f"rendered as normal objects")
        collection_settings(child, warn)


def camera_clip(cam_obj, meshes, warn) -> None:
    """Cycles clips camera rays to clip start .. clip end (view depth); the core does not. Says
    so when some geometry lies beyond clip end or nearer than clip start inside the view."""
    cam = cam_obj.data
    start, end = float(getattr(cam, "clip_start", 0.0)), float(getattr(cam, "clip_end", np.inf))
    m = np.array(cam_obj.matrix_world, np.float64)
    axis = -m[:3, 2] / np.linalg.norm(m[:3, 2])
    origin = m[:3, 3]
    near, far = [], []
    for mesh in meshes:
        depth, lateral = _view_coordinates(mesh, origin, axis)
        if depth.size == 0:
            continue
        if depth.max() > end:
            far.append(mesh.name)
        # in front of the camera, nearer than clip start, and inside a wide (127 deg) view cone
        # (orthographic: inside the view's extent)
        wide = float(cam.ortho_scale) if cam.type == "ORTHO" else 2 * depth
        if np.any((depth > 0) & (depth < start) & (lateral < wide)):
            near.append(mesh.name)
    where = f"camera '{cam_obj.name}'"
    for names, what in ((far, f"clip end {end:g}"), (near, f"clip start {start:g}")):
        if names:
            warn(f"{where}: {what} is not supported by the core: {owners('object', list(dict.fromkeys(names)))} "
                 f"reach beyond it, where Cycles cuts them away and the core does not")


def _view_coordinates(mesh, origin, axis):
    """View depths and distances from the view axis of a core mesh's vertices."""
    p = np.asarray(mesh.positions, np.float64)
    if mesh.transform is not None:
        t = np.asarray(mesh.transform, np.float64)
        p = p @ t[:3, :3].T + t[:3, 3]
    rel = p - origin
    depth = rel @ axis
    return depth, np.linalg.norm(rel - depth[:, None] * axis, axis=1)
