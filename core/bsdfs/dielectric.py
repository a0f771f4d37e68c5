"""Rough dielectric (Cycles' Glass BSDF with roughness > 0; with `transmission_only`, the
Refraction BSDF): GGX reflection and transmission after Walter et al. 2007, sampled
through visible normals (the lobe picked with the Fresnel reflectance at the sampled h).

The geometric normal points to the outside (IOR 1), `ior` is the inside; the colour tints
both lobes (as Cycles' Glass). With the generalised half vector h = -(eta_g wg + eta_s ws)
(eta_g: index on the given side, eta_s on the sampled side; h flipped to the given side)
  reflection   f = F D G2 / (4 |wg.n||ws.n|),   pdf = F D_wg(h) / (4 wg.h)
  transmission f = (1-F) D G2 |wg.h||ws.h| eta^2 / (|wg.n||ws.n| den^2),
               pdf = (1-F) D_wg(h) eta_s^2 |ws.h| / den^2,   den = eta_g wg.h + eta_s ws.h
with eta^2 = eta_g^2 on camera paths (RADIANCE: wg looks at the camera, so this is Walter's
eta_o^2) and eta_s^2 on light paths (IMPORTANCE: the adjoint f(ws -> wg)); the sample
weight is then (eta_g / eta_s)^2 G2 / G1 in RADIANCE and G2 / G1 in IMPORTANCE mode,
the rough counterpart of the smooth glass's radiance scaling (Veach ch. 5).
The Refraction BSDF drops the reflection lobe and the (1 - F) factor (Cycles' refraction
closure has no Fresnel); where h would reflect totally the sample is lost.
Lobes are told apart by the side of the shading normal ws lies on; the geometric side
must agree or f is 0 (no light leaks through shading normals). sample() returns pdf 0 only
for lost samples (mass pdf() does not count); a sample on the wrong geometric side keeps
its density and gets weight 0. Rows with
alpha < microfacet.ALPHA_DELTA become GLASS in the material table."""
import numpy as np

from ..geometry import dot
from . import IMPORTANCE
from . import microfacet as mf


def _setup(wg, ns, ng, ior):
    side, nsf, t, b = mf.setup(wg, ns, ng)
    ior = ior.astype(np.float64)
    outside = side > 0
    eta_g = np.where(outside, 1.0, ior)
    eta_s = np.where(outside, ior, 1.0)
    return side, nsf, t, b, eta_g, eta_s


def lobe_f_pdf(wo, wi, eta_g, eta_s, a2, tonly, mode):
    """(untinted f, pdf) of the pair in the local frame of wo's side."""
    refl = wi[:, 2] > 0
    pdf_r, h_r, woh_r, ok_r = mf.reflection_pdf(wo, wi, a2)
    f_r, _ = mf.reflection_f(wo, wi, a2)
    F_r, _ = mf.fresnel_dielectric(woh_r, eta_g, eta_s)
    F_r = np.where(tonly, 0.0, F_r)
    pdf_t, base_t, F_t, ok_t = mf.refraction_terms(wo, wi, eta_g, eta_s, a2)
    T = np.where(tonly, 1.0, 1.0 - F_t)
    eta2 = eta_s * eta_s if mode == IMPORTANCE else eta_g * eta_g
    f = np.where(refl, F_r * f_r, T * base_t * eta2)
    pdf = np.where(refl, F_r * pdf_r, T * pdf_t)
    return f, pdf


def lobe_sample(wo, eta_g, eta_s, alpha, tonly, u):
    """Sampled local direction (VNDF h, then Fresnel choice between mirror and refraction
    about h); ok False where a Refraction BSDF's h reflects totally."""
    h = mf.sample_vndf(wo, alpha, u[:, 0], u[:, 1])
    woh = dot(wo, h)
    F, _ = mf.fresnel_dielectric(woh, eta_g, eta_s)
    refl = (u[:, 2] < F) & ~tonly
    wi_t, ok_t = mf.refract_local(wo, h, eta_g / eta_s)
    wi = np.where(refl[:, None], mf.reflect_local(wo, h), wi_t)
    # a microfacet sample that ends on the other side of the shading normal than its lobe
    # belongs to (rough surfaces do that) is lost: pdf() counts it for the other lobe
    return wi, np.where(refl, wi[:, 2] > 0, ok_t & (wi[:, 2] < 0))


def _geo_ok(wg, ws, ng, side, wi):
    g = dot(ws, ng) * side
    return np.where(wi[:, 2] > 0, g > 0, g < 0) & (dot(wg, ng) * side > 0)


def sample(wg, ns, ng, m, u, mode):
    side, nsf, t, b, eta_g, eta_s = _setup(wg, ns, ng, m.ior)
    wo = mf.to_local(wg, t, b, nsf)
    wo_ok = wo[:, 2] > 0
    wo[:, 2] = np.maximum(wo[:, 2], 1e-9)
    alpha = m.alpha.astype(np.float64)
    tonly = m.transmission_only.astype(bool)
    wi, ok = lobe_sample(wo, eta_g, eta_s, alpha, tonly, u)
    ws = mf.to_world(wi, t, b, nsf)
    f, pdf = lobe_f_pdf(wo, wi, eta_g, eta_s, alpha * alpha, tonly, mode)
    ok &= wo_ok & (pdf > 0)
    # the wrong geometric side (shading normals) carries no light but keeps its density
    w = np.where(ok & _geo_ok(wg, ws, ng, side, wi), f * np.abs(wi[:, 2]) / np.where(ok, pdf, 1), 0.0)
    return ws, (m.color * w[:, None]).astype(np.float32), np.where(ok, pdf, 0.0), np.zeros(len(wg), bool)


def _f_pdf(wg, ws, ns, ng, m, mode):
    side, nsf, t, b, eta_g, eta_s = _setup(wg, ns, ng, m.ior)
    wo, wi = mf.to_local(wg, t, b, nsf), mf.to_local(ws, t, b, nsf)
    f, pdf = lobe_f_pdf(wo, wi, eta_g, eta_s, m.alpha.astype(np.float64) ** 2, m.transmission_only.astype(bool), mode)
    f = f * _geo_ok(wg, ws, ng, side, wi)
    return (m.color * f[:, None]).astype(np.float32), pdf


def evaluate(wg, ws, ns, ng, m, mode):
    return _f_pdf(wg, ws, ns, ng, m, mode)[0]


def pdf(wg, ws, ns, ng, m):
    return _f_pdf(wg, ws, ns, ng, m, IMPORTANCE)[1]


def eval_pdf(wg, ws, ns, ng, m, mode):
    f, fwd = _f_pdf(wg, ws, ns, ng, m, mode)
    return f, fwd, pdf(ws, wg, ns, ng, m)
