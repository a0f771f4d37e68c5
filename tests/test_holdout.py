"""Object holdout (Mesh.holdout: Blender's object or collection Holdout): where the camera
sees the mesh first the film is black with alpha 0, in PT, LT and BPT alike (exactly: no
technique carries a path whose first camera-side vertex is on it); every other ray sees
its material, so away from it the image is the one without the holdout (its shadows and
reflections stay). The Cornell box's tall block is the holdout, 24 x 24 pixels; the
statistical rule is stat_utils'."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from core.canonical import cornell_box
from core.render import RenderSettings, render
from stat_utils import assert_agree, mean_bound, runs

W = H = 24
COMMON = dict(spp=16, max_length=4, threads=1, parallel="threads")
MEAN_Z = mean_bound(6, 6)


def _held(scene):
    return replace(scene, meshes=[replace(m, holdout=m.name == "tall_block") for m in scene.meshes])


@pytest.fixture(scope="module")
def masks():
    """(pixels the block covers wholly, pixels it does not touch), from coverage at 256 spp."""
    a = render(_held(cornell_box(W, H)), RenderSettings(integrator="pt", spp=256, alpha=True, max_length=1,
                                                        threads=1, parallel="threads")).alpha
    return a == 0.0, a == 1.0


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_the_holdout_is_a_black_hole_in_the_film(masks, integrator):
    hole, _ = masks
    assert hole.sum() >= 20
    out = render(_held(cornell_box(W, H)), RenderSettings(integrator=integrator, alpha=True, seed=4, **COMMON))
    assert np.all(out.image[hole] == 0.0), integrator
    assert np.all(out.alpha[hole] == 0.0)


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_other_rays_see_the_holdout_as_it_is(masks, integrator):
    _, clear = masks
    held, _ = runs(_held(cornell_box(W, H)), range(0, 6), integrator=integrator, **COMMON)
    plain, _ = runs(cornell_box(W, H), range(50, 56), integrator=integrator, **COMMON)
    assert_agree(held, plain, f"{integrator}: away from the holdout", mask=clear, mean_z=MEAN_Z)
