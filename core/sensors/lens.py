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
|cos| / A."""
from __future__ import annotations

import numpy as np

from ..geometry import dot, dotc, full_vectors, outer
from ..sampling import uniform
from .pinhole import Pinhole


class ThinLens(Pinhole):
    delta_position = False
    hittable = True
    area0 = True

    def __init__(self, cam):
        super().__init__(cam)
        self.radius = float(cam.aperture_radius)
        self.focus = float(cam.focus_distance)
        self.lens_area = np.pi * self.radius ** 2

    def lens_point(self, u):
        r = self.radius * np.sqrt(u[:, 0].astype(np.float64))
        phi = 2 * np.pi * u[:, 1].astype(np.float64)
        off = outer(r * np.cos(phi), self.right) + outer(r * np.sin(phi), self.up)
        return (self.position + off).astype(np.float32)

    def generate(self, pixel, rng):
        _, dp, _ = self.sample_rays(pixel, uniform(rng, len(pixel), 2))
        z = self.lens_point(uniform(rng, len(pixel), 2))
        # dp has forward component cos; the focus-plane point lies at focus / cos along it
        cos_p = (dp.astype(np.float64) @ self.forward.astype(np.float64))
        F = self.position + (self.focus / cos_p)[:, None] * dp
        d = (F - z).astype(np.float64)
        d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        return z, d, z, np.full(len(pixel), 1 / self.lens_area), self.pdf_dir_at(z, d)

    def _focus_direction(self, z, d):
        """The pinhole direction through the focus-plane point of rays (z, d)."""
        cos = dotc(d.astype(np.float64), self.forward.astype(np.float64))
        safe = np.where(cos > 1e-8, cos, 1.0)
        depth = dotc((z - self.position).astype(np.float64), self.forward)
        F = z.astype(np.float64) + ((self.focus - depth) / safe)[:, None] * d
        q = F - self.position
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return q.astype(np.float32), cos

    def importance_at(self, z, d):
        q, cos = self._focus_direction(z, d)
        _, pixel, _ = self.importance(q)
        on = (pixel >= 0) & (cos > 1e-8)
        c2 = np.where(on, cos, 1.0) ** 2
        we = np.where(on, 1.0 / (self.area * self.lens_area * c2 * c2), 0.0)
        return we, np.where(on, pixel, -1), cos

    def pdf_dir_at(self, z, d):
        we, _, cos = self.importance_at(z, d)
        return we * self.lens_area * np.maximum(cos, 0)

    def connect(self, y, rng):
        z = self.lens_point(uniform(rng, len(y), 2))
        w = (y - z).astype(np.float32)
        d2 = dot(w, w).astype(np.float64)
        w = w / np.sqrt(np.maximum(d2, 1e-30)).astype(np.float32)[:, None]
        we, pixel, cos = self.importance_at(z, w)
        return dict(z=z, w=w, d2=d2, dist=np.sqrt(d2), we=we, cos=cos, pixel=pixel,
                    pdf_pos=np.full(len(y), 1 / self.lens_area), pdf_dir=self.pdf_dir_at(z, w))

    def intersect_lens(self, o, d, tmax):
        """Rays (o, d) crossing the lens disk from the front within (0, tmax): mask and point."""
        f = self.forward.astype(np.float64)
        den = d.astype(np.float64) @ f
        safe = np.where(den < 0, den, -1.0)
        t = ((self.position - o).astype(np.float64) @ f) / safe
        z = o.astype(np.float64) + t[:, None] * d
        q = z - self.position
        r2 = dot(q, q)
        hit = (den < 0) & (t > 0) & (t < tmax) & (r2 <= self.radius ** 2)
        return hit, z.astype(np.float32)


class Orthographic(Pinhole):
    delta_position = False
    inf = True

    @staticmethod
    def _half_extent(cam):
        return 0.5 * float(cam.ortho_scale)

    def _film(self, y):
        """Film coordinates (x, y) of the projections of points y, and their depth."""
        q = (y - self.position).astype(np.float64)
        return q @ self.right.astype(np.float64), q @ self.up.astype(np.float64), q @ self.forward.astype(np.float64)

    def _pixel(self, x, y):
        rx = (x - (self.center_x - self.half_w)) / self.pixel_w
        ry = ((self.center_y + self.half_h) - y) / self.pixel_h
        px, py = np.floor(rx).astype(np.int64), np.floor(ry).astype(np.int64)
        x0, y0, x1, y1 = self.crop
        on = (px >= x0) & (px < x1) & (py >= y0) & (py < y1)
        return np.where(on, (py - y0) * self.crop_width + (px - x0), -1)

    def sample_rays(self, pixel, u):
        px = self.crop[0] + pixel % self.crop_width
        py = self.crop[1] + pixel // self.crop_width
        x, y = self._plane(px + u[:, 0], py + u[:, 1])
        o = (self.position + outer(x, self.right) + outer(y, self.up)).astype(np.float32)
        return o, full_vectors(len(o), self.forward), np.ones(len(o), np.float32)

    def generate(self, pixel, rng):
        o, d, _ = self.sample_rays(pixel, uniform(rng, len(pixel), 2))
        # vertex 0 is a direction (pseudo-density 1); the first hit gets |cos| / A
        return o, d, o, np.ones(len(pixel)), np.full(len(pixel), 1 / self.area)

    def importance(self, d):
        n = len(d)
        return np.zeros(n), np.full(n, -1, np.int64), d @ self.forward

    def importance_at(self, z, d):
        x, y, _ = self._film(z)
        return np.zeros(len(z)), self._pixel(x, y), d @ self.forward

    def pdf_dir(self, d):
        return np.full(len(d), 1 / self.area)

    def pdf_dir_at(self, z, d):
        return self.pdf_dir(d)

    def connect(self, y, rng):
        x, yy, depth = self._film(y)
        pixel = np.where(depth > 0, self._pixel(x, yy), -1)
        z = (y - outer(depth, self.forward)).astype(np.float32)
        n = len(y)
        w = full_vectors(n, self.forward)
        return dict(z=z, w=w, d2=np.ones(n), dist=np.maximum(depth, 0), we=np.where(pixel >= 0, 1 / self.area, 0.0),
                    cos=np.ones(n), pixel=pixel, pdf_pos=np.ones(n), pdf_dir=np.full(n, 1 / self.area))

    def raster(self, points):
        x, y, _ = self._film(points)
        return (x - (self.center_x - self.half_w)) / self.pixel_w, ((self.center_y + self.half_h) - y) / self.pixel_h
