"""The acceleration build answers cancel: a mesh goes into Embree as geometries of at most
accel.CHUNK triangles, each hit mapped back to its scene triangle (by the numpy code and
the kernel alike), and the BVH is built without holding the GIL, so prepare() polling
cancel returns within a second even while Embree takes in millions of triangles."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from core import accel
from core.canonical import cornell_box
from core.render import RenderSettings, prepare, render
from core.scene import Material, Mesh, PinholeCamera, PointLight, Scene

# the requirement is 1 s; the margin is for a loaded machine
BOUND = 1.5


def grid_scene(k: int) -> Scene:
    """A flat k x k grid of 2 k^2 triangles in z = 0, spanning [-1, 1]^2."""
    x, y = np.meshgrid(np.linspace(-1, 1, k + 1), np.linspace(-1, 1, k + 1))
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    i = (np.arange(k)[:, None] * (k + 1) + np.arange(k)[None]).ravel()
    idx = np.concatenate([np.stack([i, i + 1, i + k + 2], 1), np.stack([i, i + k + 2, i + k + 1], 1)])
    return Scene(meshes=[Mesh(pos, idx)], materials=[Material()], lights=[PointLight((0, 0, 1), (1, 1, 1))],
                 camera=PinholeCamera((0, 0, 3), (0, 0, 0), width=8, height=8))


def test_hits_name_scene_triangles_across_geometries(monkeypatch):
    monkeypatch.setattr(accel, "CHUNK", 7)
    rng = np.random.default_rng(3)
    tri = rng.random((40, 3, 3)) * 0.3 + np.arange(40)[:, None, None] * np.array([1.0, 0, 0])
    a = accel.Accel(tri, n_blockers=30)
    assert len(a._first) == 5 and len(a._light_first) == 2       # several Embree geometries each
    centre = tri.mean(axis=1).astype(np.float32)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal = (normal / np.linalg.norm(normal, axis=1, keepdims=True)).astype(np.float32)
    o, d = centre + 0.01 * normal, -normal
    hit, t, u, v = a.intersect(o[:30], d[:30])
    np.testing.assert_array_equal(hit, np.arange(30))
    lights, t, u, v = a.intersect_lights(o[30:], d[30:], np.full(10, 1.0, np.float32))
    np.testing.assert_array_equal(lights, np.arange(30, 40))
    miss, *_ = a.intersect(np.array([[0, 5, 0]], np.float32), np.array([[0, 1, 0]], np.float32))
    assert miss[0] == -1


def test_a_movable_scene_splits_geometries_at_parts_and_moves_them(monkeypatch):
    """Parts get geometries of their own (CHUNK still bounds each); moving a part, chunked
    or not, makes rays find its triangles where they went and nowhere else."""
    monkeypatch.setattr(accel, "CHUNK", 7)
    np.testing.assert_array_equal(accel.geometry_starts(30, [0, 10, 12, 12, 30]), [0, 7, 10, 12, 19, 26])
    rng = np.random.default_rng(4)
    tri = rng.random((30, 3, 3)) * 0.3 + np.arange(30)[:, None, None] * np.array([1.0, 0, 0])
    a = accel.Accel(tri, parts=[0, 10, 12])
    assert a.movable and list(a._first) == [0, 7, 10, 12, 19, 26]
    moved = tri.copy()
    moved[12:30] += (0.0, 0.0, 5.0)
    moved[0:10] += (0.0, 3.0, 0.0)
    a.move(moved, [(0, 10), (12, 30)])
    centre = moved.mean(axis=1).astype(np.float32)
    down = np.tile(np.float32([0, 0, -1]), (30, 1))
    hit, *_ = a.intersect(centre + (0, 0, 1), down)
    np.testing.assert_array_equal(hit, np.arange(30))
    old, *_ = a.intersect(tri.mean(axis=1).astype(np.float32)[:10] + (0, 0, 1), down[:10])
    assert (old == -1).all()
    with pytest.raises(ValueError, match="movable"):
        accel.Accel(tri).move(moved, [(0, 10)])


def test_a_move_waits_for_the_queries_running_and_holds_the_next():
    """Batches of a cancelled pass may still trace when the next scene moves parts: the
    move waits for the query running."""
    rng = np.random.default_rng(5)
    tri = rng.random((20, 3, 3)) + np.arange(20)[:, None, None] * np.array([1.0, 0, 0])
    a = accel.Accel(tri, parts=[0, 10])
    real, events = a._scene, []

    class Slow:             # the scene, its queries slow and logged
        def __getattr__(self, name):
            return getattr(real, name)

        def run(self, *args, **kw):
            events.append("query starts")
            time.sleep(0.3)
            out = real.run(*args, **kw)
            events.append("query ends")
            return out
    a._scene = Slow()
    o = np.zeros((4, 3), np.float32)
    d = np.tile(np.float32([1, 0, 0]), (4, 1))
    t = threading.Thread(target=a.intersect, args=(o, d))
    t.start()
    time.sleep(0.1)
    moved = tri.copy()
    moved[10:] += (0.0, 0.0, 1.0)
    a._scene = real          # the move itself talks to the scene
    a.move(moved, [(10, 20)])
    events.append("moved")
    t.join()
    assert events == ["query starts", "query ends", "moved"]


def test_chunked_build_renders_the_same_image(monkeypatch):
    settings = RenderSettings(integrator="bpt", spp=2, seed=5, threads=1, parallel="threads")
    whole = render(cornell_box(16, 16), settings).image
    monkeypatch.setattr(accel, "CHUNK", 5)         # the box's triangles in several geometries
    chunked = render(cornell_box(16, 16), settings).image
    np.testing.assert_array_equal(whole, chunked)


def test_the_bvh_is_built_without_the_gil():
    """embreex's own commit (on the first run()) holds the GIL; Accel commits through
    Embree directly, which it can only do where the layout check passes."""
    a = accel.Accel(np.zeros((1, 3, 3)))
    assert a._scene.is_committed
    assert accel._scene_handle(a._scene, a._device)


@pytest.fixture(scope="module")
def big_scene():
    return grid_scene(1000)             # 2M triangles


def _end_of_builds():
    """Wait for cancelled builds, left to end on their own, so they do not slow the next."""
    for t in threading.enumerate():
        if t.name == "duality-prepare":
            t.join()


@pytest.mark.parametrize("phase", ["TriangleMesh", "commit"])
def test_cancel_during_the_embree_build_is_answered_within_a_second(monkeypatch, big_scene, phase):
    """Cancel turns true as the build thread enters the phase (embreex's copy of a mesh,
    Embree's BVH build); prepare() must return soon after (copying 2M triangles in as one
    geometry holds the GIL for seconds)."""
    asked = {}
    step = getattr(accel, phase)

    def flagged(*a, **kw):
        asked.setdefault("t", time.perf_counter())
        return step(*a, **kw)

    monkeypatch.setattr(accel, phase, flagged)
    try:
        assert prepare(big_scene, lambda: "t" in asked) is None
        answered = time.perf_counter() - asked["t"]
    finally:
        _end_of_builds()
    assert answered < BOUND, f"cancel during {phase} answered after {answered:.2f} s"
