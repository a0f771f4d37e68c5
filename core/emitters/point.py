"""Point and spot lights.

A point light has a delta position and an isotropic radiant intensity I (W/sr): power
4 pi I, never hit by a ray, its positional density 1 (a delta: selection alone). Light
paths leave it uniformly over the sphere of directions, pdf 1 / (4 pi).

A spot (a point light, or a sphere light, with an axis a) multiplies its emission by
Cycles' mask m(d) = smoothstep((cos - cos_half) k), cos = d . a, k = 1 / ((1 - cos_half)
blend), smoothstep(x) = x² (3 - 2x) for x clamped to [0, 1]; blend 0 makes it a step at
cos_half (k infinite), and m = 0 outside the cone. The mask does not concentrate power:
inside the blend-free core a spot is the point light of the same intensity; its power is
4 pi I times the mask's mean over the sphere (`mask_fraction`). A point spot's light paths
leave uniformly inside its cone, pdf 1 / (2 pi (1 - cos_half)), carrying the mask in the
emitted value.

Scalar functions (compiled), a light's cos_o (NO_SPOT: no spot), spot_k and unit axis a
(float64), as the LightTable holds them:
    spot_mask(cos_o, k, ax, ay, az, dx, dy, dz) -> float64 mask (1 for a light without a spot)
    point_direction(cos_o, ax, ay, az, u1, u2) -> (dx, dy, dz) float32 emission direction
    point_pdf_dir(cos_o, ax, ay, az, dx, dy, dz) -> float64 solid-angle density of it
"""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from .warps import cone_about, uniform_sphere

NO_SPOT = -2.0      # cos_o of a light without a spot


def _spot_mask(cos_o, k, ax, ay, az, dx, dy, dz):
    if cos_o < -1.5:
        return 1.0
    c = np.float64(dx) * ax + np.float64(dy) * ay + np.float64(dz) * az
    if not c > cos_o:
        return 0.0
    if np.isinf(k):          # no blend: a step
        return 1.0
    x = min(max((c - cos_o) * k, 0.0), 1.0)
    return x * x * (3 - 2 * x)


spot_mask = _jit(_spot_mask)


def _point_direction(cos_o, ax, ay, az, u1, u2):
    if cos_o < -1.5:
        return uniform_sphere(u1, u2)
    # spots emit only inside their cone: sample it uniformly
    return cone_about(ax, ay, az, cos_o, u1, u2)


point_direction = _jit(_point_direction)


def _point_pdf_dir(cos_o, ax, ay, az, dx, dy, dz):
    if cos_o < -1.5:
        return 1 / (4 * np.pi)
    c = np.float64(dx) * ax + np.float64(dy) * ay + np.float64(dz) * az
    return 1.0 / (2 * np.pi * max(1 - cos_o, 1e-300)) if c >= cos_o else 0.0


point_pdf_dir = _jit(_point_pdf_dir)


# --- setup (numpy, once per scene)


def spot_params(light):
    """(unit axis, cos of the half angle, k) of a scene SpotLight."""
    d = np.asarray(light.direction, np.float64)
    cos_o = float(np.cos(0.5 * float(light.spot_size)))
    width = (1 - cos_o) * float(light.spot_blend)
    k = 1.0 / width if width > 0 else np.inf
    return d / np.linalg.norm(d), cos_o, k


def mask_fraction(cos_o, k):
    """(1 / 4 pi) x integral of the spot mask over the sphere: the power a mask keeps."""
    c = np.linspace(cos_o, 1.0, 4097)
    x = np.clip((c - cos_o) * (k if np.isfinite(k) else 1.0), 0, 1)
    x = x if np.isfinite(k) else (c > cos_o).astype(float)
    m = x * x * (3 - 2 * x)
    return 0.5 * float(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(c)))
