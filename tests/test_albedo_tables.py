"""The GGX albedo tables behind the Principled BSDF's layering and Multiscatter GGX
(core.bsdfs.albedo), against references computed here by other means:
  * E (white single-scattering GGX albedo) at grid cells against test_materials'
    ggx_albedo (its own quadrature code), and Eavg against a Gauss-Legendre integral of it;
  * S (the specular layer's remapped Fresnel averaged over visible normals) against a
    Monte Carlo estimate from randomly sampled visible normals (standard error measured);
  * the lookup reproduces grid values and interpolates linearly between them, as Cycles'.
Breakage seen to fail: the lookup reading the axes in the wrong order (Cycles' tables are
stored with the roughness axis fastest)."""
import sys

import numpy as np
import pytest

from core.bsdfs import albedo
from core.bsdfs import microfacet as mf

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_materials import ggx_albedo  # noqa: E402

CELLS_E = [(0, 31), (7, 30), (16, 16), (31, 5), (31, 31), (20, 2)]     # (roughness index, mu index)
CELLS_S = [(3, 15, 5), (8, 8, 7), (15, 2, 10), (12, 12, 3)]            # (roughness, mu, z index)


@pytest.mark.parametrize("i,j", CELLS_E)
def test_E_against_independent_integral(i, j):
    r, mu = max(i / 31, 1e-4), max(j / 31, 1e-4)
    ref = ggx_albedo(np.arccos(mu), r * r, n=1024)
    assert albedo.tables()["E"][j, i] == pytest.approx(ref, abs=3e-4)


@pytest.mark.parametrize("i", (4, 16, 31))
def test_Eavg_against_independent_integral(i):
    r = i / 31
    x, w = np.polynomial.legendre.leggauss(24)
    mus = 0.5 * (x + 1)
    ref = sum(wk * m * ggx_albedo(np.arccos(m), r * r, n=512) for m, wk in zip(mus, w))
    assert albedo.tables()["Eavg"][i] == pytest.approx(ref, abs=5e-4)


@pytest.mark.parametrize("i,j,k", CELLS_S)
def test_S_against_monte_carlo(i, j, k):
    r, mu = max(i / 15, 1e-4), max(j / 15, 1e-4)
    eta = float(albedo.ior_from_F0(np.clip(k / 15, 1e-4, 0.99) ** 4))
    n = 400_000
    rng = np.random.default_rng([i, j, k])
    wo = np.tile([np.sqrt(1 - mu * mu), 0.0, mu], (n, 1))
    h = mf.sample_vndf(wo, np.full(n, r * r), rng.random(n), rng.random(n))
    wi = mf.reflect_local(wo, h)
    F, _ = mf.fresnel_dielectric(np.clip((wo * h).sum(1), 0, 1), np.ones(n), np.full(n, eta))
    f0 = ((eta - 1) / (eta + 1)) ** 2
    x = np.where(wi[:, 2] > 0, np.clip((F - f0) / (1 - f0), 0, 1), 0.0)
    se = x.std(ddof=1) / np.sqrt(n)
    assert abs(albedo.tables()["S"][k, j, i] - x.mean()) <= 4 * se + 1e-4, (x.mean(), se)


def test_lookup_is_multilinear_on_the_grid():
    t = albedo.tables()
    assert albedo.ggx_E(np.array([5 / 31]), np.array([9 / 31]))[0] == pytest.approx(t["E"][9, 5])
    mid = albedo.ggx_E(np.array([5.5 / 31]), np.array([9.25 / 31]))[0]
    lo = 0.5 * (t["E"][9, 5] + t["E"][9, 6])
    hi = 0.5 * (t["E"][10, 5] + t["E"][10, 6])
    assert mid == pytest.approx(0.75 * lo + 0.25 * hi)
    assert albedo.ggx_Eavg(np.array([2.0]))[0] == t["Eavg"][-1]      # clamped to the last point
    eta = float(albedo.ior_from_F0((4 / 15) ** 4))
    assert albedo.dielectric_S(np.array([1 / 15]), np.array([2 / 15]), np.array([eta]))[0] == pytest.approx(t["S"][4, 2, 1])
