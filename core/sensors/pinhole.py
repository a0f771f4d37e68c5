"""Pinhole camera as an importance emitter (light-transport doc, section 4).

The film is the image rectangle on the plane at distance 1 in front of the pinhole; with a
crop window the sensor's film is that window alone, so W_e integrates to 1 over what is
rendered and light tracing needs no rescaling. A = film area at distance 1:
    W_e(w) = 1 / (A cos^4 theta),   pdf(w) = 1 / (A cos^3 theta)   on the film, else 0.
Pixels are addressed top row first; each pixel's filter is the 1x1 box."""
from __future__ import annotations

import numpy as np

from .. import kernels
from ..geometry import dot, dotc, full_vectors, scale, vectors
from ..sampling import uniform


class Pinhole:
    delta_position = True          # technique t = 0 is impossible
    hittable = False               # a light path cannot hit it (no t = 0)
    inf = False                    # not a delta direction
    area0 = False                  # vertex 0 is a point, no density to convert there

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

    # --- raster <-> film plane
    def _plane(self, rx, ry):
        x = self.center_x - self.half_w + rx * self.pixel_w
        y = self.center_y + self.half_h - ry * self.pixel_h
        return x, y

    def sample_rays(self, pixel: np.ndarray, u: np.ndarray):
        """Primary rays for crop-window pixel indices (row-major) with jitter u (N, 2).
        Returns origins, unit directions and cos(theta) to the view axis."""
        n = len(pixel)
        d, cos = vectors(n), np.empty(n, np.float32)
        r, up, f = (v.astype(np.float64) for v in (self.right, self.up, self.forward))
        kernels.pinhole_rays(np.asarray(pixel, np.int64), u, self.crop_width, self.crop[0], self.crop[1],
                             self.center_x - self.half_w, self.center_y + self.half_h, self.pixel_w, self.pixel_h,
                             r, up, f, d, cos)
        return full_vectors(n, self.position), d, cos

    def importance(self, d: np.ndarray):
        """W_e for unit directions d leaving the pinhole, and the crop pixel each lands in
        (-1 when off the film or behind the camera)."""
        cos = dotc(d, self.forward)
        # directions behind the camera are masked off below; clamping their cosine keeps
        # the arithmetic finite (masks by arithmetic: np.where is slow on mixed masks)
        safe = np.maximum(cos, np.float32(1e-8))
        x = dotc(d, self.right) / safe
        y = dotc(d, self.up) / safe
        rx = (x - (self.center_x - self.half_w)) / self.pixel_w
        ry = ((self.center_y + self.half_h) - y) / self.pixel_h
        px = np.floor(rx).astype(np.int64)
        py = np.floor(ry).astype(np.int64)
        x0, y0, x1, y1 = self.crop
        on = (cos > 1e-8) & (px >= x0) & (px < x1) & (py >= y0) & (py < y1)
        c2 = safe.astype(np.float64) ** 2
        we = on / (self.area * c2 * c2)
        pixel = on * ((py - y0) * self.crop_width + (px - x0) + 1) - 1
        return we, pixel, cos

    def pdf_dir(self, d: np.ndarray) -> np.ndarray:
        """Solid-angle density of a primary ray direction (whole film, as MIS needs)."""
        we, _, cos = self.importance(d)
        return we * np.maximum(cos, 0)

    def raster(self, points: np.ndarray):
        """Continuous raster coordinates (x, y) of world points (for tests and tools)."""
        d = points - self.position
        cos = d @ self.forward
        x = (d @ self.right) / cos
        y = (d @ self.up) / cos
        return (x - (self.center_x - self.half_w)) / self.pixel_w, ((self.center_y + self.half_h) - y) / self.pixel_h

    # --- the interface the walks and techniques use (shared with the thin lens and ortho)
    def generate(self, pixel: np.ndarray, rng):
        """Primary rays: origins, directions, vertex-0 positions, the density of vertex 0
        (1: a delta position) and of the direction (solid angle)."""
        o, d, cos = self.sample_rays(pixel, uniform(rng, len(pixel), 2))
        # pdf_dir(d) = 1 / (A cos^3): the rays are on the film by construction, and their
        # cos to the view axis is the normalisation sample_rays applied
        c = cos.astype(np.float64)
        return o, d, o, np.ones(len(pixel)), 1.0 / (self.area * (c * c * c))

    def importance_at(self, z, d):
        return self.importance(d)

    def pdf_dir_at(self, z, d):
        return self.pdf_dir(d)

    def connect(self, y: np.ndarray, rng):
        """Technique t = 1 towards points y: the camera point z, unit w from z to y, the
        squared distance in G, W_e, cos at z, the crop pixel, z's density (1: the pinhole)
        and the camera-side density of y's direction (for MIS)."""
        z = full_vectors(len(y), self.position)
        w = vectors(len(y))
        for c in range(3):
            np.subtract(y[:, c], self.position[c], out=w[:, c])
        d2 = dot(w, w).astype(np.float64)
        w = scale(w, 1.0 / np.sqrt(np.maximum(d2, 1e-30)))
        we, pixel, cos = self.importance(w)
        return dict(z=z, w=w, d2=d2, dist=np.sqrt(d2), we=we, cos=cos, pixel=pixel,
                    pdf_pos=np.ones(len(y)), pdf_dir=we * np.maximum(cos, 0))
