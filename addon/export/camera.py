"""The Blender camera and render window to a core camera (pinhole, thin lens, orthographic).

Blender's view plane (BKE_camera_params_compute_viewplane, mirrored by Cycles): the sensor
fit picks the axis the sensor size spans (AUTO: the larger of width x pixel_aspect_x and
height x pixel_aspect_y, with sensor_width); fov = 2 atan(sensor / 2 / lens) along it; the
lens shift is in units of that fitted extent. The core measures shift in units of the
larger film extent, so the shift is rescaled when the fitted axis is the smaller one.

Border render: Blender renders only the border window (pixel bounds truncated from the
border fractions times the resolution, y counted from the bottom) and itself places it
into the full frame unless use_crop_to_border; the core renders the same window as its
crop (top-left origin), so the result matches Blender's render result size exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .._core import core_import


@dataclass
class Film:
    width: int
    height: int
    crop: Optional[tuple]     # (x0, y0, x1, y1), top-left origin, end exclusive; None = full frame

    @property
    def size(self):
        """(width, height) of the rendered window."""
        if self.crop is None:
            return self.width, self.height
        x0, y0, x1, y1 = self.crop
        return x1 - x0, y1 - y0


def film_from_render(render, resolution=None) -> Film:
    """Resolution (with percentage) and border window of scene.render. `resolution`
    (width, height) overrides the computed size (the engine knows Blender's own)."""
    if resolution is None:
        pct = int(render.resolution_percentage)
        resolution = (int(render.resolution_x) * pct // 100, int(render.resolution_y) * pct // 100)
    w, h = (max(int(v), 1) for v in resolution)
    crop = None
    if render.use_border:
        crop = border_crop((render.border_min_x, render.border_min_y, render.border_max_x, render.border_max_y), w, h)
    return Film(w, h, crop)


def border_crop(fractions, w: int, h: int, slack: float = 0.0):
    """The crop (x0, y0, x1, y1), top-left origin, end exclusive, of a border given as
    fractions (min_x, min_y, max_x, max_y) of a w x h frame, y up: Blender's pixel bounds
    (truncated, `slack` pixels added first); None for the whole frame or an empty border."""
    x0, y0, x1, y1 = fractions
    px0, px1 = (max(0, min(int(float(v) * w + slack), w)) for v in (x0, x1))
    ymin, ymax = (max(0, min(int(float(v) * h + slack), h)) for v in (y0, y1))
    if (px0, ymin, px1, ymax) == (0, 0, w, h) or px1 <= px0 or ymax <= ymin:
        return None
    return px0, h - ymax, px1, h - ymin


def fov_and_shift(cam, render, width, height):
    """(fov radians, fov_axis 'x'|'y', core shift (sx, sy)) for a Blender camera data-block."""
    aspx, aspy = float(render.pixel_aspect_x), float(render.pixel_aspect_y)
    fx, fy = width * aspx, height * aspy          # film extents in comparable units
    fit = cam.sensor_fit
    if fit == "AUTO":
        axis, sensor = ("x" if fx >= fy else "y"), cam.sensor_width
    elif fit == "HORIZONTAL":
        axis, sensor = "x", cam.sensor_width
    else:
        axis, sensor = "y", cam.sensor_height
    fov = 2 * math.atan(0.5 * float(sensor) / float(cam.lens))
    fitted = fx if axis == "x" else fy
    scale = fitted / max(fx, fy)
    return fov, axis, (float(cam.shift_x) * scale, float(cam.shift_y) * scale)


def focus_distance(cam, cam_obj):
    """Blender's focus distance: to the focus object's origin along the view axis when one is
    set (as Cycles: the distance projected on the camera's -Z), else dof.focus_distance."""
    dof = cam.dof
    target = getattr(dof, "focus_object", None)
    if target is not None:
        m = np.array(cam_obj.matrix_world, np.float64)
        back = m[:3, 2] / np.linalg.norm(m[:3, 2])
        t = np.array(target.matrix_world, np.float64)[:3, 3]
        sub = getattr(dof, "focus_subtarget", "")
        if sub and getattr(target, "type", "") == "ARMATURE" and target.pose is not None:
            bone = target.pose.bones.get(sub)
            if bone is not None:
                t = np.array(target.matrix_world, np.float64) @ np.append(np.array(bone.head, np.float64), 1.0)
                t = t[:3]
        return float(-(t - m[:3, 3]) @ back)
    return float(dof.focus_distance)


def aperture_radius(lens_mm, fstop):
    """Thin-lens aperture radius in metres (scene units): lens 1e-3 / (2 fstop) (doc section 6)."""
    return float(lens_mm) * 1e-3 / (2.0 * float(fstop))


def ortho_extent(cam):
    """Film extent along the fitted axis of an orthographic camera (Blender's ortho_scale)."""
    return float(cam.ortho_scale)


def export_camera(cam_obj, render, film: Film, warn):
    """Core camera for the camera object (evaluated, so constraints and animation apply):
    PinholeCamera, ThinLensCamera with depth of field, OrthographicCamera."""
    OrthographicCamera, PinholeCamera, SceneError, ThinLensCamera = core_import(
        "scene", "OrthographicCamera", "PinholeCamera", "SceneError", "ThinLensCamera")

    cam = cam_obj.data
    where = f"camera '{cam_obj.name}'"
    if cam_obj.type != "CAMERA":
        raise SceneError(f"{where}: the scene camera is a {cam_obj.type.lower()} object, not a camera")
    kind = cam.type
    if kind not in ("PERSP", "ORTHO"):
        warn(f"{where}: {kind.lower()} cameras are not supported by the core yet; rendering a perspective view with the same lens")
        kind = "PERSP"
    if not float(cam.lens) > 0 or not float(cam.sensor_width) > 0 or not float(cam.sensor_height) > 0:
        raise SceneError(f"{where}: focal length and sensor size must be positive")
    m = np.array(cam_obj.matrix_world, np.float64)
    # Blender ignores the camera's scale: only its position and orientation matter
    right, up, back = (m[:3, i] for i in range(3))
    if min(np.linalg.norm(right), np.linalg.norm(up), np.linalg.norm(back)) < 1e-12:
        raise SceneError(f"{where}: the camera has zero scale, so it has no orientation")
    back = back / np.linalg.norm(back)
    up = up - back * (up @ back)
    up = up / np.linalg.norm(up)
    pos = m[:3, 3]
    fov, axis, shift = fov_and_shift(cam, render, film.width, film.height)
    common = dict(position=pos, look_at=pos - back, up=up, width=film.width, height=film.height,
                  fov_axis=axis, shift=shift,
                  pixel_aspect=float(render.pixel_aspect_x) / float(render.pixel_aspect_y),
                  crop=film.crop, name=cam_obj.name, pixel_filter=pixel_filter(render))
    dof = getattr(cam, "dof", None)
    use_dof = dof is not None and getattr(dof, "use_dof", False)
    if kind == "ORTHO":
        if use_dof:
            warn(f"{where}: depth of field with an orthographic camera is not supported by the core; rendered sharp")
        scale = ortho_extent(cam)
        if not scale > 0:
            raise SceneError(f"{where}: orthographic scale must be positive")
        return OrthographicCamera(fov=math.radians(40.0), ortho_scale=scale, **common, **clipping(cam))
    if not fov < math.pi * 0.999:
        raise SceneError(f"{where}: field of view {math.degrees(fov):.1f} deg is too wide for a pinhole")
    if use_dof:
        fstop = float(dof.aperture_fstop)
        if getattr(dof, "aperture_blades", 0) >= 3:
            warn(f"{where}: polygonal aperture ({dof.aperture_blades} blades) is not supported by the core; using a round one")
        if abs(float(getattr(dof, "aperture_ratio", 1.0)) - 1.0) > 1e-6:
            warn(f"{where}: anamorphic aperture ratio {dof.aperture_ratio:g} is not supported by the core; using a round one")
        dist = focus_distance(cam, cam_obj)
        if fstop > 0 and dist > 0:
            return ThinLensCamera(fov=fov, aperture_radius=aperture_radius(cam.lens, fstop),
                                  focus_distance=dist, **common)
        warn(f"{where}: depth of field with f-stop {fstop:g} and focus distance {dist:g} cannot be rendered; "
             f"rendering with a pinhole")
    return PinholeCamera(fov=fov, **common, **clipping(cam))


FILTERS = {"BOX": "box", "GAUSSIAN": "gaussian", "BLACKMAN_HARRIS": "blackman_harris"}


def pixel_filter(render):
    """Render > Film > Pixel Filter (Cycles' setting, which every .blend carries; Cycles'
    default, Blackman-Harris 1.5 px, where Cycles is not registered)."""
    PixelFilter = core_import("scene", "PixelFilter")
    cyc = getattr(getattr(render, "id_data", None), "cycles", None)
    if cyc is None:
        return PixelFilter("blackman_harris", 1.5)
    kind = FILTERS.get(cyc.pixel_filter_type, "blackman_harris")
    # Cycles' Box is one pixel wide whatever the width (its panel hides the width then)
    return PixelFilter(kind, 1.0 if kind == "box" else float(cyc.filter_width))


def clipping(cam) -> dict:
    """The camera's clip start and end, as the core camera's arguments (a thin lens takes
    none: export.settings.camera_clip says what it renders that Cycles clips)."""
    start, end = float(getattr(cam, "clip_start", 0.0)), float(getattr(cam, "clip_end", math.inf))
    return dict(clip_start=max(start, 0.0), clip_end=end if end > max(start, 0.0) else math.inf)
