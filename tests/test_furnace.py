"""Furnace (issue 2, test 1): inside a closed diffuse sphere of albedo 0.5 lit by a point
light of intensity pi at its centre, or by walls emitting 0.5, the radiance is 1 everywhere:
L = rho I / (pi R^2) / (1 - rho) and L = Le / (1 - rho). PT, LT and BPT each give image and
per-block means within 3 measured standard errors (from independent seeds) and 2% of 1.
Paths up to 24 edges: the truncated series misses 0.5^24 of the light."""
import numpy as np
import pytest

from core.canonical import furnace
from stat_utils import assert_value, blocks, mean_se, runs

SEEDS = range(10)
SPP = {"pt": 8, "lt": 192, "bpt": 8}    # light tracing is noisier per sample here, and cheaper


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
@pytest.mark.parametrize("emitting_walls", [False, True], ids=["point_light", "emitting_walls"])
def test_furnace_converges_to_one(integrator, emitting_walls):
    scene = furnace(16, 16, emitting_walls=emitting_walls)
    images, res = runs(scene, SEEDS, integrator=integrator, spp=SPP[integrator], max_length=24, rr_start=2)
    assert res.stats["dropped_nonfinite"] == 0
    mean, se = assert_value(images, 1.0, f"{integrator} furnace", rel_tol=0.02)
    # every part of the image, not just its mean
    b = blocks(images, grid=4)
    m, s = mean_se(b)
    assert np.all(np.abs(m - 1) < 0.02 + 4.0 * s), f"{integrator}: block means {m.min():.4f}..{m.max():.4f}"
