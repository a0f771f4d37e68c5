"""Materials: rough conductor, rough dielectric (Glass / Refraction), the
Principled-style layered material, Mix, textures and vertex colours.

Sampling (test 1 of the issue): every configuration is a surface from test_bsdfs
(generic ng, optional shading-normal tilt, wg at theta on either side). Per side of the
shading normal (reflection / transmission hemisphere) the non-delta samples are binned
around that side's lobe peak (mirror or Snell direction): psi = pi s^3 from the peak
(fine near it, so roughness 0.05 lobes resolve), azimuth around it, equal-probability
bins from a midpoint grid of pdf(); chi-square p > 0.01 / M (Bonferroni over all M
chi-square and binomial tests of this file). A binomial test checks that the fraction of
samples on each side equals pdf()'s integral there (catches a wrong normalisation that
the shape test cannot). Samples where pdf() is 0 (below the shading horizon of a
reflection lobe, a microfacet refraction ending on the reflection side) are "lost":
sample() gives them pdf 0 and they are not counted; their mass is exactly what pdf()
does not integrate to (the binomial test sees it otherwise).
Also: pdf() = the sampling pdf, f |cos| / pdf = the weight, eval_pdf = (evaluate, pdf,
swapped pdf), and the adjoint: f(wg, ws) in IMPORTANCE mode equals f(ws, wg) in RADIANCE
mode (the eta^2 only where the walk carries radiance).

White furnace (test 2 of the issue): see the section's comment further down.

Breakages seen to fail (each patched into core for one run, then restored):
  the separable G1 G1 in place of the height-correlated G2 (conductor furnace at 45-85
  degrees and the loss trend, 13 tests); the eta^2 of the rough dielectric in the wrong
  transport mode (both-mode furnace, 32 tests); the Principled diffuse base without the
  coating's transmission on the way in (albedo 1.15 at 85 degrees, specular 2); the metal
  lobe of the Principled 5% too bright (metallic 1 no longer equals the conductor); the
  Mix picking its components with 1 - k in place of k (albedo 0.81 vs 0.69); the
  Principled's or the Multiscatter conductor's view-dependent factors taken at wg in
  importance mode too (the adjoint check, 40 and 10 tests); the diffuse base not layered
  under the specular layer, or Multiscatter GGX without its energy factors (white albedo
  1.1 and 0.6-0.9, 15 and 4 tests)."""
import sys

import numpy as np
import pytest
from scipy import stats

from core import bsdfs
from core.bsdfs import microfacet as mf

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_bsdfs import NG, dot, surface  # noqa: E402

TINT = np.array([0.9, 0.7, 0.5])


def params(kind, n, color=TINT, **kw):
    d = dict(color=np.repeat(np.asarray(color, np.float32)[None], n, 0),
             ior=np.full(n, kw.pop("ior", 1.5), np.float32))
    for k, v in kw.items():
        d[k] = np.tile(np.float32(v), (n, 1)) if np.ndim(v) else np.full(n, v, bool if isinstance(v, bool) else np.float32)
    return bsdfs.BsdfParams(np.full(n, kind, np.int8), **d)


def mix_params(n, a, b, factor):
    """A MIX row over a two-row table (a, b are single-row BsdfParams)."""
    rows = [a, b]
    table = bsdfs.BsdfParams(*[np.concatenate([getattr(r, f) for r in rows]) for f in
                               ("kind", "color", "ior", "alpha", "metallic", "transmission", "specular",
                                "transmission_only", "mix_a", "mix_b", "mix_factor", "delta_only")])
    m = bsdfs.BsdfParams(np.full(n, bsdfs.MIX, np.int8), np.ones((n, 3), np.float32), np.ones(n, np.float32),
                         mix_a=np.zeros(n, np.int32), mix_b=np.ones(n, np.int32),
                         mix_factor=np.full(n, factor, np.float32), delta_only=np.zeros(n, bool))
    m.table = table
    return m


def material(name, n):
    """BsdfParams of n rows for a named test material."""
    kind, kw = MATERIALS[name]
    if kind == "mix":
        a, b, k = kw
        return mix_params(n, material(a, 1), material(b, 1), k)
    return params(kind, n, **kw)


MATERIALS = {
    "cond.05": (bsdfs.CONDUCTOR, dict(alpha=0.05 ** 2)),
    "cond.3": (bsdfs.CONDUCTOR, dict(alpha=0.3 ** 2)),
    "cond.8": (bsdfs.CONDUCTOR, dict(alpha=0.8 ** 2)),
    "glass.05": (bsdfs.DIELECTRIC, dict(alpha=0.05 ** 2)),
    "glass.3": (bsdfs.DIELECTRIC, dict(alpha=0.3 ** 2)),
    "glass.8": (bsdfs.DIELECTRIC, dict(alpha=0.8 ** 2)),
    "glass.3w": (bsdfs.DIELECTRIC, dict(alpha=0.3 ** 2, ior=1.33)),
    "glass.05w": (bsdfs.DIELECTRIC, dict(alpha=0.05 ** 2, ior=1.33)),
    "refr.3": (bsdfs.DIELECTRIC, dict(alpha=0.3 ** 2, transmission_only=True)),
    "princ.3": (bsdfs.PRINCIPLED, dict(alpha=0.3 ** 2, metallic=0.3, transmission=0.4)),
    "princ.8": (bsdfs.PRINCIPLED, dict(alpha=0.8 ** 2, metallic=0.5, transmission=0.3, ior=1.33)),
    "princ0": (bsdfs.PRINCIPLED, dict(alpha=0.0, metallic=0.3, transmission=0.4)),
    "plastic.05": (bsdfs.PRINCIPLED, dict(alpha=0.05 ** 2)),
    # Multiscatter GGX: view-dependent energy factors (the adjoint differs from radiance mode)
    "plastic.5ms": (bsdfs.PRINCIPLED, dict(alpha=0.5 ** 2, metallic=0.3, multiscatter=True)),
    "cond.5ms": (bsdfs.CONDUCTOR, dict(alpha=0.5 ** 2, multiscatter=True)),
    "princ.5v1": (bsdfs.PRINCIPLED, dict(alpha=0.5 ** 2, metallic=0.3, transmission=0.2, principled_v1=True)),
    # Blender 4's coat: a rough GGX layer over a rough base, and over delta lobes
    "coat.4": (bsdfs.PRINCIPLED, dict(alpha=0.4 ** 2, metallic=0.3, multiscatter=True, coat=0.8, coat_alpha=0.15 ** 2,
                                      coat_ior=1.6, coat_tint=(0.9, 0.6, 0.4))),
    "coat0": (bsdfs.PRINCIPLED, dict(alpha=0.0, transmission=0.3, coat=1.0, coat_alpha=0.2 ** 2, coat_ior=1.5,
                                     coat_tint=(0.7, 0.8, 1.0))),
    "mix": ("mix", ("cond.3", "diffuse", 0.6)),
    "mixdelta": ("mix", ("mirror", "glass.3", 0.5)),
    "diffuse": (bsdfs.DIFFUSE, {}),
    "mirror": (bsdfs.MIRROR, {}),
}

SAMPLED = ["cond.05", "cond.3", "cond.8", "glass.05", "glass.3", "glass.8", "glass.3w", "glass.05w", "refr.3",
           "princ.3", "princ.8", "princ0", "plastic.05", "plastic.5ms", "cond.5ms", "princ.5v1",
           "coat.4", "coat0", "mix", "mixdelta"]
ANGLES = [(0, 1, 0), (45, 1, 20), (80, 1, 0), (60, -1, 0), (85, -1, 20)]
CASES = [(name, th, side, tilt) for name in SAMPLED for th, side, tilt in ANGLES]
# chi-square and binomial per hemisphere (the counts that ran are below M)
M_TESTS = 4 * len(CASES)
P_MIN = 0.01 / M_TESTS
N_SAMPLES = 60_000


def peak(wg, nsf, eta_g, eta_s, transmit):
    """The lobe's centre on one side: mirror direction, or Snell refraction (-n under TIR)."""
    c = wg @ nsf
    if not transmit:
        return 2 * c * nsf - wg
    eta = eta_g / eta_s
    s2 = eta * eta * (1 - c * c)
    if s2 >= 1:
        return -nsf
    return -eta * wg + (eta * c - np.sqrt(1 - s2)) * nsf


def _dirs(frame, psi, phi):
    t, b, c = frame
    return (np.sin(psi) * np.cos(phi))[..., None] * t + (np.sin(psi) * np.sin(phi))[..., None] * b + np.cos(psi)[..., None] * c


def chi_square_around(ws, pdf_of, nsf, hemi, center, n_bands=8, n_sectors=10, sub=8):
    """p-value of directions against pdf_of (solid angle) restricted to one hemisphere of
    the shading normal nsf: cells in polar coordinates (psi, phi) around the lobe centre,
    psi geometric from 1e-6 (a roughness-0.05 refraction lobe is ~1e-3 wide), midpoint
    masses, cells cut by the horizon integrated on a sub x sub grid; equal-probability
    bins as in test_bsdfs. Returns (p, mass of pdf_of on the hemisphere, bins)."""
    c = center / np.linalg.norm(center)
    a = np.array([1.0, 0, 0]) if abs(c[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(c, a)
    t /= np.linalg.norm(t)
    frame = (t, np.cross(c, t), c)
    # plus a uniform grid: a refraction limited by total internal reflection piles up at the
    # horizon, where the geometric bands alone (5% wide there) misjudge its steep density
    pe = np.unique(np.concatenate([[0.0], np.geomspace(1e-6, np.pi, 480), np.linspace(0, np.pi, 721)]))
    fe = np.linspace(-np.pi, np.pi, 129)
    P, F = np.meshgrid(0.5 * (pe[1:] + pe[:-1]), 0.5 * (fe[1:] + fe[:-1]), indexing="ij")
    dA = (np.cos(pe[:-1]) - np.cos(pe[1:]))[:, None] * np.diff(fe)[None, :]
    mass = pdf_of(_dirs(frame, P, F).reshape(-1, 3)).reshape(P.shape) * dA
    # cells the horizon cuts: corners on both sides
    zc = _dirs(frame, *np.meshgrid(pe, fe, indexing="ij")) @ nsf * hemi
    cut = np.nonzero((np.minimum.reduce([zc[:-1, :-1], zc[1:, :-1], zc[:-1, 1:], zc[1:, 1:]]) < 0) &
                     (np.maximum.reduce([zc[:-1, :-1], zc[1:, :-1], zc[:-1, 1:], zc[1:, 1:]]) > 0))
    if len(cut[0]):
        q = (np.arange(sub) + 0.5) / sub
        i, j = cut
        c0, c1 = np.cos(pe[i]), np.cos(pe[i + 1])
        cs = c0[:, None] + (c1 - c0)[:, None] * q[None]       # uniform in cos psi: equal areas
        ps = np.arccos(np.clip(cs, -1, 1))
        fs = fe[j][:, None] + np.diff(fe)[j][:, None] * q[None]
        PS, FS = np.repeat(ps, sub, 1), np.tile(fs, (1, sub))
        mass[i, j] = pdf_of(_dirs(frame, PS, FS).reshape(-1, 3)).reshape(len(i), -1).mean(1) * dA[i, j]
    total = mass.sum()
    if not total > 0:
        return 1.0, 0.0, 0
    rowm = mass.sum(1)
    cum = np.cumsum(rowm) / total
    band = np.minimum((cum - 0.5 * rowm / total) * n_bands, n_bands - 1).astype(int)
    cell = np.zeros(P.shape, int)
    for k in range(n_bands):
        rows = band == k
        m = mass[rows].sum(0)
        if m.sum() == 0:
            cell[rows] = k * n_sectors
            continue
        cp = np.cumsum(m) / m.sum()
        cell[rows] = k * n_sectors + np.minimum((cp - 0.5 * m / m.sum()) * n_sectors, n_sectors - 1).astype(int)[None]
    nb = n_bands * n_sectors
    expected = np.bincount(cell.ravel(), weights=mass.ravel(), minlength=nb) / total * len(ws)
    w = ws.astype(np.float64)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    # atan2, not arccos: near the centre arccos of a dot product has lost half its digits
    psi = np.arctan2(np.linalg.norm(np.cross(w, c), axis=1), w @ c)
    ip = np.clip(np.searchsorted(pe, psi) - 1, 0, P.shape[0] - 1)
    jf = np.clip(np.searchsorted(fe, np.arctan2(w @ frame[1], w @ frame[0])) - 1, 0, P.shape[1] - 1)
    observed = np.bincount(cell[ip, jf], minlength=nb).astype(float)
    small = expected < 5
    e, o = list(expected[~small]), list(observed[~small])
    if len(e) < 2:
        return 1.0, total, 1
    if small.any():
        i = int(np.argmin(e))
        e[i] += expected[small].sum()
        o[i] += observed[small].sum()
    e, o = np.array(e), np.array(o)
    chi2 = ((o - e) ** 2 / e).sum()
    return stats.chi2.sf(chi2, len(e) - 1), total, len(e)


def draw(name, theta, side, tilt, mode=bsdfs.RADIANCE, n=N_SAMPLES, seed=0):
    wg, ns, ng = surface(theta, side, tilt, n)
    m = material(name, n)
    key = [SAMPLED.index(name) if name in SAMPLED else 99, theta, side + 1, tilt, mode, seed]
    u = np.random.default_rng(key).random((n, 3), dtype=np.float32)
    return (wg, ns, ng, m) + bsdfs.sample(m, wg, ns, ng, u, mode)


@pytest.mark.parametrize("name,theta,side,tilt", CASES)
def test_sampling_chi_square(name, theta, side, tilt):
    wg, ns, ng, m, ws, weight, pdf, delta = draw(name, theta, side, tilt)
    n = len(wg)
    one = m.take(np.zeros(1, int))
    rep = lambda a, k: np.repeat(a[:1], k, 0)

    def pdf_of(d, hemi):
        k = len(d)
        p = bsdfs.pdf(one.take(np.zeros(k, int)), rep(wg, k), d, rep(ns, k), rep(ng, k), np.zeros(k, bool))
        return p * (np.sign(dot(d, rep(nsf, k))) == hemi)

    nsf = (side * ns[0]).astype(np.float32)[None]
    ior = float(m.ior[0]) if m.kind[0] != bsdfs.MIX else 1.5
    eta_g, eta_s = (1.0, ior) if side > 0 else (ior, 1.0)
    nd = ~delta
    valid = pdf > 0     # sample() gives pdf 0 to lost samples (the mass pdf() lacks)
    ran = 0
    for hemi in (1, -1):
        on = nd & valid & (np.sign(dot(ws, np.repeat(nsf, n, 0))) == hemi)
        center = peak(wg[0].astype(np.float64), nsf[0].astype(np.float64), eta_g, eta_s, hemi < 0)
        p_of = lambda d: pdf_of(d, hemi)
        frame = nsf[0].astype(np.float64)
        if on.sum() < 200:
            # too few samples for a shape test: the density must be small there too
            _, mass, _ = chi_square_around(ws[:1], p_of, frame, hemi, center)
            assert mass * n < 200 + 5 * np.sqrt(200), f"{name}: pdf() puts {mass:.3g} on side {hemi}, sampling {on.sum()}"
            continue
        p_value, mass, bins = chi_square_around(ws[on], p_of, frame, hemi, center)
        assert p_value > P_MIN, f"{name} side {hemi}: chi-square p = {p_value:.3g} over {bins} bins"
        # the fraction landing on this side is pdf()'s mass there
        p_bin = stats.binomtest(int(on.sum()), n, min(mass, 1.0)).pvalue
        assert p_bin > P_MIN, f"{name} side {hemi}: {on.sum()}/{n} samples, pdf() integrates to {mass:.5f}"
        ran += 2
    assert ran > 0


@pytest.mark.parametrize("mode", [bsdfs.RADIANCE, bsdfs.IMPORTANCE])
@pytest.mark.parametrize("name,theta,side,tilt", CASES)
def test_weights_and_densities(name, theta, side, tilt, mode):
    wg, ns, ng, m, ws, weight, pdf, delta = draw(name, theta, side, tilt, mode, n=8000, seed=1)
    ok = pdf > 0
    assert np.all(np.isfinite(weight)) and np.all(weight >= 0) and np.all(np.isfinite(pdf))
    assert not weight[~ok].any(), "a sample without density carries weight"
    # pdf() with the sampled lobe's delta flag reproduces the sampling density; pdf()
    # recomputes the (generalised) half vector from float32 ws, ill-conditioned for
    # refraction close to the critical angle: 99.5% to 1e-4, all to 5%
    p2 = bsdfs.pdf(m, wg, ws, ns, ng, delta)
    r = p2[ok] / pdf[ok]
    assert np.quantile(np.abs(r - 1), 0.99) < 1e-3 and np.abs(r - 1).max() < 5e-2, np.abs(r - 1).max()
    # weight = f |cos| / pdf for non-delta samples
    f, fwd, rev = bsdfs.eval_pdf(m, wg, ws, ns, ng, mode)
    nd = ok & ~delta
    cos = np.abs(dot(ws, ns))
    expect = f[nd] * (cos[nd] / pdf[nd])[:, None]
    good = np.abs(r - 1)[~delta[ok]] < 1e-3
    np.testing.assert_allclose(weight[nd][good], expect[good], rtol=2e-3, atol=1e-5)
    # eval_pdf is (evaluate, pdf, pdf with swapped arguments), non-delta parts
    np.testing.assert_allclose(f, bsdfs.evaluate(m, wg, ws, ns, ng, mode), rtol=1e-5, atol=1e-7)
    nod = np.zeros(len(wg), bool)
    np.testing.assert_allclose(fwd, bsdfs.pdf(m, wg, ws, ns, ng, nod), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(rev, bsdfs.pdf(m, ws, wg, ns, ng, nod), rtol=1e-5, atol=1e-9)
    # adjoint: importance-mode f(wg, ws) is radiance-mode f(ws, wg)
    other = bsdfs.RADIANCE if mode == bsdfs.IMPORTANCE else bsdfs.IMPORTANCE
    f_sw = bsdfs.evaluate(m, ws, wg, ns, ng, other)
    np.testing.assert_allclose(f[nd], f_sw[nd], rtol=2e-3, atol=1e-6)
    # delta samples: the pseudo-density of a vanishingly rough lobe, reverse via delta=True
    d = delta & (weight.max(1) > 0)
    if d.any():
        i = np.nonzero(d)[0]
        rev_d = bsdfs.pdf(m.take(i), ws[i], wg[i], ns[i], ng[i], np.ones(len(i), bool))
        assert np.all(rev_d > 0)
        # a mirror reflection keeps the angle: its reverse pseudo-density is the forward one
        refl = np.sign(dot(ws[i], ng[i])) == side
        np.testing.assert_allclose(rev_d[refl], pdf[i][refl], rtol=1e-4)



@pytest.mark.parametrize("name", SAMPLED)
def test_sampling_is_the_same_in_both_modes(name):
    """The sampled directions, densities and delta flags do not depend on the transport
    mode (only the weights do): the chi-square tests above, run in RADIANCE mode, cover
    IMPORTANCE mode too."""
    for theta, side, tilt in ANGLES:
        wg, ns, ng = surface(theta, side, tilt, 4000)
        m = material(name, 4000)
        u = np.random.default_rng([7, theta, side + 1, tilt]).random((4000, 3), dtype=np.float32)
        a = bsdfs.sample(m, wg, ns, ng, u, bsdfs.RADIANCE)
        b = bsdfs.sample(m, wg, ns, ng, u, bsdfs.IMPORTANCE)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])


# ----------------------------------------------------------------------------- white furnace
#
# A white (colour 1) surface lit from every direction reflects (and
# transmits) its directional albedo E(wg) = integral of f |cos| dws, estimated here as the
# mean sample weight of N_FURNACE samples (the estimator the walks use). Its standard error
# se is measured from the same samples; every comparison allows Z_FURNACE se, z from the
# normal quantile at a family-wise false alarm of 1e-2 over all M_FURNACE comparisons of
# this section (Bonferroni, two-sided), plus 2e-6 (float32 rounding of the weights, which
# are exact for the smooth lobes and have se 0). Against a reference value se is at least
# sqrt(E_ref (1 - E_ref) / N) (see within()).
#
# The reference E_ref is an independent numeric integral of the same single-scattering
# model (the formulas below, not core's code): over microfacet normals h,
#   E = int D(h) |wg.h| / |wg.n| [F G2(wg, w_r) 1{w_r above} + (1-F) G2(wg, w_t) 1{w_t below}] dh
# (the conductor has F = 1; the Refraction BSDF drops the reflection term and the 1 - F),
# which is the importance-mode albedo (the radiance mode multiplies transmission by
# (eta_g / eta_s)^2). The h integral uses D(h) cos(h) dh = dxi dphi / 2pi with
# tan^2(theta_h) = alpha^2 xi / (1 - xi), then xi = 1 - s^2 (the integrand grows like
# 1 / sqrt(1 - xi) at the horizon), midpoint rule 768 x 768: converged to ~1e-5, far below se.
# Known figure: at alpha = 1 and normal incidence D = 1/pi, Lambda = (1/cos - 1) / 2 and
# E = 1 - ln 2 exactly.

N_FURNACE = 40_000
FURNACE_ROUGH = (0.05, 0.3, 0.5, 0.8, 1.0)
FURNACE_THETA = (0, 45, 70, 85)
# single-scattering GGX loses energy: 1 - E at normal incidence per roughness (from the
# reference integral; Multiscatter GGX gives these back), checked against core below
LOSS_NORMAL = {0.05: 0.0, 0.3: 0.0093, 0.5: 0.0842, 0.8: 0.4448, 1.0: 0.6931}
SIDES = (1, -1)
DIELECTRIC_CASES = ([(r, th, side, 1.5, False) for r in (0.05, 0.3, 0.8) for th in (0, 45, 85) for side in SIDES]
                    + [(0.3, th, side, 1.33, False) for th in (45, 85) for side in SIDES]
                    + [(r, th, side, 1.5, True) for r in (0.3, 0.8) for th in (0, 85) for side in SIDES])
# edge values: metallic, transmission 0 / 1, roughness 0 / 1, specular scale 0 / 2
# (Blender's Specular IOR Level 0 / 1), and roughness 0.5 with specular 2
PRINCIPLED_EDGES = ([(met, tr, r, spec) for met in (0.0, 1.0) for tr in (0.0, 1.0) for r in (0.0, 1.0)
                     for spec in (0.0, 2.0)] + [(met, tr, 0.5, 2.0) for met in (0.0, 1.0) for tr in (0.0, 1.0)])
PRINCIPLED_ANGLES = [(0, 1), (60, 1), (85, 1), (45, -1), (85, -1)]
# white Multiscatter Principled keeps (nearly) all energy: (metallic, roughness, view angle)
WHITE_PRINCIPLED = [(met, r, th) for met in (0.0, 1.0) for r in (0.25, 0.5, 1.0) for th in (0, 45, 70)]
M_FURNACE = (len(FURNACE_ROUGH) * len(FURNACE_THETA) + 1 + 2 * len(DIELECTRIC_CASES)
             + 2 * len(PRINCIPLED_EDGES) * len(PRINCIPLED_ANGLES) + 2 * 3 + 2 + 2 * 2 * 2 + len(WHITE_PRINCIPLED) + 4)
Z_FURNACE = stats.norm.isf(0.01 / (2 * M_FURNACE))


def ggx_albedo(theta, alpha, eta_g=1.0, eta_s=None, transmission_only=False, n=768):
    """Independent reference: directional albedo (importance mode) of single-scattering
    GGX with height-correlated Smith G2; eta_s None is the conductor (F = 1)."""
    wo = np.array([np.sin(theta), 0.0, np.cos(theta)])
    sq = (np.arange(n) + 0.5) / n
    S, P = np.meshgrid(sq, (np.arange(n) + 0.5) / n * 2 * np.pi, indexing="ij")
    xi = 1 - S * S
    tan2 = alpha ** 2 * xi / (1 - xi)
    ch = 1 / np.sqrt(1 + tan2)
    sh = np.sqrt(tan2) * ch
    h = np.stack([sh * np.cos(P), sh * np.sin(P), ch], -1)
    woh = h @ wo

    def lam(w):
        c2 = np.maximum(w[..., 2] ** 2, 1e-30)
        return 0.5 * (np.sqrt(1 + alpha ** 2 * np.maximum(1 - c2, 0) / c2) - 1)

    wr = 2 * woh[..., None] * h - wo
    refl = (wr[..., 2] > 0) / (1 + lam(wo) + lam(wr))
    if eta_s is None:
        val = refl
    else:
        eta = eta_g / eta_s
        c = np.clip(woh, 0, 1)
        s2t = eta * eta * (1 - c * c)
        tir = s2t >= 1
        ct = np.sqrt(np.maximum(0, 1 - s2t))
        rs = (eta * c - ct) / np.maximum(eta * c + ct, 1e-300)
        rp = (c - eta * ct) / np.maximum(c + eta * ct, 1e-300)
        F = np.where(tir, 1.0, 0.5 * (rs * rs + rp * rp))
        wt = -eta * wo + (eta * c - ct)[..., None] * h
        trans = (~tir & (wt[..., 2] < 0)) / (1 + lam(wo) + lam(wt))
        val = trans if transmission_only else F * refl + (1 - F) * trans
    integrand = np.where(woh > 0, woh / (wo[2] * ch), 0.0) * val
    return float((integrand * 2 * S).mean())


def white_albedo(m, theta, side, mode, seed):
    """(mean weight, its standard error, per-sample weights, ws, wg, ns) of a white surface."""
    n = len(m)
    wg, ns, ng = surface(theta, side, 0, n)
    u = np.random.default_rng([seed, theta, side + 1]).random((n, 3), dtype=np.float32)
    ws, weight, pdf, delta = bsdfs.sample(m, wg, ns, ng, u, mode)
    assert np.all(np.isfinite(weight)) and np.all(weight >= 0)
    x = weight.astype(np.float64).mean(1)
    return x.mean(), x.std(ddof=1) / np.sqrt(n), x, ws, wg, ns


def within(est, se, ref, what, n=N_FURNACE):
    # a loss of probability ~1e-5 (a near-mirror's GGX tail below the horizon) is seldom
    # seen in n samples, so the measured se can be ~0 while the estimate is off by ~1e-5:
    # weights in [0, 1] have variance <= E (1 - E) (Bhatia-Davis), the floor used here
    se = max(se, np.sqrt(max(ref * (1 - ref), 0.0) / n))
    tol = Z_FURNACE * se + 2e-6
    assert abs(est - ref) <= tol, f"{what}: albedo {est:.5f} vs reference {ref:.5f} ({(est - ref) / max(se, 1e-12):.1f} se, se {se:.2g})"


def test_ggx_reference_known_figures():
    """The reference integral itself: 1 - ln 2 at alpha 1, normal incidence (closed form);
    a near-mirror keeps everything; a smooth-ish dielectric at normal incidence splits into
    R + T = 1 with no loss."""
    assert ggx_albedo(0.0, 1.0) == pytest.approx(1 - np.log(2), abs=1e-5)
    assert ggx_albedo(0.0, 1e-4) == pytest.approx(1.0, abs=1e-5)
    assert ggx_albedo(0.0, 1e-4, 1.0, 1.5) == pytest.approx(1.0, abs=1e-4)
    for r, loss in LOSS_NORMAL.items():
        assert 1 - ggx_albedo(0.0, r * r) == pytest.approx(loss, abs=1e-4)


@pytest.mark.parametrize("rough", FURNACE_ROUGH)
def test_white_furnace_rough_conductor(rough):
    """Colour 1: the albedo is <= 1 at every angle, equals the independent single-scattering
    integral at every angle, and the loss grows with roughness at normal incidence (and at
    45 degrees); at roughness 1 and normal incidence it is 1 - ln 2. Both modes give the
    same weights (the BRDF is symmetric)."""
    alpha = rough * rough
    m = params(bsdfs.CONDUCTOR, N_FURNACE, color=(1, 1, 1), alpha=alpha)
    for th in FURNACE_THETA:
        est, se, x, *_ = white_albedo(m, th, 1, bsdfs.RADIANCE, 7)
        assert est <= 1 + Z_FURNACE * se + 2e-6, f"roughness {rough}, {th} deg: albedo {est:.5f} > 1"
        within(est, se, ggx_albedo(np.radians(th), alpha), f"conductor roughness {rough} at {th} deg")
        est_i, _, x_i, *_ = white_albedo(m, th, 1, bsdfs.IMPORTANCE, 7)
        np.testing.assert_allclose(x_i, x, rtol=1e-6)
        if rough == 1.0 and th == 0:
            within(est, se, 1 - np.log(2), "conductor roughness 1, normal incidence (1 - ln 2)")


def test_conductor_loss_grows_with_roughness():
    """The single-scattering loss 1 - E grows with roughness at 0 and 45 degrees (at
    grazing angles it does not: roughness 0.5 loses less than 0.3 at 85 degrees, as the
    reference integral says too); consecutive roughnesses differ by >> se."""
    for th in (0, 45):
        E = [white_albedo(params(bsdfs.CONDUCTOR, N_FURNACE, color=(1, 1, 1), alpha=r * r), th, 1,
                          bsdfs.RADIANCE, 8)[:2] for r in FURNACE_ROUGH]
        for (e0, s0), (e1, s1) in zip(E[:-1], E[1:]):
            assert e1 < e0 - Z_FURNACE * np.hypot(s0, s1) or (e0 == e1 == 1.0), f"{th} deg: albedo {e0:.5f} -> {e1:.5f}"


@pytest.mark.parametrize("rough,theta,side,ior,tonly", DIELECTRIC_CASES)
def test_white_furnace_rough_dielectric(rough, theta, side, ior, tonly):
    """Colour 1 Glass (reflection + transmission) and Refraction BSDFs, from either side:
    importance mode reflects + transmits the reference albedo (<= 1); radiance mode carries
    the same energy once the transmitted samples' (eta_g / eta_s)^2 is divided out (sample
    by sample, the same random numbers)."""
    alpha = rough * rough
    m = params(bsdfs.DIELECTRIC, N_FURNACE, color=(1, 1, 1), alpha=alpha, ior=ior, transmission_only=tonly)
    eta_g, eta_s = (1.0, ior) if side > 0 else (ior, 1.0)
    est, se, x_i, ws, wg, ns = white_albedo(m, theta, side, bsdfs.IMPORTANCE, 9)
    ref = ggx_albedo(np.radians(theta), alpha, eta_g, eta_s, tonly)
    assert est <= 1 + Z_FURNACE * se + 2e-6, f"albedo {est:.5f} > 1"
    within(est, se, ref, f"dielectric roughness {rough} IOR {ior} side {side} at {theta} deg")
    _, _, x_r, ws_r, _, _ = white_albedo(m, theta, side, bsdfs.RADIANCE, 9)
    np.testing.assert_array_equal(ws_r, ws)
    transmitted = np.sign(dot(ws, ns)) != side
    scale = np.where(transmitted, (eta_s / eta_g) ** 2, 1.0)
    np.testing.assert_allclose(x_r * scale, x_i, rtol=1e-5, atol=1e-7)
    if not tonly and rough == 0.05 and theta == 0:
        assert est == pytest.approx(1.0, abs=1e-3)      # no loss when nearly smooth


@pytest.mark.parametrize("ms", (False, True))
@pytest.mark.parametrize("met,tr,rough,spec", PRINCIPLED_EDGES)
def test_white_furnace_principled_edges(met, tr, rough, spec, ms):
    """Principled with base colour 1 and metallic, transmission, roughness and the specular
    scale at their edge values (and roughness 0.5), GGX and Multiscatter GGX: albedo <= 1 at
    normal, oblique and grazing view directions from outside and inside (radiance mode,
    refraction's (eta_g / eta_s)^2 divided out). Only the view direction's albedo is bounded:
    like Cycles' the layering and energy factors depend on the view direction, so the BSDF
    is not reciprocal and the adjoint (importance mode) albedo exceeds 1 at grazing light
    (1.5 for a smooth coat at 85 degrees), as Cycles' BSDF integrated over view directions
    does. 2e-3 allows the tables' linear interpolation (a white Multiscatter metal reflects
    E / E_table)."""
    m = params(bsdfs.PRINCIPLED, N_FURNACE // 2, color=(1, 1, 1), alpha=rough * rough, metallic=met,
               transmission=tr, specular=spec, ior=1.5, multiscatter=ms)
    for th, side in PRINCIPLED_ANGLES:
        eta_g, eta_s = (1.0, 1.5) if side > 0 else (1.5, 1.0)
        est, se, x, ws, wg, ns = white_albedo(m, th, side, bsdfs.RADIANCE, 10)
        x = x * np.where(np.sign(dot(ws, ns)) != side, (eta_s / eta_g) ** 2, 1.0)
        est, se = x.mean(), x.std(ddof=1) / np.sqrt(len(x))
        assert est <= 1 + Z_FURNACE * se + 2e-3 * ms + 2e-6, (
            f"metallic {met} transmission {tr} roughness {rough} specular {spec} multiscatter {ms}, {th} deg "
            f"side {side}: albedo {est:.5f} (se {se:.2g}) > 1")


@pytest.mark.parametrize("rough", (0.3, 0.8))
def test_principled_pure_lobes_are_the_pure_bsdfs(rough):
    """Metallic 1 is the rough conductor (with Multiscatter GGX: the conductor row with
    `multiscatter`) and transmission 1 the rough glass (the material table maps them to
    those kinds; the Principled code must agree): equal albedos within the standard error
    of the difference, at normal and grazing incidence, in both modes (the metal's energy
    factor is taken at wg in one, at ws in the other). The glass is white: tinted, the two
    differ (test_principled_glass_tints_refraction_by_the_root_of_its_colour)."""
    a = rough * rough
    for th in (0, 80):
        for kw, pure in ((dict(metallic=1.0), params(bsdfs.CONDUCTOR, N_FURNACE, alpha=a)),
                         (dict(metallic=1.0, multiscatter=True),
                          params(bsdfs.CONDUCTOR, N_FURNACE, alpha=a, multiscatter=True)),
                         (dict(transmission=1.0, color=(1, 1, 1)),
                          params(bsdfs.DIELECTRIC, N_FURNACE, alpha=a, color=(1, 1, 1)))):
            for mode in (bsdfs.IMPORTANCE, bsdfs.RADIANCE):
                pr = params(bsdfs.PRINCIPLED, N_FURNACE, alpha=a, **kw)
                e1, s1, *_ = white_albedo(pr, th, 1, mode, 11)
                e2, s2, *_ = white_albedo(pure, th, 1, mode, 12)
                assert abs(e1 - e2) <= Z_FURNACE * np.hypot(s1, s2), f"{kw} at {th} deg mode {mode}: {e1:.5f} vs {e2:.5f}"


@pytest.mark.parametrize("rough", (0.0, 0.4))
def test_principled_glass_tints_refraction_by_the_root_of_its_colour(rough):
    """Blender 4's Principled glass of base colour c, as Cycles': reflection untinted, each
    refraction tinted by sqrt(c) (a solid object passes c). Its albedo at normal incidence
    from outside, refraction's eta^2 divided out, is the white glass's reflected part plus
    sqrt(c) times its refracted part, per channel."""
    c = np.array([0.25, 0.64, 1.0])
    white = params(bsdfs.PRINCIPLED, N_FURNACE, alpha=rough * rough, transmission=1.0, color=(1, 1, 1))
    tinted = params(bsdfs.PRINCIPLED, N_FURNACE, alpha=rough * rough, transmission=1.0, color=tuple(c))
    parts = []
    for m, seed in ((white, 21), (tinted, 22)):
        wg, ns, ng = surface(0, 1, 0, len(m))
        u = np.random.default_rng(seed).random((len(m), 3), dtype=np.float32)
        ws, weight, _, _ = bsdfs.sample(m, wg, ns, ng, u, bsdfs.RADIANCE)
        x = weight.astype(np.float64)
        refracted = (np.sum(ws * ns, axis=1) < 0)[:, None]
        x = x * np.where(refracted, (1.0 / 1.5) ** 2, 1.0)
        parts.append((np.where(refracted, 0.0, x).mean(0), np.where(refracted, x, 0.0).mean(0),
                      x.std(0, ddof=1) / np.sqrt(len(x))))
    (r_w, t_w, se_w), (r_t, t_t, se_t) = parts
    expect = r_w + np.sqrt(c) * t_w
    assert np.all(np.abs(r_t + t_t - expect) <= Z_FURNACE * np.hypot(se_w, se_t) + 1e-6), (r_t + t_t, expect)


@pytest.mark.parametrize("theta", (0, 45, 70, 85))
def test_white_furnace_principled_v1_smooth(theta):
    """Blender < 4.0's Principled at roughness 0, base colour 1: the mirror reflects the
    real Fresnel F of IOR 1.5 (F0 0.04 at Specular 0.5) and, not layered, the Disney diffuse
    adds (1 - FV / 2)(1 - 1/42) (its Lambert part, FL averaged over the hemisphere; no
    retro-reflection at roughness 0): the albedo exceeds 1 towards grazing, as Cycles 3.x's
    does (no energy conservation in that model)."""
    m = params(bsdfs.PRINCIPLED, N_FURNACE, color=(1, 1, 1), alpha=0.0, principled_v1=True)
    est, se, *_ = white_albedo(m, theta, 1, bsdfs.RADIANCE, 16)
    mu = np.cos(np.radians(theta))
    F, _ = mf.fresnel_dielectric(np.array([mu]), np.ones(1), np.full(1, 1.5))
    ref = float(F[0]) + (1 - 0.5 * (1 - mu) ** 5) * (1 - 1 / 42)
    assert abs(est - ref) <= Z_FURNACE * se + 2e-4, f"{theta} deg: albedo {est:.5f} vs {ref:.5f} (se {se:.2g})"


@pytest.mark.parametrize("met,rough,theta", WHITE_PRINCIPLED)
def test_white_multiscatter_principled_keeps_its_energy(met, rough, theta):
    """Base colour 1, Multiscatter GGX: the diffuse base gets what the specular layer does
    not reflect and the metal gets back what single scattering loses, so the albedo (view
    direction, radiance mode) is 1 within 1% (the tables' interpolation and the layering's
    estimate of the coat's albedo, as in Cycles), where single-scattering GGX loses up to
    60% (metal, roughness 1)."""
    m = params(bsdfs.PRINCIPLED, N_FURNACE, color=(1, 1, 1), alpha=rough * rough, metallic=met, multiscatter=True)
    est, se, *_ = white_albedo(m, theta, 1, bsdfs.RADIANCE, 15)
    assert abs(est - 1.0) <= 0.01 + Z_FURNACE * se, f"metallic {met} roughness {rough} at {theta} deg: albedo {est:.5f} (se {se:.2g})"


def test_white_furnace_mix():
    """Mix of a white rough conductor and white diffuse by 0.3: the albedo is the mixture of
    theirs, (0.7 E_conductor + 0.3) (the diffuse reflects all); with a smooth mirror in
    place of the conductor (a delta component) it is exactly 1."""
    n = N_FURNACE
    for th in (0, 70):
        m = mix_params(n, params(bsdfs.CONDUCTOR, 1, color=(1, 1, 1), alpha=0.64), params(bsdfs.DIFFUSE, 1, color=(1, 1, 1)), 0.3)
        est, se, *_ = white_albedo(m, th, 1, bsdfs.RADIANCE, 13)
        within(est, se, 0.7 * ggx_albedo(np.radians(th), 0.64) + 0.3, f"mix at {th} deg")
    m = mix_params(n, params(bsdfs.MIRROR, 1, color=(1, 1, 1)), params(bsdfs.DIFFUSE, 1, color=(1, 1, 1)), 0.3)
    est, se, *_ = white_albedo(m, 45, 1, bsdfs.RADIANCE, 14)
    within(est, se, 1.0, "mix of mirror and diffuse")
