"""Lights at infinity: the sun (a delta direction, or a uniform cone of directions) and the
environment (constant, or an equirectangular image importance-sampled by luminance x sin
theta). Directions w point from the scene towards the light.

A light vertex at infinity is a direction: its density is a solid-angle density (no cos,
no distance), and a light path starting there picks its origin uniformly on the disk of
the scene's bounding sphere facing w, so the first hit gets the planar density
|cos| / (pi R²) (light-transport doc, section 3, pbrt's convention)."""
from __future__ import annotations

import numpy as np

from ..geometry import columns, dotc, full_vectors, luminance, rows, stack3, to_world, where3, zero_vectors


def cone_sample(axis, cos_max, u1, u2):
    """Uniform directions in the cone around unit `axis` (3,) of half-angle acos(cos_max)."""
    c = 1.0 - u1.astype(np.float64) * (1.0 - cos_max)
    s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
    phi = 2 * np.pi * u2.astype(np.float64)
    local = stack3(s * np.cos(phi), s * np.sin(phi), c, np.float64)
    a = np.asarray(axis, np.float64)
    w = to_world(local, full_vectors(len(local), a, np.float64))
    out = w.astype(np.float32)
    # float32 rounding can put a direction on the cone's rim just outside it: pull those
    # towards the axis, so every sample lies where pdf() and eval() are non-zero
    for eps in (1e-7, 1e-6, 1e-5):
        bad = (out.astype(np.float64) * a).sum(axis=-1) < cos_max
        if not bad.any():
            break
        v = w[bad] + eps * a
        out[bad] = (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)
    return out


def cone_solid_angle(cos_max):
    return 2 * np.pi * (1.0 - cos_max)


class Sun:
    def __init__(self, direction, irradiance, angle):
        d = np.asarray(direction, np.float64)
        self.w = d / np.linalg.norm(d)
        self.E = np.asarray(irradiance, np.float64)
        self.delta = float(angle) == 0.0
        half = 0.5 * float(angle)
        self.cos_max = float(np.cos(half))
        # one minus cos without cancellation for tiny suns
        self.one_minus = 2 * np.sin(half / 2) ** 2
        self.L = self.E if self.delta else self.E / (np.pi * np.sin(half) ** 2)

    def luminance_integral(self):
        """Integral of luminance over directions (= irradiance at normal incidence)."""
        return float(max(luminance(self.E), 0))

    def sample(self, u1, u2):
        n = len(u1)
        if self.delta:
            return full_vectors(n, self.w.astype(np.float32)), np.ones(n)
        w = cone_sample(self.w, self.cos_max, u1, u2)
        return w, np.full(n, 1.0 / (2 * np.pi * self.one_minus))

    def inside(self, w):
        return dotc(w.astype(np.float64), self.w) >= self.cos_max

    def pdf(self, w):
        if self.delta:
            return np.zeros(len(w))
        return np.where(self.inside(w), 1.0 / (2 * np.pi * self.one_minus), 0.0)

    def eval(self, w):
        if self.delta:
            return zero_vectors(len(w))
        return where3(self.inside(w), self.L, 0.0)


class Environment:
    """Radiance color x strength x image(w). Blender's equirectangular mapping: image
    u = 0.5 - phi / (2 pi) with phi = atan2(y, x) (u = 0.5 looks along +X, 0.25 along +Y),
    v = theta / pi from the top row (+Z). Nearest-pixel lookup: the radiance is exactly the
    piecewise-constant function the sampling distribution is built from."""

    def __init__(self, color, strength, image=None, rotation=None):
        self.scale = np.asarray(color, np.float64) * float(strength)
        self.R = None if rotation is None else np.asarray(rotation, np.float64)
        self.image = None if image is None else np.asarray(image, np.float32)
        if self.image is None:
            self._integral = 4 * np.pi * max(float(luminance(self.scale)), 0)
            return
        H, W = self.image.shape[:2]
        self.H, self.W = H, W
        rad = self.image.astype(np.float64) * self.scale
        self.rad = rad.astype(np.float32)
        self._rad_texels = columns(self.rad.reshape(H * W, 3))    # gathers of it: batches
        lum = np.maximum(luminance(rad), 0)
        th0 = np.pi * np.arange(H) / H
        th1 = np.pi * np.arange(1, H + 1) / H
        # exact solid angle of each pixel: the integral of the piecewise-constant radiance
        self._integral = float((lum * ((2 * np.pi / W) * (np.cos(th0) - np.cos(th1)))[:, None]).sum())
        sin_c = np.sin(np.pi * (np.arange(H) + 0.5) / H)
        w = lum * sin_c[:, None]
        total = w.sum()
        if not total > 0:
            w = np.ones_like(w) * sin_c[:, None]
            total = w.sum()
        self.pdf_uv = w * (H * W) / total                      # density on the unit square
        row = w.sum(axis=1)
        self.row_cdf = np.cumsum(row) / total
        self.row_cdf[-1] = 1.0
        self.row_p = row / total
        with np.errstate(invalid="ignore", divide="ignore"):
            self.col_cdf = np.cumsum(w, axis=1) / row[:, None]
        self.col_cdf[~(row > 0)] = np.linspace(1.0 / W, 1.0, W)
        self.col_cdf[:, -1] = 1.0
        # rows offset by their index make one monotone array: one searchsorted for all rows
        self.flat_cdf = (np.arange(H)[:, None] + self.col_cdf).ravel()

    def luminance_integral(self):
        return self._integral

    # --- direction <-> image
    def _to_img(self, w):
        w = w.astype(np.float64)
        return w if self.R is None else w @ self.R.T

    def _from_img(self, d):
        return d if self.R is None else d @ self.R

    def _uv(self, w):
        d = self._to_img(w)
        theta = np.arccos(np.clip(d[:, 2], -1, 1))
        phi = np.arctan2(d[:, 1], d[:, 0])
        u = np.mod(0.5 - phi / (2 * np.pi), 1.0)
        return u, theta / np.pi, np.sin(theta)

    def _pixel(self, u, v):
        j = np.clip((u * self.W).astype(np.int64), 0, self.W - 1)
        i = np.clip((v * self.H).astype(np.int64), 0, self.H - 1)
        return i, j

    def eval(self, w):
        if self.image is None:
            return full_vectors(len(w), self.scale.astype(np.float32))
        u, v, _ = self._uv(w)
        i, j = self._pixel(u, v)
        return rows(self._rad_texels, i * self.W + j)

    def pdf(self, w):
        if self.image is None:
            return np.full(len(w), 1 / (4 * np.pi))
        u, v, s = self._uv(w)
        i, j = self._pixel(u, v)
        return np.where(s > 0, self.pdf_uv[i, j] / (2 * np.pi ** 2 * np.maximum(s, 1e-300)), 0.0)

    def sample(self, u1, u2):
        u1 = u1.astype(np.float64)
        u2 = u2.astype(np.float64)
        if self.image is None:
            z = 1 - 2 * u1
            r = np.sqrt(np.maximum(0, 1 - z * z))
            phi = 2 * np.pi * u2
            return stack3(r * np.cos(phi), r * np.sin(phi), z), np.full(len(u1), 1 / (4 * np.pi))
        i = np.minimum(np.searchsorted(self.row_cdf, u1, side="right"), self.H - 1)
        lo = np.where(i > 0, self.row_cdf[np.maximum(i - 1, 0)], 0.0)
        fv = np.clip((u1 - lo) / np.maximum(self.row_p[i], 1e-300), 0, 1 - 1e-9)
        u2 = np.minimum(u2, 1 - 1e-12)
        j = np.clip(np.searchsorted(self.flat_cdf, i + u2, side="right") - i * self.W, 0, self.W - 1)
        lo_c = np.where(j > 0, self.col_cdf[i, np.maximum(j - 1, 0)], 0.0)
        pc = self.col_cdf[i, j] - lo_c
        fu = np.clip((u2 - lo_c) / np.maximum(pc, 1e-300), 0, 1 - 1e-9)
        u = (j + fu) / self.W
        v = (i + fv) / self.H
        theta = np.pi * v
        phi = 2 * np.pi * (0.5 - u)
        s = np.sin(theta)
        d = stack3(s * np.cos(phi), s * np.sin(phi), np.cos(theta), np.float64)
        w = columns(self._from_img(d))
        # the density of the float32 direction the caller gets (it may round into the
        # neighbouring pixel): pdf() and eval() agree with it exactly
        return w, self.pdf(w)
