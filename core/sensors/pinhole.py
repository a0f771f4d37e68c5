"""Pinhole camera as an importance emitter (light-transport doc, section 4).

The film is the image rectangle on the plane at distance 1 in front of the pinhole; with a
crop window the sensor's film is that window alone, so W_e integrates to 1 over what is
rendered and light tracing needs no rescaling. A = film area at distance 1:
    W_e(w) = 1 / (A cos^4 theta),   pdf(w) = 1 / (A cos^3 theta)   on the film, else 0.
Pixels are addressed top row first; each pixel's filter is the camera's pixel filter
(filter.py; the 1-pixel box by default).

The math is the scalar compiled functions below (st: the camera's Sensor record, table.py;
points and directions: float64 3-tuples), dispatched with the other kinds' in
dispatch.py; the class's methods run them over batches (batch.py)."""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from ..sampling import FILM, PAIR, uniform
from . import filter as pixel_filter
from .filter import offset, pack
from .table import PINHOLE, sensor_record


def _dot3(a, b):
    return np.float64(a[0]) * b[0] + np.float64(a[1]) * b[1] + np.float64(a[2]) * b[2]


dot3 = _jit(_dot3, inline="always")


def _unit_from(o, y):
    """The unit direction from point o to y and their squared distance (float64)."""
    wx, wy, wz = np.float64(y[0]) - o[0], np.float64(y[1]) - o[1], np.float64(y[2]) - o[2]
    d2 = wx * wx + wy * wy + wz * wz
    inv = 1.0 / np.sqrt(max(d2, 1e-30))
    return (wx * inv, wy * inv, wz * inv), d2


unit_from = _jit(_unit_from, inline="always")


def _film_pixel(st, x, y):
    """The crop pixel of film-plane point (x, y), -1 off the crop window (NaN included:
    the bounds are tested before the floor); with a pixel filter other than the 1-pixel
    box, the point packed (filter.pack: -1 off the widened window)."""
    rx = (x - st.film[0]) / st.film[2]
    ry = (st.film[1] - y) / st.film[3]
    c = st.crop
    if st.filt_packed:
        m = st.filt_margin
        return pack(rx, ry, c, m, c[2] - c[0] + 2 * m)
    if not (rx >= c[0] and rx < c[2] and ry >= c[1] and ry < c[3]):
        return np.int64(-1)
    return (np.int64(np.floor(ry)) - c[1]) * st.crop_w + (np.int64(np.floor(rx)) - c[0])


film_pixel = _jit(_film_pixel, inline="always")


def _film_point(st, pixel, u0, u1):
    """Raster coordinates of crop pixel `pixel`'s camera sample (u0, u1): jittered within
    the pixel (the 1-pixel box), or offset from its centre by the pixel filter."""
    py, px = pixel // st.crop_w, pixel % st.crop_w
    if st.filt_packed:
        return (px + st.crop[0] + 0.5 + offset(st.filt_cdf, st.filt_r, np.float64(u0)),
                py + st.crop[1] + 0.5 + offset(st.filt_cdf, st.filt_r, np.float64(u1)))
    return (px + np.float64(u0)) + st.crop[0], (py + np.float64(u1)) + st.crop[1]


film_point = _jit(_film_point, inline="always")


def _pinhole_ray(st, pixel, u0, u1):
    """The unit direction (float32 values) through crop pixel `pixel` jittered by (u0, u1)
    and its cosine to the view axis (the inverse length of the film-plane vector, whose
    forward component is 1)."""
    fx, fy = film_point(st, pixel, u0, u1)
    x = st.film[0] + fx * st.film[2]
    y = st.film[1] - fy * st.film[3]
    r, up, f = st.right, st.up, st.fwd
    dx = np.float32(x * r[0] + y * up[0] + f[0])
    dy = np.float32(x * r[1] + y * up[1] + f[1])
    dz = np.float32(x * r[2] + y * up[2] + f[2])
    inv = np.float32(1.0) / np.sqrt(dx * dx + dy * dy + dz * dz)
    return (np.float64(dx * inv), np.float64(dy * inv), np.float64(dz * inv)), np.float64(inv)


pinhole_ray = _jit(_pinhole_ray, inline="always")


def _pinhole_land(st, w):
    """W_e, the crop pixel and cos theta of unit direction w leaving the pinhole (W_e 0,
    pixel -1 behind the camera or off the crop window)."""
    cos = dot3(w, st.fwd)
    if not cos > 1e-8:
        return 0.0, np.int64(-1), cos
    pixel = film_pixel(st, dot3(w, st.right) / cos, dot3(w, st.up) / cos)
    if pixel < 0:
        return 0.0, pixel, cos
    c2 = cos * cos
    return 1.0 / (st.area * c2 * c2), pixel, cos


pinhole_land = _jit(_pinhole_land, inline="always")


def _pinhole_sample_ray(st, pixel, u0, u1):
    """A primary ray: origin (the pinhole), direction, the densities of vertex 0 (1: a delta
    position) and of the direction (1 / (A cos³): on the film by construction), cos."""
    d, cos = pinhole_ray(st, pixel, u0, u1)
    p = st.pos
    return (np.float64(p[0]), np.float64(p[1]), np.float64(p[2])), d, 1.0, 1.0 / (st.area * cos * cos * cos), cos


pinhole_sample_ray = _jit(_pinhole_sample_ray, inline="always")


def _pinhole_connect(st, y):
    """Technique t = 1 towards point y: the pinhole z, the unit w from z to y, their squared
    distance, W_e, the crop pixel, cos at z, z's density (1) and the pinhole's density of
    w (for MIS); ok: y lands on the film."""
    z = (np.float64(st.pos[0]), np.float64(st.pos[1]), np.float64(st.pos[2]))
    w, d2 = unit_from(z, y)
    we, pixel, cos = pinhole_land(st, w)
    return z, w, d2, we, pixel, cos, 1.0, we * max(cos, 0.0), pixel >= 0


pinhole_connect = _jit(_pinhole_connect, inline="always")


def _pinhole_raster(st, p):
    """Continuous raster coordinates of world point p (for tests and tools)."""
    q = (np.float64(p[0]) - st.pos[0], np.float64(p[1]) - st.pos[1], np.float64(p[2]) - st.pos[2])
    cos = dot3(q, st.fwd)
    x, y = dot3(q, st.right) / cos, dot3(q, st.up) / cos
    return (x - st.film[0]) / st.film[2], (st.film[1] - y) / st.film[3]


pinhole_raster = _jit(_pinhole_raster, inline="always")



def _batch():
    """The batch loops (batch.py), imported when first used: they dispatch over every
    kind's file, and lens.py imports this one."""
    from . import batch
    return batch


class Pinhole:
    delta_position = True          # technique t = 0 is impossible
    hittable = False               # a light path cannot hit it (no t = 0)
    inf = False                    # not a delta direction
    area0 = False                  # vertex 0 is a point, no density to convert there
    kind = PINHOLE

    @staticmethod
    def _half_extent(cam):
        """Half the film's extent along the fitted axis (on the plane at distance 1)."""
        return np.tan(float(cam.fov) / 2)

    def __init__(self, cam):
        pos = np.asarray(cam.position, np.float64)
        fwd = np.asarray(cam.look_at, np.float64) - pos
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(cam.up, np.float64))
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        self.position = pos.astype(np.float32)
        self.forward, self.right, self.up = (v.astype(np.float32) for v in (fwd, right, up))
        self.width, self.height = int(cam.width), int(cam.height)
        fx = self.width * float(cam.pixel_aspect)
        fy = float(self.height)
        axis = cam.fov_axis if cam.fov_axis != "auto" else ("x" if fx >= fy else "y")
        half = self._half_extent(cam)
        if axis == "x":
            self.half_w, self.half_h = half, half * fy / fx
        else:
            self.half_h, self.half_w = half, half * fx / fy
        big = 2 * max(self.half_w, self.half_h)
        self.center_x = float(cam.shift[0]) * big
        self.center_y = float(cam.shift[1]) * big
        x0, y0, x1, y1 = cam.crop if cam.crop is not None else (0, 0, self.width, self.height)
        self.crop = (int(x0), int(y0), int(x1), int(y1))
        self.crop_width, self.crop_height = self.crop[2] - self.crop[0], self.crop[3] - self.crop[1]
        # film-plane size of one pixel and the film (= crop window) area at distance 1
        self.pixel_w = 2 * self.half_w / self.width
        self.pixel_h = 2 * self.half_h / self.height
        self.area = self.pixel_w * self.crop_width * self.pixel_h * self.crop_height
        self.n_pixels = self.crop_width * self.crop_height
        self.clip_start, self.clip_end = float(cam.clip_start), float(cam.clip_end)
        self.clipped = self.clip_start > 0 or np.isfinite(self.clip_end)
        self.filter = pixel_filter.table(cam.pixel_filter.kind, cam.pixel_filter.width)
        self._lens_setup(cam)
        self.table = self._record()
        # the pinhole's own view of this camera: its film rays and W_e (the thin lens's film)
        self.pinhole = self.table._replace(kind=np.int64(PINHOLE))

    def _lens_setup(self, cam):
        pass

    def _record(self):
        return sensor_record(self.kind, self)

    def sample_rays(self, pixel: np.ndarray, u: np.ndarray):
        """Primary rays for crop-window pixel indices (row-major) with jitter u (N, 2).
        Returns origins, unit directions and cos(theta) to the view axis (of the film's
        rays: the pinhole's for a thin lens)."""
        o, d, cos, _, _ = _batch().rays(self.pinhole, pixel, u)
        return o, d, cos

    def importance(self, d: np.ndarray):
        """W_e for unit directions d leaving the pinhole, and the crop pixel each lands in
        (-1 when off the film or behind the camera), and cos theta."""
        we, pixel, cos, _ = _batch().importance(self.pinhole, None, d)
        return we, pixel, cos

    def pdf_dir(self, d: np.ndarray) -> np.ndarray:
        """Solid-angle density of a primary ray direction (whole film, as MIS needs)."""
        return _batch().importance(self.pinhole, None, d)[3]

    def raster(self, points: np.ndarray):
        """Continuous raster coordinates (x, y) of world points (for tests and tools)."""
        return _batch().raster(self.table, points)

    # --- the interface the walks and techniques use (shared with the thin lens and ortho)
    def generate(self, pixel: np.ndarray, rng):
        """Primary rays: origins, directions, vertex-0 positions, the density of vertex 0
        and of the direction (solid angle; ortho: the planar 1 / A)."""
        o, d, _, pdf_pos, pdf_dir = _batch().rays(self.table, pixel, *self._generate_uniforms(rng, len(pixel)))
        return o, d, o, pdf_pos, pdf_dir

    def clip_rays(self, o, d):
        """Where rays from sensor points o along unit d start (the near clipping plane) and
        how far they reach (the far one; inf without clip end): (o, None) when the camera
        does not clip."""
        if not self.clipped:
            return o, None
        return _batch().clip(self.table, o, d)

    def _generate_uniforms(self, rng, n):
        return (uniform(rng, n, 2, FILM, PAIR),)

    def importance_at(self, z, d):
        """W_e, crop pixel and cos theta of rays leaving sensor points z along d."""
        we, pixel, cos, _ = _batch().importance(self.table, z, d)
        return we, pixel, cos

    def pdf_dir_at(self, z, d):
        """The sensor's density of direction d from its point z (MIS)."""
        return _batch().importance(self.table, z, d)[3]

    def connect(self, y: np.ndarray, rng, rows=None, group=None):
        """Technique t = 1 towards points y: the camera point z, unit w from z to y, the
        squared distance in G, W_e, cos at z, the crop pixel, z's density and the
        camera-side density of y's direction (for MIS). A thin lens draws its lens points
        from rng (two uniforms per point, sampling.uniform: a Sampler's for `rows` of its
        batch in `group`)."""
        return _batch().connect(self.table, y, self.connect_uniforms(rng, len(y), rows, group))

    def connect_uniforms(self, rng, n, rows=None, group=None):
        """The uniforms connect draws for n sensor points (the pinhole: none); a Sampler
        draws them for `rows` of its batch in `group`."""
        return None
