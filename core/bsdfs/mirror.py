"""Ideal mirror about the shading normal, scaled by an RGB reflectance: the colour itself
(Cycles' sharp Glossy), or in rows with `metallic` > 0 (a smooth Principled metal) the
Schlick tint c + (1 - c)(1 - cos)^5 (Cycles' F82 with a white tint)."""
import numpy as np

from ..geometry import dot, reflect, zero_vectors
from .microfacet import schlick


def sample(wg, ns, ng, m, u, mode):
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    nsf = ns * side[:, None]
    cos_g = dot(wg, nsf)
    ws = reflect(wg, nsf)
    ok = (dot(ws, ng) * side > 0) & (cos_g > 0)
    color = m.color
    if m.metallic.any():
        color = np.where((m.metallic > 0)[:, None], schlick(color, cos_g), color).astype(np.float32)
    weight = color * ok[:, None].astype(np.float32)
    return ws, weight, _pseudo(cos_g), np.ones(len(wg), bool)


def _pseudo(cos_g):
    return 1.0 / np.maximum(np.abs(cos_g).astype(np.float64), 1e-8)


def evaluate(wg, ws, ns, ng, m, mode):
    return zero_vectors(len(wg))


def pdf(wg, ws, ns, ng, m):
    return _pseudo(dot(wg, ns))


def eval_pdf(wg, ws, ns, ng, m, mode):
    return evaluate(wg, ws, ns, ng, m, mode), pdf(wg, ws, ns, ng, m), pdf(ws, wg, ns, ng, m)
