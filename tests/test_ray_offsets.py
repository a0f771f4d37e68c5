"""Ray offsets follow each point's own magnitude: a ray leaving a surface point neither hits
its own triangle again nor starts on the wrong side of it, from 1e-3 to 1e7 from the
origin; shadow rays between two surfaces are not blocked by either; geometry far away
(a 20 km ground plane, a cube 100 km off) leaves a room's picture as it was, and so does
a camera 1 km away; coordinates float32 cannot place are refused with the mesh's name."""
from __future__ import annotations

import numpy as np
import pytest

from core import kernels
from core.canonical import box_walls, cornell_box, quads
from core.geometry import columns, dot, rows
from core.prepared import PreparedScene
from core.scene import Black, Diffuse, Material, Mesh, OrthographicCamera, PinholeCamera, PointLight, RectLight, Scene
from core.scene import SceneError

from stat_utils import assert_agree, mean_bound, runs

MAGNITUDES = [10.0 ** e for e in range(-3, 8)]


def _triangles_scene(M, size, n=400, seed=0, plane=False):
    """n random triangles of about `size` (uniformly oriented) whose centroids lie
    0.3..0.6 M from the origin; with `plane`, also an axis-aligned square of half-size
    0.9 M through z = 0.01 M (a ground plane: points on it from near the origin to M)."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(n, 3))
    c *= M * rng.uniform(0.3, 0.6, (n, 1)) / np.linalg.norm(c, axis=1, keepdims=True)
    pts = np.stack([size * rng.uniform(-1, 1, (n, 3)) for _ in range(3)], 1)
    pts += c[:, None] - pts.mean(1, keepdims=True)
    meshes = [Mesh(pts.reshape(-1, 3), np.arange(3 * n).reshape(n, 3), 0, name="triangles")]
    if plane:
        R, z = 0.9 * M, 0.01 * M
        meshes.append(Mesh(*quads([[[-R, -R, z], [R, -R, z], [R, R, z], [-R, R, z]]]), 0, name="plane"))
    cam = PinholeCamera(position=(0, 0, 0), look_at=(1, 0, 0), up=(0, 0, 1), width=4, height=4)
    return PreparedScene(Scene(meshes, [Material("m", Diffuse((0.5, 0.5, 0.5)))], [PointLight((0, 0, 0), (1, 1, 1))], cam))


def _points(scene, k, rng):
    """k random points on every triangle (as the walk makes hits: from barycentrics)."""
    tri = np.repeat(np.arange(scene.n_triangles), k)
    u = rng.random(len(tri)).astype(np.float32)
    v = (rng.random(len(tri)) * (1 - u)).astype(np.float32)
    return tri, scene.surface_points(tri, u, v), rows(scene.ng, tri)


def _directions(ng, rng):
    """Unit directions on both sides of the normals, a third of them within 0.06 degrees
    of the surface."""
    n = ng.astype(np.float64)
    d = rng.normal(size=n.shape)
    g = rng.random(len(d)) < 1 / 3
    d[g] -= (d[g] * n[g]).sum(1, keepdims=True) * n[g] * rng.uniform(0.999, 1.0, (int(g.sum()), 1))
    return columns(d / np.linalg.norm(d, axis=1, keepdims=True))


def _signed_distance(scene, tri, q):
    """Distance of points q from the planes of triangles tri (float64, from the float32
    vertices Embree holds), positive on the side the normal points to."""
    p0 = rows(scene.p0, tri).astype(np.float64)
    e1, e2 = rows(scene.e1, tri).astype(np.float64), rows(scene.e2, tri).astype(np.float64)
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return ((q.astype(np.float64) - p0) * n).sum(1)


@pytest.mark.parametrize("M", MAGNITUDES)
def test_spawned_rays_leave_their_triangle(M):
    """Rays off triangles of size 0.3 M and 1e-3 M, off triangles 10 M wide whose points
    come as close as M to the origin (their vertices, not the point, set the rounding)
    and off a ground plane, reflected and transmitted, grazing too: Embree never reports
    their own triangle, and the origin lies strictly on the side the direction goes to."""
    rng = np.random.default_rng(int(np.log10(M)) + 10)
    sizes = [(0.3 * M, M < 1e7), (1e-3 * M, False)] + ([(10 * M, False)] if 21 * M <= 1e7 else [])
    for size, plane in sizes:
        scene = _triangles_scene(M, size, plane=plane)
        tri, p, ng = _points(scene, 20, rng)
        d = _directions(ng, rng)
        o = scene.offset(p, ng, d, tri)
        hit, _, _, _ = scene.accel.intersect(o, d)
        again = np.flatnonzero(hit == tri)
        assert not len(again), f"M={M:g}, size {size:g}: {len(again)} of {len(tri)} rays hit their own triangle again"
        side = _signed_distance(scene, tri, o)
        wrong = np.flatnonzero((side > 0) != (dot(d, ng) >= 0))
        assert not len(wrong), f"M={M:g}, size {size:g}: {len(wrong)} of {len(tri)} origins on the wrong side"


def _shadow_rays(a, na, ca, fa, b, nb, cb, fb):
    """The connection kernels' shadow rays (core.kernels.shadow_between) from points a to
    points b: each end moved off its surface (normal n, bound f) to the side its cosine c
    with the segment says."""
    import numba

    @numba.njit
    def between(a, na, ca, fa, b, nb, cb, fb, ray_o, ray_d, ray_t):
        for m in range(len(ca)):
            kernels.shadow_between(a[m, 0], a[m, 1], a[m, 2], na[m, 0], na[m, 1], na[m, 2], ca[m], fa[m],
                                   b[m, 0], b[m, 1], b[m, 2], nb[m, 0], nb[m, 1], nb[m, 2], cb[m], fb[m],
                                   m, ray_o, ray_d, ray_t)

    n = len(ca)
    ray_o, ray_d, ray_t = columns(np.zeros((n, 3))), columns(np.zeros((n, 3))), np.zeros(n, np.float32)
    between(a, na, ca, fa, b, nb, cb, fb, ray_o, ray_d, ray_t)
    return ray_o, ray_d, ray_t


@pytest.mark.parametrize("M", MAGNITUDES)
def test_shadow_rays_between_facing_surfaces_are_clear(M):
    """Two squares of size M/4 facing each other a gap of M/20 apart, M from the origin:
    the connections' shadow rays between random points of the two meet neither square."""
    rng = np.random.default_rng(int(np.log10(M)) + 30)
    s, g, x = 0.125 * M, 0.05 * M, 0.7 * M
    lower = quads([[[x - s, x - s, x], [x + s, x - s, x], [x + s, x + s, x], [x - s, x + s, x]]])
    upper = quads([[[x - s, x - s, x + g], [x - s, x + s, x + g], [x + s, x + s, x + g], [x + s, x - s, x + g]]])
    cam = PinholeCamera(position=(0, 0, 0), look_at=(1, 1, 1), up=(0, 0, 1), width=4, height=4)
    scene = PreparedScene(Scene([Mesh(*lower, 0, name="lower"), Mesh(*upper, 0, name="upper")],
                                [Material("m", Diffuse((0.5, 0.5, 0.5)))], [PointLight((0, 0, 0), (1, 1, 1))], cam))
    n = 4000
    a_tri, b_tri = rng.integers(0, 2, n), rng.integers(2, 4, n)
    ua, ub = (rng.random((n, 2)) * [1, 0.5]).astype(np.float32), (rng.random((n, 2)) * [1, 0.5]).astype(np.float32)
    a, b = scene.surface_points(a_tri, ua[:, 0], ua[:, 1]), scene.surface_points(b_tri, ub[:, 0], ub[:, 1])
    na, nb = rows(scene.ng, a_tri), rows(scene.ng, b_tri)
    w = b - a
    o, dirs, tmax = _shadow_rays(a, na, dot(w, na), scene.tri_bound[a_tri], b, nb, -dot(w, nb), scene.tri_bound[b_tri])
    blocked = np.flatnonzero(~scene.accel.visible(o, dirs, tmax))
    assert not len(blocked), f"M={M:g}: {len(blocked)} of {n} shadow rays blocked by their own ends"
    assert np.all(tmax > 0.9 * g)


def test_kernels_offset_as_numpy():
    """The walk's next-ray kernel moves origins exactly as PreparedScene.offset does (the
    rays through a light shape), bit for bit."""
    rng = np.random.default_rng(5)
    scene = _triangles_scene(100.0, 3.0)
    tri, p, ng = _points(scene, 5, rng)
    d = _directions(ng, rng)
    n = len(tri)
    alive = np.ones(n, bool)
    w, pdf, beta = columns(np.ones((n, 3))), np.ones(n), columns(np.ones((n, 3)))
    out = (np.empty(n, np.intp), np.empty(n)) + tuple(columns(np.zeros((n, 3))) for _ in range(4))
    kernels.extend(alive, np.arange(n), d, w, pdf, beta, p, ng, tri, scene.tri_bound, False, *out)
    assert np.array_equal(out[5], scene.offset(p, ng, d, tri))


# ----------------------------------------------------------------------------- far geometry


def cornell_box_m(res=32):
    """The Cornell box in metres (its official data is in millimetres)."""
    s = cornell_box(res, res)
    for m in s.meshes:
        m.transform = np.diag([1e-3, 1e-3, 1e-3, 1.0])
    L = s.lights[0]
    s.lights[0] = RectLight(corner=tuple(np.multiply(L.corner, 1e-3)), edge_u=tuple(np.multiply(L.edge_u, 1e-3)),
                            edge_v=tuple(np.multiply(L.edge_v, 1e-3)), radiance=L.radiance, name="light")
    s.camera = PinholeCamera(position=(0.278, 0.273, -0.8), look_at=(0.278, 0.273, 0), up=(0, 1, 0),
                             width=res, height=res, fov=s.camera.fov, fov_axis="auto")
    return s


def _with_ground(scene, half=1e4):
    """A black square of 2 x `half` metres 1 mm under the box's floor: it blocks the light
    that would leave the box downwards, which nothing brings back, so the picture is the
    box's alone."""
    scene.materials.append(Material("ground", Black()))
    p, i = quads([[[-half, -1e-3, -half], [-half, -1e-3, half], [half, -1e-3, half], [half, -1e-3, -half]]])
    scene.meshes.append(Mesh(p, i, len(scene.materials) - 1, name="ground"))
    return scene


def _with_far_cube(scene):
    """A white cube of 1 m, 100 km away: the light it sends back is far below the noise."""
    p, i = box_walls(0.5)
    scene.meshes.append(Mesh(p + [1e5, 0, 0], i[:, [0, 2, 1]], 0, name="far_cube"))
    return scene


SEEDS = range(8)


@pytest.mark.parametrize("integrator", ["pt", "bpt"])
@pytest.mark.parametrize("extra", ["ground 2 km", "ground 20 km", "cube 100 km"])
def test_far_geometry_leaves_the_room_unchanged(integrator, extra):
    """The Cornell box (metres) alone and next to a 2 km or 20 km ground plane, or a cube
    100 km away: the same picture within noise (image mean and 8x8 block means)."""
    settings = dict(integrator=integrator, spp=64 if integrator == "pt" else 32, max_length=6)
    alone, _ = runs(cornell_box_m(), SEEDS, **settings)
    scene = {"ground 2 km": lambda s: _with_ground(s, 1e3), "ground 20 km": _with_ground,
             "cube 100 km": _with_far_cube}[extra](cornell_box_m())
    other, _ = runs(scene, [s + 100 for s in SEEDS], **settings)
    assert_agree(alone, other, f"{integrator}, box with {extra}", mean_z=mean_bound(6, len(SEEDS)))


@pytest.mark.parametrize("integrator", ["pt", "bpt"])
def test_far_camera_sees_the_room_as_a_near_one(integrator):
    """An orthographic camera 1 km in front of the box sees what one 0.8 m in front sees
    (parallel rays): hit points carry no rounding of the far ray origins (they come from
    barycentrics), and the splats' shadow rays from that far stop short of their target by
    the bound of a point that far out."""
    def box(dist):
        s = cornell_box_m()
        s.camera = OrthographicCamera(position=(0.278, 0.273, -dist), look_at=(0.278, 0.273, 0), up=(0, 1, 0),
                                      width=32, height=32, ortho_scale=0.6)
        return s
    settings = dict(integrator=integrator, spp=32, max_length=6)
    near, _ = runs(box(0.8), SEEDS, **settings)
    far, _ = runs(box(1000.0), [s + 100 for s in SEEDS], **settings)
    assert_agree(near, far, f"{integrator}, orthographic camera at 1 km", mean_z=mean_bound(2, len(SEEDS)))


# ----------------------------------------------------------------------------- refused coordinates


def test_vertex_at_float_max_is_refused_by_name():
    """A vertex at Blender's float max (an "Inf" typed in the UI) is finite, but float32
    cannot trace rays there: refused, naming the mesh, the limit and why."""
    scene = cornell_box(8, 8)
    p, i = quads([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 3.4e38, 0]]])
    scene.meshes.append(Mesh(p, i, 0, name="Plane.001"))
    with pytest.raises(SceneError, match=r"mesh 'Plane\.001'.*1e\+07.*float32"):
        PreparedScene(scene)


def test_transform_beyond_the_limit_is_refused():
    """The limit holds in world space: object coordinates a transform carries past 1e7 are
    refused, and 9e6 is still fine."""
    p, i = quads([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]])
    for shift, ok in ((9e6, True), (2e7, False)):
        scene = cornell_box(8, 8)
        t = np.eye(4)
        t[0, 3] = shift
        scene.meshes.append(Mesh(p, i, 0, transform=t, name="moved"))
        if ok:
            PreparedScene(scene)
        else:
            with pytest.raises(SceneError, match=r"mesh 'moved'.*world space"):
                PreparedScene(scene)
