"""Duality BPT and Cycles agree on small diffuse scenes, one per light kind
(point, spot, sun, square area, disk area, emission mesh, world colour).

Both engines render the same Blender scene in this process: 24 x 24 pixels, diffuse
materials, at most B bounces (Cycles' max bounces B = Duality's max path length B + 2 edges:
camera -> surface -> light is 0 bounces). Cycles runs unbiased: CPU, no denoising, no
adaptive sampling, no clamping, no light threshold, BOX pixel filter (a 1 x 1 pixel box,
like Duality's film).

Standard errors are measured, not assumed: each engine renders K independent replicates
(different seeds). Per pixel, the replicate variance s^2 / K is the variance of the
replicate mean; summed over a block's pixels it would be the block mean's variance if pixels
were independent. They are not (a BPT light path splats into several pixels; Cycles
correlates its pixels' samples), so the pooled estimate is scaled by the measured
inflation: sum over blocks of the blocks' replicate variances / sum of their pooled
estimates (at least 1), which has 9 (K - 1) degrees of freedom. The image mean uses the
larger of that and its own replicate variance. Checked on 14 independent seed sets each
for the point and square-area scenes: the z-scores have standard deviation 0.97 and 1.05.
Pass: the luminance mean of the image agrees within 3 combined standard errors
(sqrt(se_duality^2 + se_cycles^2)), and every 8 x 8 block within the Bonferroni-corrected
bound of the scene's 9 blocks at a family-wise false-alarm rate of 1e-3 (z < 3.86; the core
tests use the same rule); the relative standard error of the mean is ~0.25 %, so a 1 % unit
error fails.

The sphere and soft-spot scenes turn Cycles' Soft Falloff off (on, Cycles darkens surfaces
near the light: measured +0.8 % overall, +1.5 % near the light for Duality, z = 4.2; the
exporter warns). The sky image is 128 x 64 with 4 x 4-texel patches and the floor texture
is float: the core looks environment texels up nearest and decodes sRGB byte textures before
filtering, Cycles filters bilinearly and decodes after (a magnified 6 x 6 byte texture came
out 24 % brighter), so the scenes keep those effects to texel edges.

Spot, sun and world (added with the core's emitters), measured at these seeds in bpy 5.0:
relative mean differences -0.14 %, -0.36 %, -0.01 % (z -0.50, -0.62, 0.08); scaling the
exported light by 1.01 moves z to 2.15, 1.28, 6.90 (the sun scene is the noisiest, ~0.5 %
relative standard error). In Blender 3.4 the spot scene is skipped: its Cycles multiplies
the cone mask by the cosine to the axis (measured: Duality 7.9 % brighter, z = 20), which
the core's Cycles >= 4.0 spot does not model. Lights block no ray in either engine and are
hidden from the camera as Blender's Ray Visibility says (AREA_IN_VIEW: hidden and shown).

A perfect renderer still fails a scene with probability ~0.4 % (0.27 % for the mean, 0.1 %
for the blocks); the seeds are fixed, so the test is deterministic. Should a change in the
core's sampling make it fail, rerun with other seeds (SEEDS): a real bias stays, a
fluctuation moves.
"""
from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

BOUNCES = 3
K = 6                       # replicates per engine
BLOCK_Z = NormalDist().inv_cdf(1 - 1e-3 / (2 * 9))    # Bonferroni over a scene's 9 blocks: 3.86
SEEDS = [11, 12, 13, 14, 15, 16]
CYCLES_SPP = 64
DUALITY_SPP = 32
SIZE = 24
LUMA = np.array([0.2126, 0.7152, 0.0722])   # Rec. 709


def _cycles(scene, seed):
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = CYCLES_SPP
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = seed
    c.use_animated_seed = False
    for name in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                 "volume_bounces", "transparent_max_bounces"):
        setattr(c, name, BOUNCES)
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0
    c.pixel_filter_type = "BOX"
    c.caustics_reflective = c.caustics_refractive = True
    c.blur_glossy = 0.0
    if hasattr(c, "use_fast_gi"):
        c.use_fast_gi = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    return _combined(S.render_to_exr(scene, f"cycles_{seed}"))


def _combined(layers):
    """Combined RGB, and with a transparent film its alpha as a 4th channel."""
    rgb = S.rgb(layers, "ViewLayer", "Combined").astype(np.float64)
    if bpy.context.scene.render.film_transparent:
        return np.concatenate([rgb, layers["ViewLayer.Combined.A"][..., None].astype(np.float64)], -1)
    return rgb


def _duality(scene, seed):
    scene.render.engine = "DUALITY"
    d = scene.duality
    d.integrator, d.samples, d.max_length, d.seed, d.rr_start = "BPT", DUALITY_SPP, BOUNCES + 2, seed, 3
    d.technique_passes = False
    return _combined(S.render_to_exr(scene, f"duality_{seed}"))


def _blocks(x):
    """Sums over 8 x 8 blocks of the last two (pixel) axes."""
    b = SIZE // 8
    return x.reshape(x.shape[:-2] + (b, 8, b, 8)).sum((-3, -1))


def _var_of_means(reps):
    """Variances of the replicate-mean image mean and block means of one engine's replicates
    (K, H, W): pixel variances pooled, scaled by the measured correlation inflation."""
    k = len(reps)
    pix = reps.var(0, ddof=1) / k                        # variance of each pixel's mean
    pooled_blocks = _blocks(pix) / 64 ** 2               # if pixels were independent
    direct_blocks = _blocks(reps).var(0, ddof=1) / 64 ** 2 / k
    inflation = max(1.0, direct_blocks.sum() / max(pooled_blocks.sum(), 1e-300))
    n = reps.shape[1] * reps.shape[2]
    direct_mean = reps.mean((1, 2)).var(ddof=1) / k
    return max(pix.sum() / n ** 2 * inflation, direct_mean), pooled_blocks * inflation


def agreement(duality, cycles):
    """z-scores (Duality - Cycles) / sqrt(se_d^2 + se_c^2) of the image luminance mean and of
    the 8 x 8 block luminance means, from (K, H, W, 3) replicate stacks."""
    ld, lc = duality @ LUMA, cycles @ LUMA
    vmd, vbd = _var_of_means(ld)
    vmc, vbc = _var_of_means(lc)
    z_mean = (ld.mean() - lc.mean()) / np.sqrt(vmd + vmc)
    diff = (_blocks(ld.mean(0)) - _blocks(lc.mean(0))) / 64
    se = np.sqrt(vbd + vbc)
    z_blocks = np.where(se > 0, diff / np.where(se > 0, se, 1), 0.0)
    return float(z_mean), z_blocks


KINDS = ["POINT", "SPOT", "SUN", "AREA_SQUARE", "AREA_DISK", "EMISSION", "WORLD",
         # beyond the first list: sphere lights, a spot with a radius, an equirect sky image,
         # image textures on UVs and vertex colours
         "SPHERE", "SPOT_SOFT", "WORLD_IMAGE", "WORLD_IMAGE_MAPPED", "TEXTURED",
         # an area light in view: hidden from the camera (Blender's default) and shown;
         # Cycles' lights block nothing either way
         "AREA_IN_VIEW", "AREA_IN_VIEW_SHOWN"]


@pytest.mark.parametrize("kind", KINDS)
def test_duality_bpt_agrees_with_cycles(scene, kind):
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    from addon.export.lights import legacy_spot_cosine
    if kind in ("SPOT", "SPOT_SOFT") and legacy_spot_cosine():
        pytest.skip("this Blender's Cycles multiplies the spot cone by the cosine to the axis; the core "
                    "models Cycles >= 4.0's mask (the exporter warns)")
    if kind in ("SPHERE", "SPOT_SOFT") and "use_soft_falloff" not in bpy.types.PointLight.bl_rna.properties:
        pytest.skip("this Blender's Cycles shades a light with a radius as a disk facing the shading point, "
                    "not the sphere the core has (the exporter warns)")
    _check_agreement(scene, kind)


def test_transparent_film_agrees_with_cycles(scene):
    """Film > Transparent on the box under a coloured sky: the sky seen straight from the
    camera is black with alpha 0, the box is lit by it as before; Duality's RGB and alpha
    (the coverage it estimates from camera rays of their own) agree with Cycles'."""
    _transparent_box(scene, "WORLD")
    duality, cycles = _both(scene)
    # sky: pixels without coverage in Cycles, nor in their 8 neighbours (an edge pixel's
    # sliver of wall may be hit by one renderer's samples and missed by the other's)
    bare = np.pad(cycles[..., 3].mean(0) < 1e-6, 1, constant_values=True)
    sky = np.logical_and.reduce([bare[1 + dy:bare.shape[0] - 1 + dy, 1 + dx:bare.shape[1] - 1 + dx]
                                 for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    assert sky.sum() >= 16 and (cycles[..., 3].mean(0) > 1 - 1e-6).sum() >= 200, "the view must hold sky and box"
    assert np.all(duality[:, sky, :3] == 0) and np.all(duality[:, sky, 3] == 0)
    _rgb_and_alpha_agree(duality, cycles, "transparent film")


def _transparent_box(scene, light):
    """The open box lit by `light` on a transparent film (skipped without Cycles)."""
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    S.open_box(light)
    scene.render.film_transparent = True


def _both(scene):
    """K replicates of Duality (which warns of nothing) and of Cycles."""
    from addon.engine import LAST_RENDER
    duality = np.stack([_duality(scene, s) for s in SEEDS[:K]])
    assert not LAST_RENDER["warnings"], LAST_RENDER["warnings"]
    return duality, np.stack([_cycles(scene, s) for s in SEEDS[:K]])


def _rgb_and_alpha_agree(duality, cycles, what):
    """RGB and alpha (the 4th channel) of replicate stacks agree: mean within 3 z, blocks
    within BLOCK_Z."""
    for channel, d, c in (("rgb", duality[..., :3], cycles[..., :3]),
                          ("alpha", np.repeat(duality[..., 3:], 3, -1), np.repeat(cycles[..., 3:], 3, -1))):
        z_mean, z_blocks = agreement(d, c)
        msg = (f"{what}, {channel}: mean Duality {d.mean():.5f} vs Cycles {c.mean():.5f}, z = {z_mean:.2f}; "
               f"blocks {np.round(z_blocks, 2)}")
        assert abs(z_mean) < 3 and np.all(np.abs(z_blocks) < BLOCK_Z), msg


def test_holdout_and_cut_out_agree_with_cycles_in_a_transparent_film(scene):
    """The square-area box on a transparent film, its block a Holdout (a hole in the film
    that still casts its shadow) under a veil that covers 40 % (a Mix Shader of Transparent
    and Diffuse): Duality's RGB and alpha (BPT: camera and light paths pass the veil, shadow
    rays too) agree with Cycles', with no warning."""
    _transparent_box(scene, "AREA_SQUARE")
    hole = S.node_material("hole", lambda nt: nt.nodes.new("ShaderNodeHoldout").outputs[0])
    bpy.data.objects["block"].data.materials[0] = hole

    def veil(nt):
        mix = nt.nodes.new("ShaderNodeMixShader")
        mix.inputs[0].default_value = 0.6
        diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
        diffuse.inputs["Color"].default_value = (0.7, 0.6, 0.3, 1)
        nt.links.new(diffuse.outputs[0], mix.inputs[1])
        nt.links.new(nt.nodes.new("ShaderNodeBsdfTransparent").outputs[0], mix.inputs[2])
        return mix.outputs[0]

    S.quad("veil", [(-0.9, -0.6, 1.0), (0.1, -0.6, 1.0), (0.1, 0.9, 1.0), (-0.9, 0.9, 1.0)],
           S.node_material("veil", veil))
    duality, cycles = _both(scene)
    assert (cycles[..., 3].mean(0) < 1e-6).sum() >= 8, "the holdout must be in view"
    _rgb_and_alpha_agree(duality, cycles, "holdout and veil")


@pytest.mark.parametrize("how", ["object", "collection"])
def test_object_holdout_agrees_with_cycles_in_a_transparent_film(scene, how):
    """The square-area box on a transparent film, its block an object Holdout (or in a
    Holdout collection): a hole in the film for camera rays, while light bounces off the
    block's own white material and it casts its shadow (unlike the Holdout shader, black
    for every ray); RGB and alpha agree with Cycles', with no warning."""
    _transparent_box(scene, "AREA_SQUARE")
    block = bpy.data.objects["block"]
    if how == "object":
        block.is_holdout = True
    else:
        group = bpy.data.collections.new("held")
        scene.collection.children.link(group)
        for c in list(block.users_collection):
            c.objects.unlink(block)
        group.objects.link(block)
        bpy.context.view_layer.layer_collection.children["held"].holdout = True
    duality, cycles = _both(scene)
    assert (cycles[..., 3].mean(0) < 1e-6).sum() >= 8, "the holdout must be in view"
    _rgb_and_alpha_agree(duality, cycles, f"{how} holdout")


def test_a_block_hidden_from_the_camera_agrees_with_cycles(scene):
    """The square-area box with its block's Ray Visibility > Camera off: the camera sees the
    floor and wall behind it, the light still casts the block's shadow and bounces off it;
    Duality BPT agrees with Cycles, with no warning."""
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    S.open_box("AREA_SQUARE")
    bpy.data.objects["block"].visible_camera = False
    duality, cycles = _both(scene)
    z_mean, z_blocks = agreement(duality, cycles)
    assert abs(z_mean) < 3 and np.all(np.abs(z_blocks) < BLOCK_Z), (z_mean, np.round(z_blocks, 2))


@pytest.mark.parametrize("camera_kind", ["DOF", "ORTHO"])
def test_thin_lens_and_orthographic_agree_with_cycles(scene, camera_kind):
    """The square-area scene through Blender's depth of field (f/0.5, focus on the block:
    the core's thin lens, BPT with its t = 0 techniques) and an orthographic camera."""
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    from addon.engine import LAST_RENDER
    _check_agreement(scene, "AREA_SQUARE", camera_kind)
    expected = {"DOF": "ThinLensCamera", "ORTHO": "OrthographicCamera"}[camera_kind]
    assert type(LAST_RENDER["export"].scene.camera).__name__ == expected


@pytest.mark.parametrize("floor", ["GLOSSY", "METAL", "MIX"])
def test_glossy_metal_and_mix_floors_agree_with_cycles(scene, floor):
    """The square-area scene with a non-diffuse floor: Glossy BSDF (GGX, roughness 0.5) ->
    core Glossy, Principled metallic 1 (GGX, roughness 0.4) -> core Principled, Mix Shader
    of Diffuse and Glossy -> core Mix. (The Glossy BSDF's Multiscatter GGX is left out: the
    core's Glossy is single-scattering GGX, the exporter warns; the Principled BSDF's layering
    and Multiscatter GGX are checked in test_principled_furnace.py.)"""
    try:
        scene.render.engine = "CYCLES"
    except TypeError:
        pytest.skip("Cycles is not available in this Blender")
    _check_agreement(scene, "AREA_SQUARE", floor=floor)


def _check_agreement(scene, kind, camera_kind="PERSP", floor=None):
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    S.open_box(kind, camera_kind=camera_kind, floor=floor)
    from addon.engine import LAST_RENDER
    duality = [_duality(scene, s) for s in SEEDS[:K]]
    assert not LAST_RENDER["warnings"], LAST_RENDER["warnings"]     # nothing approximated
    cycles = [_cycles(scene, s) for s in SEEDS[:K]]
    duality, cycles = np.stack(duality), np.stack(cycles)
    assert cycles.mean() > 0.01, "Cycles rendered (nearly) black: the scene is broken"
    z_mean, z_blocks = agreement(duality, cycles)
    md, mc = duality.mean((0, 1, 2)), cycles.mean((0, 1, 2))
    msg = (f"{kind} ({camera_kind}, floor {floor}): mean Duality {md} vs Cycles {mc} (relative {md / mc - 1}), z = {z_mean:.2f}; "
           f"block z (max {np.abs(z_blocks).max():.2f}):\n{np.round(z_blocks, 2)}")
    assert abs(z_mean) < 3, msg
    assert np.all(np.abs(z_blocks) < BLOCK_Z), msg
