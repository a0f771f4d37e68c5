"""Column-major vector batches (core.geometry): the helpers give numpy's values in either
layout and return column-major batches; Embree reads them as they are; and the walks keep
the layout end to end (a C-order batch slipping in is still right, only slower, so only a
test notices)."""
import numpy as np
import pytest

from core import accel as accel_mod
from core.canonical import cornell_box
from core.geometry import cross, dot, max3, normalize, put_rows, rows, scale, stack3, vectors, where3
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.sampling import uniform


def both(a):
    return [np.ascontiguousarray(a), np.asfortranarray(a)]


@pytest.fixture
def data():
    rng = np.random.default_rng(3)
    return rng.normal(size=(257, 3)).astype(np.float32), rng.normal(size=(257, 3)).astype(np.float32), rng


def column_major(a):
    return a.ndim == 2 and a.flags.f_contiguous


def test_helpers_match_numpy_in_either_layout(data):
    a, b, rng = data
    idx = rng.integers(0, len(a), 100)
    s = rng.random(len(a)).astype(np.float32)
    mask = rng.random(len(a)) < 0.5
    for x in both(a):
        for y in both(b):
            np.testing.assert_array_equal(rows(x, idx), a[idx])
            assert column_major(rows(x, idx)) == column_major(x)
            np.testing.assert_array_equal(dot(x, y), (a * b)[:, 0] + (a * b)[:, 1] + (a * b)[:, 2])
            np.testing.assert_array_equal(scale(x, s), a * s[:, None])
            np.testing.assert_array_equal(where3(mask, x, y), np.where(mask[:, None], a, b))
            np.testing.assert_allclose(cross(x, y), np.cross(a, b), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(normalize(x), a / np.linalg.norm(a, axis=1, keepdims=True), rtol=1e-6)
            np.testing.assert_array_equal(max3(x), a.max(axis=1))
            for out in (scale(x, s), where3(mask, x, y), cross(x, y), normalize(x)):
                assert column_major(out)
            dst = np.zeros_like(x)
            put_rows(dst, np.arange(0, len(a), 2), y[::2])
            ref = np.zeros_like(a)
            ref[::2] = b[::2]
            np.testing.assert_array_equal(dst, ref)
    np.testing.assert_array_equal(stack3(a[:, 0], a[:, 1], a[:, 2]), a)
    assert column_major(stack3(a[:, 0], a[:, 1], 0.0)) and column_major(vectors(5))
    u = uniform(np.random.default_rng(0), 10, 4)
    assert u.shape == (10, 4) and column_major(u) and u.dtype == np.float32


def test_embree_reads_column_major_rays_as_they_are():
    prep = PreparedScene(cornell_box(8, 8))
    rng = np.random.default_rng(1)
    o = (rng.random((5000, 3)) * 0.5 + 0.2).astype(np.float32) * np.float32(prep.extent / 2)
    d = rng.normal(size=(5000, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = [prep.accel.intersect(oo, dd) for oo, dd in zip(both(o), both(d))]
    assert (hits[0][0] >= 0).mean() > 0.5
    for x, y in zip(hits[0], hits[1]):
        np.testing.assert_array_equal(x, y)
    far = np.full(len(o), 0.5, np.float32)
    np.testing.assert_array_equal(prep.accel.visible(o, d, far), prep.accel.visible(np.asfortranarray(o), np.asfortranarray(d), far))


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_walks_hand_embree_column_major_batches(monkeypatch, integrator):
    seen = []
    orig = accel_mod._rays

    def spy(a):
        seen.append(np.asarray(a).flags.f_contiguous or len(a) <= 1)
        return orig(a)

    monkeypatch.setattr(accel_mod, "_rays", spy)
    render(cornell_box(16, 16), RenderSettings(integrator=integrator, spp=2, threads=1, parallel="threads"))
    assert seen and all(seen), f"{integrator}: {seen.count(False)} of {len(seen)} ray batches reached Embree in C order"
