"""One sensor, one point: the scalar functions the techniques need, dispatching on the
sensor's kind to its own file (pinhole.py; lens.py: thin lens and orthographic).
Compiled code calls them directly (the batch loops of batch.py, the connection kernels
of core.connections), with st the camera's Sensor record (table.py) as one argument.
Points and directions are float64 3-tuples (sensor points hold float32 values); pixel
is the crop pixel (row-major in the crop window), -1 off the film.

    sensor_sample_ray(st, pixel, u0, u1, u2, u3)
        -> (origin, direction, pdf_pos, pdf_dir, cos)
        a primary ray through crop pixel `pixel`, jittered by (u0, u1) (the thin lens:
        its lens point by (u2, u3)); the density of vertex 0 (1 for the pinhole and, as
        a pseudo-density, for ortho's direction; 1 / (pi r²) on the lens), of the
        direction (solid angle; ortho: the planar 1 / A of the first hit) and cos theta
        of the film's ray (pinhole and lens: the pinhole's direction; ortho: 1)
    sensor_connect(st, y, u0, u1)
        -> (z, w, d2, We, pixel, cos, pdf_pos, pdf_dir, ok)
        technique t = 1 towards point y: the sensor point z (pinhole: its position; thin
        lens: a lens point from (u0, u1); ortho: the projection of y along the axis),
        unit w from z to y, their squared distance (ortho: 1, no falloff), W_e, the crop
        pixel, cos theta at z, z's density and the sensor's density of w (MIS); ok: y
        lands on the film (ortho: in front of it) at a view depth within the clipping
        range. A y at infinity never reaches ortho.
    sensor_clip_ray(st, z, w) -> (origin, reach)
        the part of the ray from sensor point z along unit w that the sensor sees: it
        starts on the near clipping plane (z itself without clip start) and reaches the
        far one after `reach` (inf without clip end). Primary rays and the shadow rays
        of connections t = 1 start there: nearer surfaces are invisible to the sensor
    sensor_importance_at(st, z, w) -> (We, pixel, cos)
        W_e of the ray leaving sensor point z along unit w (ortho: 0, a delta
        direction; its pixel is z's), its crop pixel and cos theta
    sensor_pdf_dir_at(st, z, w) -> pdf_dir
        the sensor's density of w from z, as sensor_connect gives it
    sensor_hit_lens(st, o, d, tmax) -> (hit, z)
        whether ray (o, d) crosses the thin lens's disk from the front within (0, tmax),
        and where (the pinhole and ortho: never)
    sensor_raster(st, p) -> (rx, ry)
        continuous raster coordinates of world point p (tests and tools)
"""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from .lens import (lens_connect, lens_hit, lens_importance_at, lens_sample_ray, ortho_connect, ortho_importance_at,
                   ortho_raster, ortho_sample_ray)
from .pinhole import pinhole_connect, pinhole_land, pinhole_raster, pinhole_sample_ray
from .table import ORTHO, PINHOLE, THIN_LENS  # noqa: F401  (kinds, for callers)


def _sensor_sample_ray(st, pixel, u0, u1, u2, u3):
    if st.kind == THIN_LENS:
        return lens_sample_ray(st, pixel, u0, u1, u2, u3)
    if st.kind == ORTHO:
        return ortho_sample_ray(st, pixel, u0, u1)
    return pinhole_sample_ray(st, pixel, u0, u1)


sensor_sample_ray = _jit(_sensor_sample_ray)


def _kind_connect(st, y, u0, u1):
    if st.kind == THIN_LENS:
        return lens_connect(st, y, u0, u1)
    if st.kind == ORTHO:
        return ortho_connect(st, y)
    return pinhole_connect(st, y)


kind_connect = _jit(_kind_connect, inline="always")


def _sensor_connect(st, y, u0, u1):
    z, w, d2, we, pixel, cos, pdf_pos, pdf_dir, ok = kind_connect(st, y, u0, u1)
    depth = ((y[0] - st.pos[0]) * np.float64(st.fwd[0]) + (y[1] - st.pos[1]) * np.float64(st.fwd[1])
             + (y[2] - st.pos[2]) * np.float64(st.fwd[2]))
    if not st.clip[0] <= depth <= st.clip[1]:
        return z, w, d2, 0.0, np.int64(-1), cos, pdf_pos, 0.0, False
    return z, w, d2, we, pixel, cos, pdf_pos, pdf_dir, ok


sensor_connect = _jit(_sensor_connect)


def _sensor_clip_ray(st, z, w):
    x, y, h = np.float64(z[0]), np.float64(z[1]), np.float64(z[2])
    if not (st.clip[0] > 0 or st.clip[1] < np.inf):
        return (x, y, h), np.inf
    per_depth = 1.0 / max(w[0] * np.float64(st.fwd[0]) + w[1] * np.float64(st.fwd[1]) + w[2] * np.float64(st.fwd[2]),
                          1e-8)
    t = st.clip[0] * per_depth
    return (x + w[0] * t, y + w[1] * t, h + w[2] * t), (st.clip[1] - st.clip[0]) * per_depth


sensor_clip_ray = _jit(_sensor_clip_ray)


def _sensor_importance_at(st, z, w):
    if st.kind == THIN_LENS:
        return lens_importance_at(st, z, w)
    if st.kind == ORTHO:
        return ortho_importance_at(st, z, w)
    return pinhole_land(st, w)


sensor_importance_at = _jit(_sensor_importance_at)


def _sensor_pdf_dir_at(st, z, w):
    if st.kind == ORTHO:
        return 1.0 / st.area
    we, _, cos = sensor_importance_at(st, z, w)
    lens = st.lens_area if st.kind == THIN_LENS else 1.0
    return we * lens * max(cos, 0.0)


sensor_pdf_dir_at = _jit(_sensor_pdf_dir_at)


def _sensor_hit_lens(st, o, d, tmax):
    if st.kind == THIN_LENS:
        return lens_hit(st, o, d, tmax)
    return False, (0.0, 0.0, 0.0)


sensor_hit_lens = _jit(_sensor_hit_lens)


def _sensor_raster(st, p):
    if st.kind == ORTHO:
        return ortho_raster(st, p)
    return pinhole_raster(st, p)


sensor_raster = _jit(_sensor_raster)
