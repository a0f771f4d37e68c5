"""The sensor record compiled code reads: one per camera, built by the camera's class
(pinhole.py, lens.py) from the numbers it derives once (axes, film plane, crop window).

    kind        PINHOLE, THIN_LENS or ORTHO
    pos         (3,) float32 position (the lens centre; ortho: a point of the film plane)
    fwd, right, up   (3,) float32 unit view axes
    film        (4,) float64 the film's left and top edges and a pixel's width and height
                on the plane at distance 1 (ortho: on the film plane, scene units)
    crop        (4,) int64 the rendered window x0, y0, x1, y1 (pixels, end exclusive)
    crop_w      int64 its width: crop pixel = row * crop_w + column, rows from the top
    area        float64 the crop window's area on that plane (W_e integrates to 1 over it)
    radius, focus, lens_area   float64 the thin lens's disk and focus distance (0 else)
    clip        (2,) float64 the view depths the sensor sees, clip start and end
    filt_cdf, filt_r, filt_margin, filt_packed   the pixel filter (filter.py): its CDF over
                [-R, R], R, the widened window's margin, and whether film points are
                packed (every filter but the 1-pixel box)
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .filter import margin

PINHOLE, THIN_LENS, ORTHO = 0, 1, 2

Sensor = namedtuple("Sensor", "kind pos fwd right up film crop crop_w area radius focus lens_area clip "
                               "filt_cdf filt_r filt_margin filt_packed")


def sensor_record(kind, c, radius=0.0, focus=0.0) -> Sensor:
    """The Sensor of camera object c (a Pinhole or one of its subclasses)."""
    f32 = lambda v: np.ascontiguousarray(v, np.float32)
    film = np.array([c.center_x - c.half_w, c.center_y + c.half_h, c.pixel_w, c.pixel_h], np.float64)
    return Sensor(np.int64(kind), f32(c.position), f32(c.forward), f32(c.right), f32(c.up), film,
                  np.array(c.crop, np.int64), np.int64(c.crop_width), np.float64(c.area), np.float64(radius),
                  np.float64(focus), np.float64(np.pi * radius * radius),
                  np.array([c.clip_start, c.clip_end], np.float64),
                  np.ascontiguousarray(c.filter.cdf, np.float64), np.float64(c.filter.radius),
                  np.int64(margin(c.filter.radius)), not c.filter.unit_box)
