"""Thin-lens and orthographic cameras (light-transport doc, section 4).

Thin lens: a uniform point z on the lens disk (radius r, density 1 / (pi r²)) and a point
on the focus plane (distance f along the view axis) chosen as the pinhole would choose its
film point; the ray runs from z through that point. Per lens point the directional density
is the pinhole's 1 / (A cos³), and W_e = 1 / (A pi r² cos⁴) for directions whose focus-plane
point lands on the (crop) film. The lens is hittable: a light path crossing the disk from
the front is technique t = 0.

Orthographic: rays along the view axis from a uniform point of the film rectangle (area A
in scene units) on the plane through the camera position. A delta direction: W_e =
(1 / A) delta(w - forward); a light vertex y connects by projecting onto the film (t = 1,
no distance falloff, like the sun's next-event estimation); t = 0 is impossible. The
camera vertex is treated as a direction at infinity: the first hit has the planar density
|cos| / A.

As in pinhole.py: scalar compiled functions (st: the Sensor record; float64 3-tuples),
dispatched in dispatch.py, run over batches by the classes' methods (batch.py). Points
on the lens and the film are rounded to float32, as the walk stores points, so that a
kernel and the batch methods hand the same point to what follows."""
from __future__ import annotations

import numpy as np

from ..geometry import kernel_batch
from ..kernels import _jit
from ..sampling import FILM, LENS, PAIR, uniform
from .pinhole import Pinhole, _batch, dot3, film_pixel, film_point, pinhole_land, pinhole_ray, unit_from
from .table import ORTHO, THIN_LENS, sensor_record


def _f32_point(x, y, z):
    return np.float64(np.float32(x)), np.float64(np.float32(y)), np.float64(np.float32(z))


f32_point = _jit(_f32_point, inline="always")


def _lens_point(st, u0, u1):
    """A uniform point of the lens disk (density 1 / lens_area) from two uniforms."""
    r = st.radius * np.sqrt(np.float64(u0))
    phi = 2 * np.pi * np.float64(u1)
    a, b = r * np.cos(phi), r * np.sin(phi)
    p, ri, up = st.pos, st.right, st.up
    return f32_point(p[0] + a * ri[0] + b * up[0], p[1] + a * ri[1] + b * up[1], p[2] + a * ri[2] + b * up[2])


lens_point = _jit(_lens_point, inline="always")


def _lens_sample_ray(st, pixel, u0, u1, u2, u3):
    """A primary ray from lens point (u2, u3) through the focus-plane point of the
    pinhole's film ray (u0, u1): origin, unit direction, the lens's density, the
    direction's (the pinhole's 1 / (A cos³) per lens point) and cos to the view axis."""
    dp, cos_p = pinhole_ray(st, pixel, u0, u1)
    z = lens_point(st, u2, u3)
    s = st.focus / dot3(dp, st.fwd)
    p = st.pos
    d, _ = unit_from(z, (p[0] + s * dp[0], p[1] + s * dp[1], p[2] + s * dp[2]))
    d = (np.float64(np.float32(d[0])), np.float64(np.float32(d[1])), np.float64(np.float32(d[2])))
    c = dot3(d, st.fwd)
    return z, d, 1.0 / st.lens_area, 1.0 / (st.area * c * c * c), c


lens_sample_ray = _jit(_lens_sample_ray, inline="always")


def _lens_focus_direction(st, z, d):
    """The pinhole direction through the focus-plane point of ray (z, d), and d's cosine
    to the view axis (the direction is meaningless unless it is positive)."""
    cos = dot3(d, st.fwd)
    safe = cos if cos > 1e-8 else 1.0
    q = (np.float64(z[0]) - st.pos[0], np.float64(z[1]) - st.pos[1], np.float64(z[2]) - st.pos[2])
    s = (st.focus - dot3(q, st.fwd)) / safe
    q, _ = unit_from((0.0, 0.0, 0.0), (q[0] + s * d[0], q[1] + s * d[1], q[2] + s * d[2]))
    return q, cos


lens_focus_direction = _jit(_lens_focus_direction, inline="always")


def _lens_importance_at(st, z, d):
    """W_e, crop pixel and cos theta of the ray leaving lens point z along unit d."""
    q, cos = lens_focus_direction(st, z, d)
    if not cos > 1e-8:
        return 0.0, np.int64(-1), cos
    _, pixel, _ = pinhole_land(st, q)
    if pixel < 0:
        return 0.0, pixel, cos
    c2 = cos * cos
    return 1.0 / (st.area * st.lens_area * c2 * c2), pixel, cos


lens_importance_at = _jit(_lens_importance_at, inline="always")


def _lens_connect(st, y, u0, u1):
    """Technique t = 1 towards y from lens point (u0, u1): as pinhole_connect, with the
    lens's density 1 / lens_area and its directional density W_e lens_area cos."""
    z = lens_point(st, u0, u1)
    w, d2 = unit_from(z, y)
    we, pixel, cos = lens_importance_at(st, z, w)
    return z, w, d2, we, pixel, cos, 1.0 / st.lens_area, we * st.lens_area * max(cos, 0.0), pixel >= 0 and we > 0


lens_connect = _jit(_lens_connect, inline="always")


def _lens_hit(st, o, d, tmax):
    """Whether ray (o, d) crosses the lens disk from the front within (0, tmax), and where."""
    den = dot3(d, st.fwd)
    if not den < 0:
        return False, (0.0, 0.0, 0.0)
    p = st.pos
    t = ((p[0] - np.float64(o[0])) * st.fwd[0] + (p[1] - np.float64(o[1])) * st.fwd[1]
         + (p[2] - np.float64(o[2])) * st.fwd[2]) / den
    z = (o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2])
    qx, qy, qz = z[0] - p[0], z[1] - p[1], z[2] - p[2]
    hit = t > 0 and t < tmax and qx * qx + qy * qy + qz * qz <= st.radius * st.radius
    return hit, f32_point(z[0], z[1], z[2])


lens_hit = _jit(_lens_hit, inline="always")


def _ortho_film(st, p):
    """Film coordinates (x, y) of point p's projection, and its depth along the axis."""
    q = (np.float64(p[0]) - st.pos[0], np.float64(p[1]) - st.pos[1], np.float64(p[2]) - st.pos[2])
    return dot3(q, st.right), dot3(q, st.up), dot3(q, st.fwd)


ortho_film = _jit(_ortho_film, inline="always")


def _ortho_sample_ray(st, pixel, u0, u1):
    """A primary ray along the view axis from the jittered point of crop pixel `pixel` on
    the film plane: origin, direction, pseudo-density 1 of vertex 0 (a direction), the
    planar 1 / A of the first hit, cos 1."""
    fx, fy = film_point(st, pixel, u0, u1)
    x = st.film[0] + fx * st.film[2]
    y = st.film[1] - fy * st.film[3]
    p, r, up, f = st.pos, st.right, st.up, st.fwd
    o = f32_point(p[0] + x * r[0] + y * up[0], p[1] + x * r[1] + y * up[1], p[2] + x * r[2] + y * up[2])
    return o, (np.float64(f[0]), np.float64(f[1]), np.float64(f[2])), 1.0, 1.0 / st.area, 1.0


ortho_sample_ray = _jit(_ortho_sample_ray, inline="always")


def _ortho_importance_at(st, z, d):
    """0 (a delta direction: only its connection carries W_e), the crop pixel of film
    point z, and d's cosine to the view axis."""
    x, y, _ = ortho_film(st, z)
    return 0.0, film_pixel(st, x, y), dot3(d, st.fwd)


ortho_importance_at = _jit(_ortho_importance_at, inline="always")


def _ortho_connect(st, y):
    """Technique t = 1 towards y: its projection z on the film plane, w the view axis,
    d2 1 (no falloff), W_e 1 / A on the film, cos 1, densities 1 and 1 / A; y behind the
    film plane lands nowhere."""
    x, yy, depth = ortho_film(st, y)
    pixel = film_pixel(st, x, yy) if depth > 0 else np.int64(-1)
    f = st.fwd
    z = f32_point(y[0] - depth * f[0], y[1] - depth * f[1], y[2] - depth * f[2])
    we = 1.0 / st.area if pixel >= 0 else 0.0
    return z, (np.float64(f[0]), np.float64(f[1]), np.float64(f[2])), 1.0, we, pixel, 1.0, 1.0, 1.0 / st.area, pixel >= 0


ortho_connect = _jit(_ortho_connect, inline="always")


def _ortho_raster(st, p):
    x, y, _ = ortho_film(st, p)
    return (x - st.film[0]) / st.film[2], (st.film[1] - y) / st.film[3]


ortho_raster = _jit(_ortho_raster, inline="always")


class ThinLens(Pinhole):
    delta_position = False
    hittable = True
    area0 = True
    kind = THIN_LENS

    def _lens_setup(self, cam):
        self.radius = float(cam.aperture_radius)
        self.focus = float(cam.focus_distance)
        self.lens_area = np.pi * self.radius ** 2

    def _record(self):
        return sensor_record(THIN_LENS, self, self.radius, self.focus)

    def lens_point(self, u):
        """Uniform lens points (float32) from uniforms u (N, 2)."""
        return _batch().lens_points(self.table, u)

    def lens_uniforms(self, z):
        """The uniforms (N, 2) that lens_point maps to lens points z (N, 3): a path rebuilt
        from its vertices names its lens point, the connections take uniforms."""
        q = np.asarray(z, np.float64) - np.asarray(self.position, np.float64)
        a, b = q @ np.asarray(self.right, np.float64), q @ np.asarray(self.up, np.float64)
        u0 = np.minimum((a * a + b * b) / self.radius ** 2, 1.0)
        u1 = np.mod(np.arctan2(b, a) / (2 * np.pi), 1.0)
        return kernel_batch(np.stack([u0, u1], axis=1))

    def _generate_uniforms(self, rng, n):
        return uniform(rng, n, 2, FILM, PAIR), uniform(rng, n, 2, LENS, PAIR)

    def connect_uniforms(self, rng, n, rows=None, group=None):
        return uniform(rng, n, 2, group, PAIR, rows)          # a lens point per connection

    def _focus_direction(self, z, d):
        """The pinhole direction through the focus-plane point of rays (z, d), and cos."""
        return _batch().focus_directions(self.table, z, d)

    def intersect_lens(self, o, d, tmax):
        """Rays (o, d) crossing the lens disk from the front within (0, tmax): mask and point."""
        return _batch().hit_lens(self.table, o, d, tmax)


class Orthographic(Pinhole):
    delta_position = False
    inf = True
    kind = ORTHO

    @staticmethod
    def _half_extent(cam):
        return 0.5 * float(cam.ortho_scale)

    def sample_rays(self, pixel, u):
        o, d, cos, _, _ = _batch().rays(self.table, pixel, u)
        return o, d, cos

    def importance(self, d):
        n = len(d)
        return np.zeros(n), np.full(n, -1, np.int64), _batch().importance(self.table, np.zeros((n, 3), np.float32), d)[2]

    def pdf_dir(self, d):
        return np.full(len(d), 1 / self.area)
