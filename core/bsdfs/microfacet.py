"""GGX (Trowbridge-Reitz) microfacet pieces shared by the rough lobes, in a local frame
whose +z is the shading normal on the given direction's side.

Isotropic alpha (Cycles: alpha = roughness^2). Masking-shadowing is the height-correlated
Smith form G2 = 1 / (1 + Lambda(wo) + Lambda(wi)) that Cycles' 'GGX' uses (the separable
G1 G1 is a few percent darker at high roughness, light-transport doc section 6).
Visible normals are sampled as Heitz 2018 ("Sampling the GGX distribution of visible
normals"): density D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo.z.
All densities are computed in float64: at alpha ~1e-3 D peaks at 1/(pi alpha^2) ~ 3e5.
Local vectors are (N, 3) column-major batches like the world ones (core.geometry)."""
import numpy as np

from ..geometry import cross, dot, frame, stack3, where3

# Below this alpha a lobe is the ideal (delta) one. Its width (~alpha radians: 0.06 degrees)
# is below any pixel footprint and float32 direction noise is ~1e-7, so the switch is
# invisible; the delta pseudo-density keeps MIS weights those of a vanishingly rough lobe,
# so the weights also do not jump. Above it D stays finite in float64.
ALPHA_DELTA = 1e-3


def to_local(w, t, b, n):
    return stack3(dot(w, t), dot(w, b), dot(w, n), np.float64)


def local_frame(n):
    t, b = frame(n.astype(np.float32))
    return t, b


def to_world(l, t, b, n):
    return (l[:, 0:1] * t + l[:, 1:2] * b + l[:, 2:3] * n).astype(np.float32)


def D(hz, a2):
    """GGX normal distribution for unit microfacet normals with cos = hz (> 0)."""
    c2 = hz * hz
    den = c2 * (a2 - 1.0) + 1.0
    return np.where(hz > 0, a2 / (np.pi * den * den), 0.0)


def Lambda(cz, a2):
    c2 = np.maximum(cz * cz, 1e-30)
    return 0.5 * (np.sqrt(1.0 + a2 * np.maximum(1.0 - c2, 0.0) / c2) - 1.0)


def G1(cz, a2):
    return 1.0 / (1.0 + Lambda(cz, a2))


def G2(cz_o, cz_i, a2):
    return 1.0 / (1.0 + Lambda(cz_o, a2) + Lambda(cz_i, a2))


def sample_vndf(wo, alpha, u1, u2):
    """Microfacet normal h (local, unit) visible from wo (wo.z > 0), Heitz 2018."""
    vh = stack3(alpha * wo[:, 0], alpha * wo[:, 1], wo[:, 2], np.float64)
    vh /= np.linalg.norm(vh, axis=1, keepdims=True)
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    inv = np.where(lensq > 0, 1.0 / np.sqrt(np.where(lensq > 0, lensq, 1)), 0.0)
    t1 = where3(lensq > 0, stack3(-vh[:, 1] * inv, vh[:, 0] * inv, 0.0, np.float64), np.array([1.0, 0.0, 0.0]),
                np.float64)
    t2 = cross(vh, t1)
    r = np.sqrt(u1.astype(np.float64))
    phi = 2 * np.pi * u2.astype(np.float64)
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1.0 + vh[:, 2])
    p2 = (1.0 - s) * np.sqrt(np.maximum(0.0, 1.0 - p1 * p1)) + s * p2
    nh = p1[:, None] * t1 + p2[:, None] * t2 + np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))[:, None] * vh
    h = stack3(alpha * nh[:, 0], alpha * nh[:, 1], np.maximum(nh[:, 2], 1e-12), np.float64)
    return h / np.linalg.norm(h, axis=1, keepdims=True)


def vndf_pdf(wo, h, a2):
    """Density of h from sample_vndf (solid angle of h)."""
    woh = dot(wo, h)
    ok = (wo[:, 2] > 0) & (woh > 0)
    return np.where(ok, G1(wo[:, 2], a2) * np.maximum(woh, 0) * D(h[:, 2], a2) / np.where(ok, wo[:, 2], 1), 0.0)


def reflect_local(wo, h):
    return 2.0 * dot(wo, h)[:, None] * h - wo


def schlick(color, cos):
    """Schlick-style tint: F = c + (1 - c)(1 - cos)^5 per RGB channel."""
    k = (1.0 - np.clip(cos, 0.0, 1.0)) ** 5
    return color + (1.0 - color) * k[:, None]


def fresnel_dielectric(cos_i, eta_i, eta_t):
    """Unpolarised Fresnel reflectance (float64), 1 beyond total internal reflection, and
    the cosine of the refracted direction."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin2_t = (eta_i / eta_t) ** 2 * (1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    rpar = (eta_t * cos_i - eta_i * cos_t) / np.maximum(eta_t * cos_i + eta_i * cos_t, 1e-300)
    rper = (eta_i * cos_i - eta_t * cos_t) / np.maximum(eta_i * cos_i + eta_t * cos_t, 1e-300)
    return np.where(tir, 1.0, 0.5 * (rpar * rpar + rper * rper)), cos_t


# ---------------------------------------------------------------- reflection lobe

def reflection_pdf(wo, wi, a2):
    """Density of wi from VNDF sampling + mirror about h: D_wo(h) / (4 wo.h)."""
    h = wo + wi
    hl = np.linalg.norm(h, axis=1)
    ok = (wo[:, 2] > 0) & (wi[:, 2] > 0) & (hl > 0)
    h = h / np.where(hl > 0, hl, 1)[:, None]
    woh = dot(wo, h)
    pdf = G1(wo[:, 2], a2) * D(h[:, 2], a2) / (4.0 * np.where(ok, wo[:, 2], 1))
    return np.where(ok & (woh > 0), pdf, 0.0), h, woh, ok


def reflection_f(wo, wi, a2, separable=None):
    """D G2 / (4 |wo.z| |wi.z|) (no Fresnel) and the half vector's wo.h; in rows
    `separable` the separable Smith G1(wo) G1(wi) replaces G2 (Cycles before 4.0)."""
    _, h, woh, ok = reflection_pdf(wo, wi, a2)
    G = G2(wo[:, 2], wi[:, 2], a2)
    if separable is not None and np.any(separable):
        G = np.where(separable, G1(wo[:, 2], a2) * G1(np.maximum(wi[:, 2], 1e-12), a2), G)
    f = D(h[:, 2], a2) * G / (4.0 * np.where(ok, wo[:, 2] * wi[:, 2], 1))
    return np.where(ok, f, 0.0), woh


# ---------------------------------------------------------------- transmission lobe

def refraction_half(wo, wi, eta_g, eta_s):
    """Generalised half vector (Walter et al. 2007) of a refraction pair, on wo's side;
    ok where wo and wi lie on opposite sides of both n and h."""
    h = -(eta_g[:, None] * wo + eta_s[:, None] * wi)
    h = where3(h[:, 2] < 0, -h, h, np.float64)
    hl = np.linalg.norm(h, axis=1)
    h = h / np.where(hl > 0, hl, 1)[:, None]
    woh = dot(wo, h)
    wih = dot(wi, h)
    ok = (wo[:, 2] > 0) & (wi[:, 2] < 0) & (woh > 0) & (wih < 0) & (hl > 0)
    return h, woh, wih, ok


def refraction_terms(wo, wi, eta_g, eta_s, a2):
    """For a refraction pair: the VNDF density of wi without the lobe probability,
    D G2 |wo.h||wi.h| / (|wo.z||wi.z| den^2) (the BTDF without Fresnel and eta^2 factor),
    Fresnel at h, and ok. den = eta_g wo.h + eta_s wi.h."""
    h, woh, wih, ok = refraction_half(wo, wi, eta_g, eta_s)
    den = eta_g * woh + eta_s * wih
    den2 = np.where(ok, den * den, 1.0)
    dwh_dwi = eta_s * eta_s * np.abs(wih) / den2
    pdf = vndf_pdf(wo, h, a2) * dwh_dwi
    base = D(h[:, 2], a2) * G2(wo[:, 2], np.abs(wi[:, 2]), a2) * woh * np.abs(wih) / (
        np.where(ok, wo[:, 2] * np.abs(wi[:, 2]), 1) * den2)
    F, _ = fresnel_dielectric(woh, eta_g, eta_s)
    return np.where(ok, pdf, 0.0), np.where(ok, base, 0.0), F, ok


def refract_local(wo, h, eta):
    """wo refracted through microfacet h (eta = eta_given / eta_sampled); valid if no TIR."""
    c = dot(wo, h)
    s2 = eta * eta * np.maximum(0.0, 1.0 - c * c)
    ct = np.sqrt(np.maximum(0.0, 1.0 - s2))
    return -eta[:, None] * wo + (eta * c - ct)[:, None] * h, s2 < 1.0


def setup(wg, ns, ng):
    """side (+1 when wg is outside), the side's shading normal and its tangent frame."""
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    nsf = (ns * side[:, None]).astype(np.float32)
    t, b = local_frame(nsf)
    return side, nsf, t, b
