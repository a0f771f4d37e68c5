"""One emitter, one point: the scalar functions every technique needs, dispatching on the
emitter's kind to its own file (point.py: point and spot; sphere.py; triangles.py;
infinite.py: sun and environment). Compiled code calls them directly (the batch kernels
of batch.py, and fused walk or connection kernels), with et the EmitterTable (table.py)
as one argument.

Emitter index k: 0..n_lights-1 the analytic lights (light index li = k), n_lights + s the
emissive triangle in slot s. Selection (select.py) is a separate step, returning k and its
probability:
    pick_origin(et, u) -> (k, p)                 a light path's emitter (by power)
    pick_nee(et, u, xx, xy, xz) -> (k, p)        next-event estimation's from x
    nee_select_pdf(et, k, xx, xy, xz) -> p       the probability pick_nee gives k from x
the densities below are conditional on k. Next-event estimation from x, say:
    k, sel = pick_nee(et, u0, xx, xy, xz)
    px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos = emitter_sample_direct(et, k, xx, xy, xz, u1, u2)
    kind, li, tri, two_sided, is_point, inf, delta_dir, seen = emitter_flags(et, k)
picks y with area density sel x pdf_nee (a record's pdf_nee), and a light path would
start there with et.select[k] x pdf_pos (its pdf_origin).

    emitter_kind(et, k) -> kind (TRI, POINT, SPHERE, SUN, ENV of table.py)
    emitter_sample_position(et, k, u1, u2)
        -> (px, py, pz, nx, ny, nz, r, g, b, pdf_pos)
        a light-path start on emitter k: position (at infinity c + 2 R w), normal (at
        infinity w, towards the light; a point light 0), radiance (point: intensity; at
        infinity: towards -w) in float32, and its density pdf_pos (float64; area,
        solid angle at infinity, 1 for a point light or the delta sun)
    emitter_sample_direct(et, k, xx, xy, xz, u1, u2)
        -> (px, py, pz, nx, ny, nz, r, g, b, pdf_nee, pdf_pos)
        next-event estimation from x: as emitter_sample_position but a sphere light is
        sampled by the cone it subtends from x; pdf_nee the area density of that choice
        (radiance 0 where there is no cone), pdf_pos the light-path density of the point
    emitter_index(et, kind, li, tri) -> k of a record's row (-1: a triangle that does not emit)
    emitter_position_pdf(et, k, nx, ny, nz) -> pdf_pos of a point of emitter k (normal n;
        at infinity n is the direction), as emitter_sample_position draws it
    emitter_nee_pdf(et, kind, li, xx, xy, xz, px, py, pz, nx, ny, nz, pdf_pos) -> pdf_nee
        the area density with which next-event estimation from x picks point p of the
        (chosen) emitter: the cone's for spheres, pdf_pos otherwise
    emitter_emission(et, kind, li, two_sided, px, py, pz, nx, ny, nz, u1, u2)
        -> (ox, oy, oz, dx, dy, dz, pdf_dir)
        the direction a light path leaves an emitter point with, float32, and its density
        (solid angle; at infinity the planar 1 / (pi R²) of the origin o on the disk of
        the bounding sphere; elsewhere o = p)
    emitter_terms(et, kind, li, two_sided, c, dx, dy, dz)
        -> (radiance_factor, emitted_factor, pdf_dir, cos_y), float64, for direction d
        leaving the emitter point of normal n, c = n . d (float32; d is read only for
        point and sphere lights): Le(y -> d) = L x radiance_factor (0 behind a
        one-sided emitter, the spot mask); Le |cos| = L x emitted_factor (a point light:
        its intensity x mask; at infinity: L); the emission density of d (see
        emitter_emission); |cos theta_y| converting a density to area at y (1 for point
        lights and at infinity)
    emitter_spot_mask(et, kind, li, dx, dy, dz) -> float64 (1 without a spot)
    emitter_escape(et, li, wx, wy, wz) -> (r, g, b, pdf_w)
        a ray leaving the scene along w reaching light li at infinity: its radiance
        (float32) and the solid-angle density of sampling w
    emitter_flags(et, k) -> (kind, li, tri, two_sided, is_point, inf, delta_dir, camera_visible)
    sphere_lights_hit(et, ox, oy, oz, dx, dy, dz, tmax, tmin) -> (li, t)
        the nearest sphere light along a ray within (tmin, tmax), -1 and tmax if none
"""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from .infinite import disk_origin, env_eval, env_pdf, env_sample, sun_inside, sun_pdf, sun_sample
from .point import point_direction, point_pdf_dir, spot_mask
from .sphere import area_point, cone_pdf_at, cone_point, hit_distance
from .table import ENV, POINT, SPHERE, SUN, TRI
from .triangles import area_pdf_dir, cosine_emission, triangle_point

F0 = np.float32(0.0)


def _emitter_kind(et, k):
    return np.int64(et.lights.kind[k]) if k < et.n_lights else np.int64(TRI)


emitter_kind = _jit(_emitter_kind)


def _infinite_sample(et, li, u1, u2):
    lt = et.lights
    if lt.kind[li] == SUN:
        return sun_sample(lt.sun_w[li, 0], lt.sun_w[li, 1], lt.sun_w[li, 2], lt.sun_cos[li], lt.sun_om[li],
                          lt.delta[li], u1, u2)
    return env_sample(et.env, lt.env[li], u1, u2)


def _emitter_escape(et, li, wx, wy, wz):
    lt = et.lights
    if lt.kind[li] == SUN:
        s0, s1, s2, cm, d = lt.sun_w[li, 0], lt.sun_w[li, 1], lt.sun_w[li, 2], lt.sun_cos[li], lt.delta[li]
        f = np.float32(1.0) if sun_inside(s0, s1, s2, cm, d, wx, wy, wz) else F0
        return lt.L[li, 0] * f, lt.L[li, 1] * f, lt.L[li, 2] * f, sun_pdf(s0, s1, s2, cm, lt.sun_om[li], d, wx, wy, wz)
    j = lt.env[li]
    r, g, b = env_eval(et.env, j, wx, wy, wz)
    return r, g, b, env_pdf(et.env, j, wx, wy, wz)


infinite_sample = _jit(_infinite_sample)
emitter_escape = _jit(_emitter_escape)


def _far_point(et, wx, wy, wz):
    """The position of a record at infinity: c + 2 R w."""
    c, R2 = et.center, 2 * et.radius
    return (np.float32(c[0] + R2 * np.float64(wx)), np.float32(c[1] + R2 * np.float64(wy)),
            np.float32(c[2] + R2 * np.float64(wz)))


far_point = _jit(_far_point)


def _emitter_sample_position(et, k, u1, u2):
    if k >= et.n_lights:
        tt, s = et.tris, k - et.n_lights
        px, py, pz = triangle_point(tt.p0, tt.e1, tt.e2, s, u1, u2)
        return (px, py, pz, tt.ng[s, 0], tt.ng[s, 1], tt.ng[s, 2], tt.L[s, 0], tt.L[s, 1], tt.L[s, 2],
                emitter_position_pdf(et, k, F0, F0, F0))
    lt = et.lights
    kind = lt.kind[k]
    r, g, b = lt.L[k, 0], lt.L[k, 1], lt.L[k, 2]
    if kind == POINT:
        return (np.float32(lt.pos[k, 0]), np.float32(lt.pos[k, 1]), np.float32(lt.pos[k, 2]), F0, F0, F0,
                r, g, b, 1.0)
    if kind == SPHERE:
        px, py, pz, nx, ny, nz = area_point(lt.pos[k, 0], lt.pos[k, 1], lt.pos[k, 2], lt.rad[k], u1, u2)
        return px, py, pz, nx, ny, nz, r, g, b, emitter_position_pdf(et, k, nx, ny, nz)
    wx, wy, wz, pdf_w = infinite_sample(et, k, u1, u2)
    if kind == ENV:
        r, g, b = env_eval(et.env, lt.env[k], wx, wy, wz)
    px, py, pz = far_point(et, wx, wy, wz)
    return px, py, pz, wx, wy, wz, r, g, b, pdf_w


emitter_sample_position = _jit(_emitter_sample_position)


def _sphere_area_pdf(pdf_w, xx, xy, xz, px, py, pz, nx, ny, nz):
    """A solid-angle density at x as an area density at p (normal n) on the sphere."""
    vx, vy, vz = np.float64(px) - np.float64(xx), np.float64(py) - np.float64(xy), np.float64(pz) - np.float64(xz)
    d2 = max(vx * vx + vy * vy + vz * vz, 1e-30)
    c = abs(vx * np.float64(nx) + vy * np.float64(ny) + vz * np.float64(nz)) / np.sqrt(d2)
    return pdf_w * c / d2


sphere_area_pdf = _jit(_sphere_area_pdf)


def _emitter_sample_direct(et, k, xx, xy, xz, u1, u2):
    if k < et.n_lights and et.lights.kind[k] == SPHERE:
        lt = et.lights
        px, py, pz, nx, ny, nz, pdf_w = cone_point(lt.pos[k, 0], lt.pos[k, 1], lt.pos[k, 2], lt.rad[k],
                                                   xx, xy, xz, u1, u2)
        f = np.float32(1.0) if pdf_w > 0 else F0
        return (px, py, pz, nx, ny, nz, lt.L[k, 0] * f, lt.L[k, 1] * f, lt.L[k, 2] * f,
                sphere_area_pdf(pdf_w, xx, xy, xz, px, py, pz, nx, ny, nz), emitter_position_pdf(et, k, nx, ny, nz))
    px, py, pz, nx, ny, nz, r, g, b, pdf = emitter_sample_position(et, k, u1, u2)
    return px, py, pz, nx, ny, nz, r, g, b, pdf, pdf


emitter_sample_direct = _jit(_emitter_sample_direct)


def _emitter_index(et, kind, li, tri):
    if kind != TRI:
        return li
    tt = et.tris
    s = tt.slot[tri] if 0 <= tri < len(tt.slot) else -1
    return et.n_lights + s if s >= 0 else np.int64(-1)


emitter_index = _jit(_emitter_index)


def _emitter_position_pdf(et, k, nx, ny, nz):
    if k >= et.n_lights:
        return 1.0 / et.tris.area[k - et.n_lights]
    lt = et.lights
    kind = lt.kind[k]
    if kind == POINT:
        return 1.0
    if kind == SPHERE:
        return 1.0 / (4 * np.pi * lt.rad[k] ** 2)
    if kind == SUN:
        if lt.delta[k]:
            return 1.0
        return sun_pdf(lt.sun_w[k, 0], lt.sun_w[k, 1], lt.sun_w[k, 2], lt.sun_cos[k], lt.sun_om[k], False, nx, ny, nz)
    return env_pdf(et.env, lt.env[k], nx, ny, nz)


emitter_position_pdf = _jit(_emitter_position_pdf)


def _emitter_nee_pdf(et, kind, li, xx, xy, xz, px, py, pz, nx, ny, nz, pdf_pos):
    if kind != SPHERE:
        return pdf_pos
    lt = et.lights
    pdf_w = cone_pdf_at(lt.pos[li, 0], lt.pos[li, 1], lt.pos[li, 2], lt.rad[li], xx, xy, xz)
    return sphere_area_pdf(pdf_w, xx, xy, xz, px, py, pz, nx, ny, nz)


emitter_nee_pdf = _jit(_emitter_nee_pdf)


def _emitter_emission(et, kind, li, two_sided, px, py, pz, nx, ny, nz, u1, u2):
    if kind == SUN or kind == ENV:
        ox, oy, oz = disk_origin(et.center[0], et.center[1], et.center[2], et.radius, nx, ny, nz, u1, u2)
        return ox, oy, oz, -nx, -ny, -nz, et.plane
    if kind == POINT:
        dx, dy, dz = point_direction(et.lights, li, u1, u2)
        return px, py, pz, dx, dy, dz, point_pdf_dir(et.lights, li, dx, dy, dz)
    dx, dy, dz = cosine_emission(nx, ny, nz, two_sided and kind == TRI, u1, u2)
    return px, py, pz, dx, dy, dz, area_pdf_dir(two_sided, nx * dx + ny * dy + nz * dz)


emitter_emission = _jit(_emitter_emission)


def _emitter_spot_mask(et, kind, li, dx, dy, dz):
    return spot_mask(et.lights, li, dx, dy, dz) if kind == POINT or kind == SPHERE else 1.0


emitter_spot_mask = _jit(_emitter_spot_mask)


def _emitter_terms(et, kind, li, two_sided, c, dx, dy, dz):
    if kind == SUN or kind == ENV:
        return 1.0, 1.0, et.plane, 1.0
    mask = emitter_spot_mask(et, kind, li, dx, dy, dz)
    side = 1.0 if two_sided or c > 0 else 0.0
    if kind == POINT:
        return side * mask, mask, point_pdf_dir(et.lights, li, dx, dy, dz), 1.0
    a = abs(np.float64(c))
    return side * mask, a * side * mask, area_pdf_dir(two_sided, c), a


emitter_terms = _jit(_emitter_terms)


def _emitter_flags(et, k):
    if k >= et.n_lights:
        tt, s = et.tris, k - et.n_lights
        tri = tt.tri_ids[s]
        seen = tt.visible[tri] if len(tt.visible) else True
        return np.int64(TRI), np.int64(-1), tri, tt.two_sided[s], False, False, False, seen
    kind = np.int64(et.lights.kind[k])
    return (kind, np.int64(k), np.int64(-1), False, kind == POINT, kind == SUN or kind == ENV, et.lights.delta[k],
            et.lights.visible[k])


emitter_flags = _jit(_emitter_flags)


def _sphere_lights_hit(et, ox, oy, oz, dx, dy, dz, tmax, tmin):
    lt = et.lights
    best, li = np.float64(tmax), np.int64(-1)
    for k in range(et.n_lights):
        if lt.kind[k] == SPHERE:
            t = hit_distance(lt.pos[k, 0], lt.pos[k, 1], lt.pos[k, 2], lt.rad[k], ox, oy, oz, dx, dy, dz, tmin)
            if t < best:
                best, li = t, np.int64(k)
    return li, best


sphere_lights_hit = _jit(_sphere_lights_hit)
