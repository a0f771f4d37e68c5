"""Smooth dielectric: Fresnel-weighted choice between mirror reflection and refraction.

The geometric normal points to the outside (IOR 1); `ior` is the inside. The RGB colour
tints both lobes, as Cycles' Glass BSDF does. On camera paths (RADIANCE) refraction scales
radiance by (eta_given / eta_sampled)^2; importance is not scaled (Veach, ch. 5).
With `transmission_only` (Cycles' Refraction BSDF at roughness 0) it always refracts, with
no Fresnel factor; under total internal reflection the sample is lost."""
import numpy as np

from ..geometry import dot, reflect, zero_vectors
from . import IMPORTANCE


def fresnel(cos_i, eta_i, eta_t):
    """Unpolarised Fresnel reflectance for light arriving at cos_i from the eta_i side."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin2_t = (eta_i / eta_t) ** 2 * (1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    r_par = (eta_t * cos_i - eta_i * cos_t) / np.maximum(eta_t * cos_i + eta_i * cos_t, 1e-12)
    r_perp = (eta_i * cos_i - eta_t * cos_t) / np.maximum(eta_i * cos_i + eta_t * cos_t, 1e-12)
    return np.where(tir, 1.0, 0.5 * (r_par * r_par + r_perp * r_perp)), cos_t


def _setup(wg, ns, ng, ior):
    outside = dot(wg, ng) >= 0
    side = np.where(outside, 1.0, -1.0).astype(np.float32)
    nsf = ns * side[:, None]
    ior = ior.astype(np.float32)
    eta_g = np.where(outside, np.float32(1), ior)       # index on the given side
    eta_o = np.where(outside, ior, np.float32(1))       # index on the other side
    cos_g = dot(wg, nsf)
    return side, nsf, eta_g, eta_o, cos_g


def _pseudo(prob, eta_s, eta_g, cos_g):
    return prob.astype(np.float64) * (eta_s / eta_g).astype(np.float64) / np.maximum(np.abs(cos_g), 1e-8)


def sample(wg, ns, ng, m, u, mode):
    side, nsf, eta_g, eta_o, cos_g = _setup(wg, ns, ng, m.ior)
    F, cos_t = fresnel(cos_g, eta_g, eta_o)
    tonly = m.transmission_only.astype(bool)
    tir_lost = tonly & (F >= 1.0)
    F = np.where(tonly, 0.0, F)
    refl = u[:, 2] < F
    eta = eta_g / eta_o
    ws_r = reflect(wg, nsf)
    ws_t = -eta[:, None] * wg + (eta * cos_g - cos_t)[:, None] * nsf
    ws = np.where(refl[:, None], ws_r, ws_t).astype(np.float32)
    geo = dot(ws, ng) * side
    ok = np.where(refl, geo > 0, geo < 0) & (cos_g > 0) & ~tir_lost
    scale = np.ones(len(wg), np.float32) if mode == IMPORTANCE else np.where(refl, 1.0, eta * eta).astype(np.float32)
    weight = m.color * (ok * scale)[:, None]
    prob = np.where(refl, F, 1.0 - F)
    pdf = _pseudo(prob, np.where(refl, eta_g, eta_o), eta_g, cos_g)
    return ws, weight.astype(np.float32), pdf, np.ones(len(wg), bool)


def evaluate(wg, ws, ns, ng, m, mode):
    return zero_vectors(len(wg))


def pdf(wg, ws, ns, ng, m):
    side, nsf, eta_g, eta_o, cos_g = _setup(wg, ns, ng, m.ior)
    F, _ = fresnel(np.abs(cos_g), eta_g, eta_o)
    F = np.where(m.transmission_only.astype(bool), 0.0, F)
    refl = dot(ws, ng) * side > 0
    prob = np.where(refl, F, 1.0 - F)
    return _pseudo(prob, np.where(refl, eta_g, eta_o), eta_g, cos_g)


def eval_pdf(wg, ws, ns, ng, m, mode):
    return evaluate(wg, ws, ns, ng, m, mode), pdf(wg, ws, ns, ng, m), pdf(ws, wg, ns, ng, m)
