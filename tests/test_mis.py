"""MIS weights (issue 2, test 2).

Full paths come from real bidirectional connections in a closed box holding diffuse walls,
a mirror block, a smooth-shaded glass sphere, a two-sided emissive mesh, a one-sided
rectangle light and a point light. Each full path is then split at every s' and handed to
the renderer's own weight code (techniques.join / hit_emitter on subpaths rebuilt from the
path), and, independently, the weights are recomputed by brute force from explicit
per-vertex area densities (p_s = prod of light-side densities of x_0..x_{s-1} times
camera-side densities of x_s..x_k). Checked: the implementation equals brute force (1e-4
relative), the weights of all techniques sum to 1 (1e-4), each lies in [0, 1], and the
impossible ones (a connection touching a delta vertex, s = 0 at a point light, t = 0 at
the pinhole) get exactly 0 from both."""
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


def mis_box() -> PreparedScene:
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
    meshes = [Mesh(*walls, 0, name="walls"), Mesh(*block, 1, name="mirror_block"),
              Mesh(sp, si, 2, normals=sn, name="glass_ball"), Mesh(*glow, 3, name="glow")]
    lights = [RectLight((-1, 3.95, -1), (0, 0, 2), (2, 0, 0), (5, 5, 5), "rect"),
              PointLight((2.0, 2.0, -1.0), (8, 8, 8), "point")]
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
            p[s] = np.prod(pl[:s]) * np.prod(pc[s:])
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
            c = join(scene, csub, lsub, s, t, np.array([0]), rec if s == 1 else None, heuristic, "bpt")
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
                rec = scene.emitters.sample_position(rng.random((len(idx), 3), dtype=np.float32))
                c = join(scene, cam, light, 1, t, idx, rec, heuristic, "bpt")
                if c is not None:
                    pos = np.searchsorted(idx, c.sample)
                    c.rec_for_test = [take(rec, np.array([p])) for p in pos[:limit]]
            elif s == 0:
                c = hit_emitter(scene, cam, t, heuristic, "bpt")
            else:
                c = connect(scene, cam, light, s, t, heuristic, "bpt", rng)
            if c is None:
                continue
            found += [(s, t, c.weight[n], fp) for n, fp in enumerate(full_paths(scene, cam, light, s, t, c, limit))]
    return found


@pytest.mark.parametrize("heuristic", ["balance", "power", "uniform"])
def test_weights_partition_unity_and_match_brute_force(scene, heuristic):
    found = _paths(scene, heuristic, seed=11)
    kinds = {"delta": 0, "point": 0, "area": 0}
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
        assert abs(impl[s] - w_gen) <= 1e-2 * max(w_gen, 1e-2), "weight differs between the render and the rebuilt path"
        kinds["delta"] += any(is_delta_vertex(scene, x) for x in xs[1:-1])
        kinds["point"] += bool(rec.is_point[0])
        kinds["area"] += not bool(rec.is_point[0])
    # the sample must exercise what the test claims to
    assert kinds["delta"] > 10 and kinds["point"] > 10 and kinds["area"] > 10, kinds
    assert len(techniques) >= 20, sorted(techniques)
