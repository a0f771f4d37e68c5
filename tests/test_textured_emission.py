"""Emission a shader program computes per point (an emission texture), in PT, LT and BPT.

A two-sided emitter 1 x 1 above a diffuse floor emits, by its program, radiance 3 x
(1, 0.5, 0.25) where its UV's u < 0.5 and nothing elsewhere; the line u = 0.5 crosses both
its triangles. Rendered with PT, LT and BPT it agrees with PT of the same floor under an
untextured emitter covering only that half (image and 4 x 4 blocks within
stat_utils.assert_agree's bounds): the camera sees the program's radiance, next-event
estimation, light paths and their MIS weights see it where they sample the point. The
emitter's power (what lights are picked by) is the program's mean over each triangle, a
constant program folds into the material's emission, and an emission program on a
material of zero emission is refused.

Breakages seen to fail (patched into core for one run, then restored): barycentrics of
sampled points swapped (b1, b2) in the radiance lookup (every integrator against the
reference, 10+ se); a camera hit's radiance read at the triangle's first corner (PT)."""
import copy

import numpy as np
import pytest

from core.canonical import quads
from core.prepared import PreparedScene
from core.scene import Diffuse, Material, Mesh, PinholeCamera, Scene, SceneError
from core.shaders import mathops, program as P
from stat_utils import assert_agree, mean_bound, runs

SEEDS = range(8)
MEAN_Z = mean_bound(4, len(SEEDS))
TINT = (1.0, 0.5, 0.25)
GLOW = [[-0.5, 1, -0.5], [-0.5, 1, 0.5], [0.5, 1, 0.5], [0.5, 1, -0.5]]     # this winding faces +y


def half_program():
    """TINT where u < 0.5, 0 elsewhere."""
    p = P.Program(name="half glow")
    u = p.emit(P.SEPARATE, p.emit(P.UV), sub=0)
    step = p.emit(P.MATH, u, p.const(0.5), sub=mathops.MATH_OPS.index("LESS_THAN"))
    p.emit(P.VECTOR_MATH, p.emit(P.TO_VECTOR, step), p.const(TINT), sub=mathops.VECTOR_OPS.index("MULTIPLY"))
    return p


def glow_scene(textured=True, program=None):
    """The floor and the emitter (`textured`: the whole quad with the program; else its
    u < 0.5 half, x < 0, untextured), seen from below (the emitter's lower face and the
    floor)."""
    floor = quads([[[-3, 0, -3], [-3, 0, 3], [3, 0, 3], [3, 0, -3]]])
    mats = [Material("floor", Diffuse((0.5, 0.5, 0.5)))]
    if textured:
        pts, idx = quads([GLOW])
        glow = Mesh(pts, idx, 1, name="glow", uvs=np.array([[0, 0], [0, 1], [1, 1], [1, 0]], float))
        mats.append(Material("glow", Diffuse((0, 0, 0)), emission=(3, 3, 3),
                             emission_program=program if program is not None else half_program()))
    else:
        half = [[-0.5, 1, -0.5], [-0.5, 1, 0.5], [0, 1, 0.5], [0, 1, -0.5]]
        glow = Mesh(*quads([half]), 1, name="half glow")
        mats.append(Material("glow", Diffuse((0, 0, 0)), emission=tuple(3 * np.array(TINT))))
    cam = PinholeCamera((0, 0.3, -0.9), (0, 0.7, 0), (0, 1, 0), 16, 16, np.radians(100))
    return Scene([Mesh(*floor, 0, name="floor"), glow], mats, [], cam)


def test_textured_emission_matches_the_emitting_half_in_pt_lt_bpt():
    ref, _ = runs(glow_scene(False), SEEDS, integrator="pt", spp=16, max_length=3)
    assert ref.mean() > 0.05
    for integ, spp in (("pt", 16), ("lt", 32), ("bpt", 16)):
        img, res = runs(glow_scene(), SEEDS, integrator=integ, spp=spp, max_length=3)
        assert res.stats["dropped_nonfinite"] == 0
        assert_agree(img, ref, f"textured emission {integ} vs the emitting half", grid=4, mean_z=MEAN_Z)


def test_power_is_the_program_mean_and_a_constant_program_folds():
    prep = PreparedScene(glow_scene())
    tris = prep.emitters.tris
    # the line u = 0.5 (x = 0) leaves 3/4 of the first triangle's area at u < 0.5, 1/4 of the second's
    np.testing.assert_allclose(np.asarray(tris.L, np.float64), 3 * np.outer([0.75, 0.25], TINT), rtol=0.02)
    assert np.all(tris.prog >= 0)
    const = P.Program(name="constant glow")
    const.const((0.5, 1.0, 2.0))
    prep = PreparedScene(glow_scene(program=const))
    assert np.all(prep.emitters.tris.prog < 0)
    np.testing.assert_allclose(np.asarray(prep.emitters.tris.L), [[1.5, 3, 6]] * 2, rtol=1e-6)


def test_an_emission_program_needs_an_emission_to_scale():
    scene = glow_scene()
    scene.materials[1].emission = (0, 0, 0)
    with pytest.raises(SceneError, match="emission_program multiplies emission"):
        PreparedScene(copy.deepcopy(scene))
