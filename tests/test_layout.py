"""Column-major vector batches (core.geometry): the helpers give numpy's values in either
layout and return column-major batches; Embree reads them as they are; and the walks keep
the layout end to end (a C-order batch slipping in is still right, only slower, so only a
test notices): in the Cornell box, and with the glossy, Principled, Mix and glass materials
on smooth normals, the thin-lens and orthographic cameras, and point, spot, sphere, sun and
environment lights. Before their modules made column-major batches, those scenes failed:
camera and light rays reached Embree in C order, and the BSDFs took and returned it."""
import numpy as np
import pytest

from core import accel as accel_mod, bsdfs
from core import paths as paths_mod
from core.canonical import box_walls, cornell_box, quads, uv_sphere
from core.geometry import (cross, dot, full_vectors, max3, normalize, outer, put_rows, rows, scale, stack3,
                           vectors, where3)
from core.scene import (Diffuse, Environment, Glass, Glossy, Material, Mesh, Mix, OrthographicCamera, PinholeCamera,
                        PointLight, Principled, RectLight, RoughGlass, Scene, SphereLight, SpotLight, SunLight,
                        ThinLensCamera)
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
    v32, v64, s64 = a[0], a[0].astype(np.float64), s.astype(np.float64)
    for ss, vv in ((s, v32), (s, v64), (s64, v32)):       # numpy's promotion, column-major
        ref = ss[:, None] * vv
        assert outer(ss, vv).dtype == ref.dtype and column_major(outer(ss, vv))
        np.testing.assert_array_equal(outer(ss, vv), ref)
    np.testing.assert_array_equal(full_vectors(7, v32), np.tile(v32, (7, 1)))
    assert column_major(full_vectors(7, v32))
    one = np.asfortranarray(a[:1])                         # a one-row table gathers column-major
    assert column_major(rows(one, np.zeros(9, np.intp))) and column_major(rows(a[:1].copy(), [0, 0]))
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
    # the first rows of longer column-major batches: strided, read without a copy
    head = [np.asfortranarray(np.concatenate([a, a]))[:len(a)] for a in (o, d)]
    assert not head[0].flags.f_contiguous and accel_mod._rays(head[0]) is head[0]
    np.testing.assert_array_equal(prep.accel.visible(*head, far), prep.accel.visible(o, d, far))
    for x, y in zip(prep.accel.intersect(*head), hits[0]):
        np.testing.assert_array_equal(x, y)


W = H = 12


def _materials():
    """A closed box lit by a rectangle and a sphere light, two smooth balls: a Mix of a
    rough Principled (metal, glass and coat lobes) with a Glossy, and a Mix of smooth glass
    with a rough Refraction (delta and non-delta lobes in one row)."""
    b1 = uv_sphere((-0.7, -1.2, 0.6), 0.8, 12, 6, smooth=True)
    b2 = uv_sphere((0.9, -1.3, 0.2), 0.6, 12, 6, smooth=True)
    mats = [Material("wall", Diffuse((0.6, 0.6, 0.6))),
            Material("ball", Mix(Principled((0.8, 0.6, 0.4), metallic=0.3, roughness=0.4, transmission=0.3),
                                 Glossy((0.9, 0.9, 0.9), 0.3), 0.4)),
            Material("glass", Mix(Glass(1.5), RoughGlass(1.4, (1, 1, 1), 0.4, refraction_only=True), 0.5))]
    lights = [RectLight((-0.6, 1.95, -0.3), (1.2, 0, 0), (0, 0, 1.2), (6, 6, 6), "light"),
              SphereLight((0.6, 1.0, 1.0), 0.25, (5, 5, 5))]
    cam = PinholeCamera((0, 0.3, -1.9), (0, -0.5, 0.6), (0, 1, 0), W, H, np.radians(75))
    meshes = [Mesh(*box_walls(2.0), 0, name="walls"), Mesh(*b1[:2], 1, normals=b1[2], name="ball"),
              Mesh(*b2[:2], 2, normals=b2[2], name="glass")]
    return Scene(meshes, mats, lights, cam)


def _lights(cam=None):
    """A Principled floor and a smooth glossy ball under every light but the area ones: a
    point, two spots (point and sphere), a sphere, two suns (delta and with an angle) and
    a rotated image environment."""
    sky = np.random.default_rng(2).random((4, 8, 3)).astype(np.float32)
    c, s_ = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    lights = [PointLight((0.5, 1.5, 0.2), (3, 3, 3)),
              SpotLight((0, 1.6, 0.5), (0.2, -1, 0.1), np.radians(70), 0.4, intensity=(6, 6, 6)),
              SpotLight((-0.8, 1.4, -0.5), (0.3, -1, 0.2), np.radians(80), 0.3, radius=0.2, radiance=(20, 20, 20)),
              SphereLight((0.3, 1.0, 0.8), 0.3, (4, 4, 4)),
              SunLight((0.4, 1, -0.3), (1, 1, 1), 0.0), SunLight((-0.3, 1, 0.2), (2, 2, 2), np.radians(20)),
              Environment((0.5, 0.7, 1.0), 1.0, sky, rot)]
    ball = uv_sphere((0.2, 0.5, 0.1), 0.5, 12, 6, smooth=True)
    floor = quads([[[-1.5, 0, -1.5], [-1.5, 0, 1.5], [1.5, 0, 1.5], [1.5, 0, -1.5]]])
    mats = [Material("floor", Principled((0.7, 0.6, 0.5), metallic=0.2, roughness=0.3, transmission=0.2)),
            Material("ball", Glossy((0.8, 0.8, 0.8), 0.3))]
    cam = cam or PinholeCamera((0, 3, 0.1), (0, 0, 0), (0, 0, 1), W, H, np.radians(50))
    return Scene([Mesh(*floor, 0, name="floor"), Mesh(*ball[:2], 1, normals=ball[2], name="ball")], mats, lights, cam)


# cameras seen obliquely, so that no direction is axis-aligned
_LENS = ThinLensCamera((0.4, 2.8, -0.6), (0, 0, 0.1), (0, 0, 1), W, H, np.radians(50), aperture_radius=0.2,
                       focus_distance=2.5)
_ORTHO = OrthographicCamera((0.9, 2.7, -0.8), (0.1, 0, 0.2), (0.2, 0.1, 1), W, H, ortho_scale=3.0)
SCENES = {"cornell": lambda: cornell_box(16, 16), "materials": _materials, "lights": _lights,
          "thin_lens": lambda: _lights(_LENS), "orthographic": lambda: _lights(_ORTHO)}


def _batches(values):
    """The (N, 3) batches among values (tuples and dicts opened), N > 1."""
    for v in values:
        if isinstance(v, (tuple, list)):
            yield from _batches(v)
        elif isinstance(v, dict):
            yield from _batches(v.values())
        elif isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == 3 and len(v) > 1:
            yield v


@pytest.mark.parametrize("scene", list(SCENES))
@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_walks_hand_embree_column_major_batches(monkeypatch, integrator, scene):
    """Every ray batch reaching Embree, every vertex batch the walks store and every batch
    a BSDF gets or returns is column-major."""
    c_order = {}

    def spy(where, fn):
        def wrapped(*args, **kw):
            out = fn(*args, **kw)
            # column-major: each component one contiguous run (the first rows of a longer
            # batch, which the connection kernels hand to Embree, are that too)
            n = sum(not (a.flags.f_contiguous or a.strides[0] == a.itemsize) for a in _batches((args, kw, out)))
            c_order[where] = c_order.get(where, 0) + n
            return out
        return wrapped

    monkeypatch.setattr(accel_mod, "_rays", spy("Embree rays", accel_mod._rays))
    monkeypatch.setattr(paths_mod.Subpath, "store", spy("Subpath.store", paths_mod.Subpath.store))
    for name in ("sample", "evaluate", "pdf", "eval_pdf"):
        monkeypatch.setattr(bsdfs, name, spy(f"bsdfs.{name}", getattr(bsdfs, name)))
    render(SCENES[scene](), RenderSettings(integrator=integrator, spp=2, threads=1, parallel="threads"))
    assert "Embree rays" in c_order and "Subpath.store" in c_order
    bad = {k: v for k, v in c_order.items() if v}
    assert not bad, f"{scene}, {integrator}: C-order batches (counts) at {bad}"
