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
alpha < microfacet.ALPHA_DELTA become GLASS in the material table. Scalar compiled code
over one point; lobe_f_pdf and lobe_sample serve the Principled BSDF's glass lobe too."""

from ..kernels import njit
from . import IMPORTANCE
from . import microfacet as mf
from .vec import dot, f32, runtime, scale, side_frame, to_local, to_world


@njit
def _setup(ior, wg, ns, ng):
    side, n, t, b = side_frame(wg, ns, ng)
    return side, n, t, b, (1.0 if side > 0 else ior), (ior if side > 0 else 1.0)


@njit
def lobe_f_pdf(wo, wi, eta_g, eta_s, a2, tonly, mode):
    """(untinted f, pdf) of the pair in the local frame of wo's side."""
    if wi[2] > 0:
        pdf_r, f_r, woh = mf.reflection(wo, wi, a2, runtime(False))
        F = 0.0 if tonly else mf.fresnel(woh, eta_g, eta_s)[0]
        return F * f_r, F * pdf_r
    pdf_t, base_t, F_t = mf.refraction_terms(wo, wi, eta_g, eta_s, a2)
    T = 1.0 if tonly else 1.0 - F_t
    eta2 = eta_s * eta_s if mode == IMPORTANCE else eta_g * eta_g
    return T * base_t * eta2, T * pdf_t


@njit
def lobe_sample(wo, eta_g, eta_s, alpha, tonly, u0, u1, u2):
    """Sampled local direction (VNDF h, then Fresnel choice between mirror and refraction
    about h); ok False where a Refraction BSDF's h reflects totally."""
    h = mf.vndf_sample(wo, alpha, u0, u1)
    F, _ = mf.fresnel(dot(wo, h), eta_g, eta_s)
    # a microfacet sample that ends on the other side of the shading normal than its lobe
    # belongs to (rough surfaces do that) is lost: pdf() counts it for the other lobe
    if u2 < F and not tonly:
        wi = mf.reflect_h(wo, h)
        return wi, wi[2] > 0
    wi, ok = mf.refract_h(wo, h, eta_g / eta_s)
    return wi, ok and wi[2] < 0


@njit
def geo_ok(wg, ws, ng, side, wi_z):
    """ws on the geometric side its lobe (the side of wi_z) says, and wg above ng."""
    g = dot(ws, ng) * side
    return (g > 0 if wi_z > 0 else g < 0) and dot(wg, ng) * side > 0


@njit
def sample(c, ior, alpha, tonly, wg, ns, ng, u0, u1, u2, mode):
    """(ws, weight RGB, pdf)."""
    side, n, t, b, eta_g, eta_s = _setup(ior, wg, ns, ng)
    wo = to_local(wg, t, b, n)
    wo_ok = wo[2] > 0
    wo = (wo[0], wo[1], max(wo[2], 1e-9))
    wi, ok = lobe_sample(wo, eta_g, eta_s, alpha, tonly, u0, u1, u2)
    ws = f32(to_world(wi, t, b, n))
    f, pdf = lobe_f_pdf(wo, wi, eta_g, eta_s, alpha * alpha, tonly, mode)
    ok = ok and wo_ok and pdf > 0
    # the wrong geometric side (shading normals) carries no light but keeps its density
    w = f * abs(wi[2]) / pdf if ok and geo_ok(wg, ws, ng, side, wi[2]) else 0.0
    return ws, scale(c, w), (pdf if ok else 0.0)


@njit
def f_pdf(ior, alpha, tonly, wg, ws, ns, ng, mode):
    """Untinted f and the density of ws given wg."""
    side, n, t, b, eta_g, eta_s = _setup(ior, wg, ns, ng)
    wi = to_local(ws, t, b, n)
    f, pdf = lobe_f_pdf(to_local(wg, t, b, n), wi, eta_g, eta_s, alpha * alpha, tonly, mode)
    return (f if geo_ok(wg, ws, ng, side, wi[2]) else 0.0), pdf


@njit
def eval_pdf(c, ior, alpha, tonly, wg, ws, ns, ng, mode):
    """(f RGB, pdf(wg -> ws), pdf(ws -> wg))."""
    f, fwd = f_pdf(ior, alpha, tonly, wg, ws, ns, ng, mode)
    return scale(c, f), fwd, f_pdf(ior, alpha, tonly, ws, wg, ns, ng, runtime(IMPORTANCE))[1]
