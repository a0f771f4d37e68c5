"""Principled BSDF as Cycles layers it in Blender >= 4.0 (what the add-on maps Blender's
Principled BSDF onto): a dielectric specular layer over a diffuse base, blended to a rough
conductor by metallic m and to rough glass by transmission t. With base colour c, view
direction v (towards the camera: wg on camera paths, ws on light paths) and alpha, IOR:
  f = (1-m)(1-t) [ B(v) c / pi  +  K_s(v) F_s(wg.h) D G2 / (4 |wg.n||ws.n|) ]
    + m  K_m(v) Schlick(c, wg.h) D G2 / (4 |wg.n||ws.n|)                 (rough conductor)
    + (1-m) t  g  f_dielectric(alpha, IOR)                                  (rough glass)
F_s is the dielectric Fresnel of the specular layer's IOR eta: Blender's Specular IOR
Level 0.5 (`specular` 1) is the IOR itself, otherwise F0 = F0(IOR) * specular and eta the
IOR of that F0 (0: no specular layer). The glass tint g is 1 on reflection and sqrt(c) on
refraction, as Cycles' (a solid object passes c). Layering (Cycles' closure_layering_weight): the base
keeps B(v) = 1 - A_s(v), A_s the specular layer's directional albedo from the tables of
core.bsdfs.albedo. Multiscatter GGX (`multiscatter`, Blender's default): K_s, K_m are the
energy factors 1 + Fms (1 - E(v)) / E(v) (per channel for the metal), and A_s carries the
same darkening, as in Cycles; plain GGX: K = 1. The factors depend on the view direction
only, as Cycles' do, so f is not reciprocal: light paths evaluate the adjoint f(ws, wg)
(the factors at ws), and the albedo is <= 1 for every view direction (not for every light
direction). Emission is the material's, not the BSDF's.

The coat (Blender 4's, weight w, its own GGX alpha and IOR, tint) lies over all of it:
f_coat = w K_cc(v) F(wg.h) D G2 / (4 |wg.n||ws.n|) with the real Fresnel of the coat's IOR
and Multiscatter energy factor K_cc (Cycles preserves the coat's energy whatever the main
distribution), and everything under it is multiplied by (1 - w A_coat(v)) mix(1,
tint^(1 / cos_t(v)), w), A_coat the coat's directional albedo (Cycles' layering weight)
and cos_t the view cosine refracted into the coat (Cycles' optical depth). Its alpha is at
least microfacet.ALPHA_DELTA: always a rough lobe, also over delta base lobes. Unlike
Cycles, the glass lobe has no energy compensation, and there is
no sheen, subsurface or anisotropy; the coat uses the shading normal (no Coat Normal).

Rows `principled_v1` follow Blender < 4.0 (Cycles' Principled v1, see _v1): not
layered, f = (1-m)(1-t) c / pi Disney(wg, ws) + (1 - (1-m) t) F_1(wg.h) D G1 G1 / (4 ..)
+ glass, with F_1 = mix(F0, 1, the real Fresnel of the IOR of 0.04 specular remapped to
[0, 1]), F0 = 0.04 specular (1-m) + c m; reciprocal, and its albedo exceeds 1 towards
grazing (1.28 white at 85 degrees, roughness 0), as Cycles 3.x's does.

Lobes diffuse D, specular S, metal M, glass T and coat C are picked with probabilities
proportional to U (1-m)(1-t) B(wg) mean(c), U (1-m)(1-t) A_s(wg), U m max(mean Schlick(c,
wg.n), 1e-3), U (1-m) t mean(c) and max(w A_coat(wg), 1e-3), U the mean of what the coat
leaves (zero only where that lobe's f is zero); the density of a non-delta sample
is the mixture sum_l P_l pdf_l so MIS sees the whole material. With alpha below
microfacet.ALPHA_DELTA the S, M and T lobes are delta (mirror, smooth glass) and D stays
non-delta: the delta samples carry the pseudo-density sum over the delta lobes on ws's side
(reflection: (P_S + P_M + P_T F) / |wg.n|; refraction: P_T (1-F) (eta_s/eta_g) / |wg.n|).

Scalar compiled code over one point of material row r (core.bsdfs.leaf.Row, scalars),
colour c (RGB tuple), with the albedo tables E, Eavg, S; `at` gathers what depends on wg
alone."""

import math
from collections import namedtuple

from ..kernels import njit
from . import IMPORTANCE, RADIANCE
from . import albedo
from . import dielectric
from . import microfacet as mf
from .vec import dot, f32, runtime, scale, side_frame, to_local, to_world

INV_PI = 1.0 / math.pi

# What depends on wg only. rough_lobes: alpha >= ALPHA_DELTA (the S, M, T lobes are not
# delta); rough: the tables' roughness; w_b, w_s, w_m, w_t: the layers' weights; eta_c,
# f0c (RGB), has_c, fss_c: the specular layer; base_o, kc_o, km_o: view() at wo; P: the
# lobe probabilities (D, S, M, T).
_At = namedtuple("_At", "side n t b eta_g eta_s wo wo_ok rough_lobes rough alpha a2 color w_b w_s w_m w_t "
                        "eta_c f0c has_c fss_c ms v1 base_o kc_o km_o coat under_o kcc_o P")
# The coat (Blender 4's, over everything): weight, GGX alpha and a2, IOR, tint, the table
# roughness and the average Fresnel of its energy factor.
_Coat = namedtuple("_Coat", "w alpha a2 ior tint rough fss")


@njit
def layer_eta(ior, spec):
    """IOR of the specular layer and its F0 (Blender's Specular IOR Level, `spec` = 2 x
    level): the IOR itself at spec 1, else the IOR whose F0 is spec x F0(IOR)."""
    f0 = min(albedo.F0_from_ior(ior) * spec, 1.0)
    if spec == 1.0:
        return ior, f0
    eta = albedo.ior_from_F0(f0)
    return (1.0 / eta if ior < 1.0 else eta), f0


@njit
def _v1(spec, met, tr, c):
    """Blender < 4.0 (Cycles' Principled v1): no layering, a Disney diffuse base, one
    specular lobe of weight 1 - (1-m) t for the coat and the metal with F0 0.04 specular
    (1 - m) + c m (RGB) remapped on the real Fresnel of the IOR of 0.04 specular,
    separable Smith G1 G1, no energy compensation. (eta_c, f0c, has_c, w_s)."""
    f0 = min(0.04 * spec, 1.0)
    f0c = (f0 * (1 - met) + c[0] * met, f0 * (1 - met) + c[1] * met, f0 * (1 - met) + c[2] * met)
    return albedo.ior_from_F0(f0), f0c, f0 > 0 or met > 0, 1.0 - (1 - met) * tr


@njit
def _view(E, Eavg, S, rough, mu, ms, v1, w_m, c, f0c, eta_c, has_c, fss_c):
    """At view cosine mu: the base's weight B, the specular and metal energy factors K_s
    and K_m (RGB), and the specular layer's albedo A_s."""
    mu = min(max(mu, 0.0), 1.0)
    k_c, dark, k_m = 1.0, 1.0, (1.0, 1.0, 1.0)     # plain GGX (and v1): no energy factors
    if ms:
        k_c, dark = albedo.ms_scale(E, Eavg, rough, mu, fss_c)
        if w_m > 0:
            k_m = albedo.metal_scale(E, Eavg, c, rough, mu)
    f0 = (f0c[0] + f0c[1] + f0c[2]) / 3.0
    a_c = dark * (f0 + (1 - f0) * albedo.S_at(S, rough, mu, eta_c)) if has_c else 0.0
    base = 1.0 if v1 else min(max(1.0 - a_c, 0.0), 1.0)     # v1: not layered
    return base, k_c, k_m, a_c


@njit
def view(E, Eavg, S, a, mu):
    return _view(E, Eavg, S, a.rough, mu, a.ms, a.v1, a.w_m, a.color, a.f0c, a.eta_c, a.has_c, a.fss_c)


@njit
def _probabilities(e0, e1, e2, e3, e4):
    tot = e0 + e1 + e2 + e3 + e4
    if tot > 0:
        return (e0 / tot, e1 / tot, e2 / tot, e3 / tot, e4 / tot)
    return (0.0, 0.0, 0.0, 0.0, 0.0)


@njit
def coat_of(r):
    """The coat record of row r (weight 0: none)."""
    rough = math.sqrt(r.coat_alpha)
    return _Coat(r.coat, r.coat_alpha, r.coat_alpha * r.coat_alpha, r.coat_ior, r.coat_tint, rough,
                 albedo.fresnel_Fss(r.coat_ior) if r.coat > 0 else 0.0)


@njit
def coat_view(E, Eavg, S, k, mu):
    """At view cosine mu: what the coat leaves of the layers under it (RGB: Cycles'
    closure_layering_weight 1 - w A_coat, times the tint mix(1, tint^(1 / cos_t), w), cos_t
    the view's cosine refracted into the coat) and the coat lobe's energy factor."""
    if not k.w > 0:
        return (1.0, 1.0, 1.0), 1.0
    mu = min(max(mu, 0.0), 1.0)
    kc, dark = albedo.ms_scale(E, Eavg, k.rough, mu, k.fss)
    f0 = albedo.F0_from_ior(k.ior)
    a_coat = dark * (f0 + (1 - f0) * albedo.S_at(S, k.rough, mu, k.ior))
    keep = min(max(1.0 - k.w * a_coat, 0.0), 1.0)
    depth = 1.0 / math.sqrt(max(1.0 - (1.0 - mu * mu) / (k.ior * k.ior), 1e-12))
    t = k.tint
    return ((keep * (1 - k.w + k.w * t[0] ** depth), keep * (1 - k.w + k.w * t[1] ** depth),
             keep * (1 - k.w + k.w * t[2] ** depth)), kc)


@njit
def coat_albedo(E, Eavg, S, k, mu):
    """The coat's own directional albedo w A_coat at view cosine mu (its lobe's share)."""
    if not k.w > 0:
        return 0.0
    mu = min(max(mu, 0.0), 1.0)
    _, dark = albedo.ms_scale(E, Eavg, k.rough, mu, k.fss)
    f0 = albedo.F0_from_ior(k.ior)
    return k.w * dark * (f0 + (1 - f0) * albedo.S_at(S, k.rough, mu, k.ior))


@njit
def at(r, E, Eavg, S, c, wg, ns, ng):
    side, n, t, b = side_frame(wg, ns, ng)
    ior, alpha, met, tr, spec = r.ior, r.alpha, r.metallic, r.transmission, r.specular
    wo = to_local(wg, t, b, n)
    wo_ok = wo[2] > 0
    wo = (wo[0], wo[1], max(wo[2], 1e-9))
    alpha_c = max(alpha, mf.ALPHA_DELTA)
    w_b = (1 - met) * (1 - tr)
    eta_c, f0 = layer_eta(ior, spec)
    F0_eta = albedo.F0_from_ior(eta_c)
    fss_c = f0 + (1 - f0) * min(max((albedo.fresnel_Fss(eta_c) - F0_eta) / max(1 - F0_eta, 1e-9), 0.0), 1.0)
    v1 = r.v1
    ms = r.ms and not v1
    if v1:
        eta_c, f0c, has_c, w_s = _v1(spec, met, tr, c)
        w_m = 0.0
    else:
        f0c, has_c, w_s, w_m = (f0, f0, f0), eta_c != 1.0, w_b, met
    rough = math.sqrt(alpha)
    base_o, kc_o, km_o, a_c = _view(E, Eavg, S, rough, wo[2], ms, v1, w_m, c, f0c, eta_c, has_c, fss_c)
    cmean = (c[0] + c[1] + c[2]) / 3.0
    sc = mf.schlick(c, wo[2])
    k = coat_of(r)
    under_o, kcc_o = coat_view(E, Eavg, S, k, wo[2])
    u = (under_o[0] + under_o[1] + under_o[2]) / 3.0
    P = _probabilities(u * w_b * base_o * cmean, u * w_s * max(a_c, 1e-3) * (1.0 if has_c else 0.0),
                       u * w_m * max((sc[0] + sc[1] + sc[2]) / 3.0, 1e-3), u * (1 - met) * tr * cmean,
                       max(coat_albedo(E, Eavg, S, k, wo[2]), 1e-3) if k.w > 0 else 0.0)
    return _At(side, n, t, b, (1.0 if side > 0 else ior), (ior if side > 0 else 1.0), wo, wo_ok,
               alpha >= mf.ALPHA_DELTA, rough, alpha_c, alpha_c * alpha_c, c, w_b, w_s, w_m, (1 - met) * tr,
               eta_c, f0c, has_c, fss_c, ms, v1, base_o, kc_o, km_o, k, under_o, kcc_o, P)


@njit
def specular_fresnel(a, cos):
    """Fresnel (RGB) of the specular lobe: Cycles' F0-remapped real Fresnel of eta_c."""
    if not a.has_c:
        return (0.0, 0.0, 0.0)
    F, _ = mf.fresnel(abs(cos), 1.0, a.eta_c)
    F0_eta = albedo.F0_from_ior(a.eta_c)
    s = min(max((F - F0_eta) / max(1 - F0_eta, 1e-9), 0.0), 1.0)
    f = a.f0c
    return (f[0] + (1 - f[0]) * s, f[1] + (1 - f[1]) * s, f[2] + (1 - f[2]) * s)


@njit
def disney_diffuse(cos_o, cos_i, cos_oi, rough):
    """Cycles' Principled v1 diffuse over c / pi: (1 - FV/2)(1 - FL/2) + retro-reflection
    R (FL + FV + FL FV (R - 1)), R = roughness (1 + wo.wi), F = (1 - cos)^5. Symmetric."""
    fo = (1.0 - min(max(cos_o, 0.0), 1.0)) ** 5
    fi = (1.0 - min(max(cos_i, 0.0), 1.0)) ** 5
    rr = rough * (cos_oi + 1.0)
    return (1 - 0.5 * fo) * (1 - 0.5 * fi) + rr * (fo + fi + fo * fi * (rr - 1.0))


@njit
def smooth_f_pdf(E, Eavg, S, a, wi, mode):
    """Non-delta f (RGB) and the mixture density of local direction wi."""
    wo, c, P = a.wo, a.color, a.P
    if mode == IMPORTANCE:
        base, k_c, k_m, _ = view(E, Eavg, S, a, wi[2])
        under, kcc = coat_view(E, Eavg, S, a.coat, wi[2])
    else:
        base, k_c, k_m = a.base_o, a.kc_o, a.km_o
        under, kcc = a.under_o, a.kcc_o
    if a.v1:
        base = disney_diffuse(wo[2], wi[2], dot(wo, wi), a.rough)
    f = scale(c, a.w_b * base * INV_PI if wi[2] > 0 else 0.0)
    pdf = P[0] * max(wi[2], 0.0) * INV_PI
    if a.rough_lobes:
        f, pdf = _rough_lobes(a, wo, wi, c, P, f, pdf, k_c, k_m, mode)
    f = (f[0] * under[0], f[1] * under[1], f[2] * under[2])
    if a.coat.w > 0 and wi[2] > 0:
        return _coat_lobe(a.coat, wo, wi, kcc, f, pdf, P[4])
    return f, pdf


@njit
def _coat_lobe(k, wo, wi, kcc, f, pdf, p_coat):
    """f and the density with the coat's GGX reflection added (the real Fresnel of its IOR)."""
    r_pdf, r_f, woh = mf.reflection(wo, wi, k.a2, False)
    F, _ = mf.fresnel(abs(woh), 1.0, k.ior)
    fc = k.w * kcc * F * r_f
    return (f[0] + fc, f[1] + fc, f[2] + fc), pdf + p_coat * r_pdf


@njit
def _rough_lobes(a, wo, wi, c, P, f, pdf, k_c, k_m, mode):
    """The specular, metal and glass lobes added to f and the density (rough: not delta)."""
    r_pdf, r_f, woh = mf.reflection(wo, wi, a.a2, a.v1)
    # lobes of weight 0 (most materials are opaque dielectrics) are not evaluated
    fc = specular_fresnel(a, woh) if a.w_s > 0 else (0.0, 0.0, 0.0)
    sm = mf.schlick(c, woh) if a.w_m > 0 else (0.0, 0.0, 0.0)
    f_t, pdf_t = 0.0, 0.0
    if a.w_t > 0:
        f_t, pdf_t = dielectric.lobe_f_pdf(wo, wi, a.eta_g, a.eta_s, a.a2, runtime(False), mode)
    ks, km, kt = a.w_s * k_c * r_f, a.w_m * r_f, a.w_t * f_t
    g = glass_tint(a, wi[2] > 0)
    f = (f[0] + ks * fc[0] + km * k_m[0] * sm[0] + kt * g[0], f[1] + ks * fc[1] + km * k_m[1] * sm[1] + kt * g[1],
         f[2] + ks * fc[2] + km * k_m[2] * sm[2] + kt * g[2])
    return f, pdf + (P[1] + P[2]) * r_pdf + P[3] * pdf_t


@njit
def delta_pdf(a, wi_z):
    """Pseudo-density of the delta lobes on wi's side (0 with rough lobes)."""
    if a.rough_lobes:
        return 0.0
    cz = a.wo[2]
    F, _ = mf.fresnel(cz, a.eta_g, a.eta_s)
    if wi_z > 0:
        return (a.P[1] + a.P[2] + a.P[3] * F) / cz
    return a.P[3] * (1 - F) * (a.eta_s / a.eta_g) / cz


@njit
def _pick(P, u):
    """Lobe picked by u over the probabilities P, its probability and u remapped to [0, 1)."""
    lobe, lo = 0, 0.0
    while lobe < 4 and u >= lo + P[lobe]:
        lo += P[lobe]
        lobe += 1
    pl = P[lobe]
    return lobe, pl, min(max((u - lo) / pl if pl > 0 else u - lo, 0.0), 1.0 - 1e-7)


@njit
def _delta_sample(E, Eavg, S, a, lobe, pl, u, mode):
    """Local direction and weight of a delta lobe (mirror about n, or Snell refraction),
    under the coat."""
    wi, w = _delta_lobe(a, lobe, pl, u, mode)
    # what the coat leaves, at the view (light paths: at wi; a mirror direction's is wo's)
    under = coat_view(E, Eavg, S, a.coat, abs(wi[2]))[0] if mode == IMPORTANCE else a.under_o
    return wi, (w[0] * under[0], w[1] * under[1], w[2] * under[2])


@njit
def _delta_lobe(a, lobe, pl, u, mode):
    wo = a.wo
    inv = 1.0 / pl if pl > 0 else 1.0
    mirror = (-wo[0], -wo[1], wo[2])
    if lobe == 1:
        return mirror, scale(specular_fresnel(a, wo[2]), a.w_s * a.kc_o * inv)
    if lobe == 2:
        sm = mf.schlick(a.color, wo[2])
        s = a.w_m * inv
        return mirror, (s * a.km_o[0] * sm[0], s * a.km_o[1] * sm[1], s * a.km_o[2] * sm[2])
    F, cos_t = mf.fresnel(wo[2], a.eta_g, a.eta_s)
    if u < F:
        return mirror, scale(glass_tint(a, True), a.w_t * inv)
    eta = a.eta_g / a.eta_s
    s = 1.0 if mode == IMPORTANCE else eta * eta
    return (-eta * wo[0], -eta * wo[1], -cos_t), scale(glass_tint(a, False), a.w_t * s * inv)


@njit
def glass_tint(a, reflected):
    """The glass lobe's tint: as Cycles from Blender 4.0, none on reflection and the square
    root of the base colour on each refraction (a solid object passes the base colour);
    Blender < 4.0 tints both by the base colour."""
    c = a.color
    if a.v1:
        return c
    if reflected:
        return (1.0, 1.0, 1.0)
    return (math.sqrt(max(c[0], 0.0)), math.sqrt(max(c[1], 0.0)), math.sqrt(max(c[2], 0.0)))


@njit
def sample(r, E, Eavg, S, c, wg, ns, ng, u0, u1, u2, mode):
    """(ws, weight RGB, pdf, delta)."""
    a = at(r, E, Eavg, S, c, wg, ns, ng)
    wo = a.wo
    lobe, pl, u_re = _pick(a.P, u2)
    is_delta = 0 < lobe < 4 and not a.rough_lobes
    ok, w = True, (0.0, 0.0, 0.0)
    if is_delta:
        wi, w = _delta_sample(E, Eavg, S, a, lobe, pl, u_re, mode)
    elif lobe == 0:
        r, phi = math.sqrt(u0), 2.0 * math.pi * u1
        wi = (r * math.cos(phi), r * math.sin(phi), math.sqrt(max(0.0, 1.0 - u0)))
    elif lobe == 4 or lobe < 3:
        wi = mf.reflect_h(wo, mf.vndf_sample(wo, a.coat.alpha if lobe == 4 else a.alpha, u0, u1))
        ok = wi[2] > 0             # a reflection that ends below n is lost
    else:
        wi, ok = dielectric.lobe_sample(wo, a.eta_g, a.eta_s, a.alpha, runtime(False), u0, u1, u_re)
    ws = f32(to_world(wi, a.t, a.b, a.n))
    if is_delta:
        pdf = delta_pdf(a, wi[2])
    else:
        f, pdf = smooth_f_pdf(E, Eavg, S, a, wi, mode)
        w = scale(f, abs(wi[2]) / pdf if pdf > 0 else abs(wi[2]))
    ok = ok and a.wo_ok and pdf > 0 and pl > 0
    lit = ok and dielectric.geo_ok(wg, ws, ng, a.side, wi[2])  # the wrong geometric side keeps its density
    return ws, scale(w, 1.0 if lit else 0.0), (pdf if ok else 0.0), is_delta


@njit
def f_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode):
    """Non-delta f (RGB), its density, the point's `at` record and local ws."""
    a = at(r, E, Eavg, S, c, wg, ns, ng)
    wi = to_local(ws, a.t, a.b, a.n)
    f, pdf = smooth_f_pdf(E, Eavg, S, a, wi, mode)
    if not a.wo_ok:
        return (0.0, 0.0, 0.0), 0.0, a, wi
    return scale(f, 1.0 if dielectric.geo_ok(wg, ws, ng, a.side, wi[2]) else 0.0), pdf, a, wi


@njit
def pdf(r, E, Eavg, S, c, wg, ws, ns, ng, d):
    # densities do not depend on the mode; RADIANCE reads the energy factors at wg only
    _, p, a, wi = f_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, runtime(RADIANCE))
    if d:
        return delta_pdf(a, wi[2]) if a.wo_ok else 0.0
    return p


@njit
def eval_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode):
    f, fwd, _, _ = f_pdf(r, E, Eavg, S, c, wg, ws, ns, ng, mode)
    return f, fwd, f_pdf(r, E, Eavg, S, c, ws, wg, ns, ng, runtime(RADIANCE))[1]
