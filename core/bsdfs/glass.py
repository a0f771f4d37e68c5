"""Smooth dielectric: Fresnel-weighted choice between mirror reflection and refraction.

The geometric normal points to the outside (IOR 1); `ior` is the inside. The RGB colour
tints both lobes, as Cycles' Glass BSDF does. On camera paths (RADIANCE) refraction scales
radiance by (eta_given / eta_sampled)^2; importance is not scaled (Veach, ch. 5).
With `transmission_only` (Cycles' Refraction BSDF at roughness 0) it always refracts, with
no Fresnel factor; under total internal reflection the sample is lost. Delta: the density
is the pseudo-density P (eta_sampled / eta_given) / |wg.n| of the lobe (core.bsdfs)."""
from ..kernels import njit
from . import IMPORTANCE
from .microfacet import fresnel
from .vec import dot, f32, reflect, scale


@njit
def _setup(ior, wg, ns, ng):
    """side, shading normal on wg's side, index on the given side, on the other, wg.n."""
    outside = dot(wg, ng) >= 0
    side = 1.0 if outside else -1.0
    n = scale(ns, side)
    return side, n, (1.0 if outside else ior), (ior if outside else 1.0), dot(wg, n)


@njit
def _pseudo(prob, eta_s, eta_g, cos_g):
    return prob * (eta_s / eta_g) / max(abs(cos_g), 1e-8)


@njit
def sample(c, ior, tonly, wg, ns, ng, u2, mode):
    """(ws, weight RGB, pseudo-density)."""
    side, n, eta_g, eta_o, cos_g = _setup(ior, wg, ns, ng)
    F, cos_t = fresnel(cos_g, eta_g, eta_o)
    tir_lost = tonly and F >= 1.0
    if tonly:
        F = 0.0
    refl = u2 < F
    eta = eta_g / eta_o
    if refl:
        ws = reflect(wg, n)
    else:
        k = eta * cos_g - cos_t
        ws = (n[0] * k - eta * wg[0], n[1] * k - eta * wg[1], n[2] * k - eta * wg[2])
    ws = f32(ws)
    geo = dot(ws, ng) * side
    ok = (geo > 0 if refl else geo < 0) and cos_g > 0 and not tir_lost
    s = 1.0 if (mode == IMPORTANCE or refl) else eta * eta
    pdf = _pseudo(F if refl else 1.0 - F, eta_g if refl else eta_o, eta_g, cos_g)
    return ws, scale(c, s if ok else 0.0), pdf


@njit
def pdf(ior, tonly, wg, ws, ns, ng):
    side, n, eta_g, eta_o, cos_g = _setup(ior, wg, ns, ng)
    F, _ = fresnel(abs(cos_g), eta_g, eta_o)
    if tonly:
        F = 0.0
    refl = dot(ws, ng) * side > 0
    return _pseudo(F if refl else 1.0 - F, eta_g if refl else eta_o, eta_g, cos_g)
