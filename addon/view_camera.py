"""The core camera of a 3D view: what the rendered viewport renders from.

A 3D view is described by two matrices (RegionView3D): view_matrix takes world space to
the view's (x right, y up, looking down -z), window_matrix is the projection. Reading the
camera off the matrices serves every kind of view alike: a free perspective or
orthographic view, and the camera view, whose window matrix already holds the camera's
lens, sensor fit and shift and the view's zoom and pan within the region.

Perspective (an off-axis frustum): at unit distance the region spans 2/P[0][0] by
2/P[1][1] and its centre sits at (P[0][2]/P[0][0], P[1][2]/P[1][1]); the core's pinhole
has the field of view along its larger axis and the shift in units of that extent (as
Blender's lens shift), so shift = centre / extent; the clipping planes lie at view depths
P[2][3] / (P[2][2] - 1) and P[2][3] / (P[2][2] + 1). Orthographic: the extent is 2/P[0][0],
the centre -P[0][3]/P[0][0], the planes at (P[2][3] + 1) / P[2][2] and (P[2][3] - 1) /
P[2][2]; the near one may lie behind the view point (Blender's free orthographic views
clip from -clip_end / 2), so the camera moves there and clips from 0.
"""
from __future__ import annotations

import math

import numpy as np

from ._core import core_import


def view_camera(view_matrix, window_matrix, width: int, height: int, name: str = "viewport", crop=None,
                clip=None):
    """PinholeCamera or OrthographicCamera rendering a width x height view (`crop`: the
    render region within it, (x0, y0, x1, y1) from the top left, end exclusive). `clip`:
    a perspective view's (clip start, clip end), exact where the float32 matrix is not (its
    far plane, read back, is 1% short at 0.001 .. 1000 and lost at 0.001 .. 1e5)."""
    PinholeCamera, OrthographicCamera, SceneError = core_import(
        "scene", "PinholeCamera", "OrthographicCamera", "SceneError")
    v = np.array(view_matrix, np.float64).reshape(4, 4)
    p = np.array(window_matrix, np.float64).reshape(4, 4)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(p))) or abs(np.linalg.det(v[:3, :3])) < 1e-300:
        raise SceneError(f"{name}: the view has no valid orientation")
    to_world = np.linalg.inv(v)
    right, up, back = (to_world[:3, i] / np.linalg.norm(to_world[:3, i]) for i in range(3))
    pos = to_world[:3, 3]
    wide = width >= height
    common = dict(up=up, width=int(width), height=int(height), fov_axis="x" if wide else "y", name=name,
                  crop=None if crop is None else tuple(int(c) for c in crop))
    if p[3, 3] == 0.0:                        # perspective: w = -z
        half_x, half_y = 1.0 / p[0, 0], 1.0 / p[1, 1]
        centre_x, centre_y = p[0, 2] * half_x, p[1, 2] * half_y
        half = half_x if wide else half_y
        near, far = clip if clip is not None else (p[2, 3] / (p[2, 2] - 1.0), p[2, 3] / (p[2, 2] + 1.0))
        return PinholeCamera(position=pos, look_at=pos - back, fov=2.0 * math.atan(half),
                             shift=(centre_x / (2 * half), centre_y / (2 * half)), **common,
                             **_clipping(near, far))
    half_x, half_y = 1.0 / p[0, 0], 1.0 / p[1, 1]
    centre_x, centre_y = -p[0, 3] * half_x, -p[1, 3] * half_y
    half = half_x if wide else half_y
    near, far = (p[2, 3] + 1.0) / p[2, 2], (p[2, 3] - 1.0) / p[2, 2]
    start = pos - back * near
    return OrthographicCamera(position=start, look_at=start - back, ortho_scale=2.0 * half,
                              shift=(centre_x / (2 * half), centre_y / (2 * half)), **common,
                              **_clipping(0.0, far - near))


def _clipping(near, far) -> dict:
    """The core camera's clipping range, when the matrix gives a usable one (an infinite
    far plane rounds to a huge or negative depth: no clip end)."""
    near = near if np.isfinite(near) and near > 0 else 0.0
    far = far if np.isfinite(far) and far > near else math.inf
    return dict(clip_start=near, clip_end=far)


def region_camera(region_data, width: int, height: int, crop=None, clip=None):
    """view_camera of a RegionView3D (context.region_data) for a width x height image."""
    return view_camera(region_data.view_matrix, region_data.window_matrix, width, height, crop=crop, clip=clip)


def view_clip(context, scene):
    """The clip start and end a view renders with: in camera view its camera's, else the
    3D view's own (View sidebar > Clip Start / End); None when neither is known."""
    rv3d, space = context.region_data, getattr(context, "space_data", None)
    if getattr(rv3d, "view_perspective", "") == "CAMERA":
        cam = getattr(space, "camera", None) if getattr(space, "use_local_camera", False) else None
        cam = cam or scene.camera
        data = getattr(cam, "data", None)
        return (float(data.clip_start), float(data.clip_end)) if hasattr(data, "clip_start") else None
    if hasattr(space, "clip_start"):
        return float(space.clip_start), float(space.clip_end)
    return None


def project(view_matrix, window_matrix, points) -> np.ndarray:
    """Where world points land in the view, as fractions of it (x right, y up, 0..1)."""
    m = np.array(window_matrix, np.float64).reshape(4, 4) @ np.array(view_matrix, np.float64).reshape(4, 4)
    p = np.c_[np.asarray(points, np.float64), np.ones(len(points))] @ m.T
    return 0.5 * (p[:, :2] / p[:, 3:4] + 1.0)


def render_region(fractions, width: int, height: int):
    """The crop of a view's render region, as export.camera.border_crop makes it of the
    scene's Render Region; the fractions here come from projected points, so they are
    taken past their rounding error (1e-3 pixel) before Blender's truncation."""
    from .export.camera import border_crop
    return border_crop(fractions, width, height, slack=1e-3)
