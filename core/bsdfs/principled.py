"""Principled BSDF as Cycles layers it in Blender >= 4.0 (what the add-on maps Blender's
Principled BSDF onto): a dielectric specular layer over a diffuse base, blended to a rough
conductor by metallic m and to rough glass by transmission t. With base colour c, view
direction v (towards the camera: wg on camera paths, ws on light paths) and alpha, IOR:
  f = (1-m)(1-t) [ B(v) c / pi  +  K_s(v) F_s(wg.h) D G2 / (4 |wg.n||ws.n|) ]
    + m  K_m(v) Schlick(c, wg.h) D G2 / (4 |wg.n||ws.n|)                 (rough conductor)
    + (1-m) t  c  f_dielectric(alpha, IOR)                                  (rough glass)
F_s is the dielectric Fresnel of the specular layer's IOR eta: Blender's Specular IOR
Level 0.5 (`specular` 1) is the IOR itself, otherwise F0 = F0(IOR) * specular and eta the
IOR of that F0 (0: no specular layer). Layering (Cycles' closure_layering_weight): the base
keeps B(v) = 1 - A_s(v), A_s the specular layer's directional albedo from the tables of
core.bsdfs.albedo. Multiscatter GGX (`multiscatter`, Blender's default): K_s, K_m are the
energy factors 1 + Fms (1 - E(v)) / E(v) (per channel for the metal), and A_s carries the
same darkening, as in Cycles; plain GGX: K = 1. The factors depend on the view direction
only, as Cycles' do, so f is not reciprocal: light paths evaluate the adjoint f(ws, wg)
(the factors at ws), and the albedo is <= 1 for every view direction (not for every light
direction). Emission is the material's, not the BSDF's. Unlike Cycles, the glass lobe's
reflection is tinted, it has no energy compensation, and there is no sheen, coat,
subsurface or anisotropy.

Rows `principled_v1` follow Blender < 4.0 (Cycles' Principled v1, see _At._v1): not
layered, f = (1-m)(1-t) c / pi Disney(wg, ws) + (1 - (1-m) t) F_1(wg.h) D G1 G1 / (4 ..)
+ glass, with F_1 = mix(F0, 1, the real Fresnel of the IOR of 0.04 specular remapped to
[0, 1]), F0 = 0.04 specular (1-m) + c m; reciprocal, and its albedo exceeds 1 towards
grazing (1.28 white at 85 degrees, roughness 0), as Cycles 3.x's does.

Lobes diffuse D, specular S, metal M, glass T are picked with probabilities proportional
to (1-m)(1-t) B(wg) mean(c), (1-m)(1-t) A_s(wg), m max(mean Schlick(c, wg.n), 1e-3),
(1-m) t mean(c) (zero only where that lobe's f is zero); the density of a non-delta sample
is the mixture sum_l P_l pdf_l so MIS sees the whole material. With alpha below
microfacet.ALPHA_DELTA the S, M and T lobes are delta (mirror, smooth glass) and D stays
non-delta: the delta samples carry the pseudo-density sum over the delta lobes on ws's side
(reflection: (P_S + P_M + P_T F) / |wg.n|; refraction: P_T (1-F) (eta_s/eta_g) / |wg.n|)."""
import numpy as np

from ..geometry import dot, stack3
from ..sampling import cosine_hemisphere
from . import IMPORTANCE, RADIANCE
from . import albedo
from . import dielectric
from . import microfacet as mf

INV_PI = 1.0 / np.pi


def layer_eta(ior, spec):
    """IOR of the specular layer and its F0 (Blender's Specular IOR Level, `spec` = 2 x
    level): the IOR itself at spec 1, else the IOR whose F0 is spec x F0(IOR)."""
    f0 = np.minimum(albedo.F0_from_ior(ior) * spec, 1.0)
    eta = albedo.ior_from_F0(f0)
    eta = np.where(spec == 1.0, ior, np.where(ior < 1.0, 1.0 / eta, eta))
    return eta, f0


class _At:
    """Everything about the rows that depends on wg only."""

    def __init__(self, wg, ns, ng, m):
        self.side, self.nsf, self.t, self.b = mf.setup(wg, ns, ng)
        ior = m.ior.astype(np.float64)
        outside = self.side > 0
        self.eta_g = np.where(outside, 1.0, ior)
        self.eta_s = np.where(outside, ior, 1.0)
        self.wo = mf.to_local(wg, self.t, self.b, self.nsf)
        self.wo_ok = self.wo[:, 2] > 0
        self.wo[:, 2] = np.maximum(self.wo[:, 2], 1e-9)
        self.smooth = m.alpha >= mf.ALPHA_DELTA               # rough lobes (not delta)
        self.rough = np.sqrt(m.alpha.astype(np.float64))      # the tables' roughness
        self.alpha = np.maximum(m.alpha.astype(np.float64), mf.ALPHA_DELTA)
        self.a2 = self.alpha ** 2
        met = m.metallic.astype(np.float64)
        tr = m.transmission.astype(np.float64)
        self.w_b, self.w_m, self.w_t = (1 - met) * (1 - tr), met, (1 - met) * tr
        self.color = m.color.astype(np.float64)
        self.ior = ior
        self.eta_c, self.f0 = layer_eta(ior, m.specular.astype(np.float64))
        self.has_c = self.eta_c != 1.0
        F0_eta = albedo.F0_from_ior(self.eta_c)
        self.fss_c = self.f0 + (1 - self.f0) * np.clip((albedo.fresnel_Fss(self.eta_c) - F0_eta)
                                                        / np.maximum(1 - F0_eta, 1e-9), 0.0, 1.0)
        self.ms = m.multiscatter.astype(bool)
        # specular weight and F0 (RGB; column-major like the vector batches)
        self.w_s, self.f0c = self.w_b, np.asfortranarray(np.repeat(self.f0[:, None], 3, 1))
        self.v1 = m.principled_v1.astype(bool)
        if self.v1.any():
            self._v1(m, met)
        cz = self.wo[:, 2]
        self.base_o, self.kc_o, self.km_o, a_c = self.view(cz)
        cmean = self.color.mean(1)
        # lobe energies (N, 4), column-major like the vector batches (P is read by column)
        e = np.stack([self.w_b * self.base_o * cmean, self.w_s * np.maximum(a_c, 1e-3) * self.has_c,
                      self.w_m * np.maximum(mf.schlick(self.color, cz).mean(1), 1e-3), self.w_t * cmean]).T
        tot = e.sum(1, keepdims=True)
        self.P = np.where(tot > 0, e / np.where(tot > 0, tot, 1), 0.0)

    def _v1(self, m, met):
        """Blender < 4.0 (Cycles' Principled v1) in rows v1: no layering, a Disney diffuse
        base, one specular lobe of weight 1 - (1-m) t for the coat and the metal with F0
        0.04 specular (1 - m) + c m (RGB) remapped on the real Fresnel of the IOR of
        0.04 specular, separable Smith G1 G1, no energy compensation."""
        v1 = self.v1
        f0 = np.minimum(0.04 * m.specular.astype(np.float64), 1.0)
        eta = albedo.ior_from_F0(f0)
        self.eta_c, self.f0 = np.where(v1, eta, self.eta_c), np.where(v1, f0, self.f0)
        self.has_c = np.where(v1, (f0 > 0) | (met > 0), self.has_c)
        self.f0c = np.where(v1[:, None], f0[:, None] * (1 - met[:, None]) + self.color * met[:, None], self.f0c)
        self.w_s = np.where(v1, 1.0 - self.w_t, self.w_b)
        self.w_m = np.where(v1, 0.0, self.w_m)
        self.ms = self.ms & ~v1

    def view(self, mu):
        """At view cosine mu: the base's weight B, the specular and metal energy factors
        K_s (n,) and K_m (n, 3), and the specular layer's albedo A_s."""
        mu = np.clip(mu, 0.0, 1.0)
        k_c = dark = k_m = 1.0            # plain GGX (and v1): no energy factors
        if self.ms.any():
            k_c, dark = albedo.ms_scale(self.rough, mu, self.fss_c)
            k_c, dark = np.where(self.ms, k_c, 1.0), np.where(self.ms, dark, 1.0)
            if (self.w_m > 0).any():
                k_m = albedo.metal_scale(self.color, self.rough, mu, self.ms)
        f0 = self.f0c.mean(1)
        a_c = dark * (f0 + (1 - f0) * albedo.dielectric_S(self.rough, mu, self.eta_c)) * self.has_c
        base = np.where(self.v1, 1.0, np.clip(1.0 - a_c, 0.0, 1.0))   # v1: not layered
        return base, k_c, k_m, a_c

    def coat(self, cos):
        """Fresnel (n, 3) of the specular lobe: Cycles' F0-remapped real Fresnel of eta_c."""
        F, _ = mf.fresnel_dielectric(np.abs(cos), np.ones_like(self.eta_c), self.eta_c)
        F0_eta = albedo.F0_from_ior(self.eta_c)
        s = np.clip((F - F0_eta) / np.maximum(1 - F0_eta, 1e-9), 0.0, 1.0)
        return (self.f0c + (1 - self.f0c) * s[:, None]) * self.has_c[:, None]


def disney_diffuse(cos_o, cos_i, cos_oi, rough):
    """Cycles' Principled v1 diffuse over c / pi: (1 - FV/2)(1 - FL/2) + retro-reflection
    R (FL + FV + FL FV (R - 1)), R = roughness (1 + wo.wi), F = (1 - cos)^5. Symmetric."""
    fo = (1.0 - np.clip(cos_o, 0.0, 1.0)) ** 5
    fi = (1.0 - np.clip(cos_i, 0.0, 1.0)) ** 5
    rr = rough * (cos_oi + 1.0)
    return (1 - 0.5 * fo) * (1 - 0.5 * fi) + rr * (fo + fi + fo * fi * (rr - 1.0))


def _smooth_f_pdf(a: _At, wi, mode):
    """Non-delta f (n, 3) and the mixture density of local direction wi."""
    wo = a.wo
    refl = wi[:, 2] > 0
    base, k_c, k_m, _ = (a.base_o, a.kc_o, a.km_o, None) if mode != IMPORTANCE else a.view(wi[:, 2])
    if a.v1.any():
        base = np.where(a.v1, disney_diffuse(wo[:, 2], wi[:, 2], dot(wo, wi), a.rough), base)
    f = a.color * (a.w_b * base * INV_PI * refl)[:, None]
    pdf = a.P[:, 0] * np.maximum(wi[:, 2], 0) * INV_PI
    r_pdf, _, woh, _ = mf.reflection_pdf(wo, wi, a.a2)
    r_f, _ = mf.reflection_f(wo, wi, a.a2, a.v1)
    f_sm = (a.w_s * k_c * r_f)[:, None] * a.coat(woh) + (a.w_m * r_f)[:, None] * k_m * mf.schlick(a.color, woh)
    f_t, pdf_t = dielectric.lobe_f_pdf(wo, wi, a.eta_g, a.eta_s, a.a2, np.zeros(len(wo), bool), mode)
    f_sm = f_sm + a.color * (a.w_t * f_t)[:, None]
    pdf_sm = (a.P[:, 1] + a.P[:, 2]) * r_pdf + a.P[:, 3] * pdf_t
    f = f + np.where(a.smooth[:, None], f_sm, 0.0)
    pdf = pdf + np.where(a.smooth, pdf_sm, 0.0)
    return f, pdf


def _delta_pdf(a: _At, wi):
    cz = a.wo[:, 2]
    F, _ = mf.fresnel_dielectric(cz, a.eta_g, a.eta_s)
    r = (a.P[:, 1] + a.P[:, 2] + a.P[:, 3] * F) / cz
    t = a.P[:, 3] * (1 - F) * (a.eta_s / a.eta_g) / cz
    return np.where(a.smooth, 0.0, np.where(wi[:, 2] > 0, r, t)), F


def _geo_ok(wg, ws, ng, side, wi):
    g = dot(ws, ng) * side
    return np.where(wi[:, 2] > 0, g > 0, g < 0) & (dot(wg, ng) * side > 0)


def sample(wg, ns, ng, m, u, mode):
    a = _At(wg, ns, ng, m)
    wo, n = a.wo, len(wg)
    u2 = u[:, 2].astype(np.float64)
    cdf = np.cumsum(a.P, 1)
    lobe = np.minimum((u2[:, None] >= cdf[:, :3]).sum(1), 3)
    lo = np.where(lobe > 0, cdf[np.arange(n), np.maximum(lobe - 1, 0)], 0.0)
    pl = a.P[np.arange(n), lobe]
    u_re = np.clip((u2 - lo) / np.where(pl > 0, pl, 1), 0.0, 1.0 - 1e-7)

    wi_d = cosine_hemisphere(u[:, 0], u[:, 1]).astype(np.float64)
    wi_r = mf.reflect_local(wo, mf.sample_vndf(wo, a.alpha, u[:, 0], u[:, 1]))
    wi_t, ok_t = dielectric.lobe_sample(wo, a.eta_g, a.eta_s, a.alpha, np.zeros(n, bool),
                                        stack3(u[:, 0], u[:, 1], u_re, np.float64))
    # delta directions: mirror about n, and Snell refraction
    F_n, cos_t = mf.fresnel_dielectric(wo[:, 2], a.eta_g, a.eta_s)
    eta = a.eta_g / a.eta_s
    wi_m = wo * np.array([-1.0, -1.0, 1.0])
    wi_n = stack3(-eta * wo[:, 0], -eta * wo[:, 1], -cos_t, np.float64)
    t_refl = u_re < F_n
    wi_dt = np.where(t_refl[:, None], wi_m, wi_n)
    sm = a.smooth[:, None]
    wi = np.where((lobe == 0)[:, None], wi_d,
                  np.where((lobe < 3)[:, None], np.where(sm, wi_r, wi_m), np.where(sm, wi_t, wi_dt)))
    ws = mf.to_world(wi, a.t, a.b, a.nsf)
    is_delta = ~a.smooth & (lobe > 0)

    f, pdf_s = _smooth_f_pdf(a, wi, mode)
    w_s = f * np.abs(wi[:, 2:3]) / np.where(pdf_s > 0, pdf_s, 1)[:, None]
    pdf_d, _ = _delta_pdf(a, wi)
    inv = 1.0 / np.where(pl > 0, pl, 1)
    scale_t = np.where(t_refl, 1.0, 1.0 if mode == IMPORTANCE else eta * eta)
    w_d = np.where((lobe == 1)[:, None], (a.w_s * a.kc_o * inv)[:, None] * a.coat(wo[:, 2]),
                   np.where((lobe == 2)[:, None], (a.w_m * inv)[:, None] * a.km_o * mf.schlick(a.color, wo[:, 2]),
                            a.color * (a.w_t * scale_t * inv)[:, None]))
    pdf = np.where(is_delta, pdf_d, pdf_s)
    weight = np.where(is_delta[:, None], w_d, w_s)
    # lost: a refraction that reflects totally or ends above n, a reflection that ends below
    ok = a.wo_ok & (pdf > 0) & (pl > 0) & ~((lobe == 3) & a.smooth & ~ok_t)
    ok &= ~((lobe == 1) | (lobe == 2)) | ~a.smooth | (wi[:, 2] > 0)
    lit = ok & _geo_ok(wg, ws, ng, a.side, wi)  # the wrong geometric side keeps its density
    return ws, np.where(lit[:, None], weight, 0.0).astype(np.float32), np.where(ok, pdf, 0.0), is_delta


def _f_pdf(wg, ws, ns, ng, m, mode):
    a = _At(wg, ns, ng, m)
    wi = mf.to_local(ws, a.t, a.b, a.nsf)
    f, pdf = _smooth_f_pdf(a, wi, mode)
    f = f * (_geo_ok(wg, ws, ng, a.side, wi) & a.wo_ok)[:, None]
    return f.astype(np.float32), np.where(a.wo_ok, pdf, 0.0), a, wi


def evaluate(wg, ws, ns, ng, m, mode):
    return _f_pdf(wg, ws, ns, ng, m, mode)[0]


def pdf(wg, ws, ns, ng, m, delta):
    # densities do not depend on the mode; RADIANCE reads the energy factors at wg only
    _, p, a, wi = _f_pdf(wg, ws, ns, ng, m, RADIANCE)
    pd, _ = _delta_pdf(a, wi)
    return np.where(delta, np.where(a.wo_ok, pd, 0.0), p)


def eval_pdf(wg, ws, ns, ng, m, mode):
    f, fwd, _, _ = _f_pdf(wg, ws, ns, ng, m, mode)
    rev = _f_pdf(ws, wg, ns, ng, m, RADIANCE)[1]
    return f, fwd, rev
