"""Ideal mirror about the shading normal, scaled by an RGB reflectance: the colour itself
(Cycles' sharp Glossy), or with `metallic` > 0 (a smooth Principled metal) the Schlick
tint c + (1 - c)(1 - cos)^5 (Cycles' F82 with a white tint). Delta: its density is the
pseudo-density 1 / |wg.n| (core.bsdfs)."""
from ..kernels import njit
from .microfacet import schlick
from .vec import dot, f32, reflect, scale


@njit
def pseudo(cos_g):
    return 1.0 / max(abs(cos_g), 1e-8)


@njit
def sample(c, metallic, wg, ns, ng):
    """(ws, weight RGB, pseudo-density)."""
    side = 1.0 if dot(wg, ng) >= 0 else -1.0
    n = scale(ns, side)
    cos_g = dot(wg, n)
    ws = f32(reflect(wg, n))
    ok = dot(ws, ng) * side > 0 and cos_g > 0
    if metallic > 0:
        c = schlick(c, cos_g)
    return ws, scale(c, 1.0 if ok else 0.0), pseudo(cos_g)


@njit
def pdf(wg, ns):
    return pseudo(dot(wg, ns))
