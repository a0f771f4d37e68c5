"""Techniques between stored subpath vertices, compiled: one pass per batch for the
connections of core.integrators.techniques whatever the materials (each end's BSDF by
core.bsdfs.dispatch), with the value f / p, the MIS weight and the shadow ray of each path.

The kernels read a few named records:
  Vertex   one vertex slot of a subpath: the walk's rows p, ng, ns, wprev, beta, color
           ((n, 3) float32, row pos[i] for the i-th listed path) and, per path of the
           batch, the material `mat` and triangle `tri`
  Mis      per path of the batch, what the MIS weight reads at that slot j: pdf_fwd at j
           and j-1, g_rev at j, delta and v at j-1, S at j-2 (has_s: whether j >= 2)
  Outputs  the rows a kernel keeps: index into the listed paths, crop pixel (splats),
           value, weight and the shadow ray (origin, direction, length)
and return how many rows they wrote. MIS follows techniques.join's formulas (balance,
power or uniform: h = 0, 1, 2); the same shadow-ray rule as there (both ends nudged off
their surfaces by their float32 bounds, core.kernels.spawn_step)."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .bsdfs import IMPORTANCE, RADIANCE
from .bsdfs.dispatch import bsdf_eval_pdf, bsdf_pdf
from .emitters.dispatch import emitter_flags, emitter_terms, env_light_point, point_light_point, sphere_light_point, \
    sun_light_point, triangle_emitter_point
from .emitters.light_tree import tree_choose
from .emitters.select import power_pick
from .emitters.table import POINT, SPHERE, SUN, TRI
from .kernels import _jit, keep, mis, pinhole_land, rivals, shadow_between, spawn_step, splat_row

Vertex = namedtuple("Vertex", "p ng ns wprev beta color pos mat tri")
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
    fr, fg, fb, fwd, rev = bsdf_eval_pdf(mt, v.mat[k], v.color[a, 0], v.color[a, 1], v.color[a, 2], wg, w, ns, ng,
                                         mode)
    cg = w[0] * ng[0] + w[1] * ng[1] + w[2] * ng[2]
    cs = w[0] * ns[0] + w[1] * ns[1] + w[2] * ns[2]
    cgi = wg[0] * ng[0] + wg[1] * ng[1] + wg[2] * ng[2]
    csi = wg[0] * ns[0] + wg[1] * ns[1] + wg[2] * ns[2]
    return fr, fg, fb, fwd, rev, cg, cs, cgi, csi


surface_end = _jit(_surface_end, inline="always")


def _light_vertex_end(y, b, k, mt, w):
    """surface_end at a light-subpath vertex (importance mode) with Veach's adjoint factor
    |wg.ns| |w.ng| / |wg.ng| folded into f: (f RGB, pdf towards w, pdf back, w.ng, ok)."""
    fr, fg, fb, fwd, rev, cg, cs, cgi, csi = surface_end(y, b, k, mt, w, IMPORTANCE)
    den = abs(cgi)
    if not den > 0:
        return 0.0, 0.0, 0.0, fwd, rev, cg, False
    corr = abs(csi) * abs(cg) / den
    return fr * corr, fg * corr, fb * corr, fwd, rev, cg, True


light_vertex_end = _jit(_light_vertex_end, inline="always")


def _put_value(out, m, i, r, g, b, w):
    keep(m, i, np.float32(r), np.float32(g), np.float32(b), w, out.i, out.value, out.weight)


put_value = _jit(_put_value, inline="always")


def _join(z, y, idx, pixel_of, mt, h, tri_bound, mz, my, out):
    """Technique (s, t), s >= 2 and t >= 2: camera vertex z (t-1) and light vertex y (s-1)
    of paths idx (rows z.pos[i], y.pos[i]) joined by a shadow ray."""
    m = 0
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


def _splat(y, idx, cam, crop, crop_w, area, mt, h, weighted, tri_bound, my, out):
    """Technique (s, 1), s >= 2: light vertex y (s-1) of paths idx joined to a pinhole
    camera (cam as core.kernels.pinhole_land reads it): W_e and the crop pixel the
    direction lands in; light tracing's own weight is 1 (`weighted` false)."""
    m = 0
    for i in range(len(idx)):
        b, k = y.pos[i], idx[i]
        ok, wx, wy, wz, d2, cos, px, py, we = pinhole_land(y.p[b, 0], y.p[b, 1], y.p[b, 2], cam, crop, area)
        if not ok:
            continue
        pdf_cam = we * np.float64(cos)       # the pinhole's density of the direction
        fr, fg, fb, _, py_l, cg_y, ok = light_vertex_end(y, b, k, mt, (-np.float64(wx), -np.float64(wy),
                                                                    -np.float64(wz)))
        if not ok:
            continue
        f = pdf_cam / d2
        vr, vg, vb = y.beta[b, 0] * fr * f, y.beta[b, 1] * fg * f, y.beta[b, 2] * fb * f
        if not max(vr, vg, vb) > 0:
            continue
        w = 1.0
        if weighted:     # the pinhole cannot be hit: no camera-side rival
            m_y = mis(pdf_cam * abs(cg_y) / d2 / my.fwd[k], h)
            m_yp = mis(py_l * my.g_rev[k] / my.fwd_prev[k], h)
            w = 1.0 / (1.0 + rivals(m_y, m_yp, my.delta_prev[k], my.v_prev[k], my.s_prev[k], my.has_s))
        splat_row(m, i, np.float32(vr), np.float32(vg), np.float32(vb), w, px, py, crop, crop_w, cam,
                  y.p[b, 0], y.p[b, 1], y.p[b, 2], y.ng[b, 0], y.ng[b, 1], y.ng[b, 2], np.float32(cg_y),
                  tri_bound[y.tri[k]], out.i, out.px, out.value, out.weight, out.ray_o, out.ray_d, out.ray_t)
        m += 1
    return m


splat = _jit(_splat)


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


def _nee(z, idx, u, et, pixel_of, mt, h, bpt, tri_bound, mz, out):
    """Technique (1, t), t >= 2: camera vertex z (t-1) of paths idx joined to a point on
    an emitter of any kind (core.emitters.dispatch), chosen and placed by u as
    Emitters.sample_direct does; `bpt`: the camera-side rivals count too (path tracing:
    s = 0 alone)."""
    m = 0
    # the emitters' record read once (not in the loop's branches)
    nl, kinds, select, cdf, tree = et.n_lights, et.lights.kind, et.select, et.cdf, et.tree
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
        # emitter_sample_direct, the kind's function chosen here (core.emitters.dispatch)
        kind = kinds[e] if e < nl else TRI
        u1, u2 = u[i, 1], u[i, 2]
        if kind == TRI:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = triangle_emitter_point(et, e, u1, u2)
        elif kind == POINT:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = point_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
        elif kind == SPHERE:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sphere_light_point(et, e, True, x[0], x[1], x[2], u1,
                                                                                   u2)
        elif kind == SUN:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sun_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
        else:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = env_light_point(et, e, True, x[0], x[1], x[2], u1, u2)
        kind, li, tri, two_sided, is_point, inf, delta_dir, _ = emitter_flags(et, e)
        p, n, L, delta = (px, py, pz), (nx, ny, nz), (r, g, b), is_point or delta_dir
        pick = prob * pdf_nee                     # how y was chosen (area; solid angle at infinity)
        if not pick > 0:
            continue
        if inf:                                   # the edge is the light's direction, G has no distance
            w, d2 = (np.float64(n[0]), np.float64(n[1]), np.float64(n[2])), 1.0
        else:
            w, d2 = unit_edge(z, a, (np.float64(p[0]), np.float64(p[1]), np.float64(p[2])))
        c_y = np.float32(-(w[0] * n[0] + w[1] * n[1] + w[2] * n[2]))
        rad, emitted, pdf_y_to_z, cos_y = emitter_terms(et, kind, li, two_sided, c_y, np.float32(-w[0]),
                                                        np.float32(-w[1]), np.float32(-w[2]))
        fr, fg, fb, pz_y, pz_c, cg_z, cs_z, _, _ = surface_end(z, a, k, mt, w, RADIANCE)
        f = abs(cs_z) * emitted / pick / d2
        vr, vg, vb = z.beta[a, 0] * fr * L[0] * f, z.beta[a, 1] * fg * L[1] * f, z.beta[a, 2] * fb * L[2] * f
        if not max(vr, vg, vb) > 0:
            continue
        # the rival s = 2 starts the light path by power and area, not as next-event did
        corr = select[e] * pdf_pos / pick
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
        m += 1
    return m


nee = _jit(_nee)


def _reverse(w, wpos, prev, idx, delta_prev, mt, d2prev, g_rev_prev, g_rev, pdf_rev):
    """One slot j >= 2 of paths.finish: for paths idx, g_rev at j (|cos| at vertex j-1
    towards j over their squared distance) and the reverse area density of vertex j-2
    through the BSDF at j-1 (given direction towards j, sampled towards j-2, with the lobe
    kind the walk used there). w: the wprev rows of vertex j (at wpos), prev: vertex j-1."""
    for i in range(len(idx)):
        a, b, k = wpos[i], prev.pos[i], idx[i]
        wg = (-np.float64(w[a, 0]), -np.float64(w[a, 1]), -np.float64(w[a, 2]))
        ng = row(prev.ng, b)
        g_rev[k] = abs(wg[0] * ng[0] + wg[1] * ng[1] + wg[2] * ng[2]) / d2prev[k]
        p = bsdf_pdf(mt, prev.mat[k], prev.color[b, 0], prev.color[b, 1], prev.color[b, 2], wg, row(prev.wprev, b),
                     row(prev.ns, b), ng, 1 if delta_prev[k] else 0)
        pdf_rev[k] = p * g_rev_prev[k]


reverse = _jit(_reverse)
