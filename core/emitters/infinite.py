"""Lights at infinity: the sun and the environment. Directions w point from the scene
towards the light.

The sun of irradiance E (at normal incidence) and angular diameter `angle`: a delta
direction when the angle is 0 (never hit, density 1 as a pure selection, radiance E
standing for the delta), else a uniform disk of directions, the cone of half-angle
angle / 2 around its direction, with L = E / (pi sin² (angle / 2)) inside and pdf 1 / (2 pi
(1 - cos)) (1 - cos = 2 sin² (angle / 4), without cancellation).

The environment: radiance color x strength x image(w), or a constant. Blender's
equirectangular mapping: image u = 0.5 - phi / (2 pi) with phi = atan2(y, x) (u = 0.5
looks along +X, 0.25 along +Y), v = theta / pi from the top row (+Z), in the image's frame
d = R w. Nearest-pixel lookup, so the radiance is exactly the piecewise-constant function
the sampling distribution is built from: a pixel (i, j) is chosen with probability
proportional to luminance x sin(theta at the row's centre) (rows by their marginal CDF,
then the column in that row), a uniform point in it, and the density in solid angle is
pdf_uv / (2 pi² sin theta). A constant environment is sampled uniformly, 1 / (4 pi).

A light vertex at infinity is a direction: its density is a solid-angle density (no cos,
no distance), and a light path starting there picks its origin uniformly on the disk of
the scene's bounding sphere (centre c, radius R) facing w, 1.01 R out along w, so the
first hit gets the planar density |cos| / (pi R²) (light-transport doc, section 3, pbrt's
convention). Its position in a record is c + 2 R w.

Scalar functions (compiled); s = (sx, sy, sz) the sun's unit direction (float64), om =
1 - cos of its half-angle; env: the EnvTable, j: an environment in it:
    sun_sample(sx, sy, sz, cos_max, om, delta, u1, u2) -> (w: float32 x 3, pdf_w)
    sun_pdf(sx, sy, sz, cos_max, om, delta, wx, wy, wz) -> pdf_w (0 for the delta sun)
    sun_inside(sx, sy, sz, cos_max, delta, wx, wy, wz) -> bool: w sees the sun's disk
    env_sample(env, j, u1, u2) -> (w: float32 x 3, pdf_w)
    env_pdf(env, j, wx, wy, wz) -> pdf_w
    env_eval(env, j, wx, wy, wz) -> (r, g, b) float32 radiance
    disk_origin(cx, cy, cz, R, wx, wy, wz, u1, u2) -> light-path origin, float32 x 3
"""
from __future__ import annotations

import numpy as np

from .. import geometry as geo      # a module: core.geometry may be mid-import (it imports core.kernels)
from ..bsdfs.vec import borrowed
from ..kernels import _jit
from .table import env_table
from .warps import cdf_index, cone_about


# --- the sun


def _sun_inside(sx, sy, sz, cos_max, delta, wx, wy, wz):
    return not delta and np.float64(wx) * sx + np.float64(wy) * sy + np.float64(wz) * sz >= cos_max


sun_inside = _jit(_sun_inside)


def _sun_sample(sx, sy, sz, cos_max, om, delta, u1, u2):
    if delta:
        return np.float32(sx), np.float32(sy), np.float32(sz), 1.0
    wx, wy, wz = cone_about(sx, sy, sz, cos_max, u1, u2)
    return wx, wy, wz, 1.0 / (2 * np.pi * max(om, 1e-300))


sun_sample = _jit(_sun_sample)


def _sun_pdf(sx, sy, sz, cos_max, om, delta, wx, wy, wz):
    return 1.0 / (2 * np.pi * max(om, 1e-300)) if sun_inside(sx, sy, sz, cos_max, delta, wx, wy, wz) else 0.0


sun_pdf = _jit(_sun_pdf)


# --- the environment


def _env_pixel(env, j, wx, wy, wz):
    """Texel index of direction w in environment j and sin(theta) there."""
    R = env.R
    w0, w1, w2 = np.float64(wx), np.float64(wy), np.float64(wz)
    dx = R[j, 0, 0] * w0 + R[j, 0, 1] * w1 + R[j, 0, 2] * w2
    dy = R[j, 1, 0] * w0 + R[j, 1, 1] * w1 + R[j, 1, 2] * w2
    dz = R[j, 2, 0] * w0 + R[j, 2, 1] * w1 + R[j, 2, 2] * w2
    theta = np.arccos(min(max(dz, -1.0), 1.0))
    u = 0.5 - np.arctan2(dy, dx) / (2 * np.pi)
    u -= np.floor(u)
    H, W = env.H[j], env.W[j]
    fc, fr = u * W, theta / np.pi * H
    col = min(max(int(fc), 0), W - 1) if fc >= 0 else 0
    row = min(max(int(fr), 0), H - 1) if fr >= 0 else 0
    return env.off[j] + row * W + col, np.sin(theta)


env_pixel = _jit(_env_pixel)


def _env_eval(env, j, wx, wy, wz):
    if not env.has_image[j]:
        return env.scale[j, 0], env.scale[j, 1], env.scale[j, 2]
    t, _ = env_pixel(env, j, wx, wy, wz)
    return env.rad[t, 0], env.rad[t, 1], env.rad[t, 2]


env_eval = _jit(_env_eval)


def _env_pdf(env, j, wx, wy, wz):
    if not env.has_image[j]:
        return 1 / (4 * np.pi)
    t, s = env_pixel(env, j, wx, wy, wz)
    return env.pdf_uv[t] / (2 * np.pi ** 2 * max(s, 1e-300)) if s > 0 else 0.0


env_pdf = _jit(_env_pdf)


def _env_sample(env, j, u1, u2):
    u1, u2 = np.float64(u1), np.float64(u2)
    if not env.has_image[j]:
        z = 1 - 2 * u1
        r = np.sqrt(max(0.0, 1 - z * z))
        phi = 2 * np.pi * u2
        return np.float32(r * np.cos(phi)), np.float32(r * np.sin(phi)), np.float32(z), 1 / (4 * np.pi)
    H, W, ro = env.H[j], env.W[j], env.roff[j]
    i = cdf_index(env.row_cdf, ro, H, u1)
    lo = env.row_cdf[ro + i - 1] if i > 0 else 0.0
    fv = min(max((u1 - lo) / max(env.row_p[ro + i], 1e-300), 0.0), 1 - 1e-9)
    u2 = min(u2, 1 - 1e-12)
    base = env.off[j] + i * W
    c = cdf_index(env.col_cdf, base, W, u2)
    lo_c = env.col_cdf[base + c - 1] if c > 0 else 0.0
    fu = min(max((u2 - lo_c) / max(env.col_cdf[base + c] - lo_c, 1e-300), 0.0), 1 - 1e-9)
    theta = np.pi * (i + fv) / H
    phi = 2 * np.pi * (0.5 - (c + fu) / W)
    s = np.sin(theta)
    dx, dy, dz = s * np.cos(phi), s * np.sin(phi), np.cos(theta)
    R = env.R          # back from the image's frame: w = R^T d
    wx = np.float32(R[j, 0, 0] * dx + R[j, 1, 0] * dy + R[j, 2, 0] * dz)
    wy = np.float32(R[j, 0, 1] * dx + R[j, 1, 1] * dy + R[j, 2, 1] * dz)
    wz = np.float32(R[j, 0, 2] * dx + R[j, 1, 2] * dy + R[j, 2, 2] * dz)
    # the density of the float32 direction (it may round into the neighbouring pixel):
    # env_pdf and env_eval agree with it exactly
    return wx, wy, wz, env_pdf(env, j, wx, wy, wz)


env_sample = _jit(_env_sample)


# --- light paths from infinity


def _disk_origin(cx, cy, cz, R, wx, wy, wz, u1, u2):
    w0, w1, w2 = np.float64(wx), np.float64(wy), np.float64(wz)
    a0, a1 = (1.0, 0.0) if abs(w0) < 0.9 else (0.0, 1.0)
    # t = w x a (normalised), b = w x t
    t0, t1, t2 = -w2 * a1, w2 * a0, w0 * a1 - w1 * a0
    ln = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    t0, t1, t2 = t0 / ln, t1 / ln, t2 / ln
    b0, b1, b2 = w1 * t2 - w2 * t1, w2 * t0 - w0 * t2, w0 * t1 - w1 * t0
    rr = R * np.sqrt(np.float64(u1))
    phi = 2 * np.pi * np.float64(u2)
    cp, sp = rr * np.cos(phi), rr * np.sin(phi)
    return (np.float32(cx + R * 1.01 * w0 + cp * t0 + sp * b0), np.float32(cy + R * 1.01 * w1 + cp * t1 + sp * b1),
            np.float32(cz + R * 1.01 * w2 + cp * t2 + sp * b2))


disk_origin = _jit(_disk_origin)


# --- the objects the scene's lights become (setup in numpy; batches of the functions above)


SAMPLE, PDF, EVAL = 0, 1, 2      # the modes of the batches below


def _sun_rows(s, cos_max, om, delta, L, w, u, mode, pdf, out):
    for i in range(len(pdf)):
        if mode == SAMPLE:
            w[i, 0], w[i, 1], w[i, 2], pdf[i] = sun_sample(s[0], s[1], s[2], cos_max, om, delta, u[i, 0], u[i, 1])
        elif mode == PDF:
            pdf[i] = sun_pdf(s[0], s[1], s[2], cos_max, om, delta, w[i, 0], w[i, 1], w[i, 2])
        else:
            f = np.float32(1.0) if sun_inside(s[0], s[1], s[2], cos_max, delta, w[i, 0], w[i, 1], w[i, 2]) else np.float32(0.0)
            out[i, 0], out[i, 1], out[i, 2] = L[0] * f, L[1] * f, L[2] * f


_sun_rows_k = _jit(_sun_rows)


def _env_rows(env, w, u, mode, pdf, out):
    env = borrowed(env)
    for i in range(len(pdf)):
        if mode == SAMPLE:
            w[i, 0], w[i, 1], w[i, 2], pdf[i] = env_sample(env, 0, u[i, 0], u[i, 1])
        elif mode == PDF:
            pdf[i] = env_pdf(env, 0, w[i, 0], w[i, 1], w[i, 2])
        else:
            out[i, 0], out[i, 1], out[i, 2] = env_eval(env, 0, w[i, 0], w[i, 1], w[i, 2])


_env_rows_k = _jit(_env_rows)


def _run(kernel, args, mode, w=None, u1=None, u2=None):
    """A batch of _sun_rows or _env_rows: directions w (PDF, EVAL) or uniforms u1, u2
    (SAMPLE). Returns the directions, densities and radiances (EVAL)."""
    n = len(w) if w is not None else len(u1)
    w = geo.vectors(n) if w is None else np.asfortranarray(w, np.float32)
    u = np.zeros((2, n), np.float32).T
    if u1 is not None:
        u[:, 0], u[:, 1] = u1, u2
    pdf, out = np.zeros(n), geo.vectors(n if mode == EVAL else 0)
    kernel(*args, w, u, mode, pdf, out)
    return w, pdf, out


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
        return float(max(geo.luminance(self.E), 0))

    def _args(self):
        return self.w, self.cos_max, self.one_minus, self.delta, self.L.astype(np.float32)

    def sample(self, u1, u2):
        return _run(_sun_rows_k, self._args(), SAMPLE, u1=u1, u2=u2)[:2]

    def pdf(self, w):
        return _run(_sun_rows_k, self._args(), PDF, w)[1]

    def eval(self, w):
        return _run(_sun_rows_k, self._args(), EVAL, w)[2]


class Environment:
    """Radiance color x strength x image(w) (see the module docstring); `rotation` R maps
    world directions into the image's frame."""

    def __init__(self, color, strength, image=None, rotation=None):
        self.scale = np.asarray(color, np.float64) * float(strength)
        self.R = None if rotation is None else np.asarray(rotation, np.float64)
        self.image = None if image is None else np.asarray(image, np.float32)
        if self.image is None:
            self._integral = 4 * np.pi * max(float(geo.luminance(self.scale)), 0)
        else:
            self._distribution()
        self.table = env_table([self])

    def _distribution(self):
        H, W = self.image.shape[:2]
        self.H, self.W = H, W
        rad = self.image.astype(np.float64) * self.scale
        self.rad = rad.astype(np.float32)
        lum = np.maximum(geo.luminance(rad), 0)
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

    def luminance_integral(self):
        return self._integral

    def eval(self, w):
        return _run(_env_rows_k, (self.table,), EVAL, w)[2]

    def pdf(self, w):
        return _run(_env_rows_k, (self.table,), PDF, w)[1]

    def sample(self, u1, u2):
        return _run(_env_rows_k, (self.table,), SAMPLE, u1=u1, u2=u2)[:2]
