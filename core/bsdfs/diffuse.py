"""Lambertian reflection, two-sided: f = color / pi on the side the given direction is on."""
import numpy as np

from .. import kernels
from ..geometry import dot, scale, vectors

INV_PI = np.float32(1 / np.pi)


def _side_normal(wg, ns, ng):
    side = np.where(dot(wg, ng) >= 0, 1.0, -1.0).astype(np.float32)
    return side, scale(ns, side)


def sample(wg, ns, ng, m, u, mode, cos_wg=None):
    """cos_wg: (wg.ng, wg.ns) when the caller has them (the walk keeps both)."""
    # cosine_hemisphere about ns on wg's side and geometry.to_world, one component at a
    # time (the (N, 3) temporaries cost more than the arithmetic); signs by arithmetic, as
    # np.where is slow on unpredictable masks
    cg, cs = cos_wg if cos_wg is not None else (dot(wg, ng), dot(wg, ns))
    if kernels.ENABLED and m.color.ndim == 2:      # the same steps in one pass (core.kernels)
        n = len(cg)
        ws, weight, pdf = vectors(n), vectors(n), np.empty(n)
        phi = np.float32(2 * np.pi) * u[:, 1]
        kernels.lambert_sample(cg, cs, ns, ng, m.color, u, np.cos(phi), np.sin(phi), ws, weight, pdf)
        return ws, weight, pdf, np.zeros(n, bool)
    side = (cg >= 0) * np.float32(2) - np.float32(1)
    nx, ny, nz = ns[:, 0] * side, ns[:, 1] * side, ns[:, 2] * side
    u1 = np.ascontiguousarray(u[:, 0])
    r = np.sqrt(u1)
    phi = np.float32(2 * np.pi) * u[:, 1]
    lx, ly, cos_s = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(np.float32(0), np.float32(1) - u1))
    sign = (nz >= 0) * np.float32(2) - np.float32(1)
    a = np.float32(-1) / (sign + nz)
    bxy = nx * ny * a
    snx = sign * nx
    wx = lx * (np.float32(1) + snx * nx * a) + ly * bxy + cos_s * nx
    wy = lx * (sign * bxy) + ly * (sign + ny * ny * a) + cos_s * ny
    wz = cos_s * nz - lx * snx - ly * ny
    ws = vectors(len(ns))
    ws[:, 0], ws[:, 1], ws[:, 2] = wx, wy, wz
    # wg.(side ns) > 0, ws on wg's side of the geometry, and a non-degenerate sample
    ok = ((wx * ng[:, 0] + wy * ng[:, 1] + wz * ng[:, 2]) * side > 0) & (cs * side > 0) & (cos_s > 0)
    if ok.all():
        weight = m.color        # f cos / pdf = colour (never modified in place)
    else:
        weight = np.copy(m.color)
        weight[np.flatnonzero(~ok)] = 0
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
