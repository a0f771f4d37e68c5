"""GGX (Trowbridge-Reitz) microfacet pieces shared by the rough lobes, in a local frame
whose +z is the shading normal on the given direction's side.

Isotropic alpha (Cycles: alpha = roughness^2). Masking-shadowing is the height-correlated
Smith form G2 = 1 / (1 + Lambda(wo) + Lambda(wi)) that Cycles' 'GGX' uses (the separable
G1 G1 is a few percent darker at high roughness, light-transport doc section 6).
Visible normals are sampled as Heitz 2018 ("Sampling the GGX distribution of visible
normals"): density D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo.z.
All of it is scalar compiled code over one shading point (local vectors are core.bsdfs.vec
tuples), in float64: at alpha ~1e-3 D peaks at 1/(pi alpha^2) ~ 3e5. The batch forms at
the end (G1, G2, fresnel_dielectric, sample_vndf, reflect_local over arrays) loop over
the same functions, for the albedo tables' quadrature and the tests."""
import math

import numpy as np

from ..kernels import njit
from .vec import dot, cross, normalize, scale

# Below this alpha a lobe is the ideal (delta) one. Its width (~alpha radians: 0.06 degrees)
# is below any pixel footprint and float32 direction noise is ~1e-7, so the switch is
# invisible; the delta pseudo-density keeps MIS weights those of a vanishingly rough lobe,
# so the weights also do not jump. Above it D stays finite in float64.
ALPHA_DELTA = 1e-3


@njit
def d_ggx(hz, a2):
    """GGX normal distribution for unit microfacet normals with cos = hz (0 for hz <= 0)."""
    if hz <= 0:
        return 0.0
    den = hz * hz * (a2 - 1.0) + 1.0
    return a2 / (math.pi * den * den)


@njit
def smith_lambda(cz, a2):
    c2 = max(cz * cz, 1e-30)
    return 0.5 * (math.sqrt(1.0 + a2 * max(1.0 - c2, 0.0) / c2) - 1.0)


@njit
def g1(cz, a2):
    return 1.0 / (1.0 + smith_lambda(cz, a2))


@njit
def g2(cz_o, cz_i, a2):
    return 1.0 / (1.0 + smith_lambda(cz_o, a2) + smith_lambda(cz_i, a2))


@njit
def vndf_sample(wo, alpha, u1, u2):
    """Microfacet normal h (local, unit) visible from wo (wo.z > 0), Heitz 2018."""
    vh, _ = normalize((alpha * wo[0], alpha * wo[1], wo[2]))
    lensq = vh[0] * vh[0] + vh[1] * vh[1]
    if lensq > 0:
        inv = 1.0 / math.sqrt(lensq)
        t1 = (-vh[1] * inv, vh[0] * inv, 0.0)
    else:
        t1 = (1.0, 0.0, 0.0)
    t2 = cross(vh, t1)
    r = math.sqrt(u1)
    phi = 2.0 * math.pi * u2
    p1, p2 = r * math.cos(phi), r * math.sin(phi)
    s = 0.5 * (1.0 + vh[2])
    p2 = (1.0 - s) * math.sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = math.sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2))
    nh = (p1 * t1[0] + p2 * t2[0] + p3 * vh[0], p1 * t1[1] + p2 * t2[1] + p3 * vh[1],
          p1 * t1[2] + p2 * t2[2] + p3 * vh[2])
    h, _ = normalize((alpha * nh[0], alpha * nh[1], max(nh[2], 1e-12)))
    return h


@njit
def vndf_pdf(wo, h, a2):
    """Density of h from vndf_sample (solid angle of h)."""
    woh = dot(wo, h)
    if wo[2] > 0 and woh > 0:
        return g1(wo[2], a2) * woh * d_ggx(h[2], a2) / wo[2]
    return 0.0


@njit
def reflect_h(wo, h):
    c = 2.0 * dot(wo, h)
    return (h[0] * c - wo[0], h[1] * c - wo[1], h[2] * c - wo[2])


@njit
def schlick(c, cos):
    """Schlick-style tint of an RGB tuple c: F = c + (1 - c)(1 - cos)^5 per channel."""
    k = (1.0 - min(max(cos, 0.0), 1.0)) ** 5
    return (c[0] + (1.0 - c[0]) * k, c[1] + (1.0 - c[1]) * k, c[2] + (1.0 - c[2]) * k)


@njit
def fresnel(cos_i, eta_i, eta_t):
    """Unpolarised Fresnel reflectance for light arriving at cos_i from the eta_i side,
    1 beyond total internal reflection, and the cosine of the refracted direction."""
    cos_i = min(max(cos_i, 0.0), 1.0)
    sin2_t = (eta_i / eta_t) ** 2 * (1.0 - cos_i * cos_i)
    if sin2_t >= 1.0:
        return 1.0, 0.0
    cos_t = math.sqrt(max(0.0, 1.0 - sin2_t))
    rpar = (eta_t * cos_i - eta_i * cos_t) / max(eta_t * cos_i + eta_i * cos_t, 1e-300)
    rper = (eta_i * cos_i - eta_t * cos_t) / max(eta_i * cos_i + eta_t * cos_t, 1e-300)
    return 0.5 * (rpar * rpar + rper * rper), cos_t


# ---------------------------------------------------------------- reflection lobe

@njit
def reflection(wo, wi, a2, separable):
    """For a reflection pair: the density of wi from VNDF sampling + mirror about h,
    D_wo(h) / (4 wo.h); D G2 / (4 |wo.z| |wi.z|) (no Fresnel; with `separable` the
    separable Smith G1(wo) G1(wi) replaces G2, Cycles before 4.0); and wo.h."""
    h, hl = normalize((wo[0] + wi[0], wo[1] + wi[1], wo[2] + wi[2]))
    woh = dot(wo, h)
    if not (wo[2] > 0 and wi[2] > 0 and hl > 0):
        return 0.0, 0.0, woh
    d = d_ggx(h[2], a2)
    pdf = g1(wo[2], a2) * d / (4.0 * wo[2]) if woh > 0 else 0.0
    g = g1(wo[2], a2) * g1(max(wi[2], 1e-12), a2) if separable else g2(wo[2], wi[2], a2)
    return pdf, d * g / (4.0 * wo[2] * wi[2]), woh


# ---------------------------------------------------------------- transmission lobe

@njit
def refraction_half(wo, wi, eta_g, eta_s):
    """Generalised half vector (Walter et al. 2007) of a refraction pair, on wo's side,
    wo.h, wi.h, and ok where wo and wi lie on opposite sides of both n and h."""
    h = (-(eta_g * wo[0] + eta_s * wi[0]), -(eta_g * wo[1] + eta_s * wi[1]), -(eta_g * wo[2] + eta_s * wi[2]))
    if h[2] < 0:
        h = scale(h, -1.0)
    h, hl = normalize(h)
    woh, wih = dot(wo, h), dot(wi, h)
    return h, woh, wih, wo[2] > 0 and wi[2] < 0 and woh > 0 and wih < 0 and hl > 0


@njit
def refraction_terms(wo, wi, eta_g, eta_s, a2):
    """For a refraction pair: the VNDF density of wi without the lobe probability,
    D G2 |wo.h||wi.h| / (|wo.z||wi.z| den^2) (the BTDF without Fresnel and eta^2 factor),
    Fresnel at h. den = eta_g wo.h + eta_s wi.h, never 0 for a valid pair (it is -|eta_g
    wo + eta_s wi|)."""
    h, woh, wih, ok = refraction_half(wo, wi, eta_g, eta_s)
    F, _ = fresnel(woh, eta_g, eta_s)
    if not ok:
        return 0.0, 0.0, F
    den = eta_g * woh + eta_s * wih
    den2 = den * den
    pdf = vndf_pdf(wo, h, a2) * eta_s * eta_s * abs(wih) / den2
    base = d_ggx(h[2], a2) * g2(wo[2], abs(wi[2]), a2) * woh * abs(wih) / (wo[2] * abs(wi[2]) * den2)
    return pdf, base, F


@njit
def refract_h(wo, h, eta):
    """wo refracted through microfacet h (eta = eta_given / eta_sampled), and False under
    total internal reflection."""
    c = dot(wo, h)
    s2 = eta * eta * max(0.0, 1.0 - c * c)
    ct = math.sqrt(max(0.0, 1.0 - s2))
    k = eta * c - ct
    return (h[0] * k - eta * wo[0], h[1] * k - eta * wo[1], h[2] * k - eta * wo[2]), s2 < 1.0


# ---------------------------------------------------------------- batch forms

@njit
def _g_rows(cz_o, cz_i, a2, out, two):
    for i in range(len(out)):
        out[i] = g2(cz_o[i], cz_i[i], a2[i]) if two else g1(cz_o[i], a2[i])


@njit
def _fresnel_rows(cos_i, eta_i, eta_t, F, cos_t):
    for i in range(len(F)):
        F[i], cos_t[i] = fresnel(cos_i[i], eta_i[i], eta_t[i])


def _flat(*args):
    b = np.broadcast_arrays(*[np.asarray(a, np.float64) for a in args])
    return b[0].shape, [np.ascontiguousarray(x).ravel() for x in b]


def G1(cz, a2):
    shape, (c, a) = _flat(cz, a2)
    out = np.empty(len(c))
    _g_rows(c, c, a, out, False)
    return out.reshape(shape)


def G2(cz_o, cz_i, a2):
    shape, (o, i, a) = _flat(cz_o, cz_i, a2)
    out = np.empty(len(o))
    _g_rows(o, i, a, out, True)
    return out.reshape(shape)


def fresnel_dielectric(cos_i, eta_i, eta_t):
    """fresnel() over arrays: (F, cos_t)."""
    shape, (c, ei, et) = _flat(cos_i, eta_i, eta_t)
    F, ct = np.empty(len(c)), np.empty(len(c))
    _fresnel_rows(c, ei, et, F, ct)
    return F.reshape(shape), ct.reshape(shape)


@njit
def _vndf_rows(wo, alpha, u1, u2, out):
    for i in range(len(alpha)):
        h = vndf_sample((wo[i, 0], wo[i, 1], wo[i, 2]), alpha[i], u1[i], u2[i])
        out[i, 0], out[i, 1], out[i, 2] = h


def sample_vndf(wo, alpha, u1, u2):
    """vndf_sample over (n, 3) local directions: (n, 3) float64 normals."""
    wo = np.ascontiguousarray(wo, np.float64)
    n = len(wo)
    out = np.empty((n, 3))
    f = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, np.float64), (n,)))
    _vndf_rows(wo, f(alpha), f(u1), f(u2), out)
    return out


def reflect_local(wo, h):
    """reflect_h over (n, 3) batches."""
    return 2.0 * np.sum(wo * h, axis=1)[:, None] * h - wo
