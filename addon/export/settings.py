"""Blender and Cycles settings the core does not honour: one warning each, when set.

Each check reads its property with getattr, so Blender versions without it (light linking
before 4.0, Cycles not registered) simply say nothing. Settings on objects are grouped:
the same setting on many objects is one line naming the first few (report.grouped)."""
from __future__ import annotations

import numpy as np

from ..passes import WRITTEN
from .report import grouped, owners

# Object > Visibility > Ray Visibility, beyond Camera (the export honours that one for lights)
RAY_FLAGS = (("visible_diffuse", "diffuse"), ("visible_glossy", "glossy"),
             ("visible_transmission", "transmission"), ("visible_volume_scatter", "volume scatter"))
# View Layer > Filter (Cycles): all on by default
FILTER_FLAGS = (("use_sky", "Environment"), ("use_solid", "Surfaces"), ("use_strand", "Curves"),
                ("use_volumes", "Volumes"), ("use_motion_blur", "Motion Blur"), ("use_ao", "Ambient Occlusion"),
                ("use_grease_pencil", "Grease Pencil"))
# Combined and the data passes are written (addon.passes); a setting
NOT_PASSES = ("use_pass_combined", "use_pass_cryptomatte_accurate") + WRITTEN
CYCLES_PASSES = ("use_pass_volume_direct", "use_pass_volume_indirect", "use_pass_volume_scatter",
                 "use_pass_volume_transmit", "use_pass_volume_majorant", "use_pass_shadow_catcher",
                 "denoising_store_passes", "pass_debug_sample_count", "pass_render_time")


def _off(idblock, flags):
    return [label for attr, label in flags if not getattr(idblock, attr, True)]


def object_settings(obj, warn) -> None:
    """Ray visibility, shadow catcher, light group and light linking of an object
    (mesh or light) the core renders."""
    off = _off(obj, RAY_FLAGS)
    if obj.type != "LIGHT" and not getattr(obj, "visible_shadow", True):
        off.append("shadow")
    if off:
        what = "lights every surface" if obj.type == "LIGHT" else "is seen by every ray"
        grouped(warn, "object", obj.name, f"ray visibility off ({', '.join(off)}) is not supported by the "
                                          f"core; it {what}")
    if obj.type != "LIGHT":       # Camera visibility and Holdout are honoured; Shadow Catcher does not apply to lights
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


def cycles_shortcuts(cyc) -> list:
    """Cycles' Light Paths settings that trade bias for noise, as a file sets them (most keep
    Cycles' defaults, Clamping Indirect 10 and Filter Glossy 1)."""
    out = []
    for prop, label in (("sample_clamp_direct", "Clamping Direct"), ("sample_clamp_indirect", "Clamping Indirect"),
                        ("blur_glossy", "Filter Glossy")):
        value = float(getattr(cyc, prop, 0.0) or 0.0)
        if value > 0:
            out.append(f"{label} {value:g}")
    for prop, label in (("caustics_reflective", "Reflective Caustics"), ("caustics_refractive", "Refractive Caustics")):
        if getattr(cyc, prop, True) is False:
            out.append(f"{label} off")
    return out


def render_settings(scene, view_layer, warn) -> None:
    """Cycles' biased shortcuts, view layer filter, passes, AOVs, light groups."""
    cyc = getattr(scene, "cycles", None)
    shortcuts = cycles_shortcuts(cyc) if cyc is not None else []
    if shortcuts:
        warn(f"render: Cycles' Light Paths {', '.join(shortcuts)} are not applied: Duality renders the unbiased "
             f"image (highlights and caustics as bright as they are; Render properties > Duality > Light Paths "
             f"sets the path length)")
    if view_layer is None:
        return
    where = f"view layer '{view_layer.name}'"
    off = _off(view_layer, FILTER_FLAGS)
    if off:
        warn(f"{where}: Filter > {', '.join(off)} off is not supported by the core; rendered as if on")
    passes = [p.identifier[len("use_pass_"):] for p in view_layer.bl_rna.properties
              if p.identifier.startswith("use_pass_") and p.identifier not in NOT_PASSES
              and getattr(view_layer, p.identifier, False)]
    vcyc = getattr(view_layer, "cycles", None)
    passes += [name.replace("use_pass_", "") for name in CYCLES_PASSES
               if name not in WRITTEN and getattr(vcyc, name, False)]
    if passes:
        warn(f"{where}: render passes {', '.join(passes)} are not written by the core (it writes Combined, the "
             f"Data passes, the Denoising Data, and its technique passes); they stay empty")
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
    """Indirect Only of the view layer's collections (Cycles only)."""
    for child in layer_collection.children:
        if getattr(child, "exclude", False):
            continue
        for attr, label in (("indirect_only", "Indirect Only"),):      # Holdout is rendered
            if getattr(child, attr, False):
                warn(f"collection '{child.name}': {label} is not supported by the core; its objects are "
                     f"rendered as normal objects")
        collection_settings(child, warn)


def camera_clip(cam_obj, meshes, warn) -> None:
    """Cycles clips camera rays to clip start .. clip end (view depth); the core's thin lens
    does not (a light path reaches its lens through the near region). Says so when some
    geometry lies beyond clip end or nearer than clip start inside the view."""
    cam = cam_obj.data
    start, end = float(getattr(cam, "clip_start", 0.0)), float(getattr(cam, "clip_end", np.inf))
    m = np.array(cam_obj.matrix_world, np.float64)
    view = _View(m[:3, 3], -m[:3, 2] / np.linalg.norm(m[:3, 2]), start, end,
                 float(cam.ortho_scale) if cam.type == "ORTHO" else None)
    boxes = {}
    near, far = [], []
    for mesh in meshes:
        key = id(mesh.positions)
        if key not in boxes:
            p = np.asarray(mesh.positions, np.float64)
            lo, hi = p.min(0), p.max(0)
            boxes[key] = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        t = np.asarray(mesh.transform, np.float64) if mesh.transform is not None else np.eye(4)
        # the bounding box first: only meshes that may cross a clip plane are read vertex by vertex
        if view.may_clip(boxes[key] @ t[:3, :3].T + t[:3, 3]):
            v_far, v_near = view.clipped(np.asarray(mesh.positions, np.float64) @ t[:3, :3].T + t[:3, 3])
            if v_far:
                far.append(mesh.name)
            if v_near:
                near.append(mesh.name)
    where = f"camera '{cam_obj.name}'"
    for names, what in ((far, f"clip end {end:g}"), (near, f"clip start {start:g}")):
        if names:
            warn(f"{where}: {what} is not supported by the core with depth of field: "
                 f"{owners('object', list(dict.fromkeys(names)))} extend beyond it: Cycles cuts them off there, "
                 f"the core renders them whole")


class _View:
    """Which points Cycles' camera clipping removes: beyond clip end, or in front of the
    camera nearer than clip start inside a wide (127 deg) view cone (orthographic: inside
    the view's extent)."""

    def __init__(self, origin, axis, start, end, ortho_scale):
        self.origin, self.axis, self.start, self.end, self.ortho = origin, axis, start, end, ortho_scale

    def may_clip(self, corners):
        """Whether anything inside the box of these world points (N, 3) may be clipped: its
        farthest corner beyond clip end, or the box within reach of the near region."""
        if np.any((corners - self.origin) @ self.axis > self.end):
            return True
        lo, hi = corners.min(0), corners.max(0)
        gap = np.linalg.norm(np.maximum(np.maximum(lo - self.origin, self.origin - hi), 0))
        reach = np.hypot(self.start, self.ortho if self.ortho is not None else 2 * self.start)
        return gap <= reach

    def clipped(self, points):
        """(any beyond clip end, any nearer than clip start) of world points (N, 3)."""
        rel = points - self.origin
        depth = rel @ self.axis
        lateral = np.linalg.norm(rel - depth[:, None] * self.axis, axis=1)
        wide = self.ortho if self.ortho is not None else 2 * np.maximum(depth, self.start)
        far = bool(np.any(depth > self.end))
        near = bool(np.any((depth > 0) & (depth < self.start) & (lateral < wide)))
        return far, near
