"""Alpha (coverage) as stochastic geometry: rays pass a surface of alpha a with probability
1 - a, walks and shadow rays alike (core.transparency).

  * Analytic, under a delta sun straight above, seen straight down by an orthographic camera:
    a floor (albedo 0.5) half under a sheet of alpha 0.3 (albedo 0.2) at height 1 shows
    E/pi x (0.3 x 0.2 + 0.7 x 0.7 x 0.5) there (the camera sees the sheet or, through it,
    the floor the sheet's shadow dims by 0.7) and E/pi x 0.5 beside it; the film's coverage
    over the sheet alone is 0.3 (Film > Transparent).
  * A sheet whose alpha program is 1 where u < 0.5 and 0 elsewhere, between a rectangle
    light and a floor inside a box, rendered with PT, LT and BPT, agrees with PT of the box
    holding only that half of the sheet, opaque (stat_utils.assert_agree's bounds): camera
    and light walks, next-event estimation, light tracing's joins to the camera and BPT's
    connections all pass the cut-away half.
  * A Holdout sheet there: a hole in the film (alpha 0, black) beside the lit floor (alpha 1);
    that it still shadows what lies under it, as a black surface does for every other ray,
    tests/addon/test_cycles_agreement.py checks against Cycles.
  * A ray passes at most transparent_max_bounces surfaces; the next holds it.

Breakages seen to fail (patched into core for one run, then restored): the draw compared
the other way (pass where xi < alpha: the analytic values by 40+ se); shadow rays blocked
by every surface whatever its alpha (both renders)."""
import copy

import numpy as np

from core.canonical import box_walls, quads
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.scene import Black, Diffuse, Material, Mesh, OrthographicCamera, PinholeCamera, RectLight, Scene, SunLight
from core.shaders import mathops, program as P
from stat_utils import assert_agree, assert_value, mean_bound, runs

SEEDS = range(8)
MEAN_Z = mean_bound(4, len(SEEDS))


def sheet_over_floor(floor=True):
    """A sheet of alpha 0.3 over x < 0 at height 1 above a floor (albedo 0.5), a delta sun of
    irradiance pi straight above, an orthographic camera looking down over [-1, 1]^2."""
    meshes, mats = [], [Material("floor", Diffuse((0.5, 0.5, 0.5))), Material("sheet", Diffuse((0.2, 0.2, 0.2)),
                                                                             alpha=0.3)]
    if floor:
        meshes.append(Mesh(*quads([[[-3, 0, -3], [-3, 0, 3], [3, 0, 3], [3, 0, -3]]]), 0, name="floor"))
    meshes.append(Mesh(*quads([[[-3, 1, -3], [-3, 1, 3], [0, 1, 3], [0, 1, -3]]]), 1, name="sheet"))
    cam = OrthographicCamera((0, 5, 0), (0, 0, 0), (0, 0, 1), 8, 8, ortho_scale=2.0)
    return Scene(meshes, mats, [SunLight((0, 1, 0), (np.pi,) * 3)], cam)


def test_a_sheet_of_alpha_covers_and_shadows_by_its_alpha():
    img, _ = runs(sheet_over_floor(), SEEDS, integrator="pt", spp=32, max_length=2)
    # looking down with up +z, the camera's right is -x: x < 0 is the image's right half
    under, beside = img[:, :, 4:], img[:, :, :4]
    assert_value(beside, 0.5, "beside the sheet", 0.01)
    assert_value(under, 0.3 * 0.2 + 0.7 * 0.7 * 0.5, "under the sheet", 0.03)
    res = render(sheet_over_floor(False), RenderSettings(spp=256, alpha=True, max_length=2))
    a = res.alpha
    np.testing.assert_allclose(a[:, 4:].mean(), 0.3, atol=0.03)
    assert a[:, :4].max() == 0


def test_a_holdout_is_a_hole_in_the_film_that_still_casts_its_shadow():
    scene = sheet_over_floor()
    scene.materials[1] = Material("hole", Black(), holdout=True)
    res = render(scene, RenderSettings(spp=64, alpha=True, max_length=2))
    assert res.alpha[:, 4:].max() == 0 and res.alpha[:, :4].min() == 1
    assert res.image[:, 4:].max() == 0 and abs(res.image[:, :4].mean() - 0.5) < 0.02


def cut_program():
    """Alpha 1 where u < 0.5, 0 elsewhere."""
    p = P.Program(name="cut")
    u = p.emit(P.SEPARATE, p.emit(P.UV), sub=0)
    p.emit(P.MATH, u, p.const(0.5), sub=mathops.MATH_OPS.index("LESS_THAN"))
    return p


def box_with_sheet(cut=True):
    """A box (walls 0.6), a light facing down from its ceiling, a sheet (albedo 0.7) across
    the box at mid height, cut by its alpha program to its u < 0.5 half (x < 0) or, `cut`
    False, only that half, opaque; a pinhole camera below the sheet sees both halves."""
    walls = box_walls(2.0)
    mats = [Material("wall", Diffuse((0.6, 0.6, 0.6))), Material("sheet", Diffuse((0.7, 0.7, 0.7)),
                                                                alpha_program=cut_program() if cut else None)]
    if cut:
        pts, idx = quads([[[-1.5, 0.5, -1.5], [-1.5, 0.5, 1.5], [1.5, 0.5, 1.5], [1.5, 0.5, -1.5]]])
        sheet = Mesh(pts, idx, 1, name="sheet", uvs=np.array([[0, 0], [0, 1], [1, 1], [1, 0]], float))
    else:
        sheet = Mesh(*quads([[[-1.5, 0.5, -1.5], [-1.5, 0.5, 1.5], [0, 0.5, 1.5], [0, 0.5, -1.5]]]), 1, name="half")
    light = RectLight((-0.7, 1.95, -0.7), (1.4, 0, 0), (0, 0, 1.4), (6, 6, 6), "light")
    cam = PinholeCamera((0, -1.2, -1.9), (0, 0.2, 0.4), (0, 1, 0), 16, 16, np.radians(80))
    return Scene([Mesh(*walls, 0, name="walls"), sheet], mats, [light], cam)


def test_a_cut_out_sheet_matches_its_half_in_pt_lt_bpt():
    ref, _ = runs(box_with_sheet(False), SEEDS, integrator="pt", spp=16, max_length=4)
    for integ, spp in (("pt", 16), ("lt", 32), ("bpt", 16)):
        img, res = runs(box_with_sheet(), SEEDS, integrator=integ, spp=spp, max_length=4)
        assert res.stats["dropped_nonfinite"] == 0
        assert_agree(img, ref, f"cut-out sheet {integ} vs its half", grid=4, mean_z=MEAN_Z)


def test_a_ray_passes_at_most_transparent_max_bounces_surfaces():
    layers = [Material(f"clear{i}", Diffuse(), alpha=0.0) for i in range(3)]
    meshes = [Mesh(*quads([[[-1, y, -1], [-1, y, 1], [1, y, 1], [1, y, -1]]]), i, name=f"layer{i}")
              for i, y in enumerate((1.0, 2.0, 3.0))]
    cam = PinholeCamera((0, -1, 0), (0, 0, 1), (0, 0, 1), 4, 4)
    scene = Scene(meshes, layers, [SunLight((0, 1, 0), (1, 1, 1))], cam)
    o, d = np.zeros((1, 3), np.float32), np.array([[0, 1, 0]], np.float32)
    for limit, clear in ((3, True), (2, False)):
        scene.transparent_max_bounces = limit
        prep = PreparedScene(copy.deepcopy(scene))
        assert bool(prep.accel.visible(o, d, np.array([10.0], np.float32))[0]) == clear, limit
        tri = prep.accel.intersect(o, d)[0]
        assert (tri[0] < 0) == clear, limit
