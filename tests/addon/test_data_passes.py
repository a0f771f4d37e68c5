"""Data passes and denoising guides agree with Cycles' on one Blender scene.

An open box (area light above it) holds a block with a Pass Index, a UV-mapped textured
floor, a Principled plastic sphere, a smooth tinted glass sphere (the denoising guides
look through it), a rough Principled metal sphere and a panel seen from its back; the world's mist runs from 1 m over 4 m, linear.
Both engines render it in this process, 32 x 32 pixels, box filter, with every pass of
View Layer > Passes > Data and Cycles' Denoising Data.

Depth, Position and the two indices are one sample per pixel in both engines (each pixel's
first): away from edges they agree to float rounding, so the test counts the pixels that
agree (edges, where the two samples may see different objects, are the rest). The averaged
passes (Normal, UV, Mist, Denoising Normal, Depth and Albedo) are compared pixel by pixel within
tolerances a few times their measured sampling noise at 64 samples. Cycles counts only
lobes rougher than 0.075 in the albedo and Duality the BSDF's whole directional albedo,
so the surfaces here are rough or purely specular, where the two agree: through the glass
both engines see the floor, weighted by the glass's Fresnel terms."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

SIZE = 32
SPP = 64


def _principled(name, color, roughness, metallic=0.0, transmission=0.0):
    def build(nt):
        p = nt.nodes.new("ShaderNodeBsdfPrincipled")
        p.inputs["Base Color"].default_value = (*color, 1.0)
        p.inputs["Roughness"].default_value = roughness
        p.inputs["Metallic"].default_value = metallic
        key = "Transmission Weight" if "Transmission Weight" in p.inputs else "Transmission"
        p.inputs[key].default_value = transmission
        return p.outputs[0]
    return S.node_material(name, build)


def _scene():
    sc = S.empty_scene(SIZE, SIZE, SPP, "PT")
    S.open_box("AREA_SQUARE")
    block = bpy.data.objects["block"]
    block.pass_index = 7
    block.data.materials[0].pass_index = 3
    floor = bpy.data.objects["floor"]
    uv = floor.data.uv_layers.new(name="UVMap")
    for loop, (u, v) in zip(uv.data, [(0, 0), (1, 0), (1, 1), (0, 1)]):
        loop.uv = (u, v)
    pixels = np.ones((4, 4, 4))
    pixels[::2, ::2, :3] = (0.8, 0.3, 0.2)
    pixels[1::2, 1::2, :3] = (0.2, 0.4, 0.8)
    floor.data.materials[0] = S.textured_material("tiles", S.image_from_pixels("tiles", pixels))
    floor.pass_index = 2
    S.sphere_mesh("plastic", 0.25, (-0.5, -0.2, 0.25), _principled("plastic", (0.2, 0.6, 0.3), 0.4))
    S.sphere_mesh("glass", 0.25, (0.55, -0.45, 0.25), _principled("glass", (0.6, 0.8, 1.0), 0.0, transmission=1.0))
    # a panel whose faces point away from the camera: the normals are turned towards it
    S.quad("panel", [(-0.9, 0.3, 1.0), (-0.9, 0.3, 1.4), (-0.4, 0.3, 1.4), (-0.4, 0.3, 1.0)],
           S.diffuse_material("panel", (0.7, 0.7, 0.2)))
    S.sphere_mesh("metal", 0.2, (-0.2, 0.5, 0.2), _principled("metal", (0.9, 0.7, 0.4), 0.3, metallic=1.0))
    S.camera((0, -3.2, 1.4), (0, 0, 0.5), lens=30)
    world = bpy.data.worlds.new("world")
    sc.world = world
    world.mist_settings.start, world.mist_settings.depth, world.mist_settings.falloff = 1.0, 4.0, "LINEAR"
    vl = bpy.context.view_layer
    for attr in ("use_pass_z", "use_pass_mist", "use_pass_position", "use_pass_normal", "use_pass_uv",
                 "use_pass_object_index", "use_pass_material_index"):
        setattr(vl, attr, True)
    vl.cycles.denoising_store_passes = True
    return sc


def _cycles(sc):
    sc.render.engine = "CYCLES"
    c = sc.cycles
    c.device, c.samples, c.use_adaptive_sampling, c.use_denoising, c.seed = "CPU", SPP, False, False, 3
    c.pixel_filter_type = "BOX"
    return S.render_to_exr(sc, "cycles")


def _duality(sc):
    sc.render.engine = "DUALITY"
    sc.duality.samples, sc.duality.seed = SPP, 3
    return S.render_to_exr(sc, "duality")


def _pass(layers, name, channels):
    names = {"Object Index": "IndexOB", "Material Index": "IndexMA"}
    if f"ViewLayer.{name}.{channels[0]}" not in layers:
        name = names.get(name, name)
    return np.stack([layers[f"ViewLayer.{name}.{c}"] for c in channels], -1).astype(np.float64)


@pytest.fixture(scope="module")
def renders(duality):
    sc = _scene()
    return _cycles(sc), _duality(sc)


@pytest.mark.parametrize("name, channels", [("Depth", "Z"), ("Position", "XYZ"), ("Object Index", "X"),
                                           ("Material Index", "X")])
def test_one_sample_passes_match_cycles(renders, name, channels):
    """The surfaces facing the camera agree exactly; within a pixel's extent (0.1 m on the
    slanted floor here) the sample positions of the two engines differ."""
    cycles, duality = (_pass(r, name, channels) for r in renders)
    diff = np.abs(duality - cycles).max(-1)
    assert np.mean(diff < 1e-3) >= 0.5, (name, np.mean(diff < 1e-3))
    assert np.mean(diff < 0.1) >= 0.85, (name, np.mean(diff < 0.1))
    if name == "Depth":                     # the background is 1e10 in both
        assert np.array_equal(cycles[..., 0] >= 1e9, duality[..., 0] >= 1e9) or \
            np.mean((cycles[..., 0] >= 1e9) == (duality[..., 0] >= 1e9)) >= 0.97
        assert (cycles[..., 0] >= 1e9).any()


@pytest.mark.parametrize("name, channels, tol", [("Normal", "XYZ", 0.06), ("UV", "UVA", 0.06), ("Mist", "Z", 0.03),
                                                 ("Denoising Normal", "XYZ", 0.06), ("Denoising Depth", "Z", 0.15)])
def test_averaged_passes_match_cycles(renders, name, channels, tol):
    cycles, duality = (_pass(r, name, channels) for r in renders)
    diff = np.abs(duality - cycles)
    assert np.median(diff) < tol / 4, (name, np.median(diff))
    assert np.mean(diff.max(-1) < tol) >= 0.9, (name, np.mean(diff.max(-1) < tol))
    assert abs(duality.mean() - cycles.mean()) < tol / 4, (name, duality.mean(), cycles.mean())


def test_denoising_albedo_matches_cycles(renders):
    """Per 4 x 4 block: the albedo is noisy where a lobe is sampled (glass, plastic)."""
    cycles, duality = (_pass(r, "Denoising Albedo", "RGB") for r in renders)
    blocks = lambda x: x.reshape(SIZE // 4, 4, SIZE // 4, 4, 3).mean((1, 3))
    c, d = blocks(cycles), blocks(duality)
    near = np.abs(c - d) < 0.05 + 0.1 * c
    assert near.all(-1).mean() >= 0.9, near.all(-1).mean()
    assert abs(d.mean() - c.mean()) < 0.02 * c.mean(), (d.mean(), c.mean())
