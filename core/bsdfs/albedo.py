"""Directional albedo tables of GGX and the energy bookkeeping Cycles' Principled BSDF
(Blender >= 4.0) and its 'Multiscatter GGX' build on them.

Tables (our own numbers: midpoint quadrature over microfacet normals, `build()`; stored in
albedo_tables.npz next to this file and rebuilt when it is missing), on Cycles' grids and
read with its multilinear interpolation, so the approximations match Cycles' too:
  E(r, mu)        32 x 32: albedo of white single-scattering GGX (height-correlated Smith),
                  roughness r = x / 31, mu = cos(view) = y / 31 (both clamped to >= 1e-4)
  Eavg(r)         32: its cosine-weighted average over mu, 2 int E(r, mu) mu dmu
  S(r, mu, z)     16 x 16 x 16: mean over visible normals h (sampled from mu) of the real
                  dielectric Fresnel remapped to [0, 1], (F(mu_h, eta) - F0) / (1 - F0),
                  a sample that reflects below the horizon counting 0; eta = (1 + z^2) /
                  (1 - z^2), z = k / 15 in [1e-4, 0.99]. mix(F0, 1, S) is the specular
                  layer's albedo Cycles subtracts from the diffuse base below it.
Energy compensation (Kulla-Conty as Cycles applies it): a lobe with average Fresnel Fss is
scaled by 1 + Fms (1 - E) / E, Fms = Fss Eavg / (1 - Fss (1 - Eavg)), E at the view
direction (the one towards the camera), so a white lobe reflects everything it would
without the energy lost between microfacets.

The formulas are scalar compiled functions; the compiled BSDFs take the tables as arrays
of the material table record (core.bsdfs.table), never as this module's globals (numba
would freeze those into its cached code). ggx_E, ggx_Eavg and dielectric_S read them over
arrays (tests)."""
from __future__ import annotations

import math
import os
import threading

import numpy as np

from ..kernels import njit

PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "albedo_tables.npz")
N_E, N_S = 32, 16
_TABLES = None


@njit
def F0_from_ior(eta):
    return ((eta - 1.0) / (eta + 1.0)) ** 2


@njit
def ior_from_F0(f0):
    s = math.sqrt(min(max(f0, 0.0), 0.99))
    return (1.0 + s) / (1.0 - s)


@njit
def fresnel_Fss(eta):
    """Cosine-weighted average of the dielectric Fresnel reflectance (Kulla and Conty's fit,
    as Cycles uses it), for a relative IOR eta."""
    if eta < 1.0:
        return 0.997118 + eta * (0.1014 - eta * (0.965241 + eta * 0.130607))
    return (eta - 1.0) / (4.08567 + 1.00071 * eta)


@njit
def fms(fss, eavg):
    """Average Fresnel of the light that scatters more than once between microfacets."""
    return fss * eavg / (1.0 - fss * (1.0 - eavg))


@njit
def _axis(t, n):
    """Lower and upper grid index and the weight of the upper one, of t in [0, 1] on an
    n-point grid."""
    x = min(max(t, 0.0), 1.0) * (n - 1)
    i = min(int(x), n - 1)
    return i, min(i + 1, n - 1), x - i


@njit
def lookup1(table, x):
    """Linear interpolation of a 1-d table at x in [0, 1] (clamped)."""
    i0, i1, t = _axis(x, table.shape[0])
    return table[i0] * (1.0 - t) + table[i1] * t


@njit
def lookup2(table, x, y):
    """Bilinear interpolation of table[y, x] (the last axis first in memory, as Cycles)."""
    x0, x1, tx = _axis(x, table.shape[1])
    y0, y1, ty = _axis(y, table.shape[0])
    return ((table[y0, x0] * (1.0 - tx) + table[y0, x1] * tx) * (1.0 - ty)
            + (table[y1, x0] * (1.0 - tx) + table[y1, x1] * tx) * ty)


@njit
def lookup3(table, x, y, z):
    """Trilinear interpolation of table[z, y, x]."""
    z0, z1, tz = _axis(z, table.shape[0])
    return lookup2(table[z0], x, y) * (1.0 - tz) + lookup2(table[z1], x, y) * tz


@njit
def S_at(S, rough, mu, eta):
    """Table S at the specular layer's IOR (eta < 1 reads the table of 1 / eta)."""
    e = 1.0 / max(eta, 1e-6) if eta < 1.0 else eta
    return lookup3(S, rough, mu, math.sqrt(abs((e - 1.0) / (e + 1.0))))


@njit
def ms_scale(E, Eavg, rough, mu, fss):
    """Multiscatter energy factor 1 + Fms (1 - E) / E of a lobe with average Fresnel fss
    at view cosine mu, and the darkening E + Fms (1 - E) (the factor over E, the part of
    the layer's albedo Cycles takes from the layers below). E, Eavg: the tables."""
    e = max(lookup2(E, rough, mu), 1e-4)
    f = fms(fss, lookup1(Eavg, rough))
    return 1.0 + f * (1.0 - e) / e, e + f * (1.0 - e)


@njit
def metal_scale(E, Eavg, c, rough, mu):
    """Energy factor K_m (RGB tuple) of the Principled metal of colour c (Schlick F0 = c,
    Cycles' F82 with a white tint: average Fresnel F0 + (1 - F0) / 21) at view cosine mu."""
    mu = min(max(mu, 0.0), 1.0)
    e = max(lookup2(E, rough, mu), 1e-4)
    eavg = lookup1(Eavg, rough)
    k = (1.0 - e) / e
    return (1.0 + fms(c[0] + (1.0 - c[0]) / 21.0, eavg) * k, 1.0 + fms(c[1] + (1.0 - c[1]) / 21.0, eavg) * k,
            1.0 + fms(c[2] + (1.0 - c[2]) / 21.0, eavg) * k)


def tables():
    global _TABLES
    if _TABLES is None:
        if os.path.exists(PATH):
            with np.load(PATH) as d:
                _TABLES = {k: np.ascontiguousarray(d[k], np.float64) for k in d.files}
        else:
            _TABLES = build()
            folder, name = os.path.split(PATH)     # hidden: never shipped by `duality package`
            tmp = os.path.join(folder, f".{name}.tmp-{os.getpid()}-{threading.get_ident()}.npz")
            try:                # whole or not at all: another process may be reading PATH
                np.savez(tmp, **_TABLES)
                os.replace(tmp, PATH)
            except OSError:     # a read-only install computes them once per process
                if os.path.exists(tmp):
                    os.remove(tmp)
    return _TABLES


@njit
def _E_rows(table, x, y, out):
    for i in range(len(out)):
        out[i] = lookup2(table, x[i], y[i]) if table.shape[0] > 1 else lookup1(table[0], x[i])


@njit
def _S_rows(table, x, y, z, out):
    for i in range(len(out)):
        out[i] = S_at(table, x[i], y[i], z[i])


def _flat(*args):
    b = np.broadcast_arrays(*[np.asarray(a, np.float64) for a in args])
    return b[0].shape, [np.ascontiguousarray(a).ravel() for a in b]


def ggx_E(rough, mu):
    """Table E at arrays of roughness and view cosine (the compiled code reads the tables
    from the material table record, core.bsdfs.table)."""
    shape, (x, y) = _flat(rough, mu)
    out = np.empty(len(x))
    _E_rows(tables()["E"], x, y, out)
    return out.reshape(shape)


def ggx_Eavg(rough):
    shape, (x,) = _flat(rough)
    out = np.empty(len(x))
    _E_rows(tables()["Eavg"][None], x, x, out)
    return out.reshape(shape)


def dielectric_S(rough, mu, eta):
    """S_at over arrays."""
    shape, (x, y, z) = _flat(rough, mu, eta)
    out = np.empty(len(x))
    _S_rows(tables()["S"], x, y, z, out)
    return out.reshape(shape)


# ---------------------------------------------------------------- building the tables

def _h_terms(rough, mu, n):
    """Quadrature over microfacet normals h for view cosine mu: per node the measure
    D(h) dh (tan^2 theta_h = alpha^2 xi / (1 - xi), xi = 1 - s^2 on a midpoint grid
    n x n in (s, phi), phi in [0, pi) by symmetry), wo.h, G1(wo) and G2 of the mirrored
    direction (0 below the horizon). A grid over the sampler's random numbers instead
    aliases with the thin band of samples lost below the horizon (0.2% off at
    roughness 0.2)."""
    from . import microfacet as mf
    alpha = max(float(rough), 1e-4) ** 2
    a2 = alpha * alpha
    s, phi = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n * np.pi, indexing="ij")
    s, phi = s.ravel(), phi.ravel()
    xi = 1.0 - s * s
    ch = 1.0 / np.sqrt(1.0 + a2 * xi / np.maximum(1.0 - xi, 1e-300))
    sh = np.sqrt(np.maximum(0.0, 1.0 - ch * ch))
    so = np.sqrt(max(0.0, 1.0 - mu * mu))
    woh = so * sh * np.cos(phi) + mu * ch
    wr_z = 2.0 * woh * ch - mu
    ok = (woh > 0) & (wr_z > 0)
    measure = 2.0 * s / ch                    # D(h) dh per unit grid cell
    g2 = np.where(ok, mf.G2(mu, np.maximum(wr_z, 1e-12), a2), 0.0)
    return measure, np.clip(woh, 0.0, 1.0), mf.G1(mu, a2), g2, ok


def _grid(n):
    return np.clip(np.arange(n) / (n - 1), 1e-4, 1.0)


def _E(rough, mu, n):
    measure, woh, _, g2, _ = _h_terms(rough, mu, n)
    return float(np.mean(measure * woh / mu * g2))


def build(n=384, n_mu_avg=48):
    """Compute the tables (a minute or two in numpy)."""
    from . import microfacet as mf
    rough_e, mu_e = _grid(N_E), _grid(N_E)
    E = np.array([[_E(r, m, n) for r in rough_e] for m in mu_e])
    x, wq = np.polynomial.legendre.leggauss(n_mu_avg)
    mus = 0.5 * (x + 1.0)
    Eavg = np.array([sum(w * m * _E(r, m, n // 2) for m, w in zip(mus, wq)) for r in rough_e])
    rough_s, mu_s = _grid(N_S), _grid(N_S)
    etas = [ior_from_F0(float(np.clip(k / (N_S - 1), 1e-4, 0.99)) ** 4) for k in range(N_S)]
    S = np.zeros((N_S, N_S, N_S))
    for j, m in enumerate(mu_s):
        for i, r in enumerate(rough_s):
            measure, woh, g1, _, ok = _h_terms(r, m, n // 2)
            vndf = np.where(ok, measure * g1 * woh / m, 0.0)      # visible normals' density
            for k, eta in enumerate(etas):
                F, _ = mf.fresnel_dielectric(woh, np.ones_like(woh), np.full_like(woh, eta))
                f0 = F0_from_ior(eta)
                S[k, j, i] = np.mean(vndf * np.clip((F - f0) / (1.0 - f0), 0.0, 1.0))
    return {"E": np.clip(E, 0, 1), "Eavg": np.clip(Eavg, 0, 1), "S": np.clip(S, 0, 1)}


if __name__ == "__main__":      # python -m core.bsdfs.albedo: rebuild the stored tables
    t = build()
    np.savez(PATH, **t)
    print({k: v.shape for k, v in t.items()}, "->", PATH)
