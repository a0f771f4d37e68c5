"""Technique t = 0, compiled: light paths whose ray crosses a thin lens camera's aperture
(the walk records them, core.paths), technique (j + 1, 0) for a crossing of the ray from
light vertex j - 1, with the value beta W_e and the MIS weight of each path.

The kernel reads a few named records:
  Crossings  one slot's crossings as the walk records them: the light paths idx, and per
             listed path the lens point z, the throughput beta the ray carries, the
             solid-angle density pdf_dir of its direction d ((n, 3) float32 rows, C order)
  LightEnd   the light vertex j - 1 the ray leaves: the slot j of the crossings, and per
             path of the batch its delta and v flags (core.paths) and, for j = 1, whether
             vertex 0 may meet the camera at all (seen0: no delta light, none hidden from
             the camera)
  Splats     the rows it keeps: the light path (= camera sample), crop pixel, value and
             weight
and, as core.connections reads them, the light vertex j - 1 as a Vertex (j >= 2; the
listed paths' rows gathered in C order, pos[i] = i), light vertex 0 as a Light0 (j = 1),
the Mis of slot j - 1 (j >= 2), the camera's Sensor record (core.sensors.dispatch) and the
emitter and material tables. It returns how many rows it wrote and how many it dropped as
non-finite (no film sees them).

The weight is 1 / (1 + m_z (v_last + m_zp inner)): m_z the ratio of the camera's density
of the lens point (1 / lens area) to the light walk's, m_zp that of the rival t = 1's
density of vertex j - 1 (the sensor's, through the lens point) to the light walk's, and
inner the light subpath's running sum at j - 1, whose last ratio needs the reverse BSDF
density at j - 1 given the direction to the lens (not known before the crossing)."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .bsdfs.dispatch import bsdf_pdf
from .bsdfs.vec import borrowed
from .connections import row
from .emitters.dispatch import emitter_terms
from .kernels import _jit, finite, mis, rivals
from .sensors.dispatch import sensor_importance_at, sensor_pdf_dir_at

Crossings = namedtuple("Crossings", "idx z beta pdf_dir d")
LightEnd = namedtuple("LightEnd", "j delta v seen0")
Splats = namedtuple("Splats", "sample px value weight")


def outputs(n: int) -> Splats:
    """Splats for n rows; C-ordered, as the caller hands the kernel its rows: numba types
    a one-row batch as C-ordered, so this keeps one compiled signature whatever the count."""
    return Splats(np.empty(n, np.intp), np.empty(n, np.int64), np.empty((n, 3), np.float32), np.empty(n, np.float32))


def _squared_distance(z, p, a):
    """|z - p[a]|², the difference in float32 (the stored points' own precision)."""
    x, y, w = np.float32(z[0] - p[a, 0]), np.float32(z[1] - p[a, 1]), np.float32(z[2] - p[a, 2])
    return np.float64(x) * x + np.float64(y) * y + np.float64(w) * w


squared_distance = _jit(_squared_distance, inline="always")


def _emitter_end(y0, et, k, z, w):
    """Light vertex 0 of path k before the lens point z (w: from z towards it): their
    squared distance (1 from a light at infinity), the |cos| there that turns a density
    of w into one of the vertex (the emitter kind's) and the vertex's density as the
    light path picked it (by power and position)."""
    d2 = 1.0 if y0.inf[k] else squared_distance(z, y0.p, k)
    c = np.float32(y0.n[k, 0] * np.float32(w[0]) + y0.n[k, 1] * np.float32(w[1]) + y0.n[k, 2] * np.float32(w[2]))
    _, _, _, cos_y = emitter_terms(et, y0.kind[k], y0.light[k], y0.two_sided[k], c, np.float32(w[0]),
                                   np.float32(w[1]), np.float32(w[2]))
    return d2, cos_y, y0.pdf_origin[k]


emitter_end = _jit(_emitter_end, inline="always")


def _surface_end(y, a, k, z, w, mt, my, h, delta):
    """Light vertex j - 1 >= 1 (row a of y, path k) before the lens point z (w: from z
    towards it): the squared distance, |cos| at the vertex, its forward density and the
    tail of the light side's sum behind it: the ratio of vertex j - 2's reverse density
    (through the BSDF at j - 1, given the direction to the lens, with the lobe kind the
    walk sampled there) to its forward one, times v and S before it."""
    d2 = squared_distance(z, y.p, a)
    ng = row(y.ng, a)
    cos_y = abs(w[0] * ng[0] + w[1] * ng[1] + w[2] * ng[2])
    to_lens = (-w[0], -w[1], -w[2])
    pdf_r = bsdf_pdf(mt, y.mat[k], y.color[a, 0], y.color[a, 1], y.color[a, 2], row(y.inputs, a), to_lens,
                     row(y.wprev, a), row(y.ns, a), ng, 1 if delta else 0)
    m_yp = mis(pdf_r * my.g_rev[k] / my.fwd_prev[k], h)
    tail = m_yp * ((1.0 if my.v_prev[k] else 0.0) + (my.s_prev[k] if my.has_s else 0.0))
    return d2, cos_y, my.fwd[k], tail


surface_end = _jit(_surface_end, inline="always")


def _lens_weight(st, z, w, pdf_dir, cos, d2, cos_y, fwd_y, tail, delta_y, v_y, h):
    """1 / (1 + SL) of technique (j + 1, 0): the camera picks the lens point by area
    (1 / lens area) where the light walk reached it with pdf_dir |cos| / d2, and the
    rival t = 1 then reaches vertex j - 1 with the sensor's density of w."""
    l_z = pdf_dir * abs(cos) / d2
    m_z = mis(1.0 / st.lens_area / l_z if l_z > 0 else 0.0, h)
    m_zp = mis(sensor_pdf_dir_at(st, z, w) * cos_y / d2 / fwd_y, h)
    return 1.0 / (1.0 + rivals(m_z, m_zp, delta_y, v_y, tail, True))


lens_weight = _jit(_lens_weight, inline="always")


def _put_splat(out, m, k, pixel, r, g, b, wt):
    """Row m of the outputs: light path k, its crop pixel, value and weight."""
    out.sample[m], out.px[m] = k, pixel
    out.value[m, 0], out.value[m, 1], out.value[m, 2] = r, g, b
    out.weight[m] = wt


put_splat = _jit(_put_splat, inline="always")


def _lens_hits(c, y, y0, my, end, st, et, mt, h, out):
    """Technique (j + 1, 0) for the crossings c of slot j = end.j (see the module)."""
    m, dropped = 0, 0
    c, y, y0, my, end, st, et, mt, out = (borrowed(c), borrowed(y), borrowed(y0), borrowed(my), borrowed(end),
                                          borrowed(st), borrowed(et), borrowed(mt), borrowed(out))
    first = end.j == 1
    for i in range(len(c.idx)):
        k = c.idx[i]
        if first and not end.seen0[k]:
            continue
        z = row(c.z, i)
        w = (-np.float64(c.d[i, 0]), -np.float64(c.d[i, 1]), -np.float64(c.d[i, 2]))   # back into the scene
        we, pixel, cos = sensor_importance_at(st, z, w)
        if not (pixel >= 0 and we > 0):
            continue
        if first:
            d2, cos_y, fwd_y = emitter_end(y0, et, k, z, w)
            tail = 0.0
        else:
            d2, cos_y, fwd_y, tail = surface_end(y, y.pos[i], k, z, w, mt, my, h, end.delta[k])
        wt = lens_weight(st, z, w, c.pdf_dir[i], cos, d2, cos_y, fwd_y, tail, end.delta[k], end.v[k], h)
        f = np.float32(we)
        r, g, b = c.beta[i, 0] * f, c.beta[i, 1] * f, c.beta[i, 2] * f
        if not finite(r, g, b, wt):
            dropped += 1
            continue
        put_splat(out, m, k, pixel, r, g, b, wt)
        m += 1
    return m, dropped


lens_hits = _jit(_lens_hits)
