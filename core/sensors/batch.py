"""The sensors' batch methods (the classes of pinhole.py and lens.py) over rows: one
compiled loop per method around dispatch.py's scalar functions, and the numpy arrays
they fill (vectors: (n, 3) float32 column batches, as core.geometry's)."""
from __future__ import annotations

import numpy as np

from ..geometry import vectors
from ..bsdfs.vec import borrowed
from ..kernels import _jit
from . import dispatch as sd
from .lens import lens_focus_direction
from .table import THIN_LENS

_NONE = np.zeros((0, 2), np.float32)


def _put(a, i, v):
    a[i, 0], a[i, 1], a[i, 2] = v[0], v[1], v[2]


put = _jit(_put, inline="always")


def _row(a, i):
    return np.float64(a[i, 0]), np.float64(a[i, 1]), np.float64(a[i, 2])


row = _jit(_row, inline="always")


def _ray_rows(st, pixel, u, ul, o, d, cos, pdf_pos, pdf_dir):
    st = borrowed(st)
    lens = st.kind == THIN_LENS
    for i in range(len(pixel)):
        u2, u3 = (ul[i, 0], ul[i, 1]) if lens else (np.float32(0), np.float32(0))
        oi, di, pdf_pos[i], pdf_dir[i], cos[i] = sd.sensor_sample_ray(st, pixel[i], u[i, 0], u[i, 1], u2, u3)
        put(o, i, oi)
        put(d, i, di)


ray_rows = _jit(_ray_rows)


def rays(st, pixel, u, ul=None):
    """Primary rays for crop pixels (film jitter u, lens uniforms ul: (n, 2)): origins,
    directions, cos, pdf_pos, pdf_dir."""
    n = len(pixel)
    o, d, cos, pdf_pos, pdf_dir = vectors(n), vectors(n), np.empty(n, np.float32), np.empty(n), np.empty(n)
    ray_rows(st, np.asarray(pixel, np.int64), np.asarray(u, np.float32), _NONE if ul is None else np.asarray(ul, np.float32),
             o, d, cos, pdf_pos, pdf_dir)
    return o, d, cos, pdf_pos, pdf_dir


def _importance_rows(st, z, d, we, pixel, cos, pdf):
    st = borrowed(st)
    at_pos = len(z) == 0            # no points: the pinhole's (or the lens centre's) rays
    for i in range(len(d)):
        zi = (np.float64(st.pos[0]), np.float64(st.pos[1]), np.float64(st.pos[2])) if at_pos else row(z, i)
        di = row(d, i)
        we[i], pixel[i], cos[i] = sd.sensor_importance_at(st, zi, di)
        pdf[i] = sd.sensor_pdf_dir_at(st, zi, di)


importance_rows = _jit(_importance_rows)


def importance(st, z, d):
    """W_e, crop pixel, cos and pdf_dir of rays (z, d); z None: from the sensor's position."""
    n = len(d)
    we, pixel, cos, pdf = np.empty(n), np.empty(n, np.int64), np.empty(n, np.float32), np.empty(n)
    zz = np.zeros((0, 3), np.float32) if z is None else np.asarray(z, np.float32)
    importance_rows(st, zz, np.asarray(d, np.float32), we, pixel, cos, pdf)
    return we, pixel, cos, pdf


def _connect_rows(st, y, u, z, w, d2, we, pixel, cos, pdf_pos, pdf_dir):
    st = borrowed(st)
    lens = st.kind == THIN_LENS
    for i in range(len(y)):
        u0, u1 = (u[i, 0], u[i, 1]) if lens else (np.float32(0), np.float32(0))
        zi, wi, d2[i], we[i], pixel[i], cos[i], pdf_pos[i], pdf_dir[i], ok = sd.sensor_connect(st, row(y, i), u0, u1)
        if not ok:       # off the film: no importance, whatever rounding gave
            we[i], pixel[i], pdf_dir[i] = 0.0, -1, 0.0
        put(z, i, zi)
        put(w, i, wi)


connect_rows = _jit(_connect_rows)


def connect(st, y, u=None):
    """Technique t = 1 towards points y (u: the lens uniforms), the sensor's side of it over
    rows: a dict of the sensor point, the unit direction, d², W_e, pixel, cos and the
    densities."""
    n = len(y)
    z, w = vectors(n), vectors(n)
    d2, we, pixel, cos, pdf_pos, pdf_dir = (np.empty(n), np.empty(n), np.empty(n, np.int64), np.empty(n, np.float32),
                                            np.empty(n), np.empty(n))
    connect_rows(st, np.asarray(y, np.float32), _NONE if u is None else np.asarray(u, np.float32), z, w, d2, we, pixel,
                 cos, pdf_pos, pdf_dir)
    return dict(z=z, w=w, d2=d2, we=we, cos=cos, pixel=pixel, pdf_pos=pdf_pos, pdf_dir=pdf_dir)


def _clip_rows(st, z, w, o, reach):
    st = borrowed(st)
    for i in range(len(z)):
        oi, reach[i] = sd.sensor_clip_ray(st, row(z, i), row(w, i))
        put(o, i, oi)


clip_rows = _jit(_clip_rows)


def clip(st, z, w):
    """sensor_clip_ray over rows: where rays from sensor points z along unit w start
    (float32) and how far they reach (inf: no clip end)."""
    n = len(z)
    o, reach = vectors(n), np.empty(n, np.float32)
    clip_rows(st, np.asarray(z, np.float32), np.asarray(w, np.float32), o, reach)
    return o, reach


def _hit_rows(st, o, d, tmax, hit, z):
    st = borrowed(st)
    for i in range(len(o)):
        hit[i], zi = sd.sensor_hit_lens(st, row(o, i), row(d, i), np.float64(tmax[i]))
        put(z, i, zi)


hit_rows = _jit(_hit_rows)


def hit_lens(st, o, d, tmax):
    """Rays crossing the lens from the front within (0, tmax): mask and point."""
    n = len(o)
    hit, z = np.empty(n, bool), vectors(n)
    t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float64), (n,)))
    hit_rows(st, np.asarray(o, np.float32), np.asarray(d, np.float32), t, hit, z)
    return hit, z


def _lens_rows(st, u, z):
    st = borrowed(st)
    for i in range(len(u)):
        zi, _, _, _, _, _, _, _, _ = sd.sensor_connect(st, (np.float64(st.pos[0]), np.float64(st.pos[1]),
                                                            np.float64(st.pos[2])), u[i, 0], u[i, 1])
        put(z, i, zi)


lens_rows = _jit(_lens_rows)


def lens_points(st, u):
    """Lens points from uniforms (n, 2): sensor_connect's z, whatever it connects to."""
    z = vectors(len(u))
    lens_rows(st, np.asarray(u, np.float32), z)
    return z


def _focus_rows(st, z, d, q, cos):
    for i in range(len(z)):
        qi, cos[i] = lens_focus_direction(st, row(z, i), row(d, i))
        put(q, i, qi)


focus_rows = _jit(_focus_rows)


def focus_directions(st, z, d):
    """lens.lens_focus_direction over rows: the pinhole directions and the rays' cos."""
    n = len(z)
    q, cos = vectors(n), np.empty(n)
    focus_rows(st, np.asarray(z, np.float64), np.asarray(d, np.float64), q, cos)
    return q, cos


def _raster_rows(st, p, rx, ry):
    for i in range(len(p)):
        rx[i], ry[i] = sd.sensor_raster(st, row(p, i))


raster_rows = _jit(_raster_rows)


def raster(st, points):
    """Continuous raster coordinates of world points."""
    p = np.atleast_2d(np.asarray(points, np.float64))
    rx, ry = np.empty(len(p)), np.empty(len(p))
    raster_rows(st, p, rx, ry)
    return rx, ry
