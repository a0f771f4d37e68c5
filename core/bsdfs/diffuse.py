"""Lambertian reflection, two-sided: f = color / pi on the side the given direction is on.

Sampled cosine-weighted about the shading normal on that side (density cos / pi); the
weight f |cos| / pdf is the colour, or 0 for a sample below the geometric surface or when
wg is below the shading normal. Scalar compiled code over one point (core.bsdfs.vec)."""
import math

from ..kernels import njit
from .vec import dot, f32, scale, side_frame, to_world

INV_PI = 1.0 / math.pi


@njit
def sample(c, wg, ns, ng, u0, u1):
    """(ws, weight RGB, pdf) for colour c (RGB tuple)."""
    side, n, t, b = side_frame(wg, ns, ng)
    r = math.sqrt(u0)
    phi = 2.0 * math.pi * u1
    cos_s = math.sqrt(max(0.0, 1.0 - u0))
    ws = f32(to_world((r * math.cos(phi), r * math.sin(phi), cos_s), t, b, n))
    ok = dot(ws, ng) * side > 0 and dot(wg, n) > 0 and cos_s > 0
    return ws, scale(c, 1.0 if ok else 0.0), cos_s * INV_PI


@njit
def pdf(wg, ws, ns, ng):
    side = 1.0 if dot(wg, ng) >= 0 else -1.0
    return max(dot(ws, ns) * side, 0.0) * INV_PI


@njit
def eval_pdf(c, wg, ws, ns, ng):
    """(f RGB, pdf(wg -> ws), pdf(ws -> wg))."""
    side = 1.0 if dot(wg, ng) >= 0 else -1.0
    cos_g = dot(wg, ns) * side
    cos_s = dot(ws, ns) * side
    ok = dot(ws, ng) * side > 0 and cos_g > 0 and cos_s > 0
    # the reverse density flips to ws's side; where that differs from wg's, f is 0 anyway
    return scale(c, INV_PI if ok else 0.0), max(cos_s, 0.0) * INV_PI, max(cos_g, 0.0) * INV_PI
