"""The compiled kernels (core.kernels) compute what the numpy code they stand in for
computes: the same render with the kernels on and off agrees, image and per-technique
films, in scenes that reach every kernel (flat and smooth normals, one- and two-sided
emitters, each MIS heuristic). The kernels do the same float operations in the same
order, so today the renders are equal bit for bit; the test allows 1e-6 of the image's
maximum (a compiler that contracts or reorders differently stays far inside it, while a
0.1% error anywhere in a kernel fails)."""
from __future__ import annotations

import numpy as np
import pytest

from core import kernels
from core.canonical import cornell_box, quads
from core.integrators import techniques
from core import film, paths
from core.bsdfs import diffuse
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.sampling import uniform
from core.scene import Environment, Material, Mesh, PinholeCamera
from core.sensors.pinhole import Pinhole

from test_adjoint import smooth_sphere_scene


def _glowing_box():
    """The Cornell box whose short block emits too (two-sided mesh emission), and a glowing
    panel whose normal faces away from the camera (it is seen by its back)."""
    scene = cornell_box(20, 20)
    scene.materials.append(Material("glow", scene.materials[0].bsdf, emission=(2.0, 2.0, 2.0)))
    for m in scene.meshes:
        if m.name == "short_block":
            m.material = len(scene.materials) - 1
    p, i = quads([[[380, 350, 100], [480, 350, 100], [480, 450, 100], [380, 450, 100]]])    # normal +z
    scene.meshes.append(Mesh(p, i, len(scene.materials) - 1, name="panel"))
    return scene


def _sky_box():
    """The Cornell box under an environment light: camera rays that leave by the open
    front become vertices at infinity between the hits the walk's kernel stores, and s = 0
    reads them."""
    scene = cornell_box(20, 20)
    scene.lights.append(Environment(color=(0.3, 0.4, 0.5), strength=2.0))
    return scene


SCENES = {"cornell": lambda: cornell_box(20, 20), "smooth": lambda: smooth_sphere_scene(16, 16), "glowing": _glowing_box,
          "sky": _sky_box}
KERNELS = {"join": (techniques, "_fused_lambert_join"), "nee": (techniques, "_fused_lambert_nee"),
           "splat": (techniques, "_fused_lambert_splat"), "emitter_splat": (techniques, "_fused_emitter_splat"),
           "reverse": (paths, "_fused_reverse")}


@pytest.mark.parametrize("scene", list(SCENES))
@pytest.mark.parametrize("integrator,mis", [("pt", "balance"), ("lt", "balance"), ("bpt", "balance"), ("bpt", "power"), ("bpt", "uniform")])
def test_kernels_match_numpy(monkeypatch, scene, integrator, mis):
    used = {}

    def spy(name, fn):
        def wrapped(*a, **kw):
            out = fn(*a, **kw)
            used[name] = used.get(name, 0) + (out is not False)
            return out
        return wrapped

    for name, (mod, fn) in KERNELS.items():
        monkeypatch.setattr(mod, fn, spy(name, getattr(mod, fn)))
    monkeypatch.setattr(kernels, "lambert_sample", spy("sample", kernels.lambert_sample))
    monkeypatch.setattr(kernels, "triangle_points", spy("points", kernels.triangle_points))
    monkeypatch.setattr(kernels, "surface_hits", spy("hits", kernels.surface_hits))
    monkeypatch.setattr(kernels, "extend", spy("extend", kernels.extend))
    monkeypatch.setattr(kernels, "joinable", spy("joinable", kernels.joinable))
    monkeypatch.setattr(kernels, "pinhole_rays", spy("rays", kernels.pinhole_rays))
    monkeypatch.setattr(kernels, "hit_triangles", spy("triangles", kernels.hit_triangles))
    monkeypatch.setattr(kernels, "facing_rays", spy("planes", kernels.facing_rays))
    monkeypatch.setattr(kernels, "emission_directions", spy("emission", kernels.emission_directions))
    s = SCENES[scene]()
    settings = RenderSettings(integrator=integrator, mis=mis, spp=8, max_length=5, seed=4, threads=1,
                              parallel="threads", technique_films=True, technique_max_length=4)
    on = render(s, settings)
    monkeypatch.setattr(kernels, "ENABLED", False)
    off = render(s, settings)
    expected = {"pt": {"nee", "joinable", "rays", "sample", "extend"},
                "lt": {"splat", "emitter_splat", "joinable", "sample", "points", "extend"},
                "bpt": {"nee", "joinable", "rays", "sample", "join", "splat", "emitter_splat", "reverse", "points", "extend"}}[integrator]
    expected.add("triangles")
    if integrator != "pt":           # light paths start by kernel
        expected.add("emission")
    if integrator != "lt":           # camera rays look for the light shapes they cross
        expected.add("planes")
    if scene != "smooth":            # the walk's hit kernel is for flat shading
        expected.add("hits")
    if scene == "sky":               # the emitter kernels are for scenes lit by triangles alone
        expected -= {"nee", "points", "emission", "emitter_splat"}
    assert expected <= {k for k, v in used.items() if v}, f"kernels not reached: {expected - set(used)}"
    scale = float(off.image.max())
    assert scale > 0
    np.testing.assert_allclose(on.image, off.image, rtol=0, atol=1e-6 * scale)
    for key in off.techniques:
        np.testing.assert_allclose(on.techniques[key], off.techniques[key], rtol=0, atol=1e-6 * scale, err_msg=str(key))
        np.testing.assert_allclose(on.unweighted[key], off.unweighted[key], rtol=0, atol=1e-6 * max(scale, float(off.unweighted[key].max())),
                                   err_msg=f"unweighted {key}")


def test_lambert_sample_matches_numpy():
    """bsdfs.diffuse.sample with and without its kernel, on random frames and both sides."""
    rng = np.random.default_rng(7)
    n = 4096
    ng = rng.normal(size=(n, 3)).astype(np.float32)
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    ns = ng + 0.3 * rng.normal(size=(n, 3)).astype(np.float32)
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    wg = rng.normal(size=(n, 3)).astype(np.float32)
    wg /= np.linalg.norm(wg, axis=1, keepdims=True)
    u = rng.random((n, 3), dtype=np.float32)

    class M:
        color = np.asfortranarray(rng.random((n, 3), dtype=np.float32))

    a = diffuse.sample(np.asfortranarray(wg), np.asfortranarray(ns), np.asfortranarray(ng), M, u, 0)
    saved, kernels.ENABLED = kernels.ENABLED, False
    try:
        b = diffuse.sample(np.asfortranarray(wg), np.asfortranarray(ns), np.asfortranarray(ng), M, u, 0)
    finally:
        kernels.ENABLED = saved
    np.testing.assert_allclose(a[0], b[0], atol=1e-7)
    # the weight is zero exactly where a sample falls below the surface
    assert 0.05 < (b[1][:, 0] == 0).mean() < 0.95
    np.testing.assert_array_equal(a[1] == 0, b[1] == 0)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_allclose(a[2], b[2], rtol=1e-6)


@pytest.mark.parametrize("scene", ["cornell", "glowing"])
def test_triangle_points_match_numpy(monkeypatch, scene):
    """Emitters.sample_position with and without its kernel: the same emitter, point and
    densities (the glowing box has 14 emissive triangles: the binary search's case)."""
    prep = PreparedScene(SCENES[scene]())
    em = prep.emitters
    assert em.n_lights == 0 and (len(em.cdf) > 8) == (scene == "glowing")
    u = uniform(np.random.default_rng(5), 20000, 3)
    a = em.sample_position(u)
    monkeypatch.setattr(kernels, "ENABLED", False)
    b = em.sample_position(u)
    assert len(np.unique(b.tri)) == len(em.cdf)
    for name in ("p", "n", "L", "two_sided", "is_point", "pdf_origin", "pdf_nee", "tri", "camera_visible"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.plain and b.plain


def test_film_sums_match_numpy(monkeypatch):
    """The combined film's per-pixel sums, by kernel and by bincount: bit for bit (the
    same float64 additions in the same order), touched pixels alike."""
    rng = np.random.default_rng(9)
    n = 500
    items = []
    for s in range(4):
        m = int(rng.integers(100, 400))
        value = np.asfortranarray(rng.random((m, 3), dtype=np.float32) * (rng.random((m, 1)) < 0.8))
        items.append((s, 2, rng.integers(0, n - 50, m), value, rng.random(m, dtype=np.float32), 0))
    a = film.batch_sums(n, 1000, items)
    monkeypatch.setattr(kernels, "ENABLED", False)
    b = film.batch_sums(n, 1000, items)
    np.testing.assert_array_equal(a.combined[0], b.combined[0])
    np.testing.assert_array_equal(a.combined[1], b.combined[1])
    assert len(a.combined[0]) <= n - 50


def test_pinhole_rays_match_numpy(monkeypatch):
    """Primary rays by kernel and by numpy, with a crop window, lens shift and a wide film."""
    cam = Pinhole(PinholeCamera((1, 2, 3), (0, 0.5, -1), (0, 1, 0), 40, 24, np.radians(55), "auto",
                                shift=(0.1, -0.05), crop=(5, 3, 33, 20)))
    pixel = np.arange(cam.n_pixels).repeat(3)
    u = uniform(np.random.default_rng(2), len(pixel), 2)
    a = cam.sample_rays(pixel, u)
    monkeypatch.setattr(kernels, "ENABLED", False)
    b = cam.sample_rays(pixel, u)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_ray_query_kernels_match_numpy(monkeypatch):
    """Closest-hit triangles and the rays that may face a light shape, by kernel and by
    numpy, on random rays in the Cornell box (hits, misses, both sides of the light)."""
    prep = PreparedScene(SCENES["cornell"]())
    rng = np.random.default_rng(11)
    n = 20000
    o = np.asfortranarray(rng.uniform(-200, 760, (n, 3)).astype(np.float32))
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d = np.asfortranarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    a = prep.accel.intersect(o, d)
    monkeypatch.setattr(kernels, "ENABLED", False)
    b = prep.accel.intersect(o, d)
    assert 0.1 < (b[0] >= 0).mean() < 0.9
    np.testing.assert_array_equal(a[0], b[0])
    # the rays that may face a light shape, with their segments up to the hit
    tri, dist = b[0], b[1]
    sel = paths._may_face_light_shape(prep, o, d)
    assert 0 < len(sel) < n
    expected = (sel, o[sel], d[sel], np.where(tri >= 0, dist, np.float32(np.inf))[sel])
    normals, offsets = paths._light_plane_rows(prep)
    got = (np.empty(n, np.intp), np.asfortranarray(np.empty((n, 3), np.float32)), np.asfortranarray(np.empty((n, 3), np.float32)),
           np.empty(n, np.float32))
    m = kernels.facing_rays(o, d, tri, dist, normals, offsets, *got)
    for x, y in zip(got, expected):
        np.testing.assert_array_equal(x[:m], y)


@pytest.mark.parametrize("own_pixels", [False, True])
def test_clear_rows_match_numpy(own_pixels):
    """A connection kernel's outputs to the film's entries by kernel (shadow rays, then
    the drop of non-finite rows that integrators.collect does for numpy contributions)
    and by numpy (Accel.visible, the gathers, collect): the same pixels, values and
    weights, and the same count dropped."""
    from core.integrators import collect
    from core.geometry import rows, vectors
    prep = PreparedScene(SCENES["cornell"]())
    rng = np.random.default_rng(13)
    m, N = 6000, 9000
    o = np.asfortranarray(rng.uniform(0, 550, (m, 3)).astype(np.float32))
    d = rng.normal(size=(m, 3)).astype(np.float32)
    d = np.asfortranarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    value = vectors(m)
    value[:] = rng.random((m, 3), dtype=np.float32)
    value[rng.random(m) < 0.05, 1] = np.nan
    value[rng.random(m) < 0.05, 2] = np.inf
    weight = rng.random(m)
    weight[rng.random(m) < 0.05] = np.nan
    out_i = rng.permutation(m).astype(np.intp)
    out = (out_i, value, weight, o, d, rng.uniform(1, 400, m).astype(np.float32))

    class Cam:
        pixel = rng.integers(0, 400, N)

    idx = np.sort(rng.choice(N, m, replace=False)).astype(np.intp)
    px = rng.integers(0, 400, m) if own_pixels else None
    n = m - 7                        # the kernel's count: its outputs are longer
    a = []
    collect(a, 2, 2, techniques._fused_visible(prep, Cam, idx, n, out, px))
    # numpy: the clear rows, their paths' pixels, then collect's check of a plain Contribution
    v = np.flatnonzero(prep.accel.visible(o[:n], d[:n], out[5][:n]))
    sample = idx[out_i[v]]
    b = []
    collect(b, 2, 2, techniques.Contribution(sample, Cam.pixel[sample] if px is None else px[v], rows(value, v), weight[v]))
    a, b = a[0], b[0]
    assert 0 < b[5] < m and 0.1 * m < len(b[2]) < 0.9 * m       # some dropped, some blocked
    assert a[5] == b[5]
    for x, y in zip(a[2:5], b[2:5]):
        np.testing.assert_array_equal(x, y)
