"""The light tree (core/emitters/light_tree.py): next-event estimation picks a light by its
estimated contribution at the shading point.

The tree alone: at random points (with and without a surface normal) the pmf of every
emitter sums to one, or, where lights facing away shut out a whole subtree, to one less the
probability that `choose` finds no light; `choose`'s frequencies match `pmf` (chi-square,
the no-light outcome a bin of its own) and the probability it returns is pmf's; a light
that can send light to a point always has a non-zero pmf there (no bias by omission); a
single light has pmf 1 (and no tree is built for it); light_sampling "power" picks by power.

A room lit by 100 small lights of different powers and one light 1000x as strong shut
behind a wall: path tracing and BPT with the tree estimate the image that they and light
tracing estimate with power sampling (block means within measured standard errors), and at
equal samples the tree's relative MSE against a long reference is at least 3x lower than
power sampling's (path tracing)."""
import numpy as np
import pytest
from scipy import stats

from core.canonical import quads
from core.emitters import Emitters, light_tree
from core.emitters.triangles import EmissiveTriangles
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.scene import Diffuse, Environment, Material, Mesh, PinholeCamera, PointLight, RectLight, Scene, SphereLight, \
    SpotLight, SunLight
from stat_utils import ALPHA, assert_agree, mean_bound

# ------------------------------------------------------------------ the tree alone


def _triangles(rng, n, two_sided):
    p0 = rng.uniform(-3, 3, (n, 3))
    e1, e2 = rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.3, (n, 3))
    c = np.cross(e1, e2)
    area = 0.5 * np.linalg.norm(c, axis=1)
    ng = c / np.linalg.norm(c, axis=1, keepdims=True)
    L = rng.uniform(0.5, 5, (n, 1)) * np.ones((1, 3))
    return EmissiveTriangles(np.arange(n), p0, e1, e2, ng, area, L, np.full(n, two_sided), n)


def many_emitters(one_sided: bool, seed=1) -> Emitters:
    """Point and sphere lights, emissive triangles, a sky and two suns; one_sided: the
    triangles emit from their front only and there are spots (subtrees can face away)."""
    rng = np.random.default_rng(seed)
    lights = [PointLight(rng.uniform(-3, 3, 3), rng.uniform(0.1, 5, 1).repeat(3)) for _ in range(20)]
    lights += [SphereLight(rng.uniform(-3, 3, 3), rng.uniform(0.05, 0.4), rng.uniform(0.5, 3, 1).repeat(3))
               for _ in range(5)]
    lights += [Environment((0.2, 0.3, 0.4), 1.0), SunLight((0.3, 1, 0.2), (2, 2, 2), np.radians(5)),
               SunLight((-0.5, 1, 0), (1, 1, 1), 0.0)]
    if one_sided:
        lights += [SpotLight(rng.uniform(-3, 3, 3), rng.normal(size=3), np.radians(40), 0.3,
                             intensity=(20, 20, 20)) for _ in range(4)]
    return Emitters(tris=_triangles(rng, 30, not one_sided), lights=lights, center=(0, 0, 0), radius=6.0)


def _points(rng, n):
    x = rng.uniform(-4, 4, (n, 3)).astype(np.float32)
    nrm = rng.normal(size=(n, 3))
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    nrm[: n // 4] = 0          # no surface (a point in a medium)
    return x, nrm


def _all_pmfs(em, x, nrm):
    """(points, emitters) pmf table."""
    e = np.arange(em.count)
    return np.stack([light_tree.pmf_many(em.tree, np.repeat(x[i:i + 1], em.count, 0),
                                         np.repeat(nrm[i:i + 1], em.count, 0), e) for i in range(len(x))])


def test_pmf_sums_to_one():
    """Points, spheres, two-sided triangles and lights at infinity: no subtree can face
    away, so at every point the pmfs of all emitters sum to 1."""
    em = many_emitters(one_sided=False)
    assert em.tree is not None and em.count == 58
    x, nrm = _points(np.random.default_rng(2), 300)
    total = _all_pmfs(em, x, nrm).sum(axis=1)
    np.testing.assert_allclose(total, 1.0, rtol=1e-9)


@pytest.mark.parametrize("one_sided", [False, True], ids=["two_sided", "one_sided"])
def test_choose_frequencies_match_pmf(one_sided):
    """At a few points, how often choose() picks each emitter (and no emitter at all)
    matches pmf() (chi-square), and the probability choose() returns is pmf()'s."""
    em = many_emitters(one_sided)
    rng = np.random.default_rng(3)
    x, nrm = _points(rng, 8)
    table = _all_pmfs(em, x, nrm)
    assert np.all(table.sum(axis=1) <= 1 + 1e-9)
    n = 100_000
    missed_somewhere = False
    for i in range(len(x)):
        u = rng.random(n)
        light, prob = light_tree.choose_many(em.tree, np.repeat(x[i:i + 1], n, 0), np.repeat(nrm[i:i + 1], n, 0), u)
        found = light >= 0
        np.testing.assert_allclose(prob[found], table[i, light[found]], rtol=1e-9)
        assert np.all(prob[~found] == 0)
        counts = np.append(np.bincount(light[found], minlength=em.count), np.count_nonzero(~found))
        expected = np.append(table[i], max(0.0, 1 - table[i].sum())) * n
        assert np.all(counts[expected == 0] == 0), "choose() picked an emitter of pmf 0"
        big = expected >= 5
        obs = np.append(counts[big], counts[~big].sum())
        exp = np.append(expected[big], expected[~big].sum())
        keep = exp > 0
        assert stats.chisquare(obs[keep], exp[keep] * obs[keep].sum() / exp[keep].sum()).pvalue > ALPHA / len(x)
        missed_somewhere |= expected[-1] > 50
    # one-sided emitters facing away from a point make choose() find nothing sometimes
    assert missed_somewhere == one_sided


def test_pmf_positive_wherever_a_light_reaches():
    """No light is shut out where it shines: a spot's mask is positive or a triangle's
    front faces the point (one-sided) -> its pmf is positive (with and without a normal)."""
    from core.emitters import POINT, EmitterSample, spot_mask
    em = many_emitters(one_sided=True)
    x, nrm = _points(np.random.default_rng(4), 400)
    table = _all_pmfs(em, x, nrm)
    n, t = em.n_lights, em.tris
    # triangles: a point strictly in front of the plane of the triangle sees its front
    c = (t.p0 + (t.e1 + t.e2) / 3).astype(np.float64)
    front = np.einsum("pkj,kj->pk", x[:, None, :].astype(np.float64) - c[None], t.ng.astype(np.float64)) > 1e-6
    assert front.any() and (~front).any()
    assert np.all(table[:, n:][front] > 0)
    spots = np.flatnonzero(em.table.lights.cos_o > -1.5)
    assert len(spots) == 4
    for li in spots:
        d = x.astype(np.float64) - em.pos[li]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rec = EmitterSample(np.zeros((len(x), 3), np.float32), np.zeros((len(x), 3), np.float32),
                            np.ones((len(x), 3), np.float32), np.zeros(len(x), bool), np.ones(len(x), bool),
                            np.ones(len(x)), np.full(len(x), -1), kind=np.full(len(x), POINT, np.int8),
                            light=np.full(len(x), li))
        rec.table = em.table
        lit = spot_mask(rec, d.astype(np.float32)) > 0
        assert lit.any() and (~lit).any()
        assert np.all(table[lit, li] > 0)


def test_single_light_pmf_one():
    """One emitter: no tree (next-event picks it with probability 1); a tree built over one
    light gives pmf 1 and always picks it."""
    em = Emitters(lights=[PointLight((0, 1, 0), (1, 1, 1))])
    assert em.tree is None
    x, nrm = _points(np.random.default_rng(5), 50)
    rec = em.sample_direct(x, np.random.default_rng(6).random((50, 3), dtype=np.float32), nrm)
    np.testing.assert_array_equal(rec.pdf_nee, 1.0)
    one = light_tree.build(1, [0], [[0, 1, 0]], [[0, 1, 0]], [[0, 0, 1]], [-1.0], [0.0], [4 * np.pi], [False])
    light, prob = light_tree.choose_many(one, x, nrm, np.random.default_rng(7).random(50))
    np.testing.assert_array_equal(light, 0)
    np.testing.assert_array_equal(prob, 1.0)
    np.testing.assert_array_equal(light_tree.pmf_many(one, x, nrm, np.zeros(50, np.int64)), 1.0)


def test_power_setting_samples_by_power():
    """light_sampling 'power': next-event estimation picks by power again (no tree)."""
    em = many_emitters(one_sided=True)
    em.sampling = "power"
    assert em.tree is None
    x, nrm = _points(np.random.default_rng(8), 1000)
    rec = em.sample_direct(x, np.random.default_rng(9).random((1000, 3), dtype=np.float32), nrm)
    tri = rec.kind == 0
    np.testing.assert_allclose(rec.pdf_nee[tri], rec.pdf_origin[tri])


# ------------------------------------------------------------------ a room of many lights

W, H = 24, 18
MAXLEN = 3


def many_light_room(W=W, H=H) -> Scene:
    """A closed room 10 x 3 x 10 of diffuse walls. Its front part (z < 2.5) holds 100 small
    lights of different powers: 80 point lights under the ceiling and along the side walls
    and 20 small one-sided rectangles on the ceiling; a wall closes off the back part, where
    a point light 1000x as strong as a small one shines (none of its light reaches the
    front: power sampling spends ~90% of its next-event samples on it)."""
    X, Y, Z, wall = 5.0, 3.0, 5.0, 2.5
    walls = quads([[[-X, 0, -Z], [X, 0, -Z], [X, 0, Z], [-X, 0, Z]],
                   [[-X, Y, -Z], [-X, Y, Z], [X, Y, Z], [X, Y, -Z]],
                   [[-X, 0, Z], [X, 0, Z], [X, Y, Z], [-X, Y, Z]],
                   [[-X, 0, -Z], [-X, Y, -Z], [X, Y, -Z], [X, 0, -Z]],
                   [[-X, 0, -Z], [-X, 0, Z], [-X, Y, Z], [-X, Y, -Z]],
                   [[X, 0, -Z], [X, Y, -Z], [X, Y, Z], [X, 0, Z]],
                   [[-X, 0, wall], [X, 0, wall], [X, Y, wall], [-X, Y, wall]]])
    rng = np.random.default_rng(7)
    grey = lambda lo, hi: tuple([rng.uniform(lo, hi)] * 3)
    lights = []
    gx, gz = np.meshgrid(np.linspace(-4.3, 4.3, 8), np.linspace(-4.5, 2.0, 6))
    for x, z in zip(gx.ravel(), gz.ravel()):
        lights.append(PointLight((x + rng.uniform(-0.2, 0.2), 2.7, z + rng.uniform(-0.2, 0.2)), grey(0.3, 1.5)))
    for k in range(32):
        lights.append(PointLight((-4.2 if k % 2 else 4.2, rng.uniform(0.5, 1.2), rng.uniform(-4.3, 2.0)), grey(0.3, 1.5)))
    for _ in range(20):
        x, z = rng.uniform(-4.2, 4.0), rng.uniform(-4.5, 1.8)
        lights.append(RectLight((x, 2.95, z), (0.25, 0, 0), (0, 0, 0.25), grey(5, 20)))
    lights.append(PointLight((0.0, 1.5, 4.6), (1000.0, 1000.0, 1000.0), "strong"))
    cam = PinholeCamera((0, 1.5, -4.8), (0, 1.2, 2.5), (0, 1, 0), W, H, np.radians(75))
    return Scene([Mesh(*walls, 0, name="room")], [Material("wall", Diffuse((0.6, 0.6, 0.6)))], lights, cam)


@pytest.fixture(scope="module")
def room():
    return PreparedScene(many_light_room())


def _images(room, integrator, sampling, spp, seeds):
    return np.stack([render(room, RenderSettings(integrator=integrator, spp=spp, max_length=MAXLEN, seed=int(s),
                                                 light_sampling=sampling, threads=1)).image.astype(np.float64)
                     for s in seeds])


SEEDS = range(12)


def test_room_estimators_agree(room):
    """PT and BPT with the tree, PT and BPT by power and light tracing estimate one image:
    each against path tracing with the tree, on 4x4 blocks within measured standard errors."""
    assert room.emitters.tree is not None and room.emitters.count == 80 + 40 + 1
    ref = _images(room, "pt", "tree", 32, range(100, 100 + len(SEEDS)))
    z = mean_bound(4, len(SEEDS))
    for integ, sampling, spp in (("bpt", "tree", 16), ("pt", "power", 64), ("bpt", "power", 16), ("lt", "power", 256)):
        assert_agree(_images(room, integ, sampling, spp, SEEDS), ref, f"{integ} by {sampling} vs pt by tree",
                     grid=4, mean_z=z)


def relative_mse(images, ref):
    return float(np.mean([np.mean((im - ref) ** 2) for im in images]) / np.mean(ref) ** 2)


def test_room_tree_mse_three_times_lower(room):
    """At equal samples (8 per pixel) path tracing's relative MSE against a long reference
    (1024 per pixel) is at least 3x lower with the tree than by power (measured: ~9x)."""
    ref = _images(room, "pt", "tree", 1024, [1000])[0]
    seeds = range(4)
    tree = relative_mse(_images(room, "pt", "tree", 8, seeds), ref)
    power = relative_mse(_images(room, "pt", "power", 8, seeds), ref)
    assert power >= 3 * tree, f"relative MSE: tree {tree:.3g}, power {power:.3g} (ratio {power / tree:.2f})"


def test_light_sampling_setting_is_checked():
    from core.scene import SceneError
    with pytest.raises(SceneError, match="light_sampling must be tree or power"):
        RenderSettings(light_sampling="uniform").validate()
    s = RenderSettings(light_sampling="Power")
    s.validate()
    assert s.light_sampling == "power"
