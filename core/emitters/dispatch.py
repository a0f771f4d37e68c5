"""One emitter, one point: the scalar functions every technique needs, dispatching on the
emitter's kind to its own file (point.py: point and spot; sphere.py; triangles.py;
infinite.py: sun and environment). Compiled code calls them directly (the batch kernels
of batch.py, and fused walk or connection kernels), with et the EmitterTable (table.py)
as one argument: the kernels borrow it (core.bsdfs.vec.borrowed), so it reaches these
functions as one pointer. They are compiled once each, not inlined into every caller:
inlined, the emitter functions doubled what the first render compiles.

Emitter index k: 0..n_lights-1 the analytic lights (light index li = k), n_lights + s the
emissive triangle in slot s. Selection (select.py) is a separate step, returning k and its
probability:
    pick_origin(et, u) -> (k, p)                 a light path's emitter (by power)
    pick_nee(et, u, xx, xy, xz, nx, ny, nz) -> (k, p)   next-event estimation's from x of
                                                 shading normal n (k -1: no light reaches x)
    nee_select_pdf(et, k, xx, xy, xz, nx, ny, nz) -> p   the probability pick_nee gives k
the densities below are conditional on k. Next-event estimation from x, say:
    k, sel = pick_nee(et, u0, xx, xy, xz, nx, ny, nz)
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
    triangle_emitter_point(et, k, u1, u2), point_light_point, sphere_light_point,
    sun_light_point, env_light_point(et, k, direct, xx, xy, xz, u1, u2)
        -> as emitter_sample_direct (direct) for an emitter of that kind: what a loop over
        rows calls, choosing by the kind itself (kinds = et.lights.kind read before the
        loop). The functions here read the record on one path, or in two branches, and
        pass scalars on.
    emitter_index(et, kind, li, tri) -> k of a record's row (-1: a triangle that does not emit)
    emitter_position_pdf(et, k, nx, ny, nz) -> pdf_pos of a point of emitter k (normal n;
        at infinity n is the direction), as emitter_sample_position draws it
    emitter_at(et, k, px, py, pz, nx, ny, nz) -> (r, g, b, two_sided, pdf_pos)
        emitter k at one of its points p, of normal n (at infinity n is the direction
        towards the light), as a ray that meets it there finds it: its radiance L
        (float32; at infinity the radiance along -n; Le towards a direction is L x
        emitter_terms' radiance factor), whether it emits from both faces, and
        emitter_position_pdf there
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
    triangle_radiance(tt, s, b1, b2) -> (r, g, b) float32: emissive triangle s (tt =
        et.tris) at barycentrics (b1, b2), its material's emission program run there if
        it has one (core.shaders.run.emission_at)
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
from .triangles import area_pdf_dir, cosine_emission, triangle_point, triangle_uv, uv_at
from ..shaders.run import emission_at

F0 = np.float32(0.0)

# Inner helpers never take et: the functions that do read what a kind needs and pass
# scalars (or the few arrays a kind needs: the environment's) on (module docstring).


def _emitter_kind(et, k):
    return np.int64(et.lights.kind[k]) if k < et.n_lights else np.int64(TRI)


emitter_kind = _jit(_emitter_kind)


def _far(cx, cy, cz, R, wx, wy, wz):
    """The position of a record at infinity: c + 2 R w."""
    R2 = 2 * R
    return (np.float32(cx + R2 * np.float64(wx)), np.float32(cy + R2 * np.float64(wy)),
            np.float32(cz + R2 * np.float64(wz)))


far = _jit(_far)


def _far_point(et, wx, wy, wz):
    c = et.center
    return far(c[0], c[1], c[2], et.radius, wx, wy, wz)


far_point = _jit(_far_point)


def _env_point(env, j, cx, cy, cz, R, u1, u2):
    """A direction sampled from environment j, its far position, radiance and density
    (the environment alone: its tables are an argument of this function only)."""
    wx, wy, wz, pdf_w = env_sample(env, j, u1, u2)
    r, g, b = env_eval(env, j, wx, wy, wz)
    px, py, pz = far(cx, cy, cz, R, wx, wy, wz)
    return px, py, pz, wx, wy, wz, r, g, b, pdf_w


env_point = _jit(_env_point)


def _env_escape(env, j, wx, wy, wz):
    r, g, b = env_eval(env, j, wx, wy, wz)
    return r, g, b, env_pdf(env, j, wx, wy, wz)


env_escape = _jit(_env_escape)


def _emitter_escape(et, li, wx, wy, wz):
    lt = et.lights
    if lt.kind[li] == SUN:
        s0, s1, s2, cm, d = lt.sun_w[li, 0], lt.sun_w[li, 1], lt.sun_w[li, 2], lt.sun_cos[li], lt.delta[li]
        f = np.float32(1.0) if sun_inside(s0, s1, s2, cm, d, wx, wy, wz) else F0
        return lt.L[li, 0] * f, lt.L[li, 1] * f, lt.L[li, 2] * f, sun_pdf(s0, s1, s2, cm, lt.sun_om[li], d, wx, wy, wz)
    return env_escape(et.env, lt.env[li], wx, wy, wz)


emitter_escape = _jit(_emitter_escape)


def _sphere_area_pdf(pdf_w, xx, xy, xz, px, py, pz, nx, ny, nz):
    """A solid-angle density at x as an area density at p (normal n) on the sphere."""
    vx, vy, vz = np.float64(px) - np.float64(xx), np.float64(py) - np.float64(xy), np.float64(pz) - np.float64(xz)
    d2 = max(vx * vx + vy * vy + vz * vz, 1e-30)
    c = abs(vx * np.float64(nx) + vy * np.float64(ny) + vz * np.float64(nz)) / np.sqrt(d2)
    return pdf_w * c / d2


sphere_area_pdf = _jit(_sphere_area_pdf)


def _sphere_point(cx, cy, cz, r, direct, xx, xy, xz, u1, u2):
    """A point on a sphere light: by the cone from x (direct) or uniform on it; its
    normal, next-event density (area; 0 inside the sphere) and light-path density."""
    pdf_pos = 1.0 / (4 * np.pi * r * r)
    if not direct:
        px, py, pz, nx, ny, nz = area_point(cx, cy, cz, r, u1, u2)
        return px, py, pz, nx, ny, nz, pdf_pos, pdf_pos
    px, py, pz, nx, ny, nz, pdf_w = cone_point(cx, cy, cz, r, xx, xy, xz, u1, u2)
    return px, py, pz, nx, ny, nz, sphere_area_pdf(pdf_w, xx, xy, xz, px, py, pz, nx, ny, nz), pdf_pos


sphere_point = _jit(_sphere_point)


def _sun_point(sx, sy, sz, cos_max, om, delta, cx, cy, cz, R, u1, u2):
    wx, wy, wz, pdf_w = sun_sample(sx, sy, sz, cos_max, om, delta, u1, u2)
    px, py, pz = far(cx, cy, cz, R, wx, wy, wz)
    return px, py, pz, wx, wy, wz, pdf_w


sun_point = _jit(_sun_point)


def _triangle_radiance(tt, s, b1, b2):
    """The radiance of emissive triangle s (tt: et.tris) at barycentrics (b1, b2): its L,
    or where its material has an emission program, the program's factor there x scale."""
    prog = tt.prog[s]
    if prog < 0:
        return tt.L[s, 0], tt.L[s, 1], tt.L[s, 2]
    x = emission_at(tt.shading, prog, np.intp(tt.tri_ids[s]), b1, b2)
    return tt.scale[s, 0] * x[0], tt.scale[s, 1] * x[1], tt.scale[s, 2] * x[2]


triangle_radiance = _jit(_triangle_radiance)


def _triangle_sample(tt, s, u1, u2):
    px, py, pz = triangle_point(tt.p0, tt.e1, tt.e2, s, u1, u2)
    b1, b2 = triangle_uv(u1, u2)
    r, g, b = triangle_radiance(tt, s, b1, b2)
    pdf = 1.0 / tt.area[s]
    return px, py, pz, tt.ng[s, 0], tt.ng[s, 1], tt.ng[s, 2], r, g, b, pdf, pdf


triangle_sample = _jit(_triangle_sample)


def _sphere_sample(cx, cy, cz, r, L, k, direct, xx, xy, xz, u1, u2):
    px, py, pz, nx, ny, nz, pdf_nee, pdf_pos = sphere_point(cx, cy, cz, r, direct, xx, xy, xz, u1, u2)
    f = np.float32(1.0) if pdf_nee > 0 else F0
    return px, py, pz, nx, ny, nz, L[k, 0] * f, L[k, 1] * f, L[k, 2] * f, pdf_nee, pdf_pos


sphere_sample = _jit(_sphere_sample)


def _sun_sample_far(sx, sy, sz, cos_max, om, delta, L, k, c, R, u1, u2):
    px, py, pz, wx, wy, wz, pdf_w = sun_point(sx, sy, sz, cos_max, om, delta, c[0], c[1], c[2], R, u1, u2)
    return px, py, pz, wx, wy, wz, L[k, 0], L[k, 1], L[k, 2], pdf_w, pdf_w


sun_sample_far = _jit(_sun_sample_far)


def _env_sample_far(env, j, c, R, u1, u2):
    px, py, pz, wx, wy, wz, r, g, b, pdf_w = env_point(env, j, c[0], c[1], c[2], R, u1, u2)
    return px, py, pz, wx, wy, wz, r, g, b, pdf_w, pdf_w


env_sample_far = _jit(_env_sample_far)


def _triangle_emitter_point(et, k, u1, u2):
    """emitter_sample_position of emissive triangle k (>= n_lights): as
    emitter_sample_direct returns it (both densities)."""
    return triangle_sample(et.tris, k - et.n_lights, u1, u2)


triangle_emitter_point = _jit(_triangle_emitter_point)


def _point_light_point(et, k, direct, xx, xy, xz, u1, u2):
    pos, L = et.lights.pos, et.lights.L
    return (np.float32(pos[k, 0]), np.float32(pos[k, 1]), np.float32(pos[k, 2]), F0, F0, F0,
            L[k, 0], L[k, 1], L[k, 2], 1.0, 1.0)


point_light_point = _jit(_point_light_point)


def _sphere_light_point(et, k, direct, xx, xy, xz, u1, u2):
    pos, r, L = et.lights.pos, et.lights.rad, et.lights.L
    return sphere_sample(pos[k, 0], pos[k, 1], pos[k, 2], r[k], L, k, direct, xx, xy, xz, u1, u2)


sphere_light_point = _jit(_sphere_light_point)


def _sun_light_point(et, k, direct, xx, xy, xz, u1, u2):
    w, cm, om, delta, L, c, R = (et.lights.sun_w, et.lights.sun_cos, et.lights.sun_om, et.lights.delta, et.lights.L,
                                 et.center, et.radius)
    return sun_sample_far(w[k, 0], w[k, 1], w[k, 2], cm[k], om[k], delta[k], L, k, c, R, u1, u2)


sun_light_point = _jit(_sun_light_point)


def _env_light_point(et, k, direct, xx, xy, xz, u1, u2):
    env, j, c, R = et.env, et.lights.env[k], et.center, et.radius
    return env_sample_far(env, j, c, R, u1, u2)


env_light_point = _jit(_env_light_point)


def _emitter_sample_direct(et, k, xx, xy, xz, u1, u2):
    # kernels over rows choose among the kinds' functions themselves, as here (a function
    # that receives the record and reads it in some branches only counts references to
    # its arrays on every call: the kinds' functions read it on their one path)
    kind = emitter_kind(et, k)
    if kind == TRI:
        return triangle_emitter_point(et, k, u1, u2)
    if kind == POINT:
        return point_light_point(et, k, True, xx, xy, xz, u1, u2)
    if kind == SPHERE:
        return sphere_light_point(et, k, True, xx, xy, xz, u1, u2)
    if kind == SUN:
        return sun_light_point(et, k, True, xx, xy, xz, u1, u2)
    return env_light_point(et, k, True, xx, xy, xz, u1, u2)


emitter_sample_direct = _jit(_emitter_sample_direct)


def _emitter_sample_position(et, k, u1, u2):
    kind = emitter_kind(et, k)
    if kind == TRI:
        px, py, pz, nx, ny, nz, r, g, b, _, pdf = triangle_emitter_point(et, k, u1, u2)
    elif kind == POINT:
        px, py, pz, nx, ny, nz, r, g, b, _, pdf = point_light_point(et, k, False, F0, F0, F0, u1, u2)
    elif kind == SPHERE:
        px, py, pz, nx, ny, nz, r, g, b, _, pdf = sphere_light_point(et, k, False, F0, F0, F0, u1, u2)
    elif kind == SUN:
        px, py, pz, nx, ny, nz, r, g, b, _, pdf = sun_light_point(et, k, False, F0, F0, F0, u1, u2)
    else:
        px, py, pz, nx, ny, nz, r, g, b, _, pdf = env_light_point(et, k, False, F0, F0, F0, u1, u2)
    return px, py, pz, nx, ny, nz, r, g, b, pdf


emitter_sample_position = _jit(_emitter_sample_position)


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


def _emitter_at(et, k, px, py, pz, nx, ny, nz):
    nl = et.n_lights
    if k >= nl:
        s = k - nl
        tt = et.tris
        b1, b2 = uv_at(tt.p0, tt.e1, tt.e2, s, px, py, pz) if tt.prog[s] >= 0 else (np.float32(0.0), np.float32(0.0))
        r, g, b = triangle_radiance(tt, s, b1, b2)
        return r, g, b, tt.two_sided[s], 1.0 / tt.area[s]
    kind = et.lights.kind[k]
    if kind == SUN or kind == ENV:
        r, g, b, pdf_w = emitter_escape(et, k, nx, ny, nz)
        return r, g, b, False, pdf_w
    L = et.lights.L
    return L[k, 0], L[k, 1], L[k, 2], False, emitter_position_pdf(et, k, nx, ny, nz)


emitter_at = _jit(_emitter_at)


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
        lt = et.lights
        cos_o, ax, ay, az = lt.cos_o[li], np.float64(lt.axis[li, 0]), np.float64(lt.axis[li, 1]), np.float64(lt.axis[li, 2])
        dx, dy, dz = point_direction(cos_o, ax, ay, az, u1, u2)
        return px, py, pz, dx, dy, dz, point_pdf_dir(cos_o, ax, ay, az, dx, dy, dz)
    dx, dy, dz = cosine_emission(nx, ny, nz, two_sided and kind == TRI, u1, u2)
    return px, py, pz, dx, dy, dz, area_pdf_dir(two_sided, nx * dx + ny * dy + nz * dz)


emitter_emission = _jit(_emitter_emission)


def _emitter_spot_mask(et, kind, li, dx, dy, dz):
    if kind != POINT and kind != SPHERE:
        return 1.0
    lt = et.lights
    return spot_mask(lt.cos_o[li], lt.spot_k[li], np.float64(lt.axis[li, 0]), np.float64(lt.axis[li, 1]),
                     np.float64(lt.axis[li, 2]), dx, dy, dz)


emitter_spot_mask = _jit(_emitter_spot_mask)


def _point_terms(cos_o, k, ax, ay, az, spot, dx, dy, dz):
    """emitter_terms' mask and (spot: the light is a point) its emission density."""
    mask = spot_mask(cos_o, k, ax, ay, az, dx, dy, dz)
    pdf = point_pdf_dir(cos_o, ax, ay, az, dx, dy, dz) if spot else 0.0
    return mask, pdf


point_terms = _jit(_point_terms)


def _emitter_terms(et, kind, li, two_sided, c, dx, dy, dz):
    plane, cos_o, spot_k, axis = et.plane, et.lights.cos_o, et.lights.spot_k, et.lights.axis
    if kind == SUN or kind == ENV:
        return 1.0, 1.0, plane, 1.0
    side = 1.0 if two_sided or c > 0 else 0.0
    mask, pdf = 1.0, 0.0
    if kind == POINT or kind == SPHERE:
        mask, pdf = point_terms(cos_o[li], spot_k[li], np.float64(axis[li, 0]), np.float64(axis[li, 1]),
                                np.float64(axis[li, 2]), kind == POINT, dx, dy, dz)
    if kind == POINT:
        return side * mask, mask, pdf, 1.0
    a = abs(np.float64(c))
    return side * mask, a * side * mask, area_pdf_dir(two_sided, c), a


emitter_terms = _jit(_emitter_terms)


def _emitter_flags(et, k):
    if k >= et.n_lights:
        s = k - et.n_lights
        tri = et.tris.tri_ids[s]
        seen = et.tris.visible[tri] if len(et.tris.visible) else True
        return np.int64(TRI), np.int64(-1), tri, et.tris.two_sided[s], False, False, False, seen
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
