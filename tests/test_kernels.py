"""Kernels checked against the formulas they implement, written out here (the connections'
weights are checked against brute force in test_mis, their values by the agreement of PT,
LT and BPT)."""
from __future__ import annotations

import os

import numpy as np
import pytest

from core import connections, kernels
from core.canonical import cornell_box, quads
from core.integrators import techniques
from core import film, paths
from core.prepared import PreparedScene
from core.sampling import uniform
from core.scene import Material, Mesh, PinholeCamera
from core.sensors.pinhole import Pinhole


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


def test_film_sums_match_numpy():
    """The combined film's per-pixel sums, by kernel (dense batches) and by bincount
    (sparse ones): bit for bit (the same float64 additions in the same order), touched
    pixels alike."""
    rng = np.random.default_rng(9)
    n = 500
    items = []
    for s in range(4):
        m = int(rng.integers(100, 400))
        value = np.asfortranarray(rng.random((m, 3), dtype=np.float32) * (rng.random((m, 1)) < 0.8))
        items.append((s, 2, rng.integers(0, n - 50, m), value, rng.random(m, dtype=np.float32), 0))
    a = film.batch_sums(n, 1000, items)
    pix = np.concatenate([it[2] for it in items])
    value = np.concatenate([it[3] for it in items])
    weight = np.concatenate([it[4] for it in items])
    b = film._pixel_sums(pix, film._rgb(value, weight), n)
    np.testing.assert_array_equal(a.combined[0], b[0])
    np.testing.assert_array_equal(a.combined[1], b[1])
    assert len(a.combined[0]) <= n - 50


def test_pinhole_rays_match_the_film_plane():
    """Primary rays by kernel, with a crop window, lens shift and a wide film: through the
    jittered point of the film plane at distance 1 (written out here in float64), unit
    length, and the cosine to the view axis returned."""
    cam = Pinhole(PinholeCamera((1, 2, 3), (0, 0.5, -1), (0, 1, 0), 40, 24, np.radians(55), "auto",
                                shift=(0.1, -0.05), crop=(5, 3, 33, 20)))
    pixel = np.arange(cam.n_pixels).repeat(3)
    u = uniform(np.random.default_rng(2), len(pixel), 2)
    o, d, cos = cam.sample_rays(pixel, u)
    py, px = np.divmod(pixel, cam.crop_width)
    x = cam.center_x - cam.half_w + (px + u[:, 0].astype(np.float64) + cam.crop[0]) * cam.pixel_w
    y = cam.center_y + cam.half_h - (py + u[:, 1].astype(np.float64) + cam.crop[1]) * cam.pixel_h
    r, up, f = (v.astype(np.float64) for v in (cam.right, cam.up, cam.forward))
    w = x[:, None] * r + y[:, None] * up + f
    expected = w / np.linalg.norm(w, axis=1, keepdims=True)
    np.testing.assert_allclose(d, expected, atol=3e-7)
    np.testing.assert_allclose(cos, d.astype(np.float64) @ f, atol=3e-7)
    np.testing.assert_array_equal(o, np.broadcast_to(cam.position.astype(np.float32), o.shape))
    # every ray lands in the pixel it was made for
    landed = cam.importance(d)[1]
    np.testing.assert_array_equal(landed, pixel)


def test_ray_query_kernels_match_numpy():
    """Closest-hit triangles (against Embree's own primitive and geometry ids, mapped here)
    and the rays that may face a light shape (against paths._may_face_light_shape), on
    random rays in the Cornell box (hits, misses, both sides of the light)."""
    prep = PreparedScene(cornell_box(20, 20))
    rng = np.random.default_rng(11)
    n = 20000
    o = np.asfortranarray(rng.uniform(-200, 760, (n, 3)).astype(np.float32))
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d = np.asfortranarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    b = prep.accel.intersect(o, d)
    res = prep.accel._scene.run(np.ascontiguousarray(o), np.ascontiguousarray(d), query="INTERSECT", output=1)
    geom = res["geomID"]
    expected = np.where(geom >= 0, res["primID"] + prep.accel._first[np.maximum(geom, 0)], -1)
    assert 0.1 < (b[0] >= 0).mean() < 0.9
    np.testing.assert_array_equal(b[0], expected)
    # the rays that may face a light shape, with their segments up to the hit
    tri, dist = b[0], b[1]
    sel = paths._may_face_light_shape(prep, o, d)
    assert 0 < len(sel) < n
    tmax = np.where(tri >= 0, dist, np.float32(np.inf))
    expected = (sel, o[sel], d[sel], tmax[sel])
    normals, offsets = paths._light_plane_rows(prep)
    got = (np.empty(n, np.intp), np.asfortranarray(np.empty((n, 3), np.float32)), np.asfortranarray(np.empty((n, 3), np.float32)),
           np.empty(n, np.float32))
    m = kernels.facing_rays(o, d, tmax, normals, offsets, *got)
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
    prep = PreparedScene(cornell_box(20, 20))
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
    px = rng.integers(0, 400, m) if own_pixels else np.empty(m, np.int64)
    out = connections.Outputs(out_i, px, value, weight, o, d, rng.uniform(1, 400, m).astype(np.float32))

    class Cam:
        pixel = rng.integers(0, 400, N)

    idx = np.sort(rng.choice(N, m, replace=False)).astype(np.intp)
    n = m - 7                        # the kernel's count: its outputs are longer
    a = []
    collect(a, 2, 2, techniques._visible_rows(prep, Cam, idx, n, out, own_pixels))
    # numpy: the clear rows, their paths' pixels, then collect's check of a plain Contribution
    v = np.flatnonzero(prep.accel.visible(o[:n], d[:n], out.ray_t[:n]))
    sample = idx[out_i[v]]
    b = []
    collect(b, 2, 2, techniques.Contribution(sample, px[v] if own_pixels else Cam.pixel[sample], rows(value, v), weight[v]))
    a, b = a[0], b[0]
    assert 0 < b[5] < m and 0.1 * m < len(b[2]) < 0.9 * m       # some dropped, some blocked
    assert a[5] == b[5]
    for x, y in zip(a[2:5], b[2:5]):
        np.testing.assert_array_equal(x, y)


def test_kernel_caches_see_edits_in_other_files(tmp_path):
    """A cached kernel carries the compiled functions it calls from other files (the
    emitters' batch kernels: dispatch, sphere, triangles, ...): its disk cache is stamped
    with every compiled core file, so an edit in any of them recompiles it (numba alone
    checks only the kernel's own file and would load stale code)."""
    import shutil

    from core.emitters import batch
    root = os.path.dirname(os.path.abspath(kernels.__file__))
    locator = batch.sample_rows._cache._impl.locator
    assert type(locator).__name__ == "CoreLocator"
    assert locator.get_source_stamp()[1] == kernels._compiled_sources_stamp(root)
    copy = tmp_path / "core"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("__pycache__"))
    stamp = kernels._compiled_sources_stamp.__wrapped__(str(copy))
    assert stamp == kernels._compiled_sources_stamp(root)
    sphere = copy / "emitters" / "sphere.py"
    sphere.write_text(sphere.read_text().replace("2 * np.pi", "1.8 * np.pi"))
    assert kernels._compiled_sources_stamp.__wrapped__(str(copy)) != stamp


@pytest.mark.parametrize("scope", ["pt", "bpt"])
def test_emitter_hits_drop_non_finite_rows(scope):
    """s = 0's kernel (core.emitter_hits) keeps no non-finite row and counts each one it
    drops, as the connection kernels do: a camera vertex on an emitter with an infinite
    throughput or a NaN density leaves the other rows as they were."""
    from core.integrators import collect
    from core.sampling import batch_rng
    scene = PreparedScene(_glowing_box())
    rng = batch_rng(5, 0)
    t = 3
    cam = paths.camera_subpath(scene, rng.integers(0, scene.camera.n_pixels, 4000), rng, 5, 99,
                               "balance" if scope == "bpt" else None)
    hits = cam.emissive[t - 1]
    assert len(hits) > 10
    tri, p, n = paths.at(cam.tri, t - 1, hits), paths.vertex_rows(cam, "p", t - 1, hits), paths.vertex_rows(cam, "ng", t - 1, hits)
    w, d2, beta, fwd = techniques._stored_vertex(cam, t, hits)
    clean = techniques._emitter_hit(scene, cam, t, hits, tri, None, p, n, "balance", scope, (w, d2, beta, fwd))
    assert clean.dropped == 0 and len(clean.sample) > 10
    beta, fwd = np.array(beta), np.array(fwd)
    beta[0] = np.inf                  # rows 0 and 1 are kept in the clean run (their values are > 0)
    fwd[1] = np.nan
    assert set(hits[:2]) <= set(clean.sample)
    c = techniques._emitter_hit(scene, cam, t, hits, tri, None, p, n, "balance", scope, (w, d2, beta, fwd))
    assert c.dropped == 2
    keep = ~np.isin(clean.sample, hits[:2])
    np.testing.assert_array_equal(c.sample, clean.sample[keep])
    np.testing.assert_array_equal(c.value, clean.value[keep])
    np.testing.assert_array_equal(c.weight, clean.weight[keep])
    items = []
    collect(items, 0, t, c)
    assert items[0][5] == 2 and np.isfinite(items[0][3]).all() and np.isfinite(items[0][4]).all()


def test_borrowed_records_read_what_they_hold():
    """core.bsdfs.vec.borrowed: a namedtuple (arrays, scalars, a nested record) comes back
    as a pointer to its copy, which the kernel's callees read field by field, nested
    records included, in a loop over rows, as they would read the tuple itself."""
    from collections import namedtuple
    from core.bsdfs.vec import Borrowed, borrowed
    from core.kernels import njit
    Inner = namedtuple("Inner", "a n")
    Outer = namedtuple("Outer", "x inner k")

    @njit
    def row_sum(rec, i):
        return rec.x[i] + rec.inner.a[i, 1] * rec.inner.n + rec.k

    @njit
    def kernel(rec, out):
        rec = borrowed(rec)
        for i in range(len(out)):
            out[i] = row_sum(rec, i)

    rng = np.random.default_rng(1)
    rec = Outer(rng.random(7), Inner(rng.random((7, 3)), np.int64(3)), 0.25)
    out = np.empty(7)
    kernel(rec, out)
    np.testing.assert_array_equal(out, rec.x + rec.inner.a[:, 1] * 3 + 0.25)
    (arg, _), = row_sum.signatures
    assert isinstance(arg, Borrowed)


def test_the_emitter_functions_take_the_table_by_pointer():
    """Every emitter function a render compiles receives the emitter table as one
    pointer (a Borrowed record): a kernel that passed the table itself would compile
    each function it calls a second time, at about a second per function."""
    from numba.core.registry import CPUDispatcher
    from core.bsdfs.vec import Borrowed
    from core.emitters import dispatch, select
    from core.render import RenderSettings, render
    for integrator in ("pt", "bpt"):
        render(cornell_box(16, 16), RenderSettings(spp=1, max_length=4, batch_size=100, integrator=integrator))
    seen = 0
    for module in (dispatch, select):
        for name, d in vars(module).items():
            if isinstance(d, CPUDispatcher) and d.py_func.__code__.co_varnames[:1] == ("et",):
                # compiled here, or (a kernel loaded from the disk cache compiles no callee)
                # as the cache's index of this function holds them
                sigs = set(d.signatures) | {key[0] for key in d._cache._cache_file._load_index()}
                for sig in sigs:
                    seen += 1
                    assert isinstance(sig[0], Borrowed), (module.__name__, name, sig[0])
    assert seen > 10
