"""The lecture's figure 1: a point light above a glass sphere on a diffuse
floor. Path tracing cannot sample the caustic (light -> glass -> glass -> floor -> camera
needs a connection next to a delta vertex or a hit on a delta light), so PT's floor under
the sphere is black; light tracing has the caustic; BPT equals LT on the floor the camera
sees directly and PT on the directly lit floor.

"Directly lit" is taken as the direct light (path length 2): outside the shadow the floor
also receives the point light mirrored by the sphere's Fresnel reflection (~1% there),
another path PT cannot sample, so BPT's full image sits above PT's there, and the test
checks that too.

With a small sphere light in place of the point light path tracing samples the caustic too
(camera, floor, glass, glass, light hit by BSDF sampling), so there PT, LT and BPT must agree,
on a flat-shaded and on a smooth-shaded sphere: the refraction, Fresnel weights and pdfs
of light paths (through a sphere the eta^2 of radiance transport cancels, in and out:
test_adjoint's half-space sees that) and, on the smooth sphere, Veach's shading-normal
factor at every glass vertex of a light path. Tolerances: stat_utils."""
import numpy as np
import pytest

from core.canonical import glass_caustic
from core.prepared import PreparedScene
from stat_utils import assert_agree, blocks, runs

W, H = 72, 48


def floor_regions(scene):
    """Per (crop) pixel (all 3x3 sub-rays agreeing): sees the floor directly, and its floor
    point's distance from the spot below the sphere."""
    prep = PreparedScene(scene)
    cam = prep.camera
    h, w = cam.crop_height, cam.crop_width
    n = cam.n_pixels
    floor = np.ones(n, bool)
    r = np.zeros(n)
    offs = (np.arange(3) + 0.5) / 3
    for oy in offs:
        for ox in offs:
            o, d, _ = cam.sample_rays(np.arange(n), np.tile([ox, oy], (n, 1)).astype(np.float32))
            tri, t, _, _ = prep.accel.intersect(o, d)
            floor &= (tri >= 0) & (prep.tri_mat[np.maximum(tri, 0)] == 0)
            p = o + t[:, None] * d
            r += np.hypot(p[:, 0], p[:, 2]) / 9
    return floor.reshape(h, w), r.reshape(h, w)


@pytest.fixture(scope="module")
def renders():
    scene = glass_caustic(W, H)
    seeds = range(12)
    pt, pt_direct = direct_runs(scene, seeds, "pt", 4)
    lt, _ = runs(scene, seeds, integrator="lt", spp=8, max_length=6)
    bpt, bpt_direct = direct_runs(scene, seeds, "bpt", 4)
    floor, r = floor_regions(scene)
    # geometric shadow of the sphere (radius 1, centre 3 below the light): r < 4 tan(asin(1/3))
    return dict(pt=pt, lt=lt, bpt=bpt, pt_direct=pt_direct, bpt_direct=bpt_direct,
                floor=floor, caustic=floor & (r < 0.6), lit=floor & (r > 1.7))


def direct_runs(scene, seeds, integrator, spp):
    """Full images and their direct-light part (the weighted techniques with k = 2)."""
    import copy
    from core.render import RenderSettings, render
    full, direct = [], []
    for seed in seeds:
        res = render(copy.deepcopy(scene), RenderSettings(integrator=integrator, spp=spp, max_length=6, seed=seed,
                                                          technique_films=True, technique_max_length=2,
                                                          technique_unweighted=False))
        full.append(res.image.astype(np.float64))
        direct.append(sum(img.astype(np.float64) for (s, t), img in res.techniques.items() if s + t == 3))
    return np.stack(full), np.stack(direct)


def region_mean(images, mask):
    return float(blocks(images, 1, mask).mean())


def test_path_tracing_has_no_caustic(renders):
    assert renders["caustic"].sum() >= 8
    pt_caustic = region_mean(renders["pt"], renders["caustic"])
    lt_caustic = region_mean(renders["lt"], renders["caustic"])
    lt_lit = region_mean(renders["lt"], renders["lit"])
    # PT still brings light there, but only the lit floor seen back through the sphere
    assert pt_caustic < 0.1 * lt_caustic, f"path tracing cannot sample the focused caustic (PT {pt_caustic:.3g}, LT {lt_caustic:.3g})"
    assert lt_caustic > 2 * lt_lit, f"light tracing shows the focused caustic ({lt_caustic:.3g} vs lit floor {lt_lit:.3g})"


def test_bpt_matches_light_tracing_on_the_floor(renders):
    assert_agree(renders["bpt"], renders["lt"], "bpt vs lt on the floor", grid=8, mask=renders["floor"])


def test_bpt_matches_path_tracing_on_the_lit_floor(renders):
    lit = renders["lit"]
    assert lit.sum() >= 100
    assert_agree(renders["bpt_direct"], renders["pt_direct"], "direct light: bpt vs pt on the lit floor", grid=8, mask=lit)
    # and BPT adds the sphere's reflection of the point light, which PT cannot sample
    b, p = blocks(renders["bpt"], 1, lit).mean(axis=1), blocks(renders["pt"], 1, lit).mean(axis=1)
    se = np.sqrt(b.var(ddof=1) / len(b) + p.var(ddof=1) / len(p))
    assert b.mean() - p.mean() > 3 * se, f"BPT {b.mean():.5g} vs PT {p.mean():.5g} (se {se:.2g})"


# The sphere-light version. A coarse sphere (12 x 6 segments) makes the shading normals matter:
# on it, dropping the shading-normal factor puts light tracing's caustic 6% low (7 standard
# errors); on the lecture's 64 x 32 sphere by only ~0.05%. The crop (in the 96 x 64 frame) holds the
# focused caustic's rim in front of the sphere; its pixels that show the glass drop out.
LIGHT_RADIUS = 0.5
SEGMENTS = (12, 6)
CAUSTIC_CROP = (39, 40, 57, 44)
SPP = {"pt": 1024, "lt": 4096, "bpt": 1024}


@pytest.fixture(scope="module", params=["flat", "smooth"])
def sphere_light_caustic(request):
    scene = glass_caustic(96, 64, light_radius=LIGHT_RADIUS, smooth=request.param == "smooth",
                          segments=SEGMENTS, crop=CAUSTIC_CROP)
    floor, _ = floor_regions(scene)
    images = {k: runs(scene, range(16), integrator=k, spp=spp, max_length=6)[0] for k, spp in SPP.items()}
    return request.param, floor, images


def test_sphere_light_caustic_pt_lt_bpt_agree(sphere_light_caustic):
    shading, floor, images = sphere_light_caustic
    assert floor.sum() >= 40
    # a focused caustic: brighter than the floor straight below the lamp with no sphere
    # at all (rho / pi * I / d^2, d = 4)
    unoccluded = 0.8 / np.pi * 60.0 / 4.0 ** 2
    pt_caustic = region_mean(images["pt"], floor)
    assert pt_caustic > 2 * unoccluded, f"{shading} sphere: the crop misses the caustic ({pt_caustic:.3g})"
    assert_agree(images["lt"], images["pt"], f"{shading} sphere, sphere light: lt vs pt in the caustic", grid=2, mask=floor)
    assert_agree(images["bpt"], images["pt"], f"{shading} sphere, sphere light: bpt vs pt in the caustic", grid=2, mask=floor)
