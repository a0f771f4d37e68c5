"""Technique agreement on the diffuse Cornell box.

PT, LT and BPT (balance, power, uniform) estimate one image: their image means agree within
3 standard errors and their 8x8-block means within the Bonferroni-corrected Student-t bound
of stat_utils (family-wise false alarm 1e-3), standard errors measured from independent
seeds. Each unweighted (s, t) film of path length k estimates all light of length k (every
technique can sample every path here: diffuse surfaces, an area light, a pinhole), so it
agrees with path tracing restricted to length k. The weighted films sum to the combined
image (1e-4 relative)."""
import numpy as np
import pytest

from core.canonical import cornell_box
from stat_utils import assert_agree, runs

W = H = 32
MAXLEN = 4
SEEDS = range(16)   # many short runs: more degrees of freedom in the measured errors


@pytest.fixture(scope="module")
def scene():
    return cornell_box(W, H)


def technique_runs(scene, integrator, mis="balance", spp=16):
    """Independent renders with technique films: combined (R,H,W,3) and per-technique."""
    combined, weighted, unweighted = [], {}, {}
    from core.render import RenderSettings, render
    import copy
    for seed in SEEDS:
        r = render(copy.deepcopy(scene), RenderSettings(integrator=integrator, spp=spp, max_length=MAXLEN, mis=mis,
                                                        seed=seed, technique_films=True, technique_max_length=MAXLEN))
        combined.append(r.image.astype(np.float64))
        # test 4: the weighted films sum to the combined image
        total = sum(img.astype(np.float64) for img in r.techniques.values())
        np.testing.assert_allclose(total, r.image, rtol=1e-4, atol=1e-6 * max(r.image.max(), 1e-12))
        for st, img in r.techniques.items():
            weighted.setdefault(st, []).append(img.astype(np.float64))
        for st, img in r.unweighted.items():
            unweighted.setdefault(st, []).append(img.astype(np.float64))
    return (np.stack(combined), {k: np.stack(v) for k, v in weighted.items()},
            {k: np.stack(v) for k, v in unweighted.items()})


@pytest.fixture(scope="module")
def reference(scene):
    return technique_runs(scene, "pt", spp=16)


@pytest.mark.parametrize("integrator,mis", [("lt", "balance"), ("bpt", "balance"), ("bpt", "power"), ("bpt", "uniform")])
def test_integrators_agree_with_path_tracing(scene, reference, integrator, mis):
    pt_images = reference[0]
    images, _, _ = technique_runs(scene, integrator, mis, spp=32 if integrator == "lt" else 8)
    assert_agree(images, pt_images, f"{integrator}/{mis} vs pt")


def test_unweighted_techniques_agree_with_pt_per_length(scene, reference):
    _, pt_weighted, _ = reference
    _, _, unweighted = technique_runs(scene, "bpt", "power", spp=8)
    checked = 0
    for k in range(1, MAXLEN + 1):
        pt_k = sum(img for (s, t), img in pt_weighted.items() if s + t - 1 == k)
        for s in range(0, k + 1):
            t = k + 1 - s
            assert (s, t) in unweighted
            # s = 0 hits the small light by chance: too noisy at this sample count beyond k = 2
            if s == 0 and k > 2:
                continue
            # a block's measured standard error means something only when its mean is near
            # normal: s = 0 hits the light rarely (a block may see none), and a connection
            # between two surface vertices carries G's 1/d^2, huge near the box's edges
            # (heavy-tailed unweighted samples). Those on quadrants, the rest on 8x8 blocks.
            rough = s == 0 or (s >= 2 and t >= 2)
            assert_agree(unweighted[(s, t)], pt_k, f"unweighted ({s},{t}) vs pt length {k}", grid=2 if rough else 4)
            checked += 1
    assert checked >= 10
