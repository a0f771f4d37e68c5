"""Node graphs on Base Color render as in Cycles: procedural textures (Noise of every type,
Voronoi with every feature and metric, Checker, Gradient, White Noise, Wave, Magic, Brick), image textures with their interpolation and
extension modes, alpha and box projection, colour ramps, Mix blend modes, Math, Mapping, Hue/Saturation, Object Info,
Geometry's Backfacing, Wavelength, Vector Rotate, Float Curve, Map Range of vectors,
colour attributes, through the shader programs the add-on compiles them to; and graphs on
a BSDF's Roughness and Metallic, a tangent-space Normal Map, a Bump, a Mix Shader's factor,
the colour of one BSDF of a Mix Shader, and a PBR asset's maps (sRGB base colour, Non-Color roughness, metallic and normal maps)
(Principled, Glossy and Diffuse BSDFs under a sun near the mirror direction, where the
highlight follows them from point to point); and graphs on an emission's Color and
Strength (an Emission shader's image, a Principled's Checker colour and Noise strength) on
a plane seen from above, lighting a diffuse floor below it; and alpha (a Principled's
Alpha from an image's alpha channel, a Mix Shader of Transparent and Diffuse by a Checker)
on a sheet over a floor, seen through and casting its shadow.

The scene isolates the colour: square planes of Diffuse BSDF facing up under a uniform
white world of strength 1, seen straight down by an orthographic camera. Nothing else is
in view, so a pixel's value is the pixel's mean albedo (the plane sees the sky's upper
hemisphere: L = albedo E / pi = albedo), in Cycles and in Duality alike; direct light
only (Duality's paths of length 2, PT and BPT; Cycles with 0 bounces of each kind).

Both engines average the albedo over each pixel with a box filter, from their own random
positions: the pixel noise is the pattern's variation within a pixel, plus the sky's
sampling. Each engine renders two seeds; the variance of a pixel's mean is estimated from
the difference of the two, pooled over 8 x 8 blocks. Pass: every block mean agrees within
4.5 combined standard errors (about 1e-4 false alarms per block at 64 blocks) and the
image means within 1 %. A pattern of the wrong hash, offset, order or formula differs by
far more (a wrong noise octave moves block means by 10-50 standard errors)."""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

SIZE = 64
SPP = 32
SEEDS = (3, 4)
BLOCK = 8
Z_MAX = 4.5


def _scene():
    sc = S.empty_scene(SIZE, SIZE, SPP, "PT")
    S._world_background((1.0, 1.0, 1.0), 1.0)
    cam = S.camera((0, 0, 5), (0, 0, 0))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.0
    return sc


def _plane(name, material, x0=-1.0, x1=1.0, y0=-1.0, y1=1.0, z=0.0):
    """A plane facing up with UVs over [0, 1]^2 (Blender's quad, one face)."""
    obj = S.quad(name, [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)], material)
    me = obj.data
    uv = me.uv_layers.new(name="UVMap")
    for loop, (u, v) in zip(me.loops, [(0, 0), (1, 0), (1, 1), (0, 1)]):
        uv.data[loop.index].uv = (u, v)
    return obj


def _material(name, build):
    """Diffuse BSDF whose Color is build(node_tree, diffuse_node)'s output socket."""
    def tree(nt):
        bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
        nt.links.new(build(nt), bsdf.inputs["Color"])
        return bsdf.outputs[0]
    return S.node_material(name, tree)


def _mix(nt, mode, a, b, factor=0.5):
    """A Mix node (colour) of sockets or values a and b by a socket or value factor."""
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type, mix.blend_type = "RGBA", mode
    for name, x in (("Factor", factor), ("A", a), ("B", b)):
        if isinstance(x, (int, float, tuple)):
            mix.inputs[name].default_value = x
        else:
            nt.links.new(x, mix.inputs[name])
    return mix.outputs["Result"]


def _noise_ramp(nt):
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 4.0
    noise.inputs["Detail"].default_value = 3.5
    noise.inputs["Distortion"].default_value = 0.4
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    r = ramp.color_ramp
    r.interpolation = "EASE"
    r.elements[0].position, r.elements[0].color = 0.35, (0.05, 0.1, 0.6, 1)
    r.elements[1].position, r.elements[1].color = 0.65, (0.9, 0.7, 0.1, 1)
    mid = r.elements.new(0.5)
    mid.color = (0.8, 0.1, 0.1, 1)
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    return ramp.outputs["Color"]


def _object_noise(nt, **values):
    """A Noise Texture on Object coordinates with its inputs set to `values` (Detail=...)."""
    noise = nt.nodes.new("ShaderNodeTexNoise")
    for name, x in values.items():
        noise.inputs[name].default_value = x
    coords = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coords.outputs["Object"], noise.inputs["Vector"])
    return noise


def _noise_color(nt):
    noise = _object_noise(nt, Scale=2.5, Roughness=0.7)
    hsv = nt.nodes.new("ShaderNodeHueSaturation")
    hsv.inputs["Saturation"].default_value = 1.8
    hsv.inputs["Hue"].default_value = 0.3
    nt.links.new(noise.outputs["Color"], hsv.inputs["Color"])
    return hsv.outputs["Color"]


def _checker_gradient(nt):
    coords = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(30))
    mapping.inputs["Scale"].default_value = (1.5, 2.0, 1.0)
    mapping.inputs["Location"].default_value = (0.1, 0.2, 0.0)
    nt.links.new(coords.outputs["UV"], mapping.inputs["Vector"])
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 3.0
    checker.inputs["Color1"].default_value = (0.9, 0.8, 0.2, 1)
    checker.inputs["Color2"].default_value = (0.1, 0.3, 0.7, 1)
    nt.links.new(mapping.outputs["Vector"], checker.inputs["Vector"])
    grad = nt.nodes.new("ShaderNodeTexGradient")
    grad.gradient_type = "RADIAL"
    return _mix(nt, "OVERLAY", checker.outputs["Color"], grad.outputs["Color"], 0.8)


def _voronoi_math(nt):
    vor = nt.nodes.new("ShaderNodeTexVoronoi")
    vor.inputs["Scale"].default_value = 3.0
    dist = nt.nodes.new("ShaderNodeMath")
    dist.operation = "POWER"
    dist.inputs[1].default_value = 0.7
    nt.links.new(vor.outputs["Distance"], dist.inputs[0])
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.interpolation_type = "SMOOTHSTEP"
    rng.inputs["From Min"].default_value = 0.1
    rng.inputs["From Max"].default_value = 0.8
    nt.links.new(dist.outputs[0], rng.inputs["Value"])
    return _mix(nt, "MULTIPLY", vor.outputs["Color"], (0.4, 0.9, 0.6, 1), rng.outputs["Result"])


def _noise_types(nt):
    """The Noise Texture's four Musgrave types (Blender 4.1 on) as four tiles' colours: the
    ridged and hybrid multifractals, the hetero terrain and the multifractal, each with an
    offset and gain of its own, mapped into [0, 1]."""
    xyz = nt.nodes.new("ShaderNodeCombineXYZ")
    geometry = nt.nodes.new("ShaderNodeNewGeometry")
    types = (("RIDGED_MULTIFRACTAL", 0.9, 1.7, 0.3), ("HYBRID_MULTIFRACTAL", 0.4, 1.2, 0.5),
             ("HETERO_TERRAIN", 0.6, 1.0, 0.25))
    for i, (kind, offset, gain, scale) in enumerate(types):
        noise = nt.nodes.new("ShaderNodeTexNoise")
        noise.noise_type = kind
        for name, value in (("Scale", 3.0), ("Detail", 4.5), ("Roughness", 0.6), ("Lacunarity", 2.2),
                            ("Offset", offset), ("Gain", gain)):
            sock = noise.inputs.get(name)          # a type without the input: none in Blender 5
            if sock is not None:
                sock.default_value = value
        times = nt.nodes.new("ShaderNodeMath")
        times.operation, times.use_clamp = "MULTIPLY", True
        times.inputs[1].default_value = scale
        nt.links.new(geometry.outputs["Position"], noise.inputs["Vector"])
        nt.links.new(noise.outputs["Fac"], times.inputs[0])
        nt.links.new(times.outputs[0], xyz.inputs[i])
    multi = nt.nodes.new("ShaderNodeTexNoise")
    multi.noise_type = "MULTIFRACTAL"
    multi.inputs["Detail"].default_value, multi.inputs["Distortion"].default_value = 3.3, 0.3
    return _mix(nt, "MULTIPLY", xyz.outputs[0], (0.5, 0.5, 0.5, 1), multi.outputs["Fac"])


def _vector_rotate(nt):
    """Object coordinates turned about an axis through a centre, then back by an inverted
    Euler rotation and about Z, into a Checker: the squares show each turn."""
    coords = nt.nodes.new("ShaderNodeTexCoord")
    prev = coords.outputs["Object"]
    for kind, invert, values in (("AXIS_ANGLE", False, {"Axis": (1, 2, 3), "Angle": 0.7, "Center": (0.3, -0.2, 0)}),
                                 ("EULER_XYZ", True, {"Rotation": (0.2, -0.5, 0.9)}),
                                 ("Z_AXIS", True, {"Angle": 0.4})):
        rot = nt.nodes.new("ShaderNodeVectorRotate")
        rot.rotation_type, rot.invert = kind, invert
        for name, value in values.items():
            rot.inputs[name].default_value = value
        nt.links.new(prev, rot.inputs["Vector"])
        prev = rot.outputs["Vector"]
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 3.0
    nt.links.new(prev, checker.inputs["Vector"])
    return checker.outputs["Color"]


def _vector_map_range(nt):
    """Object coordinates through a stepped and then a smoothstep Map Range of vectors (each
    component its own ranges and steps), as the colour."""
    coords = nt.nodes.new("ShaderNodeTexCoord")
    prev = coords.outputs["Object"]
    for kind, values in (("STEPPED", {"From_Min_FLOAT3": (-1, -1, -1), "From_Max_FLOAT3": (1, 1, 1),
                                      "To_Min_FLOAT3": (0, 0, 0), "To_Max_FLOAT3": (1, 1, 1),
                                      "Steps_FLOAT3": (3, 4, 6)}),
                         ("SMOOTHSTEP", {"From_Min_FLOAT3": (0.1, 0.9, 0), "From_Max_FLOAT3": (0.9, 0.1, 1),
                                         "To_Min_FLOAT3": (0.1, 0.2, 0.8), "To_Max_FLOAT3": (0.9, 0.7, 0.2)})):
        rng = nt.nodes.new("ShaderNodeMapRange")
        rng.data_type, rng.interpolation_type = "FLOAT_VECTOR", kind
        for ident, value in values.items():
            next(sk for sk in rng.inputs if sk.identifier == ident).default_value = value
        nt.links.new(prev, next(sk for sk in rng.inputs if sk.identifier == "Vector"))
        prev = next(o for o in rng.outputs if o.identifier == "Vector")
    return prev


def _wavelength(nt):
    """The Wavelength node over 370-790 nm along x (both black ends and every step)."""
    coords = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["To Min"].default_value, rng.inputs["To Max"].default_value = 370.0, 790.0
    wave = nt.nodes.new("ShaderNodeWavelength")
    nt.links.new(coords.outputs["Generated"], sep.inputs[0])
    nt.links.new(sep.outputs[0], rng.inputs["Value"])
    nt.links.new(rng.outputs["Result"], wave.inputs[0])
    return wave.outputs[0]


def _voronoi(nt, feature, metric, **inputs):
    vor = nt.nodes.new("ShaderNodeTexVoronoi")
    vor.feature, vor.distance = feature, metric
    for name, value in {"Scale": 3.0, **inputs}.items():
        vor.inputs[name].default_value = value
    return vor


def _voronoi_features(nt):
    """Voronoi F2 (Manhattan), Distance to Edge and F1 (Minkowski 1.5) distances, scaled
    into [0, 1] (the core's colours are clamped there), as the colour's three channels."""
    xyz = nt.nodes.new("ShaderNodeCombineXYZ")
    for i, (feature, metric, inputs, scale) in enumerate(
            (("F2", "MANHATTAN", {}, 0.3), ("DISTANCE_TO_EDGE", "EUCLIDEAN", {}, 1.5),
             ("F1", "MINKOWSKI", {"Exponent": 1.5}, 0.8))):
        times = nt.nodes.new("ShaderNodeMath")
        times.operation, times.use_clamp = "MULTIPLY", True
        times.inputs[1].default_value = scale
        nt.links.new(_voronoi(nt, feature, metric, **inputs).outputs["Distance"], times.inputs[0])
        nt.links.new(times.outputs[0], xyz.inputs[i])
    return xyz.outputs[0]


def _voronoi_smooth(nt):
    """Voronoi Smooth F1 (Chebyshev, smoothness 0.6) colour darkened by the N-Sphere Radius."""
    smooth = _voronoi(nt, "SMOOTH_F1", "CHEBYCHEV", Smoothness=0.6, Randomness=0.8)
    radius = _voronoi(nt, "N_SPHERE_RADIUS", "EUCLIDEAN", Scale=4.0)
    return _mix(nt, "MULTIPLY", smooth.outputs["Color"], (0.3, 0.3, 0.3, 1), radius.outputs["Radius"])


def _white_noise_attribute(nt):
    white = nt.nodes.new("ShaderNodeTexWhiteNoise")
    snap = nt.nodes.new("ShaderNodeVectorMath")
    snap.operation = "SNAP"
    snap.inputs[1].default_value = (0.25, 0.25, 0.25)
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    nt.links.new(geo.outputs["Position"], snap.inputs[0])
    nt.links.new(snap.outputs["Vector"], white.inputs["Vector"])
    attr = nt.nodes.new("ShaderNodeVertexColor")
    attr.layer_name = "Col"
    return _mix(nt, "SCREEN", white.outputs["Color"], attr.outputs["Color"], 0.6)


def _object_random(nt):
    info = nt.nodes.new("ShaderNodeObjectInfo")
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.interpolation = "CONSTANT"
    ramp.color_ramp.elements[0].color = (0.8, 0.2, 0.1, 1)
    ramp.color_ramp.elements[1].color = (0.1, 0.5, 0.9, 1)
    ramp.color_ramp.elements[1].position = 0.3
    e = ramp.color_ramp.elements.new(0.6)
    e.color = (0.2, 0.9, 0.3, 1)
    nt.links.new(info.outputs["Random"], ramp.inputs["Fac"])
    return ramp.outputs["Color"]


def _image(nt):
    """A byte sRGB image with alpha (straight), Closest and Cubic filtering, Extend and
    Mirror: the Color output premultiplied (Alpha not used) in one, unassociated (Alpha
    drives a Mix) in the other."""
    rng = np.random.default_rng(5)
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = rng.random((8, 8, 3))
    px[..., 3] = np.where(rng.random((8, 8)) < 0.5, 1.0, 0.4)
    img = S.image_from_pixels("tile", px, float_buffer=False)
    coords = nt.nodes.new("ShaderNodeTexCoord")
    scale = nt.nodes.new("ShaderNodeVectorMath")
    scale.operation = "MULTIPLY_ADD"
    scale.inputs[1].default_value = (1.6, 1.6, 1.0)
    scale.inputs[2].default_value = (-0.3, -0.3, 0.0)
    nt.links.new(coords.outputs["UV"], scale.inputs[0])
    near = nt.nodes.new("ShaderNodeTexImage")
    near.image, near.interpolation, near.extension = img, "Closest", "EXTEND"
    cubic = nt.nodes.new("ShaderNodeTexImage")
    cubic.image, cubic.interpolation, cubic.extension = img, "Cubic", "MIRROR"
    for t in (near, cubic):
        nt.links.new(scale.outputs["Vector"], t.inputs["Vector"])
    return _mix(nt, "MIX", near.outputs["Color"], cubic.outputs["Color"], cubic.outputs["Alpha"])


def _brick(nt):
    """A Brick Texture (offset rows, squashed every third row, smoothed mortar, a bias) on
    Object coordinates."""
    coords = nt.nodes.new("ShaderNodeTexCoord")
    brick = nt.nodes.new("ShaderNodeTexBrick")
    brick.offset, brick.offset_frequency, brick.squash, brick.squash_frequency = 0.4, 2, 0.6, 3
    for name, value in (("Scale", 2.0), ("Mortar Size", 0.04), ("Mortar Smooth", 0.3), ("Bias", 0.2),
                        ("Brick Width", 0.6), ("Row Height", 0.3)):
        brick.inputs[name].default_value = value
    brick.inputs["Color1"].default_value = (0.8, 0.3, 0.2, 1)
    brick.inputs["Color2"].default_value = (0.5, 0.6, 0.2, 1)
    brick.inputs["Mortar"].default_value = (0.9, 0.9, 0.85, 1)
    nt.links.new(coords.outputs["Object"], brick.inputs["Vector"])
    return brick.outputs["Color"]


def _backfacing(nt):
    """Geometry > Backfacing choosing between two colours (two tiles: one seen from the
    front, one from the back)."""
    geometry = nt.nodes.new("ShaderNodeNewGeometry")
    return _mix(nt, "MIX", (0.8, 0.3, 0.1, 1), (0.1, 0.4, 0.8, 1), geometry.outputs["Backfacing"])


def _wave_magic(nt):
    wave = nt.nodes.new("ShaderNodeTexWave")
    wave.wave_type, wave.rings_direction, wave.wave_profile = "RINGS", "SPHERICAL", "SAW"
    wave.inputs["Scale"].default_value = 1.5
    wave.inputs["Distortion"].default_value = 2.0
    wave.inputs["Detail"].default_value = 1.5
    magic = nt.nodes.new("ShaderNodeTexMagic")
    magic.turbulence_depth = 3
    magic.inputs["Scale"].default_value = 2.0
    magic.inputs["Distortion"].default_value = 1.3
    return _mix(nt, "SOFT_LIGHT", magic.outputs["Color"], (0.9, 0.4, 0.1, 1), wave.outputs["Fac"])


def _box_image(nt):
    """An image projected from the object's box, blended across the faces, on a plane
    whose object-space normal is tilted towards x and y."""
    rng = np.random.default_rng(8)
    px = np.ones((6, 6, 4), np.float32)
    px[..., :3] = rng.random((6, 6, 3))
    img = S.image_from_pixels("box", px, float_buffer=True)
    coords = nt.nodes.new("ShaderNodeTexCoord")
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.projection, tex.projection_blend = img, "BOX", 0.4
    nt.links.new(coords.outputs["Object"], tex.inputs["Vector"])
    return tex.outputs["Color"]


def _curves(nt):
    """RGB Curves (combined and red curves bent, extrapolated) after a gradient."""
    grad = nt.nodes.new("ShaderNodeTexGradient")
    grad.gradient_type = "EASING"
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.1, 0.3, 0.6, 1)
    ramp.color_ramp.elements[1].color = (0.9, 0.8, 0.2, 1)
    nt.links.new(grad.outputs["Fac"], ramp.inputs["Fac"])
    curves = nt.nodes.new("ShaderNodeRGBCurve")
    m = curves.mapping
    m.curves[3].points.new(0.3, 0.6)
    m.curves[0].points.new(0.5, 0.2)
    m.curves[0].points[0].location = (0.05, 0.1)
    m.extend = "EXTRAPOLATED"
    m.update()
    curves.inputs["Fac"].default_value = 0.85
    nt.links.new(ramp.outputs["Color"], curves.inputs["Color"])
    return curves.outputs["Color"]


def _float_curve(nt):
    """A Float Curve (bent, extrapolated past its points, factor 0.9) on a gradient, as a
    colour ramp's factor."""
    grad = nt.nodes.new("ShaderNodeTexGradient")
    curve = nt.nodes.new("ShaderNodeFloatCurve")
    m = curve.mapping
    m.curves[0].points.new(0.4, 0.8)
    m.curves[0].points[0].location = (0.1, 0.2)
    m.curves[0].points[-1].location = (0.9, 0.5)
    m.extend = "EXTRAPOLATED"
    m.update()
    curve.inputs["Factor"].default_value = 0.9
    nt.links.new(grad.outputs["Fac"], curve.inputs["Value"])
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.1, 0.2, 0.7, 1)
    ramp.color_ramp.elements[1].color = (0.9, 0.6, 0.1, 1)
    nt.links.new(curve.outputs["Value"], ramp.inputs["Fac"])
    return ramp.outputs["Color"]


def _blackbody(nt):
    """Blackbody over 700 .. 13000 K along x (both clamped ends and every band), scaled."""
    coords = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(coords.outputs["Generated"], sep.inputs[0])
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["To Min"].default_value, rng.inputs["To Max"].default_value = 700.0, 13000.0
    nt.links.new(sep.outputs["X"], rng.inputs["Value"])
    bb = nt.nodes.new("ShaderNodeBlackbody")
    nt.links.new(rng.outputs["Result"], bb.inputs[0])
    scale = nt.nodes.new("ShaderNodeVectorMath")
    scale.operation = "SCALE"
    scale.inputs["Scale"].default_value = 0.15
    nt.links.new(bb.outputs[0], scale.inputs[0])
    return scale.outputs["Vector"]


def _principled_inputs(nt):
    """Principled (GGX) whose Roughness is Noise through Map Range and whose Metallic is a
    checker: shader output."""
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.distribution = "GGX"
    bsdf.inputs["Base Color"].default_value = (0.8, 0.35, 0.1, 1)
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 3.0
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["From Min"].default_value, rng.inputs["From Max"].default_value = 0.3, 0.7
    rng.inputs["To Min"].default_value, rng.inputs["To Max"].default_value = 0.08, 0.8
    nt.links.new(noise.outputs["Fac"], rng.inputs["Value"])
    nt.links.new(rng.outputs["Result"], bsdf.inputs["Roughness"])
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 2.0
    nt.links.new(checker.outputs["Fac"], bsdf.inputs["Metallic"])
    return bsdf.outputs[0]


def _glossy_roughness_map(nt):
    """Glossy (GGX) whose Roughness is a Non-Color image (Closest): shader output."""
    rng = np.random.default_rng(11)
    px = np.ones((6, 6, 4), np.float32)
    px[..., :3] = (0.05 + 0.85 * rng.random((6, 6)))[..., None]
    img = bpy.data.images.new("roughness", 6, 6, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"      # before the pixels: the change regenerates the image
    img.pixels.foreach_set(px.reshape(-1))
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = img, "Closest"
    bsdf = nt.nodes.new("ShaderNodeBsdfGlossy")
    bsdf.distribution = "GGX"
    bsdf.inputs["Color"].default_value = (0.9, 0.8, 0.6, 1)
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Roughness"])
    return bsdf.outputs[0]


def _normal_map(glossy):
    """A tangent-space Normal Map of a Non-Color image (Closest) of tilted normals on a
    Principled BSDF (GGX; strength 0.8, tilts up to 40 degrees) or, with one normal tilted
    60 degrees (its mirror direction of the view falls below the surface: Cycles turns the
    normal back towards the surface), on a Glossy BSDF: shader output."""
    def build(nt):
        rng = np.random.default_rng(12)
        tilt = rng.uniform(-0.6, 0.6, (4, 4, 2))
        if glossy:
            tilt[1, 2] = (1.7, 0.3)
        n = np.concatenate([tilt, np.ones((4, 4, 1))], 2)
        n /= np.linalg.norm(n, axis=2, keepdims=True)
        px = np.ones((4, 4, 4), np.float32)
        px[..., :3] = n * 0.5 + 0.5
        img = bpy.data.images.new("normals", 4, 4, alpha=True, float_buffer=True)
        img.colorspace_settings.name = "Non-Color"
        img.pixels.foreach_set(px.reshape(-1))
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image, tex.interpolation = img, "Closest"
        nmap = nt.nodes.new("ShaderNodeNormalMap")
        nmap.inputs["Strength"].default_value = 1.0 if glossy else 0.8
        nt.links.new(tex.outputs["Color"], nmap.inputs["Color"])
        bsdf = nt.nodes.new("ShaderNodeBsdfGlossy" if glossy else "ShaderNodeBsdfPrincipled")
        bsdf.distribution = "GGX"
        bsdf.inputs["Color" if glossy else "Base Color"].default_value = (0.7, 0.5, 0.3, 1)
        bsdf.inputs["Roughness"].default_value = 0.3
        nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
        return bsdf.outputs[0]
    return build


def _bump(nt):
    """A Principled BSDF (GGX) under a Bump (distance 0.3, strength 0.9) of smooth Noise on
    Object coordinates (Cycles differentiates the height over a tenth of the pixel's
    footprint, Duality over a millimetre: forward differences that agree where the
    height's slope changes little over 3 mm): shader output."""
    noise = _object_noise(nt, Scale=0.8, Detail=0.0)
    bump = nt.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = 0.9
    bump.inputs["Distance"].default_value = 0.3
    nt.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.distribution = "GGX"
    bsdf.inputs["Base Color"].default_value = (0.6, 0.6, 0.7, 1)
    bsdf.inputs["Roughness"].default_value = 0.45
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return bsdf.outputs[0]


def _data_image(name, values, size):
    """A Non-Color byte image (as PBR maps are saved) of `values` (size x size x 3)."""
    img = bpy.data.images.new(name, size, size, alpha=True, float_buffer=False)
    img.colorspace_settings.name = "Non-Color"      # before the pixels: the change regenerates the image
    px = np.ones((size, size, 4), np.float32)
    px[..., :3] = values
    img.pixels.foreach_set(px.reshape(-1))
    return img


def _pbr_asset(nt):
    """A PBR asset's material: a Principled BSDF (GGX, a coat of weight 0.5) reading an sRGB
    byte base-colour map, Non-Color roughness and metallic maps and a tangent-space normal
    map (on Normal and Coat Normal), all on the UV map (Linear filtering, as the asset's
    defaults): shader output."""
    rng = np.random.default_rng(21)
    base = S.image_from_pixels("base", np.concatenate([rng.random((8, 8, 3)), np.ones((8, 8, 1))], 2),
                               float_buffer=False)
    rough = _data_image("roughness", (0.15 + 0.7 * rng.random((8, 8)))[..., None], 8)
    metal = _data_image("metallic", (rng.random((8, 8)) < 0.4)[..., None].astype(np.float32), 8)
    tilt = np.concatenate([rng.uniform(-0.5, 0.5, (8, 8, 2)), np.ones((8, 8, 1))], 2)
    normals = _data_image("normal", tilt / np.linalg.norm(tilt, axis=2, keepdims=True) * 0.5 + 0.5, 8)
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.distribution = "GGX"
    if "Coat Weight" in bsdf.inputs:        # Blender 4's coat, over the normal-mapped layers
        bsdf.inputs["Coat Weight"].default_value = 0.5
        bsdf.inputs["Coat Roughness"].default_value = 0.3
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    for img, socket in ((base, bsdf.inputs["Base Color"]), (rough, bsdf.inputs["Roughness"]),
                        (metal, bsdf.inputs["Metallic"]), (normals, nmap.inputs["Color"])):
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = img
        nt.links.new(tex.outputs["Color"], socket)
    nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    if "Coat Normal" in bsdf.inputs:
        nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Coat Normal"])
    return bsdf.outputs[0]


def _mix_factor(nt):
    """A Mix Shader of a Diffuse and a Glossy (GGX) BSDF whose factor is Noise through a
    colour ramp's alpha: shader output."""
    diffuse, glossy = nt.nodes.new("ShaderNodeBsdfDiffuse"), nt.nodes.new("ShaderNodeBsdfGlossy")
    diffuse.inputs["Color"].default_value = (0.2, 0.5, 0.8, 1)
    glossy.distribution = "GGX"
    glossy.inputs["Color"].default_value = (0.9, 0.7, 0.4, 1)
    glossy.inputs["Roughness"].default_value = 0.25
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 2.5
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].position, ramp.color_ramp.elements[0].color = 0.35, (0, 0, 0, 0)
    ramp.color_ramp.elements[1].position, ramp.color_ramp.elements[1].color = 0.65, (1, 1, 1, 1)
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(ramp.outputs["Alpha"], mix.inputs[0])
    nt.links.new(diffuse.outputs[0], mix.inputs[1])
    nt.links.new(glossy.outputs[0], mix.inputs[2])
    return mix.outputs[0]


def _emission_image(nt):
    """An Emission shader whose Color is a byte sRGB image (Closest), Strength 3."""
    rng = np.random.default_rng(8)
    px = np.concatenate([rng.random((4, 4, 3)) ** 2, np.ones((4, 4, 1))], 2)
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = S.image_from_pixels("glow", px, float_buffer=False), "Closest"
    emit = nt.nodes.new("ShaderNodeEmission")
    emit.inputs["Strength"].default_value = 3.0
    nt.links.new(tex.outputs["Color"], emit.inputs["Color"])
    return emit.outputs[0]


def _principled_emission(nt):
    """A black Principled BSDF whose Emission Color is a Checker and whose Emission Strength
    is Noise through Map Range (0.5 .. 6)."""
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (0, 0, 0, 1)
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 3.0
    checker.inputs["Color1"].default_value = (1.0, 0.6, 0.2, 1)
    checker.inputs["Color2"].default_value = (0.3, 0.5, 1.0, 1)
    noise = _object_noise(nt, Scale=3.0)
    ranged = nt.nodes.new("ShaderNodeMapRange")
    ranged.inputs["To Min"].default_value, ranged.inputs["To Max"].default_value = 0.5, 6.0
    nt.links.new(noise.outputs["Fac"], ranged.inputs["Value"])
    nt.links.new(checker.outputs["Color"], bsdf.inputs.get("Emission Color") or bsdf.inputs["Emission"])
    nt.links.new(ranged.outputs["Result"], bsdf.inputs["Emission Strength"])
    return bsdf.outputs[0]


def _alpha_image(nt):
    """A Principled BSDF (GGX) whose Alpha is a byte image's alpha channel (Closest: a
    leaf-like cut-out of whole texels, half of them gone, a quarter half covered)."""
    rng = np.random.default_rng(12)
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = 0.3 + 0.6 * rng.random((8, 8, 3))
    px[..., 3] = rng.choice([0.0, 0.5, 1.0], (8, 8), p=[0.5, 0.25, 0.25])
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = S.image_from_pixels("leaf", px, float_buffer=False), "Closest"
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.distribution = "GGX"
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
    return bsdf.outputs[0]


def _alpha_mix_transparent(nt):
    """A Mix Shader of a Transparent BSDF and a Diffuse one whose factor is a Checker: a
    cut-out, the older assets' way."""
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 4.0
    checker.inputs["Color1"].default_value = (1, 1, 1, 1)
    checker.inputs["Color2"].default_value = (0.3, 0.3, 0.3, 1)
    mix = nt.nodes.new("ShaderNodeMixShader")
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (0.8, 0.4, 0.2, 1)
    nt.links.new(checker.outputs["Fac"], mix.inputs[0])
    nt.links.new(nt.nodes.new("ShaderNodeBsdfTransparent").outputs[0], mix.inputs[1])
    nt.links.new(diffuse.outputs[0], mix.inputs[2])
    return mix.outputs[0]


def _mix_textured_side(nt):
    """A Mix Shader (factor 0.4) of a Diffuse BSDF coloured by a Noise and Color Ramp and a
    plain Glossy (GGX) one: the graph colours its own side only."""
    diffuse, glossy = nt.nodes.new("ShaderNodeBsdfDiffuse"), nt.nodes.new("ShaderNodeBsdfGlossy")
    nt.links.new(_noise_ramp(nt), diffuse.inputs["Color"])
    glossy.distribution = "GGX"
    glossy.inputs["Color"].default_value = (0.9, 0.8, 0.5, 1)
    glossy.inputs["Roughness"].default_value = 0.3
    mix = nt.nodes.new("ShaderNodeMixShader")
    mix.inputs[0].default_value = 0.4
    nt.links.new(diffuse.outputs[0], mix.inputs[1])
    nt.links.new(glossy.outputs[0], mix.inputs[2])
    return mix.outputs[0]


# alpha graphs: a sheet of each at mid height over a diffuse floor under the sun and the
# world: the camera sees the floor through it, and the sun casts the cut-out's shadow
ALPHA_GRAPHS = {"alpha_principled_image": _alpha_image, "alpha_mix_transparent": _alpha_mix_transparent}

# emission graphs: a plane of each, seen from above, over a diffuse floor it lights from
# below (the camera sees its radiance, the floor what next-event estimation and light
# paths find on it)
EMISSION_GRAPHS = {"emission_image": _emission_image, "principled_emission": _principled_emission}

# graphs on a BSDF's scalar inputs and its normal, under a sun near the mirror direction:
# the highlight's strength and colour follow roughness, metallic and the normal point by point
INPUT_GRAPHS = {"principled_roughness_metallic": _principled_inputs, "glossy_roughness_image": _glossy_roughness_map,
                "normal_map_tangent": _normal_map(False), "normal_map_steep_glossy": _normal_map(True),
                "mix_shader_factor": _mix_factor, "mix_textured_side": _mix_textured_side, "normal_bump_noise": _bump, "normal_pbr_asset": _pbr_asset}

GRAPHS = {"brick": _brick, "geometry_backfacing": _backfacing, "blackbody": _blackbody, "rgb_curves": _curves, "wave_magic": _wave_magic, "box_projection": _box_image, "noise_ramp": _noise_ramp, "noise_color_hsv": _noise_color, "checker_mapping_gradient": _checker_gradient,
          "voronoi_math_map_range": _voronoi_math, "voronoi_features": _voronoi_features,
          "voronoi_smooth_radius": _voronoi_smooth, "noise_types": _noise_types, "wavelength": _wavelength,
          "vector_rotate": _vector_rotate, "float_curve": _float_curve,
          "vector_map_range": _vector_map_range, "white_noise_colour_attribute": _white_noise_attribute,
          "object_random_ramp": _object_random, "image_modes_alpha": _image}


def _build(name):
    if name == "noise_types" and bpy.app.version < (4, 1, 0):
        pytest.skip("the Noise Texture's types came with Blender 4.1 (the Musgrave Texture before)")
    if name == "wavelength" and bpy.app.version < (4, 0, 0):
        pytest.skip("Blender 3.x's colour configuration defines XYZ otherwise (the core's is D65 to Rec. 709)")
    sc = _scene()
    if name in EMISSION_GRAPHS:
        next(n for n in sc.world.node_tree.nodes if n.type == "BACKGROUND").inputs["Strength"].default_value = 0.0
        floor = S.node_material("floor", lambda nt: nt.nodes.new("ShaderNodeBsdfDiffuse").outputs[0])
        _plane("floor", floor)
        _plane("glow", S.node_material(name, EMISSION_GRAPHS[name]), -0.6, 0.5, -0.5, 0.6, 0.6)
        return sc
    if name in ALPHA_GRAPHS:
        next(n for n in sc.world.node_tree.nodes if n.type == "BACKGROUND").inputs["Strength"].default_value = 0.3
        S.light("SUN", (0, 0, 3), 3.0, rotation=(S.angle(20), S.angle(10), 0))
        floor = S.node_material("floor", lambda nt: nt.nodes.new("ShaderNodeBsdfDiffuse").outputs[0])
        _plane("floor", floor)
        _plane("sheet", S.node_material(name, ALPHA_GRAPHS[name]), -0.8, 0.8, -0.8, 0.8, 0.4)
        return sc
    if name in INPUT_GRAPHS:
        # under a normal map only the sun: Cycles softens diffuse shading from grazing light
        # there (its bump shadowing term), which Duality does not model yet
        world = 0.0 if name.startswith("normal_") else 0.3
        next(n for n in sc.world.node_tree.nodes if n.type == "BACKGROUND").inputs["Strength"].default_value = world
        S.light("SUN", (0, 0, 3), 3.0, rotation=(S.angle(8), S.angle(5), 0))
        obj = _plane("plane", S.node_material(name, INPUT_GRAPHS[name]))
        obj.rotation_euler = (0, 0, 0.3)         # the tangents turn with the object
        obj.scale = (1.45, 1.3, 1.0)           # unequal: normals transform unlike tangents; covers the view
        return sc
    mat = _material(name, GRAPHS[name])
    if name == "object_random_ramp":        # four objects: four Random values
        for i, (x, y) in enumerate([(-1, -1), (0, -1), (-1, 0), (0, 0)]):
            _plane(f"tile_{i}", mat, x, x + 1, y, y + 1)
        return sc
    if name == "geometry_backfacing":       # the right tile wound the other way: seen from its back
        _plane("front", mat, -1, 0, -1, 1)
        S.quad("back", [(0, -1, 0), (0, 1, 0), (1, 1, 0), (1, -1, 0)], mat)
        return sc
    if name == "box_projection":      # tilted in object space: the normal (1, 0.2, 1.1) blends the X and Z faces
        z = lambda x, y: (x + 0.2 * y) / 1.1
        obj = S.quad("plane", [(-1, -1, -z(-1, -1)), (1, -1, -z(1, -1)), (1, 1, -z(1, 1)), (-1, 1, -z(-1, 1))], mat)
        return sc
    obj = _plane("plane", mat)
    obj.rotation_euler = (0, 0, 0.2) if name == "noise_color_hsv" else (0, 0, 0)   # object space differs from world
    if name == "white_noise_colour_attribute":
        col = obj.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
        for i, c in enumerate([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0)]):
            col.data[i].color = (*c, 1.0)
    return sc


def _render(sc, engine, seed, integrator="PT"):
    if engine == "CYCLES":
        sc.render.engine = "CYCLES"
        c = sc.cycles
        c.device, c.samples, c.seed, c.use_animated_seed = "CPU", SPP, seed, False
        c.use_adaptive_sampling = c.use_denoising = False
        for k in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces"):
            setattr(c, k, 0)        # direct light only (Duality's paths of length 2)
        c.pixel_filter_type = "BOX"
        sc.render.threads_mode, sc.render.threads = "FIXED", 2
    else:
        sc.render.engine = "DUALITY"
        d = sc.duality
        d.integrator, d.samples, d.max_length, d.seed = integrator, SPP, 2, seed
        d.technique_passes = False
    return S.rgb(S.render_to_exr(sc, f"{engine}_{seed}"), "ViewLayer", "Combined").astype(np.float64)


def _blocks(x):
    b = SIZE // BLOCK
    return x.reshape(b, BLOCK, b, BLOCK, 3).mean((1, 3))


def _mean_and_variance(a, b):
    """Block means of the mean of two renders and their variances, from the renders' difference."""
    pix_var = (a - b) ** 2 / 4.0            # variance of the two-render mean, per pixel
    return _blocks((a + b) / 2), _blocks(pix_var) / BLOCK ** 2


@pytest.mark.parametrize("graph, integrator", [(g, "PT") for g in sorted(GRAPHS) + sorted(INPUT_GRAPHS)
                                                + sorted(EMISSION_GRAPHS) + sorted(ALPHA_GRAPHS)]
                         + [("noise_ramp", "BPT"), ("image_modes_alpha", "BPT"), ("emission_image", "BPT"),
                            ("principled_emission", "BPT"), ("alpha_principled_image", "BPT"),
                            ("alpha_mix_transparent", "BPT"),
                            ("principled_roughness_metallic", "BPT"), ("normal_map_tangent", "BPT"),
                            ("mix_shader_factor", "BPT"), ("normal_pbr_asset", "BPT")])
def test_node_graph_colours_match_cycles(duality, graph, integrator):
    """PT for every graph; BPT for six, whose light paths (from the world and the sun)
    shade the planes with the same programs."""
    sc = _build(graph)
    d = [_render(sc, "DUALITY", s, integrator) for s in SEEDS]
    c = [_render(sc, "CYCLES", s) for s in SEEDS]
    md, vd = _mean_and_variance(*d)
    mc, vc = _mean_and_variance(*c)
    # a floor on the variance: blocks of a flat colour have none in either engine
    z = (md - mc) / np.sqrt(vd + vc + (2e-4 * (md + mc)) ** 2 + 1e-12)
    worst = np.unravel_index(np.argmax(np.abs(z)), z.shape)
    assert np.abs(z).max() < Z_MAX, (f"{graph}: block {worst[:2]} channel {worst[2]}: Duality {md[worst]:.4f}, "
                                     f"Cycles {mc[worst]:.4f} (z = {z[worst]:.1f})")
    dm, cm = np.mean(d), np.mean(c)
    assert abs(dm - cm) < 0.01 * cm, (graph, dm, cm)
