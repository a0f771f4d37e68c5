"""BSDF sampling against each BSDF's own densities and against optics.

Every configuration is a surface with a geometric normal ng in a generic orientation, a
shading normal ns equal to ng or tilted from it, and a given direction wg at an angle
theta from the side's shading normal, on either side of the surface (outside: wg.ng > 0;
inside: < 0). The azimuth of wg is 120 degrees from the direction side * ns is tilted to,
which keeps wg on its geometric side.

Diffuse (non-delta):
  * chi-square goodness of fit of 100k sampled directions against bsdfs.pdf(): bins in
    (z, phi) around ng, z = cos(theta) (so dw = dz dphi), 10 bands of equal probability x
    12 sectors of equal probability within each band, both found by integrating pdf() on
    a 512 x 512 midpoint grid; bins expecting < 5 samples are merged; no sample may fall
    where pdf() is 0. dof = bins - 1.
  * pdf() integrates to 1 over the sphere (2e-3, the grid's resolution);
  * pdf(wg, ws) equals the pdf sample() returns, and f |ws.ns| / pdf = the sample weight
    (f = bsdfs.evaluate), in both transport modes, including a wg below the shading
    hemisphere (weight 0 there).
Mirror and glass (delta): for each sample, the direction obeys the mirror law or Snell's
law about the shading normal; glass picks reflection with the Fresnel probability F
(computed here from the Fresnel equations; binomial test), refraction with 1 - F (total
internal reflection: always reflection); the weight is tint for reflection, tint
(eta_given / eta_sampled)^2 for refraction in RADIANCE mode and tint in IMPORTANCE mode,
0 when the shading normal sends the direction to the wrong geometric side; the sampling
pdf equals pdf(wg, ws) and the documented pseudo-density P (eta_s / eta_g) / |wg.ns|,
and the reverse pseudo-density is what a vanishingly rough lobe gives (refraction:
rev / fwd = (eta_g / eta_s)^2 cos_g / cos_s).

Every chi-square and binomial test must have p > 0.01 / M, M = 44 the number of
configurations that run one (Bonferroni; the 8 glass cases under total internal
reflection need no test, so M is conservative). Each configuration has its own seed, so
the tests are independent and the outcome deterministic.

Breakages seen to fail (each patched into a scratch copy of core/bsdfs or core/sampling):
  cosine_hemisphere drawing z = 1 - u (uniform hemisphere), or even z = sqrt(1 - u)^0.95
  (chi-square, every configuration); diffuse sampling around ng instead of the shading
  normal (chi-square, tilted configurations only); diffuse pdf() without 1/pi
  (normalisation, pdf match, f cos / pdf); glass choosing reflection with probability
  1 - F (binomial); the Fresnel r_par with eta_i and eta_t swapped (glass, oblique
  incidence); refraction with eta_o / eta_g (Snell); the eta^2 factor applied
  in IMPORTANCE mode instead of RADIANCE (weights); glass pdf() with F of the wrong side
  (pdf match); the mirror reflecting about ng (mirror law, tilted configurations)."""
import numpy as np
import pytest
from scipy import stats

from core import bsdfs

NG = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
TINT = np.array([0.9, 0.7, 0.5])

DIFFUSE_CASES = [(th, side, tilt) for th in (10, 45, 80) for side in (1, -1) for tilt in (0, 25)]
GLASS_CASES = [(ior, th, side, tilt) for ior in (1.5, 1.33) for th in (0, 30, 60, 85)
               for side in (1, -1) for tilt in (0, 20)]
M_TESTS = len(DIFFUSE_CASES) + len(GLASS_CASES)
P_MIN = 0.01 / M_TESTS


def tangent_frame(n):
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(n, a)
    t /= np.linalg.norm(t)
    return t, np.cross(n, t)


def surface(theta_deg, side, tilt_deg, n):
    """(wg, ns, ng) rows for one configuration; wg is at theta from side * ns."""
    t1, t2 = tangent_frame(NG)
    tau = np.radians(tilt_deg)
    ns = np.cos(tau) * NG + np.sin(tau) * t1
    u1 = np.cos(tau) * t1 - np.sin(tau) * NG          # ns's own tangents
    th, az = np.radians(theta_deg), np.radians(120)
    nsf = side * ns
    wg = np.cos(th) * nsf + np.sin(th) * (np.cos(az) * side * u1 + np.sin(az) * t2)
    assert np.sign(wg @ NG) == side
    rows = lambda v: np.repeat(v[None].astype(np.float32), n, axis=0)
    return rows(wg), rows(ns), rows(NG)


def params(kind, n, ior=1.0):
    return (np.full(n, kind, np.int8), np.repeat(TINT[None].astype(np.float32), n, axis=0),
            np.full(n, ior, np.float32))


def dot(a, b):
    return np.einsum("ij,ij->i", a.astype(np.float64), b.astype(np.float64))


# ----------------------------------------------------------------------------- chi-square

def chi_square_directions(ws, pdf_of, n_bands=10, n_sectors=12, grid=512):
    """p-value of sampled unit directions ws against the density pdf_of(dirs) (solid
    angle) on the sphere, and the integral of that density. Bins as the module says."""
    t, b = tangent_frame(NG)
    dz, dphi = 2.0 / grid, 2 * np.pi / grid
    zc = -1 + dz * (np.arange(grid) + 0.5)
    pc = -np.pi + dphi * (np.arange(grid) + 0.5)
    Z, P = np.meshgrid(zc, pc, indexing="ij")
    S = np.sqrt(1 - Z * Z)
    dirs = (S * np.cos(P))[..., None] * t + (S * np.sin(P))[..., None] * b + Z[..., None] * NG
    mass = pdf_of(dirs.reshape(-1, 3).astype(np.float32)).reshape(grid, grid) * dz * dphi
    total = mass.sum()
    # equal-probability bands in z, then equal-probability sectors in phi within each band
    cz = np.cumsum(mass.sum(1)) / total
    band_of_row = np.minimum((cz - 0.5 * mass.sum(1) / total) * n_bands, n_bands - 1).astype(int)
    cell_bin = np.zeros((grid, grid), int)
    for k in range(n_bands):
        rows = band_of_row == k
        m = mass[rows].sum(0)
        if m.sum() == 0:
            cell_bin[rows] = k * n_sectors
            continue
        cp = np.cumsum(m) / m.sum()
        sector = np.minimum((cp - 0.5 * m / m.sum()) * n_sectors, n_sectors - 1).astype(int)
        cell_bin[rows] = k * n_sectors + sector[None, :]
    n_bins = n_bands * n_sectors
    expected = np.bincount(cell_bin.ravel(), weights=mass.ravel(), minlength=n_bins) / total * len(ws)
    # the sampled directions' cells
    w = ws.astype(np.float64)
    z = np.clip(w @ NG, -1, 1)
    phi = np.arctan2(w @ b, w @ t)
    iz = np.minimum(((z + 1) / dz).astype(int), grid - 1)
    ip = np.minimum(((phi + np.pi) / dphi).astype(int), grid - 1)
    in_zero = pdf_of(ws) == 0
    assert not in_zero.any(), f"{in_zero.sum()} samples where pdf() is 0"
    observed = np.bincount(cell_bin[iz, ip], minlength=n_bins).astype(float)
    # merge bins expecting < 5 into one pooled bin (and that into the smallest if still < 5)
    small = expected < 5
    exp_m, obs_m = list(expected[~small]), list(observed[~small])
    if small.any():
        pe, po = expected[small].sum(), observed[small].sum()
        if pe >= 5:
            exp_m.append(pe)
            obs_m.append(po)
        else:
            i = int(np.argmin(exp_m))
            exp_m[i] += pe
            obs_m[i] += po
    exp_m, obs_m = np.array(exp_m), np.array(obs_m)
    chi2 = ((obs_m - exp_m) ** 2 / exp_m).sum()
    return stats.chi2.sf(chi2, len(exp_m) - 1), total, len(exp_m)


@pytest.mark.parametrize("theta,side,tilt", DIFFUSE_CASES)
def test_diffuse_sampling_chi_square(theta, side, tilt):
    n = 100_000
    wg, ns, ng = surface(theta, side, tilt, n)
    kind, color, ior = params(bsdfs.DIFFUSE, n)
    rng = np.random.default_rng(900 + DIFFUSE_CASES.index((theta, side, tilt)))
    ws, weight, pdf, delta = bsdfs.sample(bsdfs.BsdfParams(kind, color, ior), wg, ns, ng,
                                          rng.random((n, 3), dtype=np.float32), bsdfs.RADIANCE)
    assert not delta.any()
    rep = lambda a, m: a[:1].repeat(m, 0)
    p_value, total, bins = chi_square_directions(
        ws, lambda d: bsdfs.pdf(bsdfs.BsdfParams(rep(kind, len(d)), rep(color, len(d)), rep(ior, len(d))),
                                rep(wg, len(d)), d, rep(ns, len(d)), rep(ng, len(d))))
    assert abs(total - 1) < 2e-3, f"pdf() integrates to {total}"
    assert p_value > P_MIN, f"chi-square p = {p_value:.3g} over {bins} bins (need > {P_MIN:.2g})"


@pytest.mark.parametrize("mode", [bsdfs.RADIANCE, bsdfs.IMPORTANCE])
@pytest.mark.parametrize("theta,side,tilt", DIFFUSE_CASES + [(88, 1, 25), (88, -1, 25)])
def test_diffuse_weight_is_f_cos_over_pdf(theta, side, tilt, mode):
    """pdf(wg, ws) = sample()'s pdf; f |ws.ns| / pdf = weight (0 where f = 0). The two
    extra cases put wg inside the geometric hemisphere but below the shading one (the
    azimuth is flipped to the tilt side), where every weight must be 0."""
    n = 20_000
    if theta == 88:
        wg, ns, ng = surface(0, side, tilt, n)
        t1 = side * (NG - (NG @ ns[0]) * ns[0])             # ns's tangent towards side * ng
        t1 /= np.linalg.norm(t1)
        w = np.cos(np.radians(92)) * side * ns[0] + np.sin(np.radians(92)) * t1
        assert np.sign(w @ NG) == side and np.sign(w @ ns[0]) == -side
        wg = np.repeat(w[None].astype(np.float32), n, axis=0)
    else:
        wg, ns, ng = surface(theta, side, tilt, n)
    kind, color, ior = params(bsdfs.DIFFUSE, n)
    rng = np.random.default_rng([1900 + theta + 100 * tilt, side + 1, mode])
    ws, weight, pdf, _ = bsdfs.sample(bsdfs.BsdfParams(kind, color, ior), wg, ns, ng, rng.random((n, 3), dtype=np.float32), mode)
    np.testing.assert_allclose(np.linalg.norm(ws, axis=1), 1, atol=1e-5)
    pdf2 = bsdfs.pdf(bsdfs.BsdfParams(kind, color, ior), wg, ws, ns, ng)
    np.testing.assert_allclose(pdf2, pdf, rtol=1e-4, atol=1e-6)
    f = bsdfs.evaluate(bsdfs.BsdfParams(kind, color, ior), wg, ws, ns, ng, mode).astype(np.float64)
    cos = np.abs(dot(ws, ns))
    expect = np.where((pdf2 > 0)[:, None], f * cos[:, None] / np.where(pdf2 > 0, pdf2, 1)[:, None], 0)
    np.testing.assert_allclose(weight, expect, rtol=1e-4, atol=1e-5)
    # the weight is the albedo where the sample is on wg's geometric side and above ns
    ok = (np.sign(dot(ws, ng)) == side) & (dot(wg, ns) * side > 0)
    np.testing.assert_allclose(weight, ok[:, None] * TINT, rtol=1e-5, atol=1e-6)
    if theta == 88:
        assert not weight.any()
    else:
        assert ok.mean() > 0.5


# ----------------------------------------------------------------------------- delta BSDFs

def fresnel_dielectric(cos_i, eta_i, eta_t):
    """Unpolarised reflectance from the Fresnel equations (float64); 1 beyond TIR."""
    sin_t = eta_i / eta_t * np.sqrt(max(0.0, 1 - cos_i * cos_i))
    if sin_t >= 1:
        return 1.0
    cos_t = np.sqrt(1 - sin_t * sin_t)
    rs = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t)
    rp = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t)
    return 0.5 * (rs * rs + rp * rp)


def test_fresnel_reference():
    """The test's own Fresnel: 0.04 at normal incidence for IOR 1.5, 0 at Brewster's angle
    for p-polarised light (so the mean there is rs^2 / 2), 1 beyond the critical angle."""
    assert fresnel_dielectric(1.0, 1.0, 1.5) == pytest.approx(0.04)
    tb = np.arctan(1.5)
    ct = np.cos(np.arcsin(np.sin(tb) / 1.5))
    rs = (np.cos(tb) - 1.5 * ct) / (np.cos(tb) + 1.5 * ct)
    assert fresnel_dielectric(np.cos(tb), 1.0, 1.5) == pytest.approx(0.5 * rs * rs)
    assert fresnel_dielectric(np.cos(np.radians(45)), 1.5, 1.0) == 1.0


def assert_reflection(wg, ws, nsf):
    c = dot(wg, nsf)
    np.testing.assert_allclose(dot(ws, nsf), c, atol=2e-6)
    h = ws.astype(np.float64) + wg
    tang = h - dot(h, nsf)[:, None] * nsf
    np.testing.assert_allclose(tang, 0, atol=3e-6)        # ws + wg along the normal


def assert_refraction(wg, ws, nsf, eta_g, eta_s):
    """Snell: ws on the far side of the normal, in the plane of incidence, tangential part
    -(eta_g / eta_s) times wg's."""
    assert np.all(dot(ws, nsf) < 0)
    tg = wg - dot(wg, nsf)[:, None] * nsf
    ts = ws.astype(np.float64) - dot(ws, nsf)[:, None] * nsf
    np.testing.assert_allclose(ts, -(eta_g / eta_s) * tg, atol=3e-6)
    np.testing.assert_allclose(np.linalg.norm(ws, axis=1), 1, atol=2e-6)


@pytest.mark.parametrize("ior,theta,side,tilt", GLASS_CASES)
def test_glass_sampling(ior, theta, side, tilt):
    n = 50_000
    wg, ns, ng = surface(theta, side, tilt, n)
    kind, color, iors = params(bsdfs.GLASS, n, ior)
    u = np.random.default_rng(3000 + GLASS_CASES.index((ior, theta, side, tilt))).random((n, 3), dtype=np.float32)
    ws, w_rad, pdf, delta = bsdfs.sample(bsdfs.BsdfParams(kind, color, iors), wg, ns, ng, u, bsdfs.RADIANCE)
    ws_i, w_imp, pdf_i, _ = bsdfs.sample(bsdfs.BsdfParams(kind, color, iors), wg, ns, ng, u, bsdfs.IMPORTANCE)
    assert delta.all()
    np.testing.assert_array_equal(ws, ws_i)
    np.testing.assert_array_equal(pdf, pdf_i)
    nsf = side * ns[:1].astype(np.float64)
    nsf = np.repeat(nsf, n, axis=0)
    eta_g, eta_s = (1.0, ior) if side > 0 else (ior, 1.0)
    cos_g = float(dot(wg[:1], nsf[:1])[0])
    F = fresnel_dielectric(cos_g, eta_g, eta_s)
    refl = dot(ws, nsf) > 0

    # lobe choice: reflection with probability F
    k = int(refl.sum())
    if F == 1.0:
        assert k == n, "total internal reflection must always reflect"
    else:
        p_value = stats.binomtest(k, n, F).pvalue
        assert p_value > P_MIN, f"{k}/{n} reflections, Fresnel F = {F:.5f}: p = {p_value:.3g}"

    # directions: mirror law, Snell's law
    assert_reflection(wg[refl], ws[refl], nsf[refl])
    if (~refl).any():
        assert_refraction(wg[~refl], ws[~refl], nsf[~refl], eta_g, eta_s)

    # weights: tint, tint (eta_g / eta_s)^2 on camera paths, 0 on the wrong geometric side
    geo_ok = np.where(refl, np.sign(dot(ws, ng)) == side, np.sign(dot(ws, ng)) == -side)
    scale = np.where(refl, 1.0, (eta_g / eta_s) ** 2)
    np.testing.assert_allclose(w_rad, (geo_ok * scale)[:, None] * TINT, rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(w_imp, geo_ok[:, None] * TINT, rtol=2e-5, atol=1e-7)
    if tilt == 0:
        assert geo_ok.all()

    # densities: the pseudo-density, pdf() agrees, reverse density of a vanishingly rough lobe
    prob = np.where(refl, F, 1 - F)
    pseudo = prob * np.where(refl, 1.0, eta_s / eta_g) / abs(cos_g)
    np.testing.assert_allclose(pdf, pseudo, rtol=1e-4)
    g = geo_ok
    mg = bsdfs.BsdfParams(kind[g], color[g], iors[g])
    np.testing.assert_allclose(bsdfs.pdf(mg, wg[g], ws[g], ns[g], ng[g]), pdf[g], rtol=1e-4)
    rev = bsdfs.pdf(mg, ws[g], wg[g], ns[g], ng[g])
    cos_s = np.abs(dot(ws[g], nsf[g]))
    ratio = np.where(refl[g], 1.0, (eta_g / eta_s) ** 2 * abs(cos_g) / cos_s)
    np.testing.assert_allclose(rev / pdf[g], ratio, rtol=1e-4)


@pytest.mark.parametrize("theta,side,tilt", [(th, s, t) for th in (0, 30, 60, 85) for s in (1, -1) for t in (0, 20)])
def test_mirror_sampling(theta, side, tilt):
    """Mirror: ws is wg reflected about the shading normal, weight = tint (0 if that lands
    on the wrong geometric side), the same in both modes; pdf = pdf(wg, ws) = 1/|wg.ns| and
    the reverse pdf equals it (reflection keeps the angle)."""
    n = 1000
    wg, ns, ng = surface(theta, side, tilt, n)
    kind, color, ior = params(bsdfs.MIRROR, n)
    u = np.random.default_rng(7).random((n, 3), dtype=np.float32)
    nsf = np.repeat(side * ns[:1].astype(np.float64), n, axis=0)
    for mode in (bsdfs.RADIANCE, bsdfs.IMPORTANCE):
        ws, weight, pdf, delta = bsdfs.sample(bsdfs.BsdfParams(kind, color, ior), wg, ns, ng, u, mode)
        assert delta.all()
        assert_reflection(wg, ws, nsf)
        ok = np.sign(dot(ws, ng)) == side
        np.testing.assert_allclose(weight, ok[:, None] * TINT, rtol=1e-6)
        cos_g = dot(wg, nsf)
        np.testing.assert_allclose(pdf, 1 / cos_g, rtol=1e-5)
        m = bsdfs.BsdfParams(kind, color, ior)
        np.testing.assert_allclose(bsdfs.pdf(m, wg, ws, ns, ng), pdf, rtol=1e-5)
        np.testing.assert_allclose(bsdfs.pdf(m, ws, wg, ns, ng), pdf, rtol=1e-4)
        assert not bsdfs.evaluate(m, wg, ws, ns, ng, mode).any()
