"""The batch kernels behind Emitters and the record functions: one compiled pass over the
rows, each row dispatching on its emitter's kind (dispatch.py). `out` is an EmitterRows
record (table.py) the kernel fills; et the EmitterTable."""
from __future__ import annotations

import numpy as np

from ..bsdfs.vec import borrowed
from ..kernels import _jit
from .dispatch import (F0, emitter_at, emitter_emission, emitter_escape, emitter_flags, emitter_index, emitter_nee_pdf,
                       emitter_position_pdf, emitter_spot_mask, emitter_terms, env_light_point, far_point,
                       point_light_point, sphere_light_point, sphere_lights_hit, sun_light_point,
                       triangle_emitter_point)
from .light_tree import tree_choose, tree_pmf
from .select import power_pick
from .table import POINT, SPHERE, SUN, TRI


def _put_flags(et, out, i, k):
    (out.kind[i], out.light[i], out.tri[i], out.two_sided[i], out.is_point[i], out.inf[i], out.delta_dir[i],
     out.camera_visible[i]) = emitter_flags(et, k)


put_flags = _jit(_put_flags)


def _sample_rows(et, u, x, ns, direct, emit, out, d, pdf_d):
    """Emitter points for uniforms u (N, 3): light-path starts, or next-event samples from
    points x of shading normals ns (direct; zero rows: no surface); with `emit` (u: (N, 5))
    the light path's first direction d, its density pdf_d, and the origin of paths from
    infinity (out.p). A next-event row whose point no light reaches holds emitter 0 with
    radiance and densities 0."""
    et = borrowed(et)
    if len(et.cdf) == 0:
        return
    # the records' arrays read once, out of the loop
    nl, kinds, select, cdf, tree = et.n_lights, et.lights.kind, et.select, et.cdf, et.tree
    by_tree = len(tree.share) > 0
    op, on, oL, o_org, o_nee = out.p, out.n, out.L, out.pdf_origin, out.pdf_nee
    o_kind, o_light, o_tri, o_two, o_point, o_inf, o_delta, o_seen = (out.kind, out.light, out.tri, out.two_sided,
                                                                      out.is_point, out.inf, out.delta_dir,
                                                                      out.camera_visible)
    missed = False
    xx = xy = xz = F0
    for i in range(u.shape[0]):
        if direct:
            xx, xy, xz = x[i, 0], x[i, 1], x[i, 2]
            if by_tree:        # select.pick_nee
                k, prob = tree_choose(tree, np.float64(xx), np.float64(xy), np.float64(xz), np.float64(ns[i, 0]),
                                      np.float64(ns[i, 1]), np.float64(ns[i, 2]), np.float64(u[i, 0]))
            else:
                k, prob = power_pick(cdf, select, u[i, 0])
            missed = k < 0
            if missed:
                k, prob = 0, 0.0
        else:
            k, prob = power_pick(cdf, select, u[i, 0])
        # emitter_sample_direct / _position, the kind's function chosen here (dispatch.py)
        kind = kinds[k] if k < nl else TRI
        u1, u2 = u[i, 1], u[i, 2]
        if kind == TRI:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = triangle_emitter_point(et, k, u1, u2)
        elif kind == POINT:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = point_light_point(et, k, direct, xx, xy, xz, u1, u2)
        elif kind == SPHERE:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sphere_light_point(et, k, direct, xx, xy, xz, u1, u2)
        elif kind == SUN:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = sun_light_point(et, k, direct, xx, xy, xz, u1, u2)
        else:
            px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = env_light_point(et, k, direct, xx, xy, xz, u1, u2)
        if direct and missed:
            r, g, b = F0, F0, F0
        if not direct:
            pdf_nee = pdf_pos
        op[i, 0], op[i, 1], op[i, 2], on[i, 0], on[i, 1], on[i, 2] = px, py, pz, nx, ny, nz
        oL[i, 0], oL[i, 1], oL[i, 2] = r, g, b
        (o_kind[i], o_light[i], o_tri[i], o_two[i], o_point[i], o_inf[i], o_delta[i],
         o_seen[i]) = emitter_flags(et, k)
        o_org[i] = select[k] * pdf_pos
        o_nee[i] = prob * pdf_nee
        if emit:
            op[i, 0], op[i, 1], op[i, 2], d[i, 0], d[i, 1], d[i, 2], pdf_d[i] = emitter_emission(
                et, o_kind[i], o_light[i], o_two[i], px, py, pz, nx, ny, nz, u[i, 3], u[i, 4])


sample_rows = _jit(_sample_rows)


def _nee_rows(et, kind, light, tri, p, n, x, ns, out):
    """Emitters.nee_density: the area density with which sample_direct from x (shading
    normals ns) picks p (selection included)."""
    et = borrowed(et)
    select, tree = et.select, et.tree
    by_tree = len(tree.share) > 0
    for i in range(len(out)):
        k = emitter_index(et, kind[i], light[i], tri[i])
        if k < 0:
            out[i] = 0.0
            continue
        pdf_pos = emitter_position_pdf(et, k, n[i, 0], n[i, 1], n[i, 2])
        sel = select[k]          # select.nee_select_pdf, the record read before the loop
        if by_tree:
            sel = tree_pmf(tree, np.float64(x[i, 0]), np.float64(x[i, 1]), np.float64(x[i, 2]), np.float64(ns[i, 0]),
                           np.float64(ns[i, 1]), np.float64(ns[i, 2]), k)
        out[i] = sel * emitter_nee_pdf(
            et, kind[i], light[i], x[i, 0], x[i, 1], x[i, 2], p[i, 0], p[i, 1], p[i, 2], n[i, 0], n[i, 1], n[i, 2],
            pdf_pos)


nee_rows = _jit(_nee_rows)


EMITTED_COS, PDF_DIR, COS_AT, SPOT_MASK = 0, 1, 2, 3


def _term_rows(et, kind, light, two_sided, n, L, d, c, mode, out1, out3):
    """The record functions over rows: mode EMITTED_COS fills out3 (L x the factor,
    float32), PDF_DIR, COS_AT and SPOT_MASK out1 (float64). c: the cosines n . d
    if the caller has them (else empty); d may then be empty too where every row is a
    triangle (which reads no direction)."""
    et = borrowed(et)
    dx = dy = dz = np.float32(0.0)
    for i in range(len(kind)):
        if len(d):
            dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
        if mode == SPOT_MASK:
            out1[i] = emitter_spot_mask(et, kind[i], light[i], dx, dy, dz)
            continue
        cos = c[i] if len(c) else n[i, 0] * dx + n[i, 1] * dy + n[i, 2] * dz
        _, f_emit, pdf, cos_y = emitter_terms(et, kind[i], light[i], two_sided[i], cos, dx, dy, dz)
        if mode == PDF_DIR:
            out1[i] = pdf
        elif mode == COS_AT:
            out1[i] = cos_y
        else:
            f = np.float32(f_emit)
            out3[i, 0], out3[i, 1], out3[i, 2] = L[i, 0] * f, L[i, 1] * f, L[i, 2] * f


term_rows = _jit(_term_rows)


def _hit_rows(et, tri, out):
    """Emitters.at_hit: camera-path hits on scene triangles tri (radiance 0 where one does
    not emit); out.p and out.n hold the hits."""
    et = borrowed(et)
    tt = et.tris
    for i in range(len(tri)):
        t = tri[i]
        s = tt.slot[t] if 0 <= t < len(tt.slot) else -1
        out.kind[i], out.tri[i], out.light[i] = TRI, t, -1
        if s >= 0:
            r, g, b, _, _ = emitter_at(et, et.n_lights + s, out.p[i, 0], out.p[i, 1], out.p[i, 2], F0, F0, F0)
            out.L[i, 0], out.L[i, 1], out.L[i, 2] = r, g, b
            out.two_sided[i] = tt.two_sided[s]
            out.pdf_origin[i] = tt.tri_select[t] * emitter_position_pdf(et, et.n_lights + s, F0, F0, F0)
        else:
            out.L[i, 0], out.L[i, 1], out.L[i, 2] = 0.0, 0.0, 0.0
            out.two_sided[i] = True
            out.pdf_origin[i] = tt.tri_select[t] if 0 <= t < len(tt.tri_select) else 0.0
        out.pdf_nee[i] = out.pdf_origin[i]


hit_rows = _jit(_hit_rows)


def _light_hit_rows(et, li, out):
    """Emitters.at_light_hit: camera-path hits on sphere lights li; out.p, out.n hold them."""
    et = borrowed(et)
    for i in range(len(li)):
        k = li[i]
        put_flags(et, out, i, k)
        out.L[i, 0], out.L[i, 1], out.L[i, 2] = et.lights.L[k, 0], et.lights.L[k, 1], et.lights.L[k, 2]
        out.pdf_origin[i] = et.select[k] * emitter_position_pdf(et, k, out.n[i, 0], out.n[i, 1], out.n[i, 2])
        out.pdf_nee[i] = out.pdf_origin[i]


light_hit_rows = _jit(_light_hit_rows)


def _escape_rows(et, li, w, out):
    """Emitters.at_escape: light li at infinity for directions w (towards the light)."""
    et = borrowed(et)
    for i in range(len(w)):
        put_flags(et, out, i, li)
        wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
        out.n[i, 0], out.n[i, 1], out.n[i, 2] = wx, wy, wz
        out.p[i, 0], out.p[i, 1], out.p[i, 2] = far_point(et, wx, wy, wz)
        out.L[i, 0], out.L[i, 1], out.L[i, 2], pdf_w = emitter_escape(et, li, wx, wy, wz)
        out.pdf_origin[i] = et.select[li] * pdf_w
        out.pdf_nee[i] = out.pdf_origin[i]


escape_rows = _jit(_escape_rows)


def _intersect_rows(et, o, d, tmax, tmin, li, t):
    et = borrowed(et)
    for i in range(len(li)):
        li[i], t[i] = sphere_lights_hit(et, o[i, 0], o[i, 1], o[i, 2], d[i, 0], d[i, 1], d[i, 2], tmax[i], tmin[i])


intersect_rows = _jit(_intersect_rows)
