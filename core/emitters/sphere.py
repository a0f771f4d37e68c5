"""Sphere lights (Blender's point and spot lights with a radius): uniform outward radiance,
hit analytically (the Embree scene holds triangles only, and a tessellation would not match
the cone sampling: the sphere is exact both ways).

Next-event estimation samples the cone the sphere subtends from the shading point
(uniform in solid angle, pdf 1 / (2 pi (1 - cos theta_max))); MIS sees it as the area
density pdf_w |cos theta_y| / d² at the sampled point, the same number a camera path that
hits that point computes. Light paths start at a uniform point of the sphere (1 / (4 pi r²))
with cosine emission."""
from __future__ import annotations

import numpy as np

from ..geometry import dot, stack3, to_world


def _one_minus_cos_max(d2, r2):
    """1 - cos(theta_max) of the cone, without cancellation (sin² / (1 + cos))."""
    s2 = np.clip(r2 / d2, 0, 1)
    return s2 / (1 + np.sqrt(1 - s2))


def cone_pdf(x, c, r):
    """Solid-angle density of the cone sampling from points x (0 inside the sphere)."""
    v = c.astype(np.float64) - x.astype(np.float64)
    d2 = dot(v, v)
    r2 = np.asarray(r, np.float64) ** 2
    out = d2 > r2
    om = _one_minus_cos_max(np.where(out, d2, 1), np.where(out, r2, 0))
    return np.where(out & (om > 0), 1.0 / (2 * np.pi * np.maximum(om, 1e-300)), 0.0)


def sample_cone(x, c, r, u1, u2):
    """Points y on the spheres (centres c, radii r) seen from x, uniform in the subtended
    cone. Returns y, the outward normal, and the solid-angle density (0 inside)."""
    x = x.astype(np.float64)
    c = c.astype(np.float64)
    r = np.asarray(r, np.float64)
    v = c - x
    d2 = dot(v, v)
    out = d2 > r * r
    dc = np.sqrt(np.maximum(d2, 1e-300))
    axis = v / dc[:, None]
    om = _one_minus_cos_max(np.where(out, d2, 1), np.where(out, r * r, 0))
    one_minus = u1.astype(np.float64) * om
    cos_t = 1 - one_minus
    sin2 = np.maximum(0, one_minus * (2 - one_minus))
    phi = 2 * np.pi * u2.astype(np.float64)
    local = stack3(np.sqrt(sin2) * np.cos(phi), np.sqrt(sin2) * np.sin(phi), cos_t, np.float64)
    w = to_world(local, axis)
    # distance to the near intersection of the ray x + t w with the sphere
    disc = np.maximum(0, r * r - d2 * sin2)
    t = dc * cos_t - np.sqrt(disc)
    y = x + t[:, None] * w
    n = (y - c) / np.where(r > 0, r, 1)[:, None]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    y = c + r[:, None] * n         # exactly on the sphere
    pdf = np.where(out & (om > 0), 1.0 / (2 * np.pi * np.maximum(om, 1e-300)), 0.0)
    return y.astype(np.float32), n.astype(np.float32), pdf


def intersect(o, d, c, r, tmin):
    """Nearest t > tmin of rays (o, d unit) with one sphere (c (3,), r); inf on a miss."""
    oc = o.astype(np.float64) - c
    dd = d.astype(np.float64)
    b = dot(oc, dd)
    cc = dot(oc, oc) - r * r
    disc = b * b - cc
    ok = disc >= 0
    sq = np.sqrt(np.where(ok, disc, 0))
    t0, t1 = -b - sq, -b + sq
    t = np.where(t0 > tmin, t0, np.where(t1 > tmin, t1, np.inf))
    return np.where(ok, t, np.inf)
