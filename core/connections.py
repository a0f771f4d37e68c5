"""Techniques between stored subpath vertices, compiled: one pass per batch for the
connections of core.integrators.techniques whatever the materials (each end's BSDF by
core.bsdfs.dispatch), with the value f / p, the MIS weight and the shadow ray of each path.

The kernels read a few named records:
  Vertex   one vertex slot of a subpath: the walk's rows p, ng, ns, wprev, beta, color,
           inputs ((n, 3) float32, row pos[i] for the i-th listed path) and, per path of the
           batch, the material `mat` and triangle `tri`
  Mis      per path of the batch, what the MIS weight reads at that slot j: pdf_fwd at j
           and j-1, g_rev at j, delta and v at j-1, S at j-2 (has_s: whether j >= 2)
  Light0   light vertex 0 of every path (the fields of its EmitterSample: p, n, L,
           two_sided, pdf_origin, kind, light, inf, tri), for s = 1
  Outputs  the rows a kernel keeps: index into the listed paths, crop pixel (splats),
           value, weight and the shadow ray (origin, direction, length)
and return how many rows they wrote. The camera is its Sensor record (core.sensors.table;
its math: core.sensors.dispatch), with per path two uniforms `u` for a thin lens's point
(an empty array for other sensors). MIS follows core.integrators.techniques (balance,
power or uniform: h = 0, 1, 2); shadow rays leave both ends nudged off their surfaces by
their float32 bounds (core.kernels.spawn_step)."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .bsdfs import IMPORTANCE, RADIANCE
from .bsdfs.dispatch import bsdf_eval_pdf, bsdf_f_pdf, bsdf_pdf
from .bsdfs.vec import adjoint_cosines, borrowed
from .emitters.dispatch import emitter_flags, emitter_terms, env_light_point, point_light_point, sphere_light_point, \
    sun_light_point, triangle_emitter_point
from .emitters.light_tree import tree_choose
from .emitters.select import power_pick
from .emitters.table import POINT, SPHERE, SUN, TRI
from .kernels import _jit, keep, mis, rivals, shadow_between, shadow_ray, spawn_step
from .sensors.dispatch import THIN_LENS, sensor_clip_ray, sensor_connect, sensor_importance_at, sensor_pdf_dir_at

Vertex = namedtuple("Vertex", "p ng ns wprev beta color inputs pos mat tri")
Light0 = namedtuple("Light0", "p n L two_sided pdf_origin kind light inf tri")
Mis = namedtuple("Mis", "fwd fwd_prev g_rev delta_prev v_prev s_prev has_s")
Outputs = namedtuple("Outputs", "i px value weight ray_o ray_d ray_t")


def outputs(n: int) -> Outputs:
    f32 = lambda: np.empty((n, 3), np.float32, order="F")
    return Outputs(np.empty(n, np.intp), np.empty(n, np.int64), f32(), np.empty(n), f32(), f32(),
                   np.empty(n, np.float32))


def _row(a, r):
    return (np.float64(a[r, 0]), np.float64(a[r, 1]), np.float64(a[r, 2]))


row = _jit(_row, inline="always")


def _unit_edge(v, a, q):
    """The unit direction from row a of vertex v to point q (float64) and their squared
    distance."""
    wx, wy, wz = q[0] - v.p[a, 0], q[1] - v.p[a, 1], q[2] - v.p[a, 2]
    d2 = max(wx * wx + wy * wy + wz * wz, 1e-30)
    inv = 1.0 / np.sqrt(d2)
    return (wx * inv, wy * inv, wz * inv), d2


unit_edge = _jit(_unit_edge, inline="always")


def _surface_end(v, a, k, mt, w, mode):
    """The BSDF at row a (path k) of vertex v for the new direction w (unit, away from it):
    f (RGB), the density of w given the arriving direction and of that given w, and the
    cosines of w and of the arriving direction with ng and ns."""
    wg, ns, ng = row(v.wprev, a), row(v.ns, a), row(v.ng, a)
    fr, fg, fb, fwd, rev = bsdf_eval_pdf(mt, v.mat[k], v.color[a, 0], v.color[a, 1], v.color[a, 2], row(v.inputs, a), wg, w, ns, ng,
                                         mode)
    cg = w[0] * ng[0] + w[1] * ng[1] + w[2] * ng[2]
    cs = w[0] * ns[0] + w[1] * ns[1] + w[2] * ns[2]
    cgi = wg[0] * ng[0] + wg[1] * ng[1] + wg[2] * ng[2]
    csi = wg[0] * ns[0] + wg[1] * ns[1] + wg[2] * ns[2]
    return fr, fg, fb, fwd, rev, cg, cs, cgi, csi


surface_end = _jit(_surface_end, inline="always")


def _surface_fwd(v, a, k, mt, w):
    """surface_end on a camera path without the density back (path tracing's rivals need
    none): f (RGB), the density of w, and w's cosines with ng and ns."""
    wg, ns, ng = row(v.wprev, a), row(v.ns, a), row(v.ng, a)
    fr, fg, fb, fwd = bsdf_f_pdf(mt, v.mat[k], v.color[a, 0], v.color[a, 1], v.color[a, 2], row(v.inputs, a), wg, w, ns, ng,
                                 RADIANCE)
    cg = w[0] * ng[0] + w[1] * ng[1] + w[2] * ng[2]
    cs = w[0] * ns[0] + w[1] * ns[1] + w[2] * ns[2]
    return fr, fg, fb, fwd, cg, cs


surface_fwd = _jit(_surface_fwd, inline="always")


def _light_vertex_end(y, b, k, mt, w):
    """surface_end at a light-subpath vertex (importance mode) with Veach's adjoint factor
    |wg.ns| |w.ng| / |wg.ng| folded into f: (f RGB, pdf towards w, pdf back, w.ng, ok)."""
    fr, fg, fb, fwd, rev, cg, cs, cgi, csi = surface_end(y, b, k, mt, w, IMPORTANCE)
    if not abs(cgi) > 0:
        return 0.0, 0.0, 0.0, fwd, rev, cg, False
    corr = adjoint_cosines(csi, cgi, cg)
    return fr * corr, fg * corr, fb * corr, fwd, rev, cg, True


light_vertex_end = _jit(_light_vertex_end, inline="always")


def _put_value(out, m, i, r, g, b, w):
    keep(m, i, np.float32(r), np.float32(g), np.float32(b), w, out.i, out.value, out.weight)


put_value = _jit(_put_value, inline="always")


def _join(z, y, idx, pixel_of, mt, h, tri_bound, mz, my, out):
    """Technique (s, t), s >= 2 and t >= 2: camera vertex z (t-1) and light vertex y (s-1)
    of paths idx (rows z.pos[i], y.pos[i]) joined by a shadow ray."""
    m = 0
    z, y, mt, mz, my, out = borrowed(z), borrowed(y), borrowed(mt), borrowed(mz), borrowed(my), borrowed(out)
    for i in range(len(idx)):
        a, b, k = z.pos[i], y.pos[i], idx[i]
        if pixel_of[k] < 0:
            continue
        w, d2 = unit_edge(z, a, row(y.p, b))
        fzr, fzg, fzb, pz_y, pz_c, cg_z, cs_z, _, _ = surface_end(z, a, k, mt, w, RADIANCE)
        back = (-w[0], -w[1], -w[2])
        fyr, fyg, fyb, py_z, py_l, cg_y, ok = light_vertex_end(y, b, k, mt, back)
        if not ok:
            continue
        f = abs(cs_z) / d2
        vr = z.beta[a, 0] * fzr * y.beta[b, 0] * fyr * f
        vg = z.beta[a, 1] * fzg * y.beta[b, 1] * fyg * f
        vb = z.beta[a, 2] * fzb * y.beta[b, 2] * fyb * f
        if not max(vr, vg, vb) > 0:
            continue
        m_z = mis(py_z * abs(cg_z) / d2 / mz.fwd[k], h)
        m_y = mis(pz_y * abs(cg_y) / d2 / my.fwd[k], h)
        m_zp = mis(pz_c * mz.g_rev[k] / mz.fwd_prev[k], h)
        m_yp = mis(py_l * my.g_rev[k] / my.fwd_prev[k], h)
        sc = rivals(m_z, m_zp, mz.delta_prev[k], mz.v_prev[k], mz.s_prev[k], mz.has_s)
        sl = rivals(m_y, m_yp, my.delta_prev[k], my.v_prev[k], my.s_prev[k], my.has_s)
        put_value(out, m, i, vr, vg, vb, 1.0 / (1.0 + sc + sl))
        shadow_between(z.p[a, 0], z.p[a, 1], z.p[a, 2], z.ng[a, 0], z.ng[a, 1], z.ng[a, 2], np.float32(cg_z),
                       tri_bound[z.tri[k]], y.p[b, 0], y.p[b, 1], y.p[b, 2], y.ng[b, 0], y.ng[b, 1], y.ng[b, 2],
                       np.float32(cg_y), tri_bound[y.tri[k]], m, out.ray_o, out.ray_d, out.ray_t)
        m += 1
    return m


join = _jit(_join)


def _lens_uniforms(st, u, i):
    """Path i's uniforms for the sensor point (a thin lens's; other sensors read none)."""
    if st.kind == THIN_LENS:
        return u[i, 0], u[i, 1]
    return np.float32(0.0), np.float32(0.0)


lens_uniforms = _jit(_lens_uniforms, inline="always")


def _camera_rival(st, pdf_y_to_z, cos, d2, pdf_pos, h):
    """SC of technique t = 1: the light path one vertex longer hitting the sensor
    (t = 0), whose density of z converts to area by cos at z; only a thin lens is hit."""
    if st.kind != THIN_LENS:
        return 0.0
    return mis(pdf_y_to_z * abs(cos) / d2 / pdf_pos, h)


camera_rival = _jit(_camera_rival, inline="always")


def _splat_row(out, m, i, vr, vg, vb, w, pixel, z, y, n, c, floor):
    """Row m of a splat kernel's outputs: keep's row, the crop pixel and the shadow ray
    from z (the sensor point, or its ray's point on the near clipping plane) to y, nudged off y's surface (normal n; floor: its
    triangle's bound) to the side that faces the sensor (c: the cosine there)."""
    keep(m, i, np.float32(vr), np.float32(vg), np.float32(vb), w, out.i, out.value, out.weight)
    out.px[m] = pixel
    e = spawn_step(y[0], y[1], y[2], n[0], n[1], n[2], c, floor)
    shadow_ray(np.float32(z[0]), np.float32(z[1]), np.float32(z[2]), y[0] + n[0] * e, y[1] + n[1] * e,
               y[2] + n[2] * e, m, out.ray_o, out.ray_d, out.ray_t)


splat_row = _jit(_splat_row, inline="always")


def _splat(y, idx, st, u, mt, h, weighted, tri_bound, my, out):
    """Technique (s, 1), s >= 2: light vertex y (s-1) of paths idx joined to the sensor
    (sensor_connect; u: the lens uniforms of the listed paths); light tracing's own
    weight is 1 (`weighted` false)."""
    m = 0
    y, st, mt, my, out = borrowed(y), borrowed(st), borrowed(mt), borrowed(my), borrowed(out)
    for i in range(len(idx)):
        b, k = y.pos[i], idx[i]
        u0, u1 = lens_uniforms(st, u, i)
        z, w, d2, we, pixel, cos, pdf_pos, pdf_dir, ok = sensor_connect(st, row(y.p, b), u0, u1)
        if not ok:
            continue
        fr, fg, fb, py_z, py_l, cg_y, ok = light_vertex_end(y, b, k, mt, (-w[0], -w[1], -w[2]))
        if not ok:
            continue
        f = we * max(cos, 0.0) / pdf_pos / d2
        vr, vg, vb = y.beta[b, 0] * fr * f, y.beta[b, 1] * fg * f, y.beta[b, 2] * fb * f
        if not max(vr, vg, vb) > 0:
            continue
        wt = 1.0
        if weighted:
            m_y = mis(pdf_dir * abs(cg_y) / d2 / my.fwd[k], h)
            m_yp = mis(py_l * my.g_rev[k] / my.fwd_prev[k], h)
            sl = rivals(m_y, m_yp, my.delta_prev[k], my.v_prev[k], my.s_prev[k], my.has_s)
            wt = 1.0 / (1.0 + camera_rival(st, py_z, cos, d2, pdf_pos, h) + sl)
        splat_row(out, m, i, vr, vg, vb, wt, pixel, sensor_clip_ray(st, z, w)[0], (y.p[b, 0], y.p[b, 1], y.p[b, 2]),
                  (y.ng[b, 0], y.ng[b, 1], y.ng[b, 2]), np.float32(cg_y), tri_bound[y.tri[k]])
        m += 1
    return m


splat = _jit(_splat)


def _sensor_towards(st, y0, k, u0, u1):
    """sensor_connect towards light vertex 0 of path k; a vertex at infinity is aimed at
    along its direction from a far point, then given that direction exactly (d2 = 1)."""
    p, n = row(y0.p, k), row(y0.n, k)
    if not y0.inf[k]:
        return sensor_connect(st, p, u0, u1)
    far = (st.pos[0] + n[0] * 1e6, st.pos[1] + n[1] * 1e6, st.pos[2] + n[2] * 1e6)
    z, _, _, _, _, _, pdf_pos, _, _ = sensor_connect(st, far, u0, u1)
    we, pixel, cos = sensor_importance_at(st, z, n)
    return z, n, 1.0, we, pixel, cos, pdf_pos, sensor_pdf_dir_at(st, z, n), pixel >= 0 and we > 0


sensor_towards = _jit(_sensor_towards, inline="always")


def _emitter_splat(y0, idx, u, st, et, h, weighted, tri_bound, out):
    """Technique (1, 1): light vertex 0 of paths idx (any emitter kind but delta ones,
    which the caller leaves out) joined to the sensor:
    Le |cos| W_e cos / (pdf_pos pdf d²), the MIS weight against the camera ray hitting
    the emitter (s = 0, t = 2) and, for a thin lens, the light ray hitting the lens
    (t = 0), and the shadow ray from the sensor point (to infinity along the light's
    direction for a light at infinity)."""
    m = 0
    y0, st, et, out = borrowed(y0), borrowed(st), borrowed(et), borrowed(out)
    for i in range(len(idx)):
        k = idx[i]
        pick = y0.pdf_origin[k]
        if not pick > 0:
            continue
        u0, u1 = lens_uniforms(st, u, i)
        z, w, d2, we, pixel, cos, pdf_pos, pdf_dir, ok = sensor_towards(st, y0, k, u0, u1)
        if not ok:
            continue
        c_y = np.float32(-(w[0] * y0.n[k, 0] + w[1] * y0.n[k, 1] + w[2] * y0.n[k, 2]))
        _, emitted, pdf_y_to_z, cos_y = emitter_terms(et, y0.kind[k], y0.light[k], y0.two_sided[k], c_y,
                                                      np.float32(-w[0]), np.float32(-w[1]), np.float32(-w[2]))
        f = emitted * we * max(cos, 0.0) / pdf_pos / pick / d2
        vr, vg, vb = y0.L[k, 0] * f, y0.L[k, 1] * f, y0.L[k, 2] * f
        if not max(vr, vg, vb) > 0:
            continue
        wt = 1.0
        if weighted:
            m_y = mis(pdf_dir * cos_y / d2 / pick, h)
            wt = 1.0 / (1.0 + camera_rival(st, pdf_y_to_z, cos, d2, pdf_pos, h) + m_y)
        if y0.inf[k]:
            keep(m, i, np.float32(vr), np.float32(vg), np.float32(vb), wt, out.i, out.value, out.weight)
            out.px[m] = pixel
            origin, reach = sensor_clip_ray(st, z, w)      # beyond clip end the camera sees the sky
            shadow_from(origin, w, min(reach, FAR), m, out)
        else:
            tri = y0.tri[k]
            splat_row(out, m, i, vr, vg, vb, wt, pixel, sensor_clip_ray(st, z, w)[0], (y0.p[k, 0], y0.p[k, 1], y0.p[k, 2]),
                      (y0.n[k, 0], y0.n[k, 1], y0.n[k, 2]), c_y, tri_bound[tri] if tri >= 0 else np.float32(0.0))
        m += 1
    return m


emitter_splat = _jit(_emitter_splat)


def _shadow_along(ox, oy, oz, nx, ny, nz, c, floor, w, m, out):
    """Row m of a shadow-ray batch from a surface point o (moved off its surface as
    shadow_between moves it) along unit direction w, as far as rays go (a light at
    infinity)."""
    e = spawn_step(ox, oy, oz, nx, ny, nz, c, floor)
    out.ray_o[m, 0], out.ray_o[m, 1], out.ray_o[m, 2] = ox + nx * e, oy + ny * e, oz + nz * e
    out.ray_d[m, 0], out.ray_d[m, 1], out.ray_d[m, 2] = w[0], w[1], w[2]
    out.ray_t[m] = FAR


shadow_along = _jit(_shadow_along, inline="always")
FAR = np.float32(1e30)     # shadow rays towards lights at infinity


def _shadow_from(z, w, tmax, m, out):
    """Row m of a shadow-ray batch from sensor point z (on no surface) along unit w, tmax
    long (towards a light at infinity: as far as the sensor sees, FAR at most)."""
    out.ray_o[m, 0], out.ray_o[m, 1], out.ray_o[m, 2] = z[0], z[1], z[2]
    out.ray_d[m, 0], out.ray_d[m, 1], out.ray_d[m, 2] = w[0], w[1], w[2]
    out.ray_t[m] = tmax


shadow_from = _jit(_shadow_from, inline="always")


def _emitter_end(z, a, k, y, pick, corr, et, mt, h, bpt, tri_bound, mz, m, i, out):
    """Row m of technique (1, t), t >= 2: row a (path k, listed path i) of camera vertex z
    joined to the emitter point y = (p, n, L, kind, light, tri, two_sided, inf, delta),
    chosen from z with density `pick` (area; solid angle at infinity); corr: the density
    the light path starts at y with (by power and area: its rival s = 2) over pick.
    Whether the row was kept (1) or not (0)."""
    p, n, L, kind, li, tri, two_sided, inf, delta = y
    if inf:                                   # the edge is the light's direction, G has no distance
        w, d2 = (np.float64(n[0]), np.float64(n[1]), np.float64(n[2])), 1.0
    else:
        w, d2 = unit_edge(z, a, (np.float64(p[0]), np.float64(p[1]), np.float64(p[2])))
    c_y = np.float32(-(w[0] * n[0] + w[1] * n[1] + w[2] * n[2]))
    _, emitted, pdf_y_to_z, cos_y = emitter_terms(et, kind, li, two_sided, c_y, np.float32(-w[0]),
                                                  np.float32(-w[1]), np.float32(-w[2]))
    if bpt:
        fr, fg, fb, pz_y, pz_c, cg_z, cs_z, _, _ = surface_end(z, a, k, mt, w, RADIANCE)
    else:
        fr, fg, fb, pz_y, cg_z, cs_z = surface_fwd(z, a, k, mt, w)
        pz_c = 0.0
    f = abs(cs_z) * emitted / pick / d2
    vr, vg, vb = z.beta[a, 0] * fr * L[0] * f, z.beta[a, 1] * fg * L[1] * f, z.beta[a, 2] * fb * L[2] * f
    if not max(vr, vg, vb) > 0:
        return 0
    m_z = mis(pdf_y_to_z * abs(cg_z) / d2 / mz.fwd[k] * corr, h)
    m_y = mis(pz_y * cos_y / d2 / pick, h) * (0.0 if delta else 1.0)
    sc = 0.0
    if bpt:
        m_zp = mis(pz_c * mz.g_rev[k] / mz.fwd_prev[k], h)
        sc = rivals(m_z, m_zp, mz.delta_prev[k], mz.v_prev[k], mz.s_prev[k], mz.has_s)
    put_value(out, m, i, vr, vg, vb, 1.0 / (1.0 + sc + m_y))
    if inf:
        shadow_along(z.p[a, 0], z.p[a, 1], z.p[a, 2], z.ng[a, 0], z.ng[a, 1], z.ng[a, 2], np.float32(cg_z),
                     tri_bound[z.tri[k]], w, m, out)
    else:
        shadow_between(z.p[a, 0], z.p[a, 1], z.p[a, 2], z.ng[a, 0], z.ng[a, 1], z.ng[a, 2], np.float32(cg_z),
                       tri_bound[z.tri[k]], p[0], p[1], p[2], n[0], n[1], n[2], c_y,
                       tri_bound[tri] if tri >= 0 else np.float32(0.0), m, out.ray_o, out.ray_d, out.ray_t)
    return 1


emitter_end = _jit(_emitter_end, inline="always")


def _emitter_point(et, e, x, u1, u2):
    """Emitter e's point for next-event estimation from x (uniforms u1, u2), by its kind
    (core.emitters.dispatch): emitter_end's y and the point's area density."""
    kind, li, tri, two_sided, is_point, inf, delta_dir, _ = emitter_flags(et, e)
    if kind == TRI:
        px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = triangle_emitter_point(et, e, u1, u2)
    elif kind == POINT:
        px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = point_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
    elif kind == SPHERE:
        px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sphere_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
    elif kind == SUN:
        px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sun_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
    else:
        px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = env_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
    y = ((px, py, pz), (nx, ny, nz), (r, g, b), kind, li, tri, two_sided, inf, is_point or delta_dir)
    return y, pdf_nee, pdf_pos


emitter_point = _jit(_emitter_point)


def _nee(z, idx, u, et, pixel_of, mt, h, bpt, tri_bound, mz, out):
    """Technique (1, t), t >= 2: camera vertex z (t-1) of paths idx joined to a point on
    an emitter of any kind, chosen and placed by u as Emitters.sample_direct does; `bpt`:
    the camera-side rivals count too (path tracing: s = 0 alone)."""
    m = 0
    z, et, mt, mz, out = borrowed(z), borrowed(et), borrowed(mt), borrowed(mz), borrowed(out)
    # the emitters' record read once (not in the loop's branches)
    select, cdf, tree = et.select, et.cdf, et.tree
    by_tree = len(tree.share) > 0
    for i in range(len(idx)):
        a, k = z.pos[i], idx[i]
        if pixel_of[k] < 0:
            continue
        x = row(z.p, a)
        if by_tree:                               # core.emitters.select.pick_nee
            e, prob = tree_choose(tree, x[0], x[1], x[2], np.float64(z.ns[a, 0]), np.float64(z.ns[a, 1]),
                                  np.float64(z.ns[a, 2]), np.float64(u[i, 0]))
        else:
            e, prob = power_pick(cdf, select, u[i, 0])
        if e < 0:                                 # the light tree finds no light that reaches x
            continue
        y, pdf_nee, pdf_pos = emitter_point(et, e, x, u[i, 1], u[i, 2])
        pick = prob * pdf_nee                     # how y was chosen (area; solid angle at infinity)
        if pick > 0:
            m += emitter_end(z, a, k, y, pick, select[e] * pdf_pos / pick, et, mt, h, bpt, tri_bound, mz, m, i, out)
    return m


nee = _jit(_nee)


def _nee_at(z, idx, y0, pdf_nee, et, pixel_of, mt, h, bpt, tri_bound, mz, out):
    """Technique (1, t) as nee computes it, for emitter points given per listed path: row i
    of y0 (a Light0 of the listed paths) with pdf_nee[i], the density next-event estimation
    picks it with from vertex z (core.emitters.Emitters.nee_density)."""
    m = 0
    z, y0, et, mt, mz, out = borrowed(z), borrowed(y0), borrowed(et), borrowed(mt), borrowed(mz), borrowed(out)
    for i in range(len(idx)):
        a, k, pick = z.pos[i], idx[i], pdf_nee[i]
        if pixel_of[k] < 0 or not pick > 0:
            continue
        kind, li = np.int64(y0.kind[i]), np.int64(y0.light[i])
        delta = kind == POINT or (kind != TRI and et.lights.delta[li])
        y = ((y0.p[i, 0], y0.p[i, 1], y0.p[i, 2]), (y0.n[i, 0], y0.n[i, 1], y0.n[i, 2]),
             (y0.L[i, 0], y0.L[i, 1], y0.L[i, 2]), kind, li, np.int64(y0.tri[i]), y0.two_sided[i], y0.inf[i], delta)
        m += emitter_end(z, a, k, y, pick, y0.pdf_origin[i] / pick, et, mt, h, bpt, tri_bound, mz, m, i, out)
    return m


nee_at = _jit(_nee_at)


def _reverse(w, wpos, prev, idx, delta_prev, mt, d2prev, g_rev_prev, g_rev, pdf_rev):
    """One slot j >= 2 of paths.finish: for paths idx, g_rev at j (|cos| at vertex j-1
    towards j over their squared distance) and the reverse area density of vertex j-2
    through the BSDF at j-1 (given direction towards j, sampled towards j-2, with the lobe
    kind the walk used there). w: the wprev rows of vertex j (at wpos), prev: vertex j-1."""
    prev, mt = borrowed(prev), borrowed(mt)
    for i in range(len(idx)):
        a, b, k = wpos[i], prev.pos[i], idx[i]
        wg = (-np.float64(w[a, 0]), -np.float64(w[a, 1]), -np.float64(w[a, 2]))
        ng = row(prev.ng, b)
        g_rev[k] = abs(wg[0] * ng[0] + wg[1] * ng[1] + wg[2] * ng[2]) / d2prev[k]
        p = bsdf_pdf(mt, prev.mat[k], prev.color[b, 0], prev.color[b, 1], prev.color[b, 2], row(prev.inputs, b), wg,
                     row(prev.wprev, b), row(prev.ns, b), ng, 1 if delta_prev[k] else 0)
        pdf_rev[k] = p * g_rev_prev[k]


reverse = _jit(_reverse)
