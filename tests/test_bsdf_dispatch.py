"""The compiled BSDF dispatch (core.bsdfs.dispatch) over the material table record
(core.bsdfs.table):
  * nested Mix Shaders flatten into one mixture whose leaves carry the product of the
    factors and of the colours on the way down: f, densities and delta pseudo-densities of
    the nested Mix equal the weighted sums over its pure leaf materials (each evaluated on
    its own rows), and a leaf is sampled with its product weight;
  * the scalar functions run inside another compiled kernel (as the renderer's fused
    walk and connection kernels call them) and agree there with the batch API."""
from __future__ import annotations

import numba
import numpy as np
import pytest

from core import bsdfs
from core.bsdfs.dispatch import bsdf_eval_pdf, bsdf_f_pdf, bsdf_pdf, bsdf_sample
from core.bsdfs.vec import borrowed

N = 4000
COLORS = np.array([[0.8, 0.5, 0.2], [0.9, 0.9, 0.6], [1.0, 0.7, 0.7], [0.5, 1.0, 0.9], [1.0, 1.0, 1.0]], np.float32)
# rows: diffuse, rough conductor, mirror, Mix(diffuse, conductor, 0.3), Mix(that, mirror, 0.4)
LEAVES = [(0, 0.6 * 0.7, COLORS[3] * COLORS[0]), (1, 0.6 * 0.3, COLORS[3] * COLORS[1]), (2, 0.4, COLORS[2])]
TOP = 4


def _table():
    K = bsdfs
    t = bsdfs.BsdfParams(np.array([K.DIFFUSE, K.CONDUCTOR, K.MIRROR, K.MIX, K.MIX], np.int8), COLORS.copy(),
                         np.ones(5, np.float32), alpha=np.array([0, 0.09, 0, 0, 0], np.float32),
                         mix_a=np.array([0, 0, 0, 0, 3], np.int32), mix_b=np.array([0, 0, 0, 1, 2], np.int32),
                         mix_factor=np.array([0, 0, 0, 0.3, 0.4], np.float32))
    t.table = t
    return t


def _points(rng, n=N):
    def unit(a):
        return (a / np.linalg.norm(a, axis=1, keepdims=True)).astype(np.float32)
    ng = unit(np.tile([0.2, -0.1, 1.0], (n, 1)))
    ns = unit(ng + 0.2 * rng.normal(size=(n, 3)))
    wg = rng.normal(size=(n, 3))
    wg[:, 2] = np.abs(wg[:, 2]) + 0.05
    ws = rng.normal(size=(n, 3))
    ws[:, 2] = np.abs(ws[:, 2]) + 0.05
    return unit(wg), unit(ws), ns, ng


def _rows(t, k, color):
    m = t.take(np.full(len(color), k))
    m.color = color
    return m


def test_nested_mix_flattens_to_product_weights_and_tints():
    mt = _table().compiled()
    s, c = mt.leaf_start[TOP], mt.leaf_count[TOP]
    got = sorted(zip(mt.leaf_mat[s:s + c].tolist(), mt.leaf_weight[s:s + c], mt.leaf_tint[s:s + c]))
    assert [g[0] for g in got] == [l[0] for l in LEAVES]
    for (_, w, tint), (_, w_ref, tint_ref) in zip(got, LEAVES):
        assert abs(w - w_ref) < 1e-7
        np.testing.assert_allclose(tint, tint_ref, rtol=1e-6)


def test_nested_mix_is_the_weighted_sum_of_its_leaves():
    rng = np.random.default_rng(3)
    t = _table()
    wg, ws, ns, ng = _points(rng)
    hit = rng.uniform(0.2, 1.0, (N, 3)).astype(np.float32)       # the Mix row's per-hit colour
    m = _rows(t, TOP, hit)
    for mode in (bsdfs.RADIANCE, bsdfs.IMPORTANCE):
        f, fwd, rev = bsdfs.eval_pdf(m, wg, ws, ns, ng, mode)
        f_ref, fwd_ref, rev_ref = np.zeros((N, 3)), np.zeros(N), np.zeros(N)
        for k, w, tint in LEAVES:
            ml = _rows(t, k, hit * tint)
            f_ref += w * bsdfs.evaluate(ml, wg, ws, ns, ng, mode)
            fwd_ref += w * bsdfs.pdf(ml, wg, ws, ns, ng, False)
            rev_ref += w * bsdfs.pdf(ml, ws, wg, ns, ng, False)
        assert f_ref.max() > 0.1 and fwd_ref.max() > 0.1
        np.testing.assert_allclose(f, f_ref, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(fwd, fwd_ref, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(rev, rev_ref, rtol=1e-5, atol=1e-9)
    mirror = _rows(t, 2, hit * COLORS[2])
    np.testing.assert_allclose(bsdfs.pdf(m, wg, ws, ns, ng, True), 0.4 * bsdfs.pdf(mirror, wg, ws, ns, ng, True),
                               rtol=1e-6)


def test_nested_mix_samples_each_leaf_with_its_weight():
    rng = np.random.default_rng(4)
    t = _table()
    wg, _, ns, ng = _points(rng)
    ns = ng                                 # no sample lost to shading normals
    hit = np.full((N, 3), 0.9, np.float32)
    ws, weight, pdf, delta = bsdfs.sample(_rows(t, TOP, hit), wg, ns, ng, rng.random((N, 3), dtype=np.float32),
                                          bsdfs.RADIANCE)
    frac, se = delta.mean(), np.sqrt(0.4 * 0.6 / N)
    assert abs(frac - 0.4) < 4 * se, frac
    # a delta sample is the mirror leaf's: its weight is the leaf's colour, its density the
    # mixture's pseudo-density 0.4 / |wg.n|
    np.testing.assert_allclose(weight[delta], np.broadcast_to(hit[0] * COLORS[2], (delta.sum(), 3)), rtol=1e-6)
    cos = np.abs(np.sum(wg[delta].astype(np.float64) * ns[delta], axis=1))
    np.testing.assert_allclose(pdf[delta], 0.4 / cos, rtol=1e-5)
    assert np.isfinite(weight).all() and np.isfinite(pdf).all()


Z = (0.0, 0.0, 0.0)      # the BSDF inputs no row of these tables reads


@numba.njit
def _kernel(mt, rows, col, wg, ws, ns, ng, u, mode, out):
    """What a fused kernel does: one point at a time, through the scalar dispatch."""
    for i in range(len(rows)):
        g = (wg[i, 0], wg[i, 1], wg[i, 2])
        s = (ws[i, 0], ws[i, 1], ws[i, 2])
        n_s = (ns[i, 0], ns[i, 1], ns[i, 2])
        n_g = (ng[i, 0], ng[i, 1], ng[i, 2])
        fr, fg, fb, fwd, rev = bsdf_eval_pdf(mt, rows[i], col[i, 0], col[i, 1], col[i, 2], Z, g, s, n_s, n_g, mode)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = fr, fg, fb, fwd, rev
        out[i, 5] = bsdf_pdf(mt, rows[i], col[i, 0], col[i, 1], col[i, 2], Z, g, s, n_s, n_g, -1)
        r = bsdf_sample(mt, rows[i], col[i, 0], col[i, 1], col[i, 2], Z, g, n_s, n_g, u[i, 0], u[i, 1], u[i, 2], mode)
        out[i, 6], out[i, 7] = r[6], r[7]


def test_scalar_dispatch_runs_inside_other_kernels():
    rng = np.random.default_rng(5)
    t = _table()
    wg, ws, ns, ng = _points(rng, 500)
    rows = rng.integers(0, 5, 500).astype(np.int32)
    col = np.ascontiguousarray(COLORS[rows])
    m = t.take(rows)
    u = rng.random((500, 3), dtype=np.float32)
    out = np.zeros((500, 8))
    _kernel(t.compiled(), rows, col, wg, ws, ns, ng, u, bsdfs.RADIANCE, out)
    f, fwd, rev = bsdfs.eval_pdf(m, wg, ws, ns, ng, bsdfs.RADIANCE)
    np.testing.assert_allclose(out[:, :3], f, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(out[:, 3], fwd, rtol=1e-12)
    np.testing.assert_allclose(out[:, 4], rev, rtol=1e-12)
    np.testing.assert_allclose(out[:, 5], bsdfs.pdf(m, wg, ws, ns, ng), rtol=1e-12)
    _, _, pdf, delta = bsdfs.sample(m, wg, ns, ng, u, bsdfs.RADIANCE)
    np.testing.assert_allclose(out[:, 6], pdf, rtol=1e-12)
    np.testing.assert_array_equal(out[:, 7] > 0, delta)


@numba.njit
def _borrowed_sums(mt):
    t = borrowed(mt)
    return t.color.sum(), t.leaf_weight.sum(), t.S.sum(), borrowed(mt.E).sum(), t.kind.shape[0]


@numba.njit
def _f_pdf_kernel(mt, rows, col, wg, ws, ns, ng, mode, out):
    for i in range(len(rows)):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = bsdf_f_pdf(
            mt, rows[i], col[i, 0], col[i, 1], col[i, 2], Z, (wg[i, 0], wg[i, 1], wg[i, 2]), (ws[i, 0], ws[i, 1], ws[i, 2]),
            (ns[i, 0], ns[i, 1], ns[i, 2]), (ng[i, 0], ng[i, 1], ng[i, 2]), mode)


@pytest.mark.parametrize("mode", [bsdfs.RADIANCE, bsdfs.IMPORTANCE])
def test_f_pdf_is_eval_pdf_without_the_reverse_density(mode):
    """bsdf_f_pdf (path tracing's next-event estimation) returns what bsdf_eval_pdf does
    but the reverse density, for every kind: the test table's and Principled BSDFs
    (layered, metallic, glass, v1) and a Mix of one."""
    K = bsdfs
    P = K.PRINCIPLED
    t = bsdfs.BsdfParams(np.array([K.DIFFUSE, K.CONDUCTOR, K.MIRROR, P, P, P, P, K.MIX], np.int8),
                         np.tile(COLORS[:4], (2, 1)), np.full(8, 1.45, np.float32),
                         alpha=np.array([0, 0.09, 0, 0.04, 0.25, 0.1, 0.3, 0], np.float32),
                         metallic=np.array([0, 0, 0, 0, 1, 0, 0.3, 0], np.float32),
                         transmission=np.array([0, 0, 0, 0, 0, 1, 0, 0], np.float32),
                         specular=np.ones(8, np.float32),
                         multiscatter=np.array([0, 0, 0, 1, 1, 1, 0, 0], bool),
                         principled_v1=np.array([0, 0, 0, 0, 0, 0, 1, 0], bool),
                         mix_a=np.array([0, 0, 0, 0, 0, 0, 0, 0], np.int32),
                         mix_b=np.array([0, 0, 0, 0, 0, 0, 0, 3], np.int32),
                         mix_factor=np.array([0, 0, 0, 0, 0, 0, 0, 0.6], np.float32))
    t.table = t
    rng = np.random.default_rng(8)
    wg, ws, ns, ng = _points(rng, 800)
    ws[::3, 2] *= -1                              # some through the surface (glass)
    ws = (ws / np.linalg.norm(ws, axis=1, keepdims=True)).astype(np.float32)
    rows = rng.integers(0, 8, 800).astype(np.int32)
    col = np.ascontiguousarray(t.color[rows])
    out = np.zeros((800, 4))
    _f_pdf_kernel(t.compiled(), rows, col, wg, ws, ns, ng, mode, out)
    f, fwd, _ = bsdfs.eval_pdf(t.take(rows), wg, ws, ns, ng, mode)
    assert (fwd > 0).mean() > 0.5
    np.testing.assert_allclose(out[:, :3], f, rtol=1e-6, atol=1e-7)
    # a mirror's density is its delta pseudo-density in eval_pdf, none in f_pdf (the
    # connections never evaluate a delta-only material)
    smooth = rows != 2
    np.testing.assert_allclose(out[smooth, 3], fwd[smooth], rtol=1e-12)
    assert (out[~smooth, 3] == 0).all()


def test_borrowed_record_reads_the_same_arrays():
    # the dispatch holds the record as vec.borrowed's uncounted view: same data, shapes, strides
    mt = _table().compiled()
    got = _borrowed_sums(mt)
    want = (mt.color.sum(), mt.leaf_weight.sum(), mt.S.sum(), mt.E.sum(), len(mt.kind))
    assert np.allclose(got, want, rtol=1e-6)
