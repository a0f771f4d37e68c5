"""MIS weights.

Full paths come from real bidirectional connections in a closed box holding diffuse walls,
a mirror block, a smooth-shaded glass sphere, a two-sided emissive mesh, a one-sided
rectangle light and a point light. Each full path is then split at every s' and handed to
the renderer's own weight code (techniques.join / hit_emitter on subpaths rebuilt from the
path), and, independently, the weights are recomputed by brute force from explicit
per-vertex area densities (p_s = prod of light-side densities of x_0..x_{s-1} times
camera-side densities of x_s..x_k; s = 1 picks x_0 by the light tree from x_1, light paths
start by power). Checked: the implementation equals brute force (1e-4
relative), the weights of all techniques sum to 1 (1e-4), each lies in [0, 1], and the
impossible ones (a connection touching a delta vertex, s = 0 at a point light, t = 0 at
the pinhole) get exactly 0 from both. The same box with the rough materials (rough
conductor, rough Principled with transmission, an emissive Mix with rough glass) runs the same
checks; a Principled or Mix reverse density from the wrong direction fails it."""
import numpy as np
import pytest

from core import bsdfs
from core.canonical import quads, uv_sphere
from core.emitters import EmitterSample, cos_at, pdf_dir, take
from core.integrators.techniques import connect, hit_emitter, join
from core.paths import Subpath, camera_subpath, finish, light_subpath
from core.prepared import PreparedScene
from core.sampling import batch_rng
from core.scene import Diffuse, Glass, Material, Mesh, Mirror, PinholeCamera, PointLight, RectLight, Scene

K = 6   # longest path (edges) in this test


def mis_box(rough=False, many=False) -> PreparedScene:
    """rough: the mirror block becomes a rough conductor, the glass ball a rough Principled
    (metallic 0.2, transmission 0.8), the glowing patch a Mix of diffuse and rough glass
    (the rough materials; every lobe non-delta, so each vertex's kind says it all).
    many: six more lights of powers 0.5 to 40 spread around the box (point lights and
    rectangles), so the light tree's choice differs much from power's."""
    s = 4.0
    walls = quads([[[-s, -s, -s], [s, -s, -s], [s, -s, s], [-s, -s, s]],      # floor
                   [[-s, s, -s], [-s, s, s], [s, s, s], [s, s, -s]],          # ceiling
                   [[-s, -s, s], [s, -s, s], [s, s, s], [-s, s, s]],          # back
                   [[-s, -s, -s], [-s, s, -s], [s, s, -s], [s, -s, -s]],      # front
                   [[-s, -s, -s], [-s, -s, s], [-s, s, s], [-s, s, -s]],      # left
                   [[s, -s, -s], [s, s, -s], [s, s, s], [s, -s, s]]])         # right
    block = quads([[[1, -4, 1], [3, -4, 1], [3, -1, 1], [1, -1, 1]],
                   [[1, -1, 1], [3, -1, 1], [3, -1, 3], [1, -1, 3]],
                   [[1, -4, 1], [1, -1, 1], [1, -1, 3], [1, -4, 3]]])
    sp, si, sn = uv_sphere((-1.5, -2.5, 1.0), 1.3, 24, 12, smooth=True)
    glow = quads([[[-3.9, 1, 2], [-3.9, 2, 2], [-3.9, 2, 3], [-3.9, 1, 3]]])
    mats = [Material("wall", Diffuse((0.7, 0.6, 0.5))), Material("mirror", Mirror((0.9, 0.9, 0.9))),
            Material("glass", Glass(1.5)), Material("glow", Diffuse((0.3, 0.3, 0.3)), emission=(2, 2, 2))]
    if rough:
        from core.scene import Glossy, Mix, Principled, RoughGlass
        mats = [mats[0], Material("metal", Glossy((0.9, 0.7, 0.5), 0.3)),
                Material("layered", Principled((0.8, 0.5, 0.3), metallic=0.2, roughness=0.4, transmission=0.8)),
                Material("glow", Mix(Diffuse((0.3, 0.3, 0.3)), RoughGlass(1.5, (1, 1, 1), 0.5), 0.5), emission=(2, 2, 2))]
    meshes = [Mesh(*walls, 0, name="walls"), Mesh(*block, 1, name="mirror_block"),
              Mesh(sp, si, 2, normals=sn, name="glass_ball"), Mesh(*glow, 3, name="glow")]
    lights = [RectLight((-1, 3.95, -1), (0, 0, 2), (2, 0, 0), (5, 5, 5), "rect"),
              PointLight((2.0, 2.0, -1.0), (8, 8, 8), "point")]
    if many:
        lights += [PointLight((-3.0, -3.0, 3.0), (40, 40, 40), "p1"), PointLight((3.5, -3.5, -3.5), (0.5, 0.5, 0.5), "p2"),
                   PointLight((0.0, 3.5, 3.5), (3, 3, 3), "p3"), PointLight((-3.5, 0.0, -3.0), (12, 12, 12), "p4"),
                   RectLight((3.95, -2, 2), (0, 0, 1), (0, 1, 0), (20, 20, 20), "r1"),
                   RectLight((-2, -3.95, -3), (1, 0, 0), (0, 0, 1), (1, 1, 1), "r2")]
    cam = PinholeCamera((0, 0, -3.5), (0, -1, 0), (0, 1, 0), 48, 48, np.radians(80))
    return PreparedScene(Scene(meshes, mats, lights, cam))


# ------------------------------------------------------------------ full paths

def full_paths(scene, cam, light, s, t, c, limit):
    """Vertex lists x_0 (light) .. x_k (camera) of contributions c of technique (s, t)."""
    out = []
    for n, i in enumerate(c.sample[:limit]):
        xs = []
        rec = None
        for j in range(s):
            xs.append(dict(p=light.p[j, i], ng=light.ng[j, i], ns=light.ns[j, i], mat=light.mat[j, i], tri=light.tri[j, i]))
        if s == 0:
            tri = cam.tri[t - 1, i]
            rec = scene.emitters.at_hit(np.array([tri]), cam.p[t - 1, i][None], cam.ng[t - 1, i][None])
        elif s == 1 and t > 1:
            rec = c.rec_for_test[n]
        else:
            rec = take(light.light, np.array([i]))
        for j in range(t - 1, -1, -1):
            xs.append(dict(p=cam.p[j, i], ng=cam.ng[j, i], ns=cam.ns[j, i], mat=cam.mat[j, i], tri=cam.tri[j, i]))
        if s == 1 and t > 1:      # the next-event point replaces x_0
            xs[0] = dict(p=rec.p[0], ng=rec.n[0], ns=rec.n[0], mat=-1, tri=rec.tri[0])
        out.append((xs, rec))
    return out


def is_delta_vertex(scene, x):
    return x["mat"] >= 0 and bool(bsdfs.is_delta(scene.mat_kind[np.array([x["mat"]])])[0])


def unit(a, b):
    w = (b - a).astype(np.float64)
    d2 = float(w @ w)
    return (w / np.sqrt(d2)).astype(np.float32)[None], d2


def bsdf_pdf(scene, x, w_given, w_sampled):
    m = scene.bsdf_params(np.array([x["mat"]]))
    return float(bsdfs.pdf(m, w_given, w_sampled, x["ns"][None], x["ng"][None])[0])


def brute_force_weights(scene, xs, rec, heuristic):
    k = len(xs) - 1
    cam = scene.camera
    pl = np.zeros(k + 1)   # light-side density of each vertex
    pc = np.zeros(k + 1)   # camera-side density
    pl[0] = rec.pdf_origin[0]
    for i in range(1, k + 1):
        w, d2 = unit(xs[i - 1]["p"], xs[i]["p"])
        cos_i = 1.0 if i == k else abs(float(w[0] @ xs[i]["ng"]))
        if i == 1:
            dens = float(pdf_dir(rec, w)[0])
        else:
            wb, _ = unit(xs[i - 1]["p"], xs[i - 2]["p"])
            dens = bsdf_pdf(scene, xs[i - 1], wb, w)
        pl[i] = dens * cos_i / d2
    pc[k] = 1.0
    for i in range(k - 1, -1, -1):
        w, d2 = unit(xs[i + 1]["p"], xs[i]["p"])
        cos_i = float(cos_at(rec, w)[0]) if i == 0 else abs(float(w[0] @ xs[i]["ng"]))
        if i == k - 1:
            dens = float(cam.pdf_dir(w)[0])
        else:
            wf, _ = unit(xs[i + 1]["p"], xs[i + 2]["p"])
            dens = bsdf_pdf(scene, xs[i + 1], wf, w)
        pc[i] = dens * cos_i / d2
    # s = 1 picks x_0 by next-event estimation from x_1 (the light tree's pmf there)
    nee0 = float(scene.emitters.nee_density(rec, xs[1]["p"][None], xs[1]["ns"][None])[0]) if k >= 2 else pl[0]
    p = np.zeros(k + 2)
    for s in range(0, k + 2):
        t = k + 1 - s
        if s == 0:
            possible = not rec.is_point[0]
        elif t == 0:
            possible = not cam.delta_position
        else:
            possible = not is_delta_vertex(scene, xs[s - 1]) and not is_delta_vertex(scene, xs[s])
            if s == 1 and t == 1 and rec.is_point[0]:
                possible = False
        if possible:
            p[s] = (nee0 if s == 1 and t >= 2 else np.prod(pl[:s])) * np.prod(pc[s:])
    m = {"balance": p, "power": p * p, "uniform": (p > 0).astype(float)}[heuristic]
    return m / m.sum()


def implementation_weights(scene, xs, rec, heuristic):
    """Split the path at every s and ask the renderer's own technique code for its weight."""
    k = len(xs) - 1
    camera = scene.camera
    out = np.zeros(k + 2)
    for s in range(0, k + 1):
        t = k + 1 - s
        if s >= 1 and is_delta_vertex(scene, xs[s - 1]) or t >= 2 and is_delta_vertex(scene, xs[s]):
            continue
        lsub = Subpath(max(s, 1), 1)
        lsub.light = rec
        for j in range(s):
            x = xs[j]
            lsub.p[j, 0], lsub.ng[j, 0], lsub.ns[j, 0], lsub.mat[j, 0], lsub.tri[j, 0] = x["p"], x["ng"], x["ns"], x["mat"], x["tri"]
            lsub.beta[j, 0] = 1
            lsub.color[j, 0] = scene.mat_color[x["mat"]] if x["mat"] >= 0 else 0
            lsub.delta[j, 0] = j > 0 and is_delta_vertex(scene, x)
        lsub.length[0] = s
        lsub.hittable0 = ~rec.is_point
        if s >= 2:
            w, _ = unit(xs[0]["p"], xs[1]["p"])
            lsub.pdf_dir0 = pdf_dir(rec, w)
        lsub.pdf_fwd[0] = rec.pdf_origin
        finish(scene, lsub, heuristic, forward=True)
        csub = Subpath(t, 1)
        csub.p[0, 0], csub.ng[0, 0], csub.ns[0, 0] = camera.position, camera.forward, camera.forward
        csub.beta[0, 0] = 1
        for j in range(1, t):
            x = xs[k - j]
            csub.p[j, 0], csub.ng[j, 0], csub.ns[j, 0], csub.mat[j, 0], csub.tri[j, 0] = x["p"], x["ng"], x["ns"], x["mat"], x["tri"]
            csub.beta[j, 0] = 1
            csub.color[j, 0] = scene.mat_color[x["mat"]]
            csub.delta[j, 0] = is_delta_vertex(scene, x)
        csub.length[0] = t
        w, _ = unit(xs[k]["p"], xs[k - 1]["p"])
        csub.pdf_dir0 = camera.pdf_dir(w)
        csub.pixel = np.maximum(camera.importance(w)[1], 0)
        csub.hittable0[:] = not camera.delta_position
        csub.pdf_fwd[0] = 1.0
        finish(scene, csub, heuristic, forward=True)
        if s == 0:
            if rec.is_point[0]:
                continue
            c = hit_emitter(scene, csub, t, heuristic, "bpt")
        else:
            if s == 1 and t == 1 and rec.is_point[0]:
                continue
            r = None
            if s == 1:     # as next-event estimation from x_1 would have picked x_0
                r = take(rec, np.array([0]))
                if t >= 2:
                    r.pdf_nee = scene.emitters.nee_density(r, xs[1]["p"][None], xs[1]["ns"][None])
            c = join(scene, csub, lsub, s, t, np.array([0]), r, heuristic, "bpt")
        assert c is not None and len(c.weight) == 1, f"technique ({s},{t}) produced nothing for a path it can sample"
        out[s] = c.weight[0]
    return out


@pytest.fixture(scope="module")
def scene():
    return mis_box()


def _paths(scene, heuristic, seed, limit=6):
    rng = batch_rng(seed, 0)
    n = 3000
    pixel = rng.integers(0, scene.camera.n_pixels, n)
    cam = camera_subpath(scene, pixel, rng, K + 1, 99, heuristic)
    light = light_subpath(scene, n, rng, K, 99, heuristic)
    found = []
    for k in range(1, K + 1):
        for s in range(0, k + 1):
            t = k + 1 - s
            if s == 1 and t > 1:
                # keep the next-event samples so the full path is known
                sel = (cam.length >= t) & ~cam.delta[t - 1]
                idx = np.nonzero(sel)[0]
                rec = scene.emitters.sample_direct(cam.p[t - 1, idx], rng.random((len(idx), 3), dtype=np.float32),
                                                   cam.ns[t - 1, idx])
                c = join(scene, cam, light, 1, t, idx, rec, heuristic, "bpt")
                if c is not None:
                    pos = np.searchsorted(idx, c.sample)
                    c.rec_for_test = [take(rec, np.array([p])) for p in pos[:limit]]
            elif s == 0:
                # emitters the walk's vertices lie on; then the light shapes its rays crossed
                # (lights block nothing: the crossing point stands in for vertex t-1)
                crossings, cam.crossings = cam.crossings, []
                c = hit_emitter(scene, cam, t, heuristic, "bpt")
                cam.crossings = crossings
                found += _crossing_paths(scene, cam, t, heuristic, limit)
            else:
                c = connect(scene, cam, light, s, t, heuristic, "bpt", rng)
            if c is None:
                continue
            found += [(s, t, c.weight[n], fp) for n, fp in enumerate(full_paths(scene, cam, light, s, t, c, limit))]
    return found


def _s0(scene, cam, t, idx, rec, heuristic, vertex=None):
    """The renderer's s = 0 (techniques._emitter_hit) at the emitter points of record rec
    as camera vertex t-1 of paths idx."""
    from core.integrators.techniques import _emitter_hit
    return _emitter_hit(scene, cam, t, idx, rec.tri, rec.light, rec.p, rec.n, heuristic, "bpt", vertex)


def _crossing_paths(scene, cam, t, heuristic, limit):
    out = []
    for cr in cam.crossings:
        if cr.slot != t - 1 or cr.tri is None:
            continue
        rec = scene.emitters.at_hit(cr.tri, cr.p, cr.n)
        c = _s0(scene, cam, t, cr.idx, rec, heuristic, vertex=(cr.wprev, cr.d2prev, cr.beta, cr.pdf_fwd))
        if c is None:
            continue
        for n, i in enumerate(c.sample[:limit]):
            pos = int(np.searchsorted(cr.idx, i))
            tri = int(cr.tri[pos])
            xs = [dict(p=cr.p[pos], ng=cr.n[pos], ns=cr.n[pos], mat=scene.tri_mat[tri], tri=tri)]
            xs += [dict(p=cam.p[j, i], ng=cam.ng[j, i], ns=cam.ns[j, i], mat=cam.mat[j, i], tri=cam.tri[j, i])
                   for j in range(t - 2, -1, -1)]
            out.append((0, t, c.weight[n], (xs, take(rec, np.array([pos])))))
    return out


@pytest.mark.parametrize("heuristic", ["balance", "power", "uniform"])
def test_weights_partition_unity_and_match_brute_force(scene, heuristic):
    kinds, techniques = _check_weights(scene, _paths(scene, heuristic, seed=11), heuristic)
    # the sample must exercise what the test claims to
    assert kinds["delta"] > 10 and kinds["point"] > 10 and kinds["area"] > 10 and kinds["crossed"] > 10, kinds
    assert len(techniques) >= 20, sorted(techniques)


@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_weights_with_many_lights(heuristic):
    """Eleven lights of different powers and places: next-event estimation's light-tree
    density of x_0 (s = 1) differs from the light path's power density (s >= 2, and the
    s = 0 rival's chain); the weights still sum to one and match brute force."""
    scene = mis_box(many=True)
    assert scene.emitters.tree is not None
    found = _paths(scene, heuristic, seed=13)
    kinds, techniques = _check_weights(scene, found, heuristic)
    assert kinds["point"] > 10 and kinds["area"] > 10 and len(techniques) >= 20, (kinds, sorted(techniques))
    # the tree's pick differs from power's on these paths (else this checks nothing new)
    ratio = []
    for s, t, _, (xs, rec) in found:
        if len(xs) >= 3:
            nee = scene.emitters.nee_density(rec, xs[1]["p"][None], xs[1]["ns"][None])[0]
            ratio.append(nee / rec.pdf_origin[0])
    ratio = np.array(ratio)
    assert np.mean((ratio > 2) | (ratio < 0.5)) > 0.2, np.percentile(ratio, [10, 50, 90])


@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_weights_with_rough_materials(heuristic):
    """The same box with the rough conductor, rough Principled (reflection and
    transmission: paths pass through the ball) and an emissive Mix of diffuse and rough
    glass: every vertex connectable, reverse densities from each BSDF's pdf() both ways."""
    scene = mis_box(rough=True)
    # the render's densities come from the sampled float32 directions, the rebuilt path's
    # from float32 vertex positions: through rough lobes (and refraction near the critical
    # angle, where test_materials bounds the pdf() round trip at 5%) the generating weight
    # matches to 5% (measured: 99% of paths within 1.3%, worst 3.1% with the power heuristic)
    found = _paths(scene, heuristic, seed=12, limit=25)
    # keep the paths touching the ball or the Mix patch, and every 8th of the others
    special = lambda xs: any(x["mat"] >= 0 and int(scene.mat_kind[x["mat"]]) in (bsdfs.PRINCIPLED, bsdfs.MIX)
                             for x in xs[1:-1])
    found = [f for i, f in enumerate(found) if special(f[3][0]) or i % 8 == 0]
    kinds, techniques = _check_weights(scene, found, heuristic, gen_tol=5e-2)
    assert kinds["delta"] == 0 and kinds["point"] > 10 and kinds["area"] > 10, kinds
    for kind in (bsdfs.CONDUCTOR, bsdfs.PRINCIPLED, bsdfs.MIX):
        assert kinds[kind] > 10, (kind, kinds)
    assert kinds["inside"] > 5, kinds       # paths through the Principled ball
    assert len(techniques) >= 20, sorted(techniques)


def _check_weights(scene, found, heuristic, gen_tol=1e-2):
    kinds = {"delta": 0, "point": 0, "area": 0, "inside": 0, bsdfs.CONDUCTOR: 0, bsdfs.PRINCIPLED: 0, bsdfs.MIX: 0}
    techniques = set()
    for s, t, w_gen, (xs, rec) in found:
        techniques.add((s, t))
        impl = implementation_weights(scene, xs, rec, heuristic)
        ref = brute_force_weights(scene, xs, rec, heuristic)
        assert np.all(impl >= 0) and np.all(impl <= 1 + 1e-6), (s, t, impl)
        assert abs(impl.sum() - 1) < 1e-4, f"({s},{t}) weights sum to {impl.sum()}: {impl}"
        np.testing.assert_allclose(impl, ref, rtol=1e-4, atol=1e-7, err_msg=f"technique ({s},{t}) path k={len(xs) - 1}")
        assert np.all(impl[ref == 0] == 0), "an impossible technique got a non-zero weight"
        # the render's first density comes from the sampled ray, the rebuilt one from float32
        # vertex positions: they agree to float32 geometry precision (worst at grazing angles,
        # squared by the power heuristic), not to 1e-4
        assert abs(impl[s] - w_gen) <= gen_tol * max(w_gen, 1e-2), "weight differs between the render and the rebuilt path"
        kinds["delta"] += any(is_delta_vertex(scene, x) for x in xs[1:-1])
        kinds["point"] += bool(rec.is_point[0])
        kinds["area"] += not bool(rec.is_point[0])
        inner = [int(scene.mat_kind[x["mat"]]) for x in xs[1:-1] if x["mat"] >= 0]
        for kind in (bsdfs.CONDUCTOR, bsdfs.PRINCIPLED, bsdfs.MIX):
            kinds[kind] += kind in inner
        kinds["inside"] += any(inner[i] == inner[i + 1] == bsdfs.PRINCIPLED for i in range(len(inner) - 1))
        # s = 0 through a light shape the camera ray crossed (lights block nothing)
        kinds["crossed"] = kinds.get("crossed", 0) + (s == 0 and int(xs[0]["tri"]) >= scene.n_blockers)
    return kinds, techniques


# ------------------------------------------------------------------ more emitters, thin lens
#
# The box gets a hole in the ceiling (the sun and the sky shine in), a sphere light, a
# point spot, a sphere spot, a delta sun, a sun of 8 degrees and an environment image; the
# camera is the pinhole or a thin lens. Paths may now start (or end) at infinity, on an
# analytic sphere, or on the lens (t = 0). Brute force below knows the densities from
# first principles: a vertex at infinity has a solid-angle density and the vertex after it
# a planar one (|cos| / pi R²); s = 1 picks a sphere light's point by the subtended cone
# (t >= 2) but a light path starts by area; a lens point has 1 / (pi r²) from the camera
# and the light walk's area density from the other side.

from core.emitters import SPHERE as K_SPHERE, Emitters  # noqa: E402
from core.integrators.techniques import hit_lens  # noqa: E402
from core.paths import ESCAPED  # noqa: E402
from core.scene import Environment, OrthographicCamera, SphereLight, SpotLight, SunLight, ThinLensCamera  # noqa: E402


def mis_box_open(lens) -> PreparedScene:
    """lens: False (pinhole), True (thin lens) or 'ortho'."""
    s, h = 4.0, 1.2
    walls = quads([[[-s, -s, -s], [s, -s, -s], [s, -s, s], [-s, -s, s]],
                   [[-s, -s, s], [s, -s, s], [s, s, s], [-s, s, s]],
                   [[-s, -s, -s], [-s, s, -s], [s, s, -s], [s, -s, -s]],
                   [[-s, -s, -s], [-s, -s, s], [-s, s, s], [-s, s, -s]],
                   [[s, -s, -s], [s, s, -s], [s, s, s], [s, -s, s]],
                   # the ceiling around a square hole
                   [[-s, s, -s], [-s, s, -h], [s, s, -h], [s, s, -s]],
                   [[-s, s, h], [-s, s, s], [s, s, s], [s, s, h]],
                   [[-s, s, -h], [-s, s, h], [-h, s, h], [-h, s, -h]],
                   [[h, s, -h], [h, s, h], [s, s, h], [s, s, -h]]])
    block = quads([[[1, -4, 1], [3, -4, 1], [3, -1, 1], [1, -1, 1]],
                   [[1, -1, 1], [3, -1, 1], [3, -1, 3], [1, -1, 3]]])
    sp, si, sn = uv_sphere((-1.5, -2.5, 1.0), 1.3, 16, 8, smooth=True)
    mats = [Material("wall", Diffuse((0.7, 0.6, 0.5))), Material("mirror", Mirror((0.9, 0.9, 0.9))),
            Material("glass", Glass(1.5))]
    meshes = [Mesh(*walls, 0, name="walls"), Mesh(*block, 1, name="mirror_block"),
              Mesh(sp, si, 2, normals=sn, name="glass_ball")]
    sky = np.random.default_rng(3).random((4, 8, 3)).astype(np.float32) + 0.2
    lights = [SphereLight((2.0, 1.5, 2.0), 0.4, (6, 6, 6), "sphere"),
              SpotLight((-2.5, 2.5, 0.0), (0.3, -1, 0.2), np.radians(70), 0.3, intensity=(60, 60, 60), name="spot"),
              SpotLight((2.5, 2.5, -2.0), (-0.3, -1, 0.4), np.radians(90), 0.2, radius=0.3, radiance=(8, 8, 8), name="ball_spot"),
              SunLight((0.2, 1, 0.3), (2, 2, 2), 0.0, "sun0"),
              SunLight((-0.3, 1, 0.1), (2, 2, 2), np.radians(8), "sun8"),
              Environment((0.3, 0.3, 0.3), 1.0, sky, name="sky")]
    if lens == "ortho":      # a delta direction: the camera vertex is a direction at infinity
        # looking up through the hole: camera rays escape straight to the sky (s = 0, t = 2)
        cam = OrthographicCamera((0.3, -3.0, 0.2), (0.3, 1, 0.6), (0, 0, 1), 48, 48, ortho_scale=6.0)
    else:
        kw = dict(aperture_radius=0.8, focus_distance=4.0) if lens else {}
        cls = ThinLensCamera if lens else PinholeCamera
        cam = cls((0, 0, -3.5), (0, -1, 0), (0, 1, 0), 48, 48, np.radians(80), **kw)
    return PreparedScene(Scene(meshes, mats, lights, cam))


def _vx(p, ng=None, ns=None, mat=-1, tri=-1, inf=False, lid=-1):
    z = np.zeros(3, np.float32)
    return dict(p=np.asarray(p, np.float32), ng=z if ng is None else ng, ns=z if ns is None else ns,
                mat=int(mat), tri=int(tri), inf=inf, lid=int(lid))


def _sub_vx(sub, j, i):
    inf = sub.light_id[j, i] == ESCAPED
    return _vx(sub.p[j, i], sub.ng[j, i], sub.ns[j, i], sub.mat[j, i], sub.tri[j, i], inf, sub.light_id[j, i])


def _dirn(a, b):
    """Unit direction from vertex a to vertex b and the squared distance (1 at infinity)."""
    if b["inf"]:
        return b["p"].astype(np.float32)[None], 1.0
    if a["inf"]:
        return (-a["p"]).astype(np.float32)[None], 1.0
    return unit(a["p"], b["p"])


def _cos(x, w, rec=None, camera=None):
    if x["inf"]:
        return 1.0
    if rec is not None:
        return float(cos_at(rec, w)[0])
    if camera is not None:
        return abs(float(w[0] @ camera.forward)) if camera.area0 else 1.0
    return abs(float(w[0] @ x["ng"]))


def brute_open(scene, xs, rec, heuristic):
    """Technique densities p_s of a full path x_0 (light) .. x_k (camera) from explicit
    per-vertex densities; impossible techniques exactly 0."""
    k = len(xs) - 1
    cam = scene.camera
    em = scene.emitters
    pl, pc = np.zeros(k + 1), np.zeros(k + 1)
    pl[0] = rec.pdf_origin[0]
    for i in range(1, k + 1):
        w, d2 = _dirn(xs[i - 1], xs[i])
        cos_i = _cos(xs[i], w, camera=cam if i == k else None)
        if i == 1:
            dens = float(pdf_dir(rec, w)[0])
        else:
            wb, _ = _dirn(xs[i - 1], xs[i - 2])
            dens = bsdf_pdf(scene, xs[i - 1], wb, w)
        pl[i] = dens * cos_i / d2
    pc[k] = 1.0 / cam.lens_area if cam.hittable else 1.0
    for i in range(k - 1, -1, -1):
        w, d2 = _dirn(xs[i + 1], xs[i])
        cos_i = _cos(xs[i], w, rec=rec if i == 0 else None)
        if i == k - 1:
            dens = float(cam.pdf_dir_at(xs[k]["p"][None], w)[0])
        else:
            wf, _ = _dirn(xs[i + 1], xs[i + 2])
            dens = bsdf_pdf(scene, xs[i + 1], wf, w)
        pc[i] = dens * cos_i / d2
    nee0 = pl[0]
    if k >= 2:    # s = 1 picks x_0 by the light tree from x_1, a sphere's point by the cone
        nee0 = float(em.nee_density(rec, xs[1]["p"][None], xs[1]["ns"][None])[0])
    delta_light = bool(rec.is_point[0] or rec.delta_dir[0])
    p = np.zeros(k + 2)
    for s in range(0, k + 2):
        t = k + 1 - s
        if s == 0:
            possible = not delta_light
        elif t == 0:
            possible = cam.hittable and not (k == 1 and delta_light)
        else:
            possible = not is_delta_vertex(scene, xs[s - 1]) and not is_delta_vertex(scene, xs[s])
            if s == 1 and t == 1 and (delta_light or cam.inf and rec.inf[0]):
                possible = False
        if possible:
            lp = pl[:s].copy()
            if s == 1 and t >= 2:
                lp[0] = nee0
            p[s] = np.prod(lp) * np.prod(pc[s:])
    m = {"balance": p, "power": p * p, "uniform": (p > 0).astype(float)}[heuristic]
    return m / m.sum()


def _source_rec(scene, x0, li):
    em = scene.emitters
    if x0["inf"]:
        return em.at_escape(li, x0["p"][None])
    if x0["lid"] >= 0:
        return em.at_light_hit(np.array([x0["lid"]]), x0["p"][None], x0["ng"][None])
    return em.at_hit(np.array([x0["tri"]]), x0["p"][None], x0["ng"][None])


def impl_open(scene, xs, rec, li, heuristic):
    """The renderer's own weight for every split of the path, on hand-built subpaths."""
    k = len(xs) - 1
    camera = scene.camera
    if li is None and rec.inf[0]:
        li = int(rec.light[0])
    out = np.zeros(k + 2)
    for s in range(0, k + 2):
        t = k + 1 - s
        if s >= 1 and t >= 1 and (is_delta_vertex(scene, xs[s - 1]) or t >= 2 and is_delta_vertex(scene, xs[s])):
            continue
        ns_ = min(s, k)                  # light vertices stored (t = 0: the lens is not one)
        lsub = Subpath(max(ns_, 1) + 1, 1)
        lsub.light = rec
        for j in range(ns_):
            x = xs[j]
            lsub.p[j, 0], lsub.ng[j, 0], lsub.ns[j, 0], lsub.mat[j, 0], lsub.tri[j, 0] = x["p"], x["ng"], x["ns"], x["mat"], x["tri"]
            lsub.beta[j, 0] = 1
            lsub.color[j, 0] = scene.mat_color[x["mat"]] if x["mat"] >= 0 else 0
            lsub.delta[j, 0] = j > 0 and is_delta_vertex(scene, x)
        if rec.inf[0]:
            lsub.ng[0, 0] = rec.n[0]
            lsub.inf0[:] = True
        lsub.length[0] = ns_
        lsub.hittable0 = ~rec.is_point & ~rec.delta_dir
        if ns_ >= 2:
            w, _ = _dirn(xs[0], xs[1])
            lsub.pdf_dir0 = pdf_dir(rec, w)
        lsub.pdf_fwd[0] = rec.pdf_origin
        finish(scene, lsub, heuristic, forward=True)
        csub = Subpath(max(t, 1), 1)
        csub.p[0, 0] = camera.position if camera.inf else xs[k]["p"]
        csub.ng[0, 0] = csub.ns[0, 0] = -camera.forward if camera.inf else camera.forward
        csub.inf0[:] = camera.inf
        csub.beta[0, 0] = 1
        for j in range(1, t):
            x = xs[k - j]
            csub.p[j, 0], csub.ng[j, 0], csub.ns[j, 0], csub.mat[j, 0], csub.tri[j, 0] = x["p"], x["ng"], x["ns"], x["mat"], x["tri"]
            csub.beta[j, 0] = 1
            csub.color[j, 0] = scene.mat_color[x["mat"]] if x["mat"] >= 0 else 0
            csub.delta[j, 0] = is_delta_vertex(scene, x) or x["inf"]
            csub.light_id[j, 0] = ESCAPED if x["inf"] else x["lid"]
        csub.length[0] = t
        w, _ = _dirn(xs[k], xs[k - 1])
        csub.pdf_dir0 = camera.pdf_dir_at(xs[k]["p"][None], w)
        if camera.inf:
            csub.pixel = np.maximum(camera.connect(xs[k - 1]["p"][None], None)["pixel"], 0)
        else:
            csub.pixel = np.maximum(camera.importance_at(xs[k]["p"][None], w)[1], 0)
        csub.hittable0[:] = camera.hittable
        csub.area0 = camera.area0
        csub.pdf_fwd[0] = 1 / camera.lens_area if camera.hittable else 1.0
        finish(scene, csub, heuristic, forward=True)
        if s == 0:
            if rec.is_point[0] or rec.delta_dir[0]:
                continue
            c = _s0(scene, csub, t, np.array([0]), _source_rec(scene, xs[0], li), heuristic)
        elif t == 0:
            if not camera.hittable:
                continue
            j = k
            w, _ = _dirn(xs[j - 1], xs[j])
            if j == 1:
                pd = pdf_dir(rec, w)
            else:
                wb, _ = _dirn(xs[j - 1], xs[j - 2])
                pd = np.array([bsdf_pdf(scene, xs[j - 1], wb, w)])
            lsub.lens_hits = [(j, np.array([0]), xs[k]["p"][None], np.ones((1, 3), np.float32), pd, w)]
            res = hit_lens(scene, lsub, k, heuristic)
            if not res:
                continue
            c = res[0][1]
        else:
            if s == 1 and t == 1 and (rec.is_point[0] or rec.delta_dir[0] or camera.inf and rec.inf[0]):
                continue
            lz = xs[k]["p"][None] if (t == 1 and camera.hittable) else None
            r = None
            if s == 1:     # as next-event estimation from x_1 would have picked x_0
                r = take(rec, np.array([0]))
                if t >= 2:
                    r.pdf_nee = scene.emitters.nee_density(r, xs[1]["p"][None], xs[1]["ns"][None])
            c = join(scene, csub, lsub, s, t, np.array([0]), r, heuristic, "bpt", lens_z=lz)
        assert c is not None and len(c.weight) == 1, f"technique ({s},{t}) produced nothing for a path it can sample"
        out[s] = c.weight[0]
    return out


def _paths_open(scene, heuristic, seed, limit=4):
    """Full paths from every technique of a real BPT sample (x_0 .. x_k, the x_0 record,
    the light at infinity it belongs to, the render's weight)."""
    rng = batch_rng(seed, 0)
    n = 4000
    camera = scene.camera
    em = scene.emitters
    pixel = rng.integers(0, camera.n_pixels, n)
    cam = camera_subpath(scene, pixel, rng, K + 1, 99, heuristic)
    light = light_subpath(scene, n, rng, K + 1, 99, heuristic)
    found = []

    def lvx(j, i):
        if j == 0 and light.light.inf[i]:
            return _vx(light.light.n[i], inf=True)
        x = _sub_vx(light, j, i)
        if j == 0 and light.light.kind[i] == K_SPHERE:
            x["lid"] = int(light.light.light[i])
        return x

    def cvx(j, i):
        if j == 0 and camera.inf:
            return _vx(-camera.forward, inf=True)
        return _sub_vx(cam, j, i)

    def keep_s0(c, t, g, x0s, recs, li):
        """The first `limit` s = 0 contributions c over paths g, x0s their emitter vertices."""
        for m, i in enumerate(c.sample[:limit] if c is not None else ()):
            pos = int(np.searchsorted(g, i))
            xs = [x0s[pos]] + [cvx(j, i) for j in range(t - 2, -1, -1)]
            found.append((0, t, c.weight[m], xs, recs[pos], li))

    for k in range(1, K + 1):
        for s in range(0, k + 1):
            t = k + 1 - s
            if s == 0:
                idx = np.nonzero(cam.length >= t)[0]
                lid = cam.light_id[t - 1, idx]
                tri = cam.tri[t - 1, idx]
                groups = [(idx[(lid == -1) & (tri >= 0)], None), (idx[lid >= 0], None)]
                groups += [(idx[lid == ESCAPED], li) for li in em.escape_lights]
                for g, li in groups:
                    if li is None and len(g):
                        g = g[(cam.light_id[t - 1, g] >= 0) | (em.tri_select[np.maximum(cam.tri[t - 1, g], 0)] > 0)]
                    if not len(g):
                        continue
                    x0s = [cvx(t - 1, i) for i in g]
                    recs = [_source_rec(scene, x0, li) for x0 in x0s]
                    from core.emitters import concat
                    keep_s0(_s0(scene, cam, t, g, concat(recs), heuristic), t, g, x0s, recs, li)
                # lights the camera rays passed through (they block nothing): the light
                # point stands in for vertex t-1, the prefix is the stored subpath
                from core.emitters import concat
                for cr in cam.crossings:
                    if cr.slot != t - 1:
                        continue
                    g = cr.idx
                    on_tri = cr.tri is not None
                    x0s = [_vx(cr.p[m], cr.n[m], cr.n[m], scene.tri_mat[cr.tri[m]] if on_tri else scene.black_material,
                               cr.tri[m] if on_tri else -1, lid=-1 if on_tri else cr.light[m]) for m in range(len(g))]
                    recs = [_source_rec(scene, x0, None) for x0 in x0s]
                    keep_s0(_s0(scene, cam, t, g, concat(recs), heuristic, vertex=(cr.wprev, cr.d2prev, cr.beta, cr.pdf_fwd)),
                            t, g, x0s, recs, None)
                continue
            sel = np.ones(n, bool)
            if t >= 2:
                sel &= (cam.length >= t) & ~cam.delta[t - 1] & (cam.light_id[t - 1] == -1)
            if s >= 2:
                sel &= (light.length >= s) & ~light.delta[s - 1] & (light.light_id[s - 1] == -1)
            elif t == 1:
                sel &= ~(light.light.is_point | light.light.delta_dir)
                if camera.inf:
                    sel &= ~light.light.inf
            idx = np.nonzero(sel)[0]
            if not len(idx):
                continue
            if s == 1 and t > 1:
                rec = em.sample_direct(cam.p[t - 1, idx], rng.random((len(idx), 3), dtype=np.float32), cam.ns[t - 1, idx])
            elif s == 1:
                rec = take(light.light, idx)
            else:
                rec = None
            lz = camera.lens_point(rng.random((len(idx), 2), dtype=np.float32)) if (t == 1 and camera.hittable) else None
            c = join(scene, cam, light, s, t, idx, rec, heuristic, "bpt", lens_z=lz)
            if c is None:
                continue
            # up to `limit` paths of each light kind (delta and soft suns apart), so every
            # kind is checked whichever the first samples happen to pick
            pos_all = np.searchsorted(idx, c.sample)
            src = take(rec, pos_all) if (s == 1 and t > 1) else take(light.light, c.sample)
            kind_key = src.kind.astype(np.int64) * 2 + src.delta_dir
            chosen = np.concatenate([np.nonzero(kind_key == kk)[0][:limit] for kk in np.unique(kind_key)])
            for m in np.sort(chosen):
                i = c.sample[m]
                pos = int(np.searchsorted(idx, i))
                if s == 1 and t > 1:
                    r0 = take(rec, np.array([pos]))
                    x0 = _vx(r0.n[0], inf=True) if r0.inf[0] else _vx(r0.p[0], r0.n[0], r0.n[0], -1, r0.tri[0],
                                                                      lid=r0.light[0] if r0.kind[0] == K_SPHERE else -1)
                    xs = [x0]
                else:
                    r0 = take(light.light, np.array([i]))
                    xs = [lvx(j, i) for j in range(s)]
                if t == 1 and camera.inf:
                    xs.append(_vx(-camera.forward, inf=True))
                elif t == 1:
                    zc = lz[pos] if lz is not None else camera.position
                    xs.append(_vx(zc))
                else:
                    xs += [cvx(j, i) for j in range(t - 1, -1, -1)]
                found.append((s, t, c.weight[m], xs, r0, None))
    if camera.hittable:
        for s, c in hit_lens(scene, light, K, heuristic):
            j = s - 1
            for m, i in enumerate(c.sample[:limit]):
                rec_i = take(light.light, np.array([i]))
                hits = [h for h in light.lens_hits if h[0] == j and i in h[1]]
                z = hits[0][2][list(hits[0][1]).index(i)]
                xs = [lvx(jj, i) for jj in range(j)] + [_vx(z)]
                found.append((s, 0, c.weight[m], xs, rec_i, None))
    return found


@pytest.mark.parametrize("lens", [False, True, "ortho"], ids=["pinhole", "thin_lens", "ortho"])
@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_weights_new_emitters_and_thin_lens(heuristic, lens):
    scene = mis_box_open(lens)
    found = _paths_open(scene, heuristic, seed=5, limit=6)
    kinds = {}
    techniques = set()
    for s, t, w_gen, xs, rec, li in found:
        techniques.add((s, t))
        impl = impl_open(scene, xs, rec, li, heuristic)
        ref = brute_open(scene, xs, rec, heuristic)
        tag = f"technique ({s},{t}) k={len(xs) - 1} light kind {int(rec.kind[0])}"
        assert np.all(impl >= 0) and np.all(impl <= 1 + 1e-6), (tag, impl)
        assert abs(impl.sum() - 1) < 1e-4, f"{tag}: weights sum to {impl.sum()}: {impl}"
        np.testing.assert_allclose(impl, ref, rtol=1e-4, atol=1e-7, err_msg=tag)
        assert np.all(impl[ref == 0] == 0), f"{tag}: an impossible technique got a non-zero weight"
        # float32 vertices: the render's densities come from the sampled rays (see above);
        # long paths from infinity add up more rounding
        tol = 2e-2 if len(xs) <= 5 else 5e-2
        assert abs(impl[s] - w_gen) <= tol * max(w_gen, 1e-2), f"{tag}: render weight {w_gen} vs rebuilt {impl[s]}"
        kind = int(rec.kind[0])
        name = {1: "point", 2: "sphere", 0: "tri", 4: "sky"}.get(kind) or ("sun0" if rec.delta_dir[0] else "sun8")
        kinds[name] = kinds.get(name, 0) + 1
        kinds["delta"] = kinds.get("delta", 0) + any(is_delta_vertex(scene, x) for x in xs[1:-1] if not x["inf"])
    for name in ("sphere", "point", "sun0", "sun8", "sky", "delta"):
        assert kinds.get(name, 0) >= (2 if lens == "ortho" else 5), kinds
    assert (0, 3) in techniques and (1, 1) in techniques and (2, 1) in techniques
    if lens == "ortho":
        assert any(s == 0 and t == 2 and rec.inf[0] for s, t, _, _, rec, _ in found)
    if lens is True:
        assert any(t == 0 for s, t in techniques), sorted(techniques)
    else:
        assert not any(t == 0 for s, t in techniques)
