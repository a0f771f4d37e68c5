"""Lambertian reflection, two-sided: f = color / pi on the side the given direction is on."""
import numpy as np

from ..geometry import dot, scale, to_world
from ..sampling import cosine_hemisphere

INV_PI = np.float32(1 / np.pi)


def _side_normal(wg, ns, ng):
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    return side, scale(ns, side)


def sample(wg, ns, ng, m, u, mode):
    # cosine_hemisphere about ns on wg's side and geometry.to_world, one component at a
    # time (the (N, 3) temporaries cost more than the arithmetic)
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    nx, ny, nz = ns[:, 0] * side, ns[:, 1] * side, ns[:, 2] * side
    u1, u2 = u[:, 0], u[:, 1]
    r = np.sqrt(u1)
    phi = np.float32(2 * np.pi) * u2
    lx, ly, cos_s = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u1))
    sign = np.where(nz >= 0, 1.0, -1.0).astype(np.float32)
    a = -1.0 / (sign + nz)
    bxy = nx * ny * a
    ws = np.empty(ns.shape, np.float32)
    ws[:, 0] = lx * (1.0 + sign * nx * nx * a) + ly * bxy + cos_s * nx
    ws[:, 1] = lx * (sign * bxy) + ly * (sign + ny * ny * a) + cos_s * ny
    ws[:, 2] = lx * (-sign * nx) + ly * (-ny) + cos_s * nz
    cos_g = wg[:, 0] * nx + wg[:, 1] * ny + wg[:, 2] * nz
    ok = (dot(ws, ng) * side > 0) & (cos_g > 0) & (cos_s > 0)
    weight = scale(m.color, ok)
    pdf = cos_s.astype(np.float64) * (1 / np.pi)
    return ws, weight, pdf, np.zeros(len(wg), bool)


def evaluate(wg, ws, ns, ng, m, mode):
    side, nsf = _side_normal(wg, ns, ng)
    ok = (dot(ws, ng) * side > 0) & (dot(wg, nsf) > 0) & (dot(ws, nsf) > 0)
    return scale(m.color, INV_PI * ok)


def pdf(wg, ws, ns, ng, m):
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    return np.maximum(dot(ws, ns) * side, 0).astype(np.float64) * (1 / np.pi)


def eval_pdf(wg, ws, ns, ng, m, mode):
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    cos_g = dot(wg, ns) * side
    cos_s = dot(ws, ns) * side
    ok = (dot(ws, ng) * side > 0) & (cos_g > 0) & (cos_s > 0)
    f = scale(m.color, INV_PI * ok)
    # the reverse density flips to ws's side; where that differs from wg's, f is 0 anyway
    return f, np.maximum(cos_s, 0).astype(np.float64) * (1 / np.pi), np.maximum(cos_g, 0).astype(np.float64) * (1 / np.pi)
