"""Small Blender scenes built in code for the add-on tests, and helpers to render and read them.

All scenes use Diffuse / Emission nodes (nothing the core must approximate) unless a test
wants a warning. Units are Blender's: metres, watts."""
from __future__ import annotations

import math
import os
import tempfile

import numpy as np

import bpy


def empty_scene(width=24, height=24, samples=4, integrator="BPT"):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "DUALITY"
    sc.render.resolution_x, sc.render.resolution_y = width, height
    sc.render.resolution_percentage = 100
    d = sc.duality
    d.samples, d.integrator, d.max_length, d.seed = samples, integrator, 4, 0
    if hasattr(sc, "cycles"):
        # Duality's own filter and unbiased light paths: no warnings about Cycles' defaults
        c = sc.cycles
        c.pixel_filter_type = "BOX"
        c.sample_clamp_direct = c.sample_clamp_indirect = c.blur_glossy = 0.0
    return sc


def link(obj):
    bpy.context.scene.collection.objects.link(obj)
    return obj


def node_material(name, build, output="Surface"):
    """A material whose node tree is `build(node_tree)`'s output socket linked to the
    Material Output's `output`."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:                 # Blender < 5 creates materials without nodes
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(build(nt), out.inputs[output])
    return mat


def diffuse_material(name, color):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:                 # Blender < 5 creates materials without nodes
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*color, 1.0)
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat


def emission_material(name, color, strength):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:                 # Blender < 5 creates materials without nodes
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (*color, 1.0)
    em.inputs["Strength"].default_value = strength
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    return mat


def mesh_object(name, verts, faces, material=None, smooth=False):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    if smooth:
        for p in me.polygons:
            p.use_smooth = True
    if material is not None:
        me.materials.append(material)
    return link(bpy.data.objects.new(name, me))


def quad(name, corners, material=None):
    return mesh_object(name, corners, [(0, 1, 2, 3)], material)


def camera(location, look_at, lens=35.0, sensor=36.0, name="Camera"):
    from mathutils import Vector
    cam = bpy.data.cameras.new(name)
    cam.lens, cam.sensor_width = lens, sensor
    obj = link(bpy.data.objects.new(name, cam))
    obj.location = location
    d = Vector(look_at) - Vector(location)
    obj.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = obj
    return obj


def light(kind, location, energy, name=None, rotation=(0, 0, 0), **settings):
    data = bpy.data.lights.new(name or kind.lower(), kind)
    data.energy = energy
    for k, v in settings.items():
        setattr(data, k, v)
    obj = link(bpy.data.objects.new(name or kind.lower(), data))
    obj.location = location
    obj.rotation_euler = rotation
    if hasattr(obj, "visible_camera"):
        obj.visible_camera = True       # Blender hides lights from the camera by default
    return obj


def image_from_pixels(name, pixels, float_buffer=True):
    """A generated image holding `pixels` (H, W, 4), rows bottom-up as Blender stores them."""
    h, w = pixels.shape[:2]
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=float_buffer)
    img.pixels.foreach_set(np.ascontiguousarray(pixels, np.float32).reshape(-1))
    return img


def textured_material(name, image):
    """Diffuse BSDF whose colour is an Image Texture on the mesh's UV map."""
    mat = diffuse_material(name, (1.0, 1.0, 1.0))
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    nt.links.new(tex.outputs["Color"], nt.nodes["Diffuse BSDF"].inputs["Color"])
    return mat


def vertex_color_material(name, attribute):
    mat = diffuse_material(name, (1.0, 1.0, 1.0))
    nt = mat.node_tree
    node = nt.nodes.new("ShaderNodeVertexColor")
    node.layer_name = attribute
    nt.links.new(node.outputs["Color"], nt.nodes["Diffuse BSDF"].inputs["Color"])
    return mat


def _world_background(color, strength):
    world = bpy.data.worlds.new("sky")
    if world.node_tree is None:           # Blender < 5 creates worlds without nodes
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*color, 1.0)
    bg.inputs["Strength"].default_value = strength
    bpy.context.scene.world = world
    return world, bg


def surface_material(kind):
    """Non-diffuse floor materials for the agreement scenes, all in what the core models
    exactly (GGX, not Multiscatter GGX)."""
    mat = bpy.data.materials.new(kind.lower())
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    if kind == "GLOSSY":
        node = nt.nodes.new("ShaderNodeBsdfGlossy")
        node.distribution = "GGX"
        node.inputs["Roughness"].default_value = 0.5
        node.inputs["Color"].default_value = (0.8, 0.7, 0.6, 1.0)
    elif kind == "METAL":
        node = nt.nodes.new("ShaderNodeBsdfPrincipled")
        node.distribution = "GGX"
        node.inputs["Base Color"].default_value = (0.8, 0.6, 0.3, 1.0)
        node.inputs["Metallic"].default_value = 1.0
        node.inputs["Roughness"].default_value = 0.4
    elif kind == "MIX":
        node = nt.nodes.new("ShaderNodeMixShader")
        node.inputs[0].default_value = 0.4
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        d.inputs["Color"].default_value = (0.2, 0.5, 0.7, 1.0)
        g = nt.nodes.new("ShaderNodeBsdfGlossy")
        g.distribution = "GGX"
        g.inputs["Roughness"].default_value = 0.3
        nt.links.new(d.outputs[0], node.inputs[1])
        nt.links.new(g.outputs[0], node.inputs[2])
    else:
        raise ValueError(kind)
    nt.links.new(node.outputs[0], out.inputs["Surface"])
    return mat


def open_box(light_kind="AREA_SQUARE", albedo=0.5, camera_kind="PERSP", floor=None):
    """A 2 x 2 x 1.6 m box without a ceiling (floor at z = 0, walls red / green / white) and
    one light above the wall tops, shining down; the camera looks in through the open front
    and sees no light, except for AREA_IN_VIEW (a tilted square light inside the box, facing
    the camera, hidden from it as Blender's default) and AREA_IN_VIEW_SHOWN (the same, shown):
    lights block nothing, and camera visibility concerns the first edge only."""
    white = diffuse_material("white", (albedo,) * 3)
    red = diffuse_material("red", (0.6, 0.1, 0.1))
    green = diffuse_material("green", (0.1, 0.5, 0.1))
    h = 1.6
    quad("floor", [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], white)
    quad("back", [(-1, 1, 0), (1, 1, 0), (1, 1, h), (-1, 1, h)], white)
    quad("left", [(-1, -1, 0), (-1, 1, 0), (-1, 1, h), (-1, -1, h)], red)
    quad("right", [(1, 1, 0), (1, -1, 0), (1, -1, h), (1, 1, h)], green)
    # a block on the floor for shadows
    s = 0.3
    verts = [(x, y, z) for z in (0, 0.6) for y in (-s, s) for x in (-s, s)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh_object("block", [(x + 0.25, y + 0.1, z) for x, y, z in verts], faces, white)
    top = 2.4
    if light_kind == "AREA_SQUARE":
        light("AREA", (0, 0, top), 100.0, "key", shape="SQUARE", size=0.6)
    elif light_kind in ("AREA_IN_VIEW", "AREA_IN_VIEW_SHOWN"):
        # inside the box, left of the block, tilted to face the camera and the floor; the
        # floor and back wall behind it show through it when hidden (and through its back)
        key = light("AREA", (-0.4, 0.2, 0.9), 40.0, "key", rotation=(math.radians(-60), 0, math.radians(15)),
                    shape="SQUARE", size=0.5)
        if hasattr(key, "visible_camera"):
            key.visible_camera = light_kind.endswith("SHOWN")
    elif light_kind == "AREA_DISK":
        light("AREA", (0, 0, top), 100.0, "key", shape="DISK", size=0.7)
    elif light_kind == "POINT":
        light("POINT", (0, -0.2, 1.4), 60.0, "key", shadow_soft_size=0.0)
    elif light_kind == "SPOT":
        # tilted towards the back wall, so the cone's edge (and blend) crosses floor and walls
        light("SPOT", (0, -0.3, 1.5), 150.0, "key", rotation=(math.radians(-25), 0, 0), shadow_soft_size=0.0,
              spot_size=math.radians(70), spot_blend=0.3)
    elif light_kind == "SUN":
        # slanted, so the walls cast shadows on the floor; angle > 0: a soft-edged cone
        light("SUN", (0, 0, 5), 3.0, "key", rotation=(math.radians(-30), math.radians(15), 0), angle=math.radians(8))
    elif light_kind == "WORLD":
        _world_background((0.6, 0.7, 0.9), 1.5)
    elif light_kind in ("WORLD_IMAGE", "WORLD_IMAGE_MAPPED"):
        # an equirect sky with bright patches in distinct directions: the walls see them
        # differently, so a flipped or turned mapping shows in the blocks
        h, w = 16, 32
        px = np.full((h, w, 4), 0.2, np.float32)
        px[..., 3] = 1
        px[h // 2:h - 2, 14:18, :3] = (6.0, 1.0, 0.5)      # around +X (u = 0.5), above the horizon
        px[h - 4:, 6:10, :3] = (0.5, 1.0, 8.0)             # around +Y (u = 0.25), high (rows bottom-up)
        px[h // 2 + 1:h // 2 + 4, 22:26, :3] = (1.0, 5.0, 1.0)   # around -Y (u = 0.75), low
        # 4 x 4 texels per patch cell: Cycles filters bilinearly, the core looks up the nearest
        # texel; at this resolution they differ only along the patch edges
        px = np.kron(px, np.ones((4, 4, 1), np.float32))
        world, bg = _world_background((1.0, 1.0, 1.0), 1.0)
        env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
        env.image = image_from_pixels("sky_image", px)
        world.node_tree.links.new(env.outputs["Color"], bg.inputs["Color"])
        if light_kind == "WORLD_IMAGE_MAPPED":
            # Generated coordinates through a Mapping node turning the sky about Z and then
            # tilting it about X: a wrong angle sign or Euler order moves the patches
            coords = world.node_tree.nodes.new("ShaderNodeTexCoord")
            mapping = world.node_tree.nodes.new("ShaderNodeMapping")
            mapping.inputs["Rotation"].default_value = (math.radians(20), 0.0, math.radians(70))
            world.node_tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
            world.node_tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
        wc = getattr(world, "cycles", None)
        if wc is not None and hasattr(wc, "sample_map_resolution"):
            wc.sampling_method = "MANUAL"         # Cycles' importance map: sampling only, not the mean
            wc.sample_map_resolution = 128
    elif light_kind == "SPHERE":
        # Soft Falloff off: Cycles' true sphere, which the core models (Blender < 4 has none)
        key = light("POINT", (0.2, 0.0, 2.05), 60.0, "key", shadow_soft_size=0.15)
        if hasattr(key.data, "use_soft_falloff"):
            key.data.use_soft_falloff = False
    elif light_kind == "SPOT_SOFT":
        key = light("SPOT", (0, -0.3, 1.5), 150.0, "key", rotation=(math.radians(-25), 0, 0), shadow_soft_size=0.1,
                    spot_size=math.radians(70), spot_blend=0.3)
        if hasattr(key.data, "use_soft_falloff"):
            key.data.use_soft_falloff = False
    elif light_kind == "TEXTURED":
        # the floor carries a 6 x 6 float (linear) image texture on its UVs, bilinear-filtered
        # across the floor; the left wall an sRGB byte image of four flat quadrants (decoding and
        # orientation; byte textures are filtered only along the quadrant edges, because Cycles
        # filters the sRGB bytes and decodes after, the core decodes first); the back wall
        # vertex colours
        light("AREA", (0, 0, top), 100.0, "key", shape="SQUARE", size=0.6)
        rng = np.random.default_rng(1)
        px = np.concatenate([rng.random((6, 6, 3)), np.ones((6, 6, 1))], 2)
        px[0, :, :3] = (0.9, 0.1, 0.1)                     # bottom row red (v = 0: the front edge)
        # 256 texels a side: the filtering-order difference lives within a texel of the
        # quadrant edges and the wrapped border, 1 % of the wall (32 texels made it 6 %: the
        # wall's blocks came out ~2 % apart, z ~ 4 over 10 seeds, in Blender 3.4 and 5.0)
        quads = np.ones((256, 256, 4))
        quads[:128, :128, :3], quads[:128, 128:, :3] = (0.9, 0.9, 0.2), (0.2, 0.3, 0.9)
        quads[128:, :128, :3], quads[128:, 128:, :3] = (0.8, 0.2, 0.6), (0.1, 0.7, 0.3)
        unit_square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32).reshape(-1)
        for name, mat in (("floor", textured_material("paint", image_from_pixels("paint", px))),
                          ("left", textured_material("quadrants", image_from_pixels("quadrants", quads, False)))):
            obj = bpy.data.objects[name]
            obj.data.materials[0] = mat
            obj.data.uv_layers.new(name="UVMap").data.foreach_set("uv", unit_square)
        back = bpy.data.objects["back"]
        col = back.data.color_attributes.new("tint", "FLOAT_COLOR", "POINT")
        col.data.foreach_set("color", np.array([[0.9, 0.2, 0.1, 1], [0.1, 0.8, 0.2, 1], [0.2, 0.3, 0.9, 1],
                                                [0.9, 0.9, 0.9, 1]], np.float32).reshape(-1))
        back.data.materials[0] = vertex_color_material("tinted", "tint")
    elif light_kind == "EMISSION":
        quad("lamp", [(-0.3, -0.3, top), (-0.3, 0.3, top), (0.3, 0.3, top), (0.3, -0.3, top)],
             emission_material("lamp", (1.0, 0.9, 0.8), 12.0))
    else:
        raise ValueError(light_kind)
    if floor is not None:
        bpy.data.objects["floor"].data.materials[0] = surface_material(floor)
    # the lights stay out of view: Blender hides lights from the camera by default
    cam = camera((0, -2.6, 1.4), (0, 0.3, 0.2), lens=28)
    if camera_kind == "DOF":              # focused on the block's front, f/0.5 (28 mm radius): the walls blur
        cam.data.dof.use_dof = True
        cam.data.dof.aperture_fstop = 0.5
        cam.data.dof.focus_distance = 2.4
    elif camera_kind == "ORTHO":
        cam.data.type = "ORTHO"
        cam.data.ortho_scale = 2.6


def set_exr_output(scene, path):
    s = scene.render.image_settings
    if hasattr(s, "media_type"):              # Blender >= 5.0
        s.media_type = "MULTI_LAYER_IMAGE"
    else:
        s.file_format = "OPEN_EXR_MULTILAYER"
    s.color_depth = "32"
    scene.render.filepath = path
    scene.render.use_file_extension = False


def read_exr_layers(path):
    """Every channel of a (multi-part) EXR as {name: (H, W) float32}, top row first.
    Blender 5 writes one EXR part per pass, so all subimages are read."""
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    out = {}
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, "float")).reshape(spec.height, spec.width, -1)
            for i, name in enumerate(spec.channelnames):
                out[name] = px[:, :, i]
            sub += 1
    finally:
        inp.close()
    return out


def rgb(layers, view_layer, pass_name):
    return np.stack([layers[f"{view_layer}.{pass_name}.{c}"] for c in "RGB"], -1)


def render_to_exr(scene, name="render"):
    """bpy.ops.render.render(write_still=True) into a temporary multilayer EXR; its layers."""
    with tempfile.TemporaryDirectory(prefix="duality_") as folder:
        path = os.path.join(folder, name + ".exr")
        set_exr_output(scene, path)
        bpy.ops.render.render(write_still=True)
        return read_exr_layers(path)


def pixel_grid_scene(width, height, aspect_x=1.0, aspect_y=1.0, shift=(0.0, 0.0), fit="AUTO", seed_cells=7):
    """A camera at z = 10 looking down -Z at emissive cells laid out exactly on its pixel
    grid (a plane parallel to the film maps to pixels linearly), so the image is exact at
    any sample count: pixel (x, y) (top row first) shows the radiance of the cell under it.
    Returns the expected (H, W) radiance image (red channel), computed from Blender's
    camera model independently of the exporter."""
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y = width, height
    sc.render.pixel_aspect_x, sc.render.pixel_aspect_y = aspect_x, aspect_y
    cam = camera((0, 0, 10), (0, 0, 0), lens=50.0, sensor=36.0)
    cam.rotation_euler = (0, 0, 0)
    cam.data.sensor_fit = fit
    cam.data.sensor_height = 24.0
    cam.data.shift_x, cam.data.shift_y = shift
    # Blender's view plane at distance 10
    fx, fy = width * aspect_x, height * aspect_y
    horizontal = fit == "HORIZONTAL" or (fit == "AUTO" and fx >= fy)
    sensor = cam.data.sensor_width if fit != "VERTICAL" else cam.data.sensor_height
    extent_fit = 10 * sensor / cam.data.lens
    if horizontal:
        plane_w, plane_h = extent_fit, extent_fit * fy / fx
    else:
        plane_h, plane_w = extent_fit, extent_fit * fx / fy
    cx, cy = shift[0] * extent_fit, shift[1] * extent_fit
    pw, ph = plane_w / width, plane_h / height
    x0, y_top = cx - plane_w / 2, cy + plane_h / 2
    # cells: a pattern with no symmetry (catches flips, swaps and offsets)
    rng = np.random.default_rng(seed_cells)
    level = rng.integers(0, 4, size=(height, width))
    expected = np.zeros((height, width))
    verts, faces, mats = [], [], []
    strengths = [0.0, 1.0, 2.0, 4.0]
    materials = [None] + [emission_material(f"cell{k}", (1.0, 1.0, 1.0), strengths[k]) for k in (1, 2, 3)]
    for yy in range(height):
        for xx in range(width):
            k = level[yy, xx]
            if k == 0:
                continue
            expected[yy, xx] = strengths[k]
            xa, xb = x0 + xx * pw, x0 + (xx + 1) * pw
            ya, yb = y_top - (yy + 1) * ph, y_top - yy * ph
            base = len(verts)
            verts += [(xa, ya, 0), (xb, ya, 0), (xb, yb, 0), (xa, yb, 0)]
            faces.append((base, base + 1, base + 2, base + 3))
            mats.append(k - 1)
    me = bpy.data.meshes.new("cells")
    me.from_pydata(verts, [], faces)
    for m in materials[1:]:
        me.materials.append(m)
    me.polygons.foreach_set("material_index", np.array(mats, np.int32))
    me.update()
    link(bpy.data.objects.new("cells", me))
    sc.duality.max_length = 1          # only the camera seeing the emitters: no noise
    return expected


def sphere_mesh(name, radius=1.0, location=(0, 0, 0), material=None, smooth=True, segments=24, rings=12):
    bpy.ops.mesh.primitive_uv_sphere_add(radius=radius, location=location, segments=segments, ring_count=rings)
    obj = bpy.context.object
    obj.name = name
    if smooth:
        for p in obj.data.polygons:
            p.use_smooth = True
    if material is not None:
        obj.data.materials.append(material)
    return obj


def angle(deg):
    return math.radians(deg)
