"""The Principled BSDF against Cycles in a white furnace, both rendered in this process.

A smooth-shaded UV sphere (128 x 64 segments, radius 1) with a Principled BSDF of base
colour 0.8 (other inputs default: IOR 1.5, Specular IOR Level 0.5, Multiscatter GGX) in a
uniform white world (strength 1), seen through an orthographic camera (2.2 m wide), so a
pixel at distance r from the centre sees the sphere at view cosine sqrt(1 - r^2). A
convex object in a furnace sees only the world: one bounce decides the image, and it
holds the whole layering (the specular layer's Fresnel, what the diffuse base keeps, the
energy Multiscatter GGX gives back). Compared: the mean over the sphere's pixels (r < 0.95)
and over a rim ring (0.8 < r < 0.95, view angles 53-72 degrees), for roughness 0, 0.25,
0.5, 1 and metallic 0, 1, Duality PT and BPT against Cycles. Pass: within 1% of Cycles
plus 3 standard errors of the difference (measured over REPS seeds per engine).

Measured in bpy 5.0 (Duality / Cycles, sphere; PT, BPT agree within 0.1%):
    roughness       0       0.25    0.5     1
    metallic 0      0.999   0.999   1.000   1.000
    metallic 1      1.000   0.999   0.998   0.995
Before the Cycles layering the dielectric rows were 0.914, 0.914, 0.903, 0.868 and the
metal rows 0.996, 0.992, 0.905, 0.493 (single scattering, and a smooth metal mirror
without the Schlick rim). Light tracing is left to the core tests (tests/test_material_renders.py):
it cannot see the world through a delta lobe and is heavy-tailed through the sharp ones.

Blender < 4.0 (Debian's 3.4, through test_in_system_blender.py) has Cycles' older,
Disney-based Principled (GGX by default, Specular 0.5 = F0 0.04, no layering), which the
exporter selects there (core Principled v1); Cycles 3.4 gives 0.839-0.856 for metallic 0.
Measured in Blender 3.4 (PT; BPT within 0.1%):
    metallic 0      0.999   0.999   1.000   1.000
    metallic 1      1.000   0.998   0.998   0.994
(the Blender 4 model there: 0.966, 0.949, 0.937, 0.917 and 1.053 for the metal at 1)."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

SIZE = 32
SPP = 48
REPS = (1, 2, 3)
COMBOS = [(r, m) for m in (0.0, 1.0) for r in (0.0, 0.25, 0.5, 1.0)]
WIDTH = 2.2


def _furnace(rough, metal, coat=None):
    """`coat`: Blender 4's coat inputs by name (Coat Weight, Coat Roughness, ...)."""
    sc = S.empty_scene(SIZE, SIZE)

    def principled(nt):
        node = nt.nodes.new("ShaderNodeBsdfPrincipled")
        # Blender's default: Multiscatter GGX from 4.0 on, GGX before
        node.distribution = "MULTI_GGX" if bpy.app.version >= (4, 0, 0) else "GGX"
        node.inputs["Base Color"].default_value = (0.8, 0.8, 0.8, 1.0)
        node.inputs["Roughness"].default_value = rough
        node.inputs["Metallic"].default_value = metal
        for name, value in (coat or {}).items():
            node.inputs[name].default_value = value
        return node.outputs[0]

    mat = S.node_material("principled", principled)
    S.sphere_mesh("ball", 1.0, material=mat, segments=128, rings=64)
    S._world_background((1.0, 1.0, 1.0), 1.0)
    cam = S.camera((0, 0, 10), (0, 0, 0))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = WIDTH
    return sc


def _masks():
    c = (np.arange(SIZE) + 0.5) / SIZE * WIDTH - WIDTH / 2
    r = np.hypot(*np.meshgrid(c, c))
    return {"sphere": r < 0.95, "rim": (r > 0.8) & (r < 0.95)}


def _cycles(sc, seed):
    sc.render.engine = "CYCLES"
    c = sc.cycles
    c.device, c.samples, c.seed = "CPU", SPP, seed
    c.use_adaptive_sampling = c.use_denoising = False
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.pixel_filter_type = "BOX"
    c.caustics_reflective = c.caustics_refractive = True
    c.blur_glossy = 0.0
    sc.render.threads_mode, sc.render.threads = "FIXED", 2
    return S.rgb(S.render_to_exr(sc, f"cycles_{seed}"), "ViewLayer", "Combined").mean(-1)


def _duality(sc, seed, integrator):
    sc.render.engine = "DUALITY"
    d = sc.duality
    d.integrator, d.samples, d.max_length, d.seed = integrator, SPP, 3, seed
    d.technique_passes = False
    return S.rgb(S.render_to_exr(sc, f"duality_{seed}"), "ViewLayer", "Combined").mean(-1)


def _stats(images, mask):
    x = np.array([im[mask].mean() for im in images])
    return x.mean(), x.std(ddof=1) / np.sqrt(len(x))


@pytest.mark.parametrize("rough,metal", COMBOS)
def test_principled_furnace_matches_cycles(scene, rough, metal):
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    _agrees_with_cycles(_furnace(rough, metal), f"roughness {rough} metallic {metal}")


def _agrees_with_cycles(sc, what):
    """Duality PT and BPT against Cycles on the sphere and its rim: within 1 % plus 3
    standard errors of the difference, and no warning."""
    from addon.engine import LAST_RENDER
    cyc = [_cycles(sc, s) for s in REPS]
    for integrator in ("PT", "BPT"):
        dual = [_duality(sc, s, integrator) for s in REPS]
        assert not LAST_RENDER["warnings"], LAST_RENDER["warnings"]
        for where, mask in _masks().items():
            (md, sd), (mc, sc_) = _stats(dual, mask), _stats(cyc, mask)
            tol = 0.01 * mc + 3 * np.hypot(sd, sc_)
            assert abs(md - mc) <= tol, (f"{what} {integrator} {where}: Duality {md:.4f} vs Cycles {mc:.4f} "
                                         f"(ratio {md / mc:.4f}, tolerance {tol:.4f})")


# Blender 4's coat: clear and smooth over a plastic, rough and tinted over a metal and over
# a smooth plastic
COATS = [(0.5, 0.0, {"Coat Weight": 1.0, "Coat Roughness": 0.03}),
         (0.25, 1.0, {"Coat Weight": 0.7, "Coat Roughness": 0.3, "Coat IOR": 1.7, "Coat Tint": (0.8, 0.5, 0.3, 1)}),
         (0.0, 0.0, {"Coat Weight": 1.0, "Coat Roughness": 0.5, "Coat Tint": (0.6, 0.8, 1.0, 1)})]


@pytest.mark.parametrize("rough,metal,coat", COATS)
def test_principled_coat_in_the_furnace_matches_cycles(scene, rough, metal, coat):
    """The coat layer (its own GGX lobe, the layers under it dimmed by its albedo and tint)
    against Cycles in the same furnace, PT and BPT."""
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    if bpy.app.version < (4, 0, 0):
        pytest.skip("the coat is Blender 4's (3.x has the Disney clearcoat, which the exporter names)")
    _agrees_with_cycles(_furnace(rough, metal, coat), f"coat {coat} over roughness {rough} metallic {metal}")


def _backface(rough):
    """A plane whose normal faces away from the camera, seen at 45 degrees. Cycles shades the
    back of an opaque Principled as its front (measured: 0.810 at roughness 0), not from inside
    the material (IOR 1/1.5 would reflect everything past 42 degrees: Duality gave 1.74 with
    the specular layer's IOR inverted on back faces)."""
    sc = _furnace(rough, 0.0)
    bpy.data.objects.remove(bpy.data.objects["ball"])
    mat = bpy.data.materials["principled"]
    S.quad("back", [(-2, -2, 0), (-2, 2, 0), (2, 2, 0), (2, -2, 0)], material=mat)
    cam = sc.camera
    cam.location = (0, -6, 6)                  # 45 degrees: inside the total internal reflection
    cam.rotation_euler = (np.radians(45), 0, 0)
    return sc


@pytest.mark.parametrize("rough", [0.0, 0.5])
def test_principled_seen_from_behind_matches_cycles(scene, rough):
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    sc = _backface(rough)
    mask = np.ones((SIZE, SIZE), bool)
    cyc = [_cycles(sc, s) for s in REPS]
    dual = [_duality(sc, s, "PT") for s in REPS]
    (md, sd), (mc, sc_) = _stats(dual, mask), _stats(cyc, mask)
    tol = 0.01 * mc + 3 * np.hypot(sd, sc_)
    assert abs(md - mc) <= tol, (f"roughness {rough} back face: Duality {md:.4f} vs Cycles {mc:.4f} "
                                 f"(ratio {md / mc:.4f}, tolerance {tol:.4f})")


def test_an_object_without_material_renders_as_in_cycles(scene):
    """Cycles' surface for an object with no material: the default Principled BSDF from
    Blender 5.0 on (11% darker than a Diffuse 0.8 in this view), a Diffuse 0.8 before."""
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    sc = S.empty_scene(SIZE, SIZE)
    S.quad("bare", [(-10, -10, 0), (10, -10, 0), (10, 10, 0), (-10, 10, 0)])
    S.light("SUN", (0, 0, 5), 3.0, rotation=(0.0, 0.3, 0.0))
    S.camera((0, -8, 1.0), (0, 0, 0))
    cyc = [_cycles(sc, s) for s in REPS]
    dual = [_duality(sc, s, "PT") for s in REPS]
    mask = np.ones((SIZE, SIZE), bool)
    (md, sd), (mc, sc_) = _stats(dual, mask), _stats(cyc, mask)
    tol = 0.01 * mc + 3 * np.hypot(sd, sc_)
    assert abs(md - mc) <= tol, f"no material: Duality {md:.4f} vs Cycles {mc:.4f} (ratio {md / mc:.4f})"
