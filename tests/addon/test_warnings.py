"""What the export does with what the core cannot render: never a silent wrong picture.

Volume-only and fully transparent materials have no surface (their faces are left out, as
Cycles lets rays pass); missing images render magenta as in Cycles; light portals emit
nothing; every other setting the core does not honour is named in one warning per render,
the same setting on many objects grouped into one line. Each scene is tiny (8 x 8 pixels,
one sample) unless it compares images."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402


def render(scene, size=8, spp=1):
    from addon.engine import LAST_RENDER
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.duality.samples = spp
    scene.duality.max_length = 3
    bpy.ops.render.render()
    assert LAST_RENDER["ok"], LAST_RENDER["error"]
    return LAST_RENDER


def export(scene):
    return render(scene)["export"]


def one(warnings, *parts):
    """The single warning containing every one of `parts`."""
    found = [w for w in warnings if all(p in w for p in parts)]
    assert len(found) == 1, (parts, warnings)
    return found[0]


node_material = S.node_material


def volume_material(name):
    return node_material(name, lambda nt: nt.nodes.new("ShaderNodeVolumeScatter").outputs[0], "Volume")


def cube(name, size, location=(0, 0, 0), materials=()):
    bpy.ops.mesh.primitive_cube_add(size=size, location=location)
    obj = bpy.context.object
    obj.name = name
    for m in materials:
        obj.data.materials.append(m)
    return obj


def lit_floor():
    """A grey floor lit by a point light at (0, 0, 1), seen from above."""
    S.quad("floor", [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], S.diffuse_material("grey", (0.5, 0.5, 0.5)))
    S.light("POINT", (0, 0, 1.0), 50.0, "bulb", shadow_soft_size=0.0)
    S.camera((0, -0.01, 6), (0, 0, 0), lens=30)


# ----------------------------------------------------------------------------- no surface

def test_volume_only_cube_renders_as_if_absent(scene):
    """A fog cube (Volume only, nothing in Surface) around the light: in Cycles the cube has no
    surface, so light leaves it; Duality leaves its faces out. The image is the one without
    the cube, pixel for pixel (the same seed), and one warning names object and material."""
    lit_floor()
    scene.duality.seed = 3
    without = render(scene, 12, 4)["result"].image.copy()
    fog = cube("fog", 1.5, (0, 0, 1.0), [volume_material("fog")])
    ex = render(scene, 12, 4)
    assert np.array_equal(ex["result"].image, without)
    assert without.mean() > 0.01
    assert not [m for m in ex["export"].scene.meshes if m.name == "fog"]
    one(ex["warnings"], "object 'fog'", "material 'fog'", "only a Volume shader", "not rendered")
    # multi-material: only the faces of the volume material go
    fog.data.materials.append(S.diffuse_material("solid", (0.5, 0.5, 0.5)))
    fog.data.polygons[0].material_index = 1
    fog.data.update()
    ex = export(scene)
    (m,) = [m for m in ex.scene.meshes if m.name == "fog"]
    assert len(m.indices) == 2
    assert {ex.scene.materials[i].name for i in np.asarray(m.material)} == {"solid"}


def test_world_volume_warns(scene):
    lit_floor()
    world = bpy.data.worlds.new("foggy")
    if world.node_tree is None:
        world.use_nodes = True
    nt = world.node_tree
    out = next(n for n in nt.nodes if n.type == "OUTPUT_WORLD")
    nt.links.new(nt.nodes.new("ShaderNodeVolumeScatter").outputs[0], out.inputs["Volume"])
    scene.world = world
    one(export(scene).warnings, "world 'foggy'", "world volume", "not rendered")


def test_transparent_and_holdout_say_what_renders(scene):
    """A white Transparent BSDF alone is no surface (exact: no warning), mixed with a
    surface a cut-out, and a Holdout a hole in the film (exact too); a dark Transparent BSDF
    renders black, one added to a surface opaque, a Holdout mixed with a surface black with
    alpha 1: each says so."""
    from core.scene import Black
    lit_floor()

    def transparent(color):
        def build(nt):
            t = nt.nodes.new("ShaderNodeBsdfTransparent")
            t.inputs["Color"].default_value = (*color, 1.0)
            return t.outputs[0]
        return build

    def half_hole(nt):
        mix = nt.nodes.new("ShaderNodeMixShader")
        nt.links.new(nt.nodes.new("ShaderNodeHoldout").outputs[0], mix.inputs[1])
        nt.links.new(nt.nodes.new("ShaderNodeBsdfDiffuse").outputs[0], mix.inputs[2])
        return mix.outputs[0]

    def combined(kind):
        def build(nt):
            mix = nt.nodes.new(kind)
            nt.links.new(nt.nodes.new("ShaderNodeBsdfTransparent").outputs[0], mix.inputs[-2])
            nt.links.new(nt.nodes.new("ShaderNodeBsdfDiffuse").outputs[0], mix.inputs[-1])
            return mix.outputs[0]
        return build

    specs = dict(clear=transparent((1, 1, 1)), dark=transparent((0.1, 0.1, 0.1)),
                 mixed=combined("ShaderNodeMixShader"), added=combined("ShaderNodeAddShader"),
                 hole=lambda nt: nt.nodes.new("ShaderNodeHoldout").outputs[0], half_hole=half_hole)
    for i, (name, build) in enumerate(specs.items()):
        cube(name, 0.2, (0.5 * i - 0.75, 0.5, 0.1), [node_material(name, build)])
    ex = export(scene)
    names = {m.name for m in ex.scene.meshes}
    assert "clear" not in names and {"dark", "mixed", "added", "hole"} <= names
    assert not [w for w in ex.warnings if "'clear'" in w], ex.warnings
    mats = {m.name: m for m in ex.scene.materials}
    assert isinstance(mats["dark"].bsdf, Black)
    one(ex.warnings, "material 'dark'", "rendered black and opaque")
    # a Mix Shader of Transparent and a surface is a cut-out: coverage 1 - factor (0.5)
    assert mats["mixed"].alpha == 0.5 and not [w for w in ex.warnings if "'mixed'" in w], ex.warnings
    one(ex.warnings, "material 'added'", "Transparent BSDF inside a shader mix", "renders opaque")
    # a Holdout is exact: black, and a hole in the film for camera rays
    assert mats["hole"].holdout and isinstance(mats["hole"].bsdf, Black)
    assert not [w for w in ex.warnings if "'hole'" in w], ex.warnings
    one(ex.warnings, "material 'half_hole'", "Holdout inside a shader mix", "black and opaque (alpha 1)")
    assert not [w for w in ex.warnings if "contributes nothing" in w]


# ----------------------------------------------------------------------------- images

def _missing_image():
    img = bpy.data.images.new("gone", 4, 4)
    img.source = "FILE"
    img.filepath = "/nonexistent/dir/gone.png"
    assert tuple(img.size) == (0, 0)
    return img


def test_missing_image_is_magenta_as_in_cycles(scene):
    """An Image Texture whose file is missing: Cycles renders magenta (1, 0, 1), so does Duality,
    with one warning naming image, path, material and node."""
    lit_floor()
    img = _missing_image()

    def emitting(nt):
        e = nt.nodes.new("ShaderNodeEmission")
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.name = "Albedo"
        tex.image = img
        nt.links.new(tex.outputs["Color"], e.inputs["Color"])
        return e.outputs[0]

    bpy.data.objects["floor"].data.materials[0] = S.textured_material("painted", img)
    from core.prepared import PreparedScene
    ex = export(scene)
    (i,) = [i for i, m in enumerate(ex.scene.materials) if m.name == "painted"]
    prep = PreparedScene(ex.scene)      # the program reads nothing of the point: folded into the colour
    assert (prep.shaders.mat_prog[i] == -1).all() and np.allclose(prep.mat_color[i], (1, 0, 1))
    one(ex.warnings, "material 'painted'", "image 'gone'", "/nonexistent/dir/gone.png", "magenta")
    # the same in Cycles: an emission fed by the missing image, seen head on
    bpy.data.objects["floor"].data.materials[0] = node_material("glow", emitting)
    scene.cycles.samples = 1
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = 8
    tex = bpy.data.materials["glow"].node_tree.nodes["Albedo"]
    for image in (img, None):                 # a missing file; no image at all
        tex.image = image
        scene.render.engine = "CYCLES"
        layers = S.render_to_exr(scene, "cycles_missing")
        scene.render.engine = "DUALITY"
        centre = S.rgb(layers, "ViewLayer", "Combined")[3:5, 3:5].reshape(-1, 3)
        assert np.allclose(centre, (1, 0, 1), atol=1e-3), (image, centre)
        ex = export(scene)
        (i,) = [i for i, m in enumerate(ex.scene.materials) if m.name == "glow"]
        assert np.allclose(PreparedScene(ex.scene).mat_emission[i], (1, 0, 1)), image
        one(ex.warnings, "material 'glow', node 'Albedo'", "magenta")
    tex.image = img
    # a world's environment image, likewise
    world = bpy.data.worlds.new("sky")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = img
    world.node_tree.links.new(env.outputs["Color"], bg.inputs["Color"])
    scene.world = world
    ex = export(scene)
    (e,) = [x for x in ex.scene.lights if type(x).__name__ == "Environment"]
    assert e.image is None and np.allclose(e.color, (1, 0, 1))
    one(ex.warnings, "world 'sky'", "image 'gone'", "magenta")


def test_world_without_image_is_magenta_as_in_cycles(scene):
    S.camera((0, 0, 0), (0, 1, 0))
    world = bpy.data.worlds.new("sky")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    world.node_tree.links.new(env.outputs["Color"], bg.inputs["Color"])
    scene.world = world
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", 1, False
    cycles = S.rgb(S.render_to_exr(scene, "cycles_sky"), "ViewLayer", "Combined")
    scene.render.engine = "DUALITY"
    assert np.allclose(cycles, (1, 0, 1), atol=1e-3)
    scene.duality.integrator = "PT"           # the sky seen directly: exact with camera paths alone
    r = render(scene)
    assert np.allclose(r["result"].image, (1, 0, 1), atol=1e-5)
    one(r["warnings"], "world 'sky'", "no image", "magenta")


# ----------------------------------------------------------------------------- lights

def test_portal_emits_nothing(scene):
    lit_floor()
    portal = S.light("AREA", (0, 0, 2), 1000.0, "window", shape="SQUARE", size=1.0)
    portal.data.cycles.is_portal = True
    ex = export(scene)
    assert not [x for x in ex.scene.lights if x.name == "window"]
    one(ex.warnings, "light 'window'", "portal", "ignored")


# ----------------------------------------------------------------------------- many settings

def _shader_warnings_material(udim):
    """A Principled BSDF with a Bump on Normal (run) and on Coat Normal (not), Specular Tint,
    Diffuse Roughness (where it exists), a UDIM texture on Base Color."""
    def build(nt):
        p = nt.nodes.new("ShaderNodeBsdfPrincipled")
        p.name = "Shiny"
        bumpy, bump = nt.nodes.new("ShaderNodeBump"), nt.nodes.new("ShaderNodeBump")
        bumpy.name = "Bumpy"
        nt.links.new(bumpy.outputs[0], p.inputs["Normal"])
        coat = p.inputs.get("Coat Normal") or p.inputs.get("Clearcoat Normal")
        nt.links.new(bump.outputs[0], coat)
        tint = p.inputs["Specular Tint"]
        tint.default_value = (0.5, 0.2, 0.2, 1.0) if tint.type == "RGBA" else 0.5
        if "Diffuse Roughness" in p.inputs:
            p.inputs["Diffuse Roughness"].default_value = 0.5
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.name = "Tiles"
        tex.image = udim
        nt.links.new(tex.outputs["Color"], p.inputs["Base Color"])
        return p.outputs[0]
    return node_material("shiny", build)


def test_cycles_biased_shortcuts_are_named(scene):
    lit_floor()
    c = scene.cycles if hasattr(scene, "cycles") else pytest.skip("no Cycles settings in this Blender")
    c.sample_clamp_indirect, c.blur_glossy, c.caustics_refractive = 10.0, 1.0, False
    one(export(scene).warnings, "Clamping Indirect 10", "Filter Glossy 1", "Refractive Caustics off", "unbiased")


def test_a_normal_map_of_strength_0_changes_nothing_and_says_nothing(scene):
    lit_floor()

    def flat(nt):
        p = nt.nodes.new("ShaderNodeBsdfPrincipled")
        nmap = nt.nodes.new("ShaderNodeNormalMap")
        nmap.inputs["Strength"].default_value = 0.0
        nt.links.new(nmap.outputs[0], p.inputs["Normal"])
        return p.outputs[0]

    cube("flat", 0.2, (0.5, 0.5, 0.1), [node_material("flat", flat)])
    assert not [w for w in export(scene).warnings if "material 'flat'" in w]


def test_clipping_warns_only_with_depth_of_field(scene):
    """The pinhole clips as Cycles does; the thin lens renders what Cycles cuts off, and
    says which objects cross which plane."""
    lit_floor()
    far = cube("far", 0.5, (0, 0, -2000))              # beyond the camera's clip end (1000)
    far.data.materials.append(S.diffuse_material("far", (0.5, 0.5, 0.5)))
    cube("speck", 0.02, (0, -0.01, 5.95))              # nearer than clip start (0.1), in view
    assert not [x for x in export(scene).warnings if "clip" in x]
    cam = bpy.data.objects["Camera"]
    cam.data.dof.use_dof = True
    cam.data.dof.focus_distance = 6.0
    w = export(scene).warnings
    one(w, "camera 'Camera'", "clip end 1000", "depth of field", "object 'far'")
    one(w, "camera 'Camera'", "clip start 0.1", "depth of field", "object 'speck'")
    assert not [x for x in w if "clip" in x and "'floor'" in x]


def test_material_override_renders_every_object_with_it(scene):
    """View Layer > Material Override: every mesh renders with that material (the
    objects' own are not read, so their nodes say nothing), lights and world as they are."""
    lit_floor()
    cube("box", 0.3, (0, 0.5, 0.15), [_shader_warnings_material(bpy.data.images.new("img", 4, 4))])
    red = S.diffuse_material("red", (0.8, 0.1, 0.1))
    bpy.context.view_layer.material_override = red
    ex = export(scene)
    assert {ex.scene.materials[int(i)].name for m in ex.scene.meshes for i in np.unique(m.material)} == {"red"}
    assert not [w for w in ex.warnings if "material" in w or "Override" in w], ex.warnings
    assert ex.scene.lights


def test_unhonoured_settings_each_warn_once(scene):
    lit_floor()
    udim = bpy.data.images.new("udim", 4, 4, tiled=True)
    udim.tiles.new(1002)
    box = cube("box", 0.3, (0, 0.5, 0.15), [_shader_warnings_material(udim)])
    box.data.uv_layers.new(name="UVMap")
    # five objects casting no shadow: one warning naming three and counting two; an object with
    # Holdout and one hidden from the camera (rendered: no warning)
    for i in range(5):
        o = cube(f"hold{i}", 0.1, (-1 + 0.3 * i, -1, 0.05))
        o.visible_shadow = False
    cube("holdout", 0.1, (-1, 0.5, 0.05)).is_holdout = True
    cube("unseen", 0.1, (-0.7, 0.5, 0.05)).visible_camera = False
    catcher = cube("catcher", 0.1, (1, 1, 0.05))
    catcher.is_shadow_catcher = True
    catcher.visible_glossy = catcher.visible_shadow = False
    bulb = bpy.data.objects["bulb"]
    bulb.visible_diffuse = False
    if hasattr(bulb.data.cycles, "cast_shadow"):
        bulb.data.cycles.cast_shadow = False
    else:
        bulb.data.use_shadow = False
    linked = hasattr(bulb, "light_linking")
    if linked:
        coll = bpy.data.collections.new("lit")
        bulb.light_linking.receiver_collection = coll
    bulb.lightgroup = "key"
    # hair drawn as strands, and a hair curves object
    lawn = cube("lawn", 0.2, (1, -1, 0.1))
    lawn.modifiers.new("hair", "PARTICLE_SYSTEM")
    lawn.particle_systems[0].settings.type = "HAIR"
    hair = S.link(bpy.data.objects.new("fur", bpy.data.hair_curves.new("fur")))
    assert hair.type == "CURVES"
    # collections, view layer, passes (the pixel filter is rendered: no warning)
    group = bpy.data.collections.new("masked")
    scene.collection.children.link(group)
    group.objects.link(cube("masked_cube", 0.1, (0.5, -1, 0.05)))
    bpy.context.view_layer.layer_collection.children["masked"].holdout = True
    bpy.context.view_layer.layer_collection.children["masked"].indirect_only = True
    vl = bpy.context.view_layer
    vl.use_sky = False
    vl.use_pass_z = vl.use_pass_mist = True       # written: no warning
    vl.use_pass_diffuse_direct = True
    vl.cycles.use_pass_shadow_catcher = True
    vl.aovs.add().name = "dirt"
    scene.cycles.pixel_filter_type = "GAUSSIAN"
    ex = export(scene)
    w = ex.warnings
    assert not [m for m in w if "'Bumpy'" in m], w       # a Bump on Normal runs
    one(w, "material 'shiny', node 'Shiny'", "Normal' input from 'Bump.001'")
    one(w, "material 'shiny'", "Specular Tint")
    if "Diffuse Roughness" in bpy.data.materials["shiny"].node_tree.nodes["Shiny"].inputs:
        one(w, "material 'shiny'", "Diffuse Roughness")
    one(w, "material 'shiny', node 'Tiles'", "UDIM image 'udim'", "1002")
    one(w, "objects 'hold0', 'hold1', 'hold2' and 2 more: ray visibility off (shadow)")
    assert not [m for m in w if "Holdout" in m and "material" not in m], w
    assert not [m for m in w if "'unseen'" in m], w
    assert [m.name for m in ex.scene.meshes if not m.camera_visible] == ["unseen"]
    held = {m.name for m in ex.scene.meshes if m.holdout}
    assert held == {"holdout", "masked_cube"}, held
    one(w, "object 'catcher'", "Shadow Catcher")
    one(w, "object 'catcher'", "ray visibility off (glossy, shadow)")
    assert not [x for x in w if "clip" in x]            # the pinhole clips as Cycles does
    one(w, "object 'bulb'", "ray visibility off (diffuse)")
    one(w, "light 'bulb'", "Cast Shadow off")
    if linked:
        one(w, "object 'bulb'", "light linking (collection 'lit')")
    one(w, "object 'bulb'", "light group 'key'")
    one(w, "object 'lawn'", "hair particles", "not rendered")
    one(w, "object 'fur'", "hair curves", "skipped")
    one(w, "collection 'masked'", "Indirect Only")
    one(w, "view layer 'ViewLayer'", "Filter > Environment off")
    passes = one(w, "view layer 'ViewLayer'", "render passes", "diffuse_direct", "shadow_catcher")
    assert "z," not in passes and "mist" not in passes, passes
    one(w, "view layer 'ViewLayer'", "shader AOVs 'dirt'")
    assert not [m for m in w if "pixel filter" in m], w
    assert len(w) == len(set(w))


def test_alpha_is_read_and_an_emitter_keeps_opaque_with_a_warning(scene):
    """A Principled's constant Alpha becomes the material's (exact: no warning); on an
    emitting Principled it is dropped, with a warning (the core's emitters are opaque)."""
    lit_floor()

    def principled(alpha, strength):
        def build(nt):
            p = nt.nodes.new("ShaderNodeBsdfPrincipled")
            p.inputs["Alpha"].default_value = alpha
            p.inputs["Emission Strength"].default_value = strength
            (p.inputs.get("Emission Color") or p.inputs["Emission"]).default_value = (1, 1, 1, 1)
            return p.outputs[0]
        return build

    cube("veil", 0.2, (0.5, 0.5, 0.1), [node_material("veil", principled(0.4, 0.0))])
    cube("lamp", 0.2, (-0.5, 0.5, 0.1), [node_material("lamp", principled(0.5, 2.0))])
    ex = export(scene)
    mats = {m.name: m for m in ex.scene.materials}
    assert abs(mats["veil"].alpha - 0.4) < 1e-6 and not [w for w in ex.warnings if "'veil'" in w], ex.warnings
    assert mats["lamp"].alpha == 1.0 and max(mats["lamp"].emission) > 0
    one(ex.warnings, "material 'lamp'", "alpha on an emitting material", "opaque")


def test_two_emission_graphs_in_one_mix_warn_and_use_their_means(scene):
    """One emission graph per material runs per point: in a Mix of two, each stands in by
    its sockets' values."""
    lit_floor()

    def glows(nt):
        mix = nt.nodes.new("ShaderNodeMixShader")
        for i, value in ((1, 2.0), (2, 4.0)):
            e = nt.nodes.new("ShaderNodeEmission")
            e.inputs["Strength"].default_value = value
            checker = nt.nodes.new("ShaderNodeTexChecker")
            nt.links.new(checker.outputs["Color"], e.inputs["Color"])
            nt.links.new(e.outputs[0], mix.inputs[i])
        return mix.outputs[0]

    cube("glow", 0.2, (0.5, 0.5, 0.1), [node_material("glows", glows)])
    ex = export(scene)
    (m,) = [m for m in ex.scene.materials if m.name == "glows"]
    assert m.emission_program is None
    # each Emission's Color socket value (white) stands in for its Checker
    assert np.allclose(m.emission, 0.5 * 2.0 + 0.5 * 4.0), m.emission
    one(ex.warnings, "material 'glows', node 'Mix Shader'", "mixed with other emission", "sockets' own values")


def test_negative_emission_and_metallic_warn(scene):
    lit_floor()

    def dark_glow(nt):
        e = nt.nodes.new("ShaderNodeEmission")
        e.inputs["Strength"].default_value = -2.0
        return e.outputs[0]

    def odd_metal(nt):
        p = nt.nodes.new("ShaderNodeBsdfPrincipled")
        v = nt.nodes.new("ShaderNodeValue")
        v.outputs[0].default_value = -0.25
        nt.links.new(v.outputs[0], p.inputs["Metallic"])
        return p.outputs[0]

    cube("glow", 0.2, (0.5, 0.5, 0.1), [node_material("dark_glow", dark_glow)])
    cube("metal", 0.2, (-0.5, 0.5, 0.1), [node_material("odd_metal", odd_metal)])
    ex = export(scene)
    (m,) = [m for m in ex.scene.materials if m.name == "dark_glow"]
    assert np.allclose(m.emission, 0)
    one(ex.warnings, "material 'dark_glow'", "negative emission", "clamped to 0")
    one(ex.warnings, "material 'odd_metal'", "Metallic -0.25", "clamped to 0")


def test_principled_glass_part_renders_without_a_warning(scene):
    """A Principled BSDF part glass renders as Cycles' (untinted reflection, sqrt(base) per
    refraction): nothing to say."""
    if bpy.app.version < (4, 0, 0):
        pytest.skip("Blender 4's Principled glass; 3.x's (Principled v1) is another model")
    lit_floor()

    def frosted(nt):
        p = nt.nodes.new("ShaderNodeBsdfPrincipled")
        p.inputs["Transmission Weight" if "Transmission Weight" in p.inputs else "Transmission"].default_value = 0.5
        return p.outputs[0]

    cube("frosted", 0.2, (0.5, 0.5, 0.1), [node_material("frosted", frosted)])
    ex = export(scene)
    assert not [w for w in ex.warnings if "'frosted'" in w and "Transmission" in w], ex.warnings


def test_grouped_warning_names_the_first_few_and_counts():
    from addon.export.report import Warnings
    said = []
    w = Warnings(said.append)
    for i in range(500):
        w.group("object", f"o{i}", "Holdout is not supported")
        w.group("object", f"o{i}", "Holdout is not supported")      # an instance of the same object
    w.group("object", "lone", "Shadow Catcher is not supported")
    w.flush()
    assert list(w) == said == ["objects 'o0', 'o1', 'o2' and 497 more: Holdout is not supported",
                               "object 'lone': Shadow Catcher is not supported"]


def test_filter_panel_is_not_shown(duality):
    """The core honours none of the view layer's Filter toggles: the panel stays hidden (the
    export warns when one is off)."""
    panel = getattr(bpy.types, "VIEWLAYER_PT_filter", None)
    if panel is not None:
        assert "DUALITY" not in panel.COMPAT_ENGINES


# ----------------------------------------------------------------------------- animated seed

def test_cycles_hash_and_animated_seed(scene):
    from addon.engine import settings_from_scene
    from addon.properties import animated_seed, hash_uint2
    # Cycles' hash_uint2, computed by its C code
    assert (hash_uint2(1, 0), hash_uint2(2, 0), hash_uint2(250, 12345)) == (1267069554, 1001505576, 3116574286)
    d = scene.duality
    assert not d.use_animated_seed
    d.seed = 12345
    scene.frame_set(250)
    assert settings_from_scene(scene).seed == 12345
    d.use_animated_seed = True
    assert settings_from_scene(scene).seed == animated_seed(12345, 250) == 3116574286


def test_animated_seed_changes_the_noise_between_frames(scene):
    lit_floor()
    d = scene.duality
    images = {}
    for animated in (False, True):
        d.use_animated_seed = animated
        for frame in (1, 2):
            scene.frame_set(frame)
            images[animated, frame] = render(scene, 8, 1)["result"].image.copy()
    assert np.array_equal(images[False, 1], images[False, 2])
    assert not np.array_equal(images[True, 1], images[True, 2])
