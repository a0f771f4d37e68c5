"""Builds the committed blend_scenes/*.blend files.

Run with Debian's Blender 3.4 so the files open in Blender 3.4 *and* 5.0 (a file saved by
Blender 5.0 uses a format 3.4 cannot read; 5.0 opens 3.4 files):

    blender -b --factory-startup --python blend_scenes/build.py -- --output blend_scenes/

It also runs in the bpy 5.0 module (`.venv/bin/python blend_scenes/build.py --output DIR`),
which the tests use to check the script itself. Only bpy API present in 3.4 and 5.0 is
used; where the two differ there is a feature check (never a version check).

Each file renders with Duality (`scene.render.engine = 'DUALITY'`) and stores its
`scene.duality` settings. The add-on is registered from this source checkout (`addon/` is a
package of the repository) before the scenes are built; registration needs neither numpy
nor embreex, so Debian's Blender on the system Python can do it. If registration fails
anyway, the settings are stored as the raw ID properties the property group reads
(enums as their item index), so the files are the same either way.

Scene data is given in Blender units (metres, watts, Z up). The scenes from
core/canonical.py and the light-transport doc (section 8) are y-up; `yup()` maps them with a
+90 degree rotation about X: (x, y, z) -> (x, -z, y), a proper rotation, so the images keep
their handedness. Light powers follow Cycles >= 4.0 units (doc, section 6): area light
radiance L = P / (pi A) -- Blender 3.4's Cycles renders the same file's area light at
pi/4 of that radiance (L = P / (4 A)); Duality follows the running Blender's rule too.
"""
from __future__ import annotations

import math
import os
import sys

import bpy
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)

# scene.duality defaults for every file (per-scene overrides in SCENES below)
DEFAULT_SETTINGS = dict(integrator="BPT", samples=64, max_length=8, rr_start=3, mis="BALANCE", seed=0,
                        time_limit=0.0, threads=0, technique_passes=True, technique_max_length=4,
                        technique_unweighted=False)
ENUM_ITEMS = {"integrator": ("PT", "LT", "BPT"), "mis": ("BALANCE", "POWER", "UNIFORM")}


# ----------------------------------------------------------------------------- helpers

def yup(p, scale=1.0):
    """A y-up point (the core's canonical scenes, the literature) in Blender's Z-up frame."""
    x, y, z = p
    return (x * scale, -z * scale, y * scale)


def register_addon() -> bool:
    """Register Duality from this checkout unless it already is (an installed add-on)."""
    if hasattr(bpy.types.Scene, "duality") and "DUALITY" in _engines():
        return True
    if REPO not in sys.path:
        sys.path.insert(0, REPO)
    try:
        import addon
        addon.register()
    except Exception as exc:              # pragma: no cover - depends on the Blender at hand
        print(f"build.py: could not register the Duality add-on ({type(exc).__name__}: {exc}); "
              f"storing its settings as raw ID properties")
        return False
    return hasattr(bpy.types.Scene, "duality")


def _engines():
    return {getattr(cls, "bl_idname", None) for cls in bpy.types.RenderEngine.__subclasses__()}


def new_scene(name, width, height, settings):
    """Empty the file and set up render, colour management, world and Duality settings."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.name = name
    r = sc.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.use_border = False
    try:
        sc.view_settings.view_transform = "Standard"     # plain sRGB (Filmic / AgX tone-map)
        sc.view_settings.look = "None"
    except TypeError:                                    # pragma: no cover
        pass
    sc.view_settings.exposure, sc.view_settings.gamma = 0.0, 1.0
    world = bpy.data.worlds.new("Black")
    world.color = (0.0, 0.0, 0.0)
    if world.node_tree is not None:                      # Blender 5 worlds always have nodes
        for node in world.node_tree.nodes:
            if node.type == "BACKGROUND":
                node.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
                node.inputs["Strength"].default_value = 0.0
    sc.world = world
    if hasattr(sc, "cycles"):                            # so Cycles renders a comparable image
        sc.cycles.samples = 256
        sc.cycles.use_denoising = False
    values = dict(DEFAULT_SETTINGS, **settings)
    try:
        sc.render.engine = "DUALITY"
    except TypeError:                                    # the add-on is not registered
        pass
    if hasattr(sc, "duality"):
        for k, v in values.items():
            setattr(sc.duality, k, v)
    else:
        # the property group stores its values as the ID property group "duality"
        sc["duality"] = {k: (ENUM_ITEMS[k].index(v) if k in ENUM_ITEMS else v) for k, v in values.items()}
    return sc


def link(obj):
    bpy.context.scene.collection.objects.link(obj)
    return obj


def node_material(name, kind, color=(0.8, 0.8, 0.8), **inputs):
    """A material whose output is one BSDF / Emission node ('ShaderNodeBsdfDiffuse', ...)."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:                            # Blender < 5 creates materials without nodes
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    node = nt.nodes.new(kind)
    node.location = (-250, 0)
    if "Color" in node.inputs:
        node.inputs["Color"].default_value = (*color, 1.0)
    distribution = inputs.pop("distribution", None)
    if distribution is not None and hasattr(node, "distribution"):
        allowed = {item.identifier for item in node.bl_rna.properties["distribution"].enum_items}
        if distribution in allowed:
            node.distribution = distribution
    for k, v in inputs.items():
        node.inputs[k].default_value = v
    nt.links.new(node.outputs[0], out.inputs["Surface"])
    mat.diffuse_color = (*color, 1.0)                    # viewport colour
    return mat


def diffuse(name, color):
    return node_material(name, "ShaderNodeBsdfDiffuse", color, Roughness=0.0)


def glossy(name, roughness, color=(0.8, 0.8, 0.8)):
    # GGX: Cycles' alpha = roughness^2 (doc, section 6)
    return node_material(name, "ShaderNodeBsdfGlossy", color, distribution="GGX", Roughness=roughness)


def glass(name, ior=1.5, color=(1.0, 1.0, 1.0)):
    # roughness 0: smooth glass in every version (3.4's SHARP distribution is gone in 4.0)
    return node_material(name, "ShaderNodeBsdfGlass", color, distribution="GGX", Roughness=0.0, IOR=ior)


def mesh_object(name, verts, faces, material=None, smooth=False):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    if smooth:
        for p in me.polygons:
            p.use_smooth = True
    if material is not None:
        me.materials.append(material)
    return link(bpy.data.objects.new(name, me))


def quads_object(name, quads, material=None):
    verts, faces = [], []
    for q in quads:
        faces.append(tuple(range(len(verts), len(verts) + 4)))
        verts += list(q)
    return mesh_object(name, verts, faces, material)


def box(name, lo, hi, material=None):
    """An axis-aligned box (Blender coordinates), faces wound outwards."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
    f = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return mesh_object(name, v, f, material)


def uv_sphere(name, center, radius, material=None, segments=64, rings=32):
    """A smooth-shaded UV sphere built from data (no operators, no context needed)."""
    cx, cy, cz = center
    verts = [(cx, cy, cz + radius)]
    for i in range(1, rings):
        th = math.pi * i / rings
        for j in range(segments):
            ph = 2 * math.pi * j / segments
            verts.append((cx + radius * math.sin(th) * math.cos(ph), cy + radius * math.sin(th) * math.sin(ph),
                          cz + radius * math.cos(th)))
    verts.append((cx, cy, cz - radius))
    south = len(verts) - 1

    def ring(i, j):
        return 1 + (i - 1) * segments + j % segments

    faces = [(0, ring(1, j), ring(1, j + 1)) for j in range(segments)]
    for i in range(1, rings - 1):
        faces += [(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)) for j in range(segments)]
    faces += [(ring(rings - 1, j + 1), ring(rings - 1, j), south) for j in range(segments)]
    return mesh_object(name, verts, faces, material, smooth=True)


def tube(name, center, radius, z0, z1, material=None, segments=48):
    """An open cylinder (no caps) around the vertical axis through `center` (x, y)."""
    cx, cy = center
    verts = []
    for z in (z0, z1):
        verts += [(cx + radius * math.cos(2 * math.pi * j / segments), cy + radius * math.sin(2 * math.pi * j / segments), z)
                  for j in range(segments)]
    faces = [(j, (j + 1) % segments, segments + (j + 1) % segments, segments + j) for j in range(segments)]
    return mesh_object(name, verts, faces, material, smooth=True)


def camera(location, look_at, fov_deg=None, lens=None, sensor=36.0, up="Y", name="Camera"):
    """A perspective camera; fov_deg spans the sensor width (sensor fit AUTO: the larger
    image side)."""
    cam = bpy.data.cameras.new(name)
    cam.sensor_fit, cam.sensor_width = "AUTO", sensor
    cam.lens = lens if lens is not None else 0.5 * sensor / math.tan(math.radians(fov_deg) / 2)
    cam.clip_start, cam.clip_end = 0.01, 1000.0
    obj = link(bpy.data.objects.new(name, cam))
    obj.location = location
    obj.rotation_euler = (Vector(look_at) - Vector(location)).to_track_quat("-Z", up).to_euler()
    bpy.context.scene.camera = obj
    return obj


def light(kind, name, location, energy, color=(1.0, 1.0, 1.0), rotation=(0.0, 0.0, 0.0), visible_camera=None,
          **settings):
    data = bpy.data.lights.new(name, kind)
    data.energy, data.color = energy, color
    for k, v in settings.items():
        setattr(data, k, v)
    obj = link(bpy.data.objects.new(name, data))
    obj.location, obj.rotation_euler = location, rotation
    if visible_camera is not None and hasattr(obj, "visible_camera"):
        obj.visible_camera = visible_camera     # Blender hides lights from the camera by default
    return obj


# ----------------------------------------------------------------------------- scenes

WHITE, RED, GREEN = (0.73, 0.73, 0.73), (0.63, 0.065, 0.05), (0.14, 0.45, 0.091)


def cornell_box():
    """The Cornell box: official measured geometry (mm, y up) in metres, Z up; camera
    (278, 273, -800) looking along +z with a 39.3 degree field of view; the light quad
    (130 x 105 mm at y = 548.8) emitting down with radiance (17, 12, 4) as in
    core.canonical.cornell_box: P = pi A L (Cycles >= 4.0 area units)."""
    new_scene("cornell_box", 256, 256, dict(samples=64, max_length=8, technique_max_length=4))
    mm = 0.001
    def q(*pts):
        return [yup(p, mm) for p in pts]
    white, red, green = diffuse("white", WHITE), diffuse("red", RED), diffuse("green", GREEN)
    quads_object("floor", [q([552.8, 0, 0], [0, 0, 0], [0, 0, 559.2], [549.6, 0, 559.2])], white)
    quads_object("ceiling", [q([556, 548.8, 0], [556, 548.8, 559.2], [0, 548.8, 559.2], [0, 548.8, 0])], white)
    quads_object("back_wall", [q([549.6, 0, 559.2], [0, 0, 559.2], [0, 548.8, 559.2], [556, 548.8, 559.2])], white)
    quads_object("green_wall", [q([0, 0, 559.2], [0, 0, 0], [0, 548.8, 0], [0, 548.8, 559.2])], green)
    quads_object("red_wall", [q([552.8, 0, 0], [549.6, 0, 559.2], [556, 548.8, 559.2], [556, 548.8, 0])], red)
    quads_object("short_block", [
        q([130, 165, 65], [82, 165, 225], [240, 165, 272], [290, 165, 114]),
        q([290, 0, 114], [290, 165, 114], [240, 165, 272], [240, 0, 272]),
        q([130, 0, 65], [130, 165, 65], [290, 165, 114], [290, 0, 114]),
        q([82, 0, 225], [82, 165, 225], [130, 165, 65], [130, 0, 65]),
        q([240, 0, 272], [240, 165, 272], [82, 165, 225], [82, 0, 225])], white)
    quads_object("tall_block", [
        q([423, 330, 247], [265, 330, 296], [314, 330, 456], [472, 330, 406]),
        q([423, 0, 247], [423, 330, 247], [472, 330, 406], [472, 0, 406]),
        q([472, 0, 406], [472, 330, 406], [314, 330, 456], [314, 0, 456]),
        q([314, 0, 456], [314, 330, 456], [265, 330, 296], [265, 0, 296]),
        q([265, 0, 296], [265, 330, 296], [423, 330, 247], [423, 0, 247])], white)
    # light: x 213-343, z 227-332 (mm), 0.1 mm below the ceiling, emitting along -Z (down)
    radiance = (17.0, 12.0, 4.0)
    w, d = 0.130, 0.105
    power = math.pi * w * d * radiance[0]
    light("AREA", "light", yup((278, 548.7, 279.5), mm), power,
          color=tuple(c / radiance[0] for c in radiance), shape="RECTANGLE", size=w, size_y=d,
          visible_camera=True)
    camera(yup((278, 273, -800), mm), yup((278, 273, 0), mm), fov_deg=39.3)


def _caustic_objects():
    """The lecture's figure 1 (core.canonical.glass_caustic): an 8 x 8 m diffuse floor, a
    glass sphere (IOR 1.5) of radius 1 resting on it, a point light of radius 0 four metres
    up with intensity 60 W/sr (P = 4 pi I)."""
    quads_object("floor", [[(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)]], diffuse("floor", (0.8, 0.8, 0.8)))
    uv_sphere("glass_sphere", (0, 0, 1), 1.0, glass("glass", 1.5))
    light("POINT", "lamp", (0, 0, 4), 4 * math.pi * 60.0, shadow_soft_size=0.0)


def glass_caustic():
    new_scene("glass_caustic", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    _caustic_objects()
    camera(yup((0, 3.2, 7.0)), yup((0, 0.6, 0)), fov_deg=45.0)


def dof_caustic():
    """glass_caustic seen through a thin lens: focused on the sphere's front, f/0.1
    (aperture radius lens / (2 fstop) = 0.22 m: a strong blur off the focus plane, and a
    lens big enough for light paths to hit it often: technique t = 0)."""
    new_scene("dof_caustic", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    _caustic_objects()
    cam = camera(yup((0, 3.2, 7.0)), yup((0, 0.6, 0)), fov_deg=45.0)
    dof = cam.data.dof
    dof.use_dof = True
    dof.focus_distance = (Vector(cam.location) - Vector((0, 0, 1))).length - 1.0
    dof.aperture_fstop = 0.1


def veach_mis():
    """Veach's MIS scene (thesis fig. 9.2; doc section 8): four glossy plates (GGX,
    Blender roughness 0.05, 0.1, 0.2, 0.4 from the back plate to the front one) and four
    sphere lights (point lights of radius 0.0333, 0.1, 0.3, 0.9 at x = -3.75, -1.25, 1.25,
    3.75) of equal power, camera (0, 2, 15) looking at (0, -2, 2.5), horizontal fov 41
    degrees, 3:2. Each plate is tilted so it mirrors the line of lights into the camera; a
    dark diffuse floor and back wall catch the rest."""
    new_scene("veach_mis", 384, 256, dict(samples=64, max_length=4, mis="POWER", technique_max_length=2))
    cam_p = Vector((0.0, 2.0, 15.0))
    light_line = Vector((0.0, 0.0, 0.0))
    colors = [(1.0, 1.0, 1.0)] * 4          # white: equal power in every channel
    for i, (x, r, col) in enumerate(zip((-3.75, -1.25, 1.25, 3.75), (0.0333, 0.1, 0.3, 0.9), colors)):
        light("POINT", f"light_{i + 1}_r{r:g}", yup((x, 0.0, 0.0)), 100.0, color=col, shadow_soft_size=r,
              visible_camera=True)
    # plates: 8 x 1 m, centres from the back (sharpest) to the front (roughest) as in the
    # pbrt / Mitsuba versions of the scene (all four within the camera's 28-degree vertical view)
    centres = [Vector((0.0, -2.39513, -0.13512)), Vector((0.0, -3.06341, 0.92313)),
               Vector((0.0, -3.58237, 2.22305)), Vector((0.0, -3.90842, 3.57446))]
    for i, (c, rough) in enumerate(zip(centres, (0.05, 0.1, 0.2, 0.4))):
        n = ((cam_p - c).normalized() + (light_line - c).normalized()).normalized()
        tx = Vector((1.0, 0.0, 0.0))
        tz = tx.cross(n).normalized()
        half_w, half_d = 4.0, 0.5
        corners = [c - tx * half_w - tz * half_d, c + tx * half_w - tz * half_d,
                   c + tx * half_w + tz * half_d, c - tx * half_w + tz * half_d]
        # the face's normal (Blender: counter-clockwise) must point along n
        if (corners[1] - corners[0]).cross(corners[2] - corners[0]).dot(n) < 0:
            corners.reverse()
        quads_object(f"plate_{i + 1}_rough{rough:g}", [[yup(p) for p in corners]],
                     glossy(f"plate_{i + 1}", rough, (0.7, 0.7, 0.7)))
    dark = diffuse("backdrop", (0.1, 0.1, 0.1))
    quads_object("floor", [[yup(p) for p in [(-12, -4, -6), (-12, -4, 20), (12, -4, 20), (12, -4, -6)]]], dark)
    quads_object("back_wall", [[yup(p) for p in [(-12, -4, -6), (12, -4, -6), (12, 10, -6), (-12, 10, -6)]]], dark)
    camera(yup(cam_p), yup((0.0, -2.0, 2.5)), fov_deg=41.0, up="Y")


def lamp_room():
    """Veach's bidirectional test (thesis fig. 10.4 in spirit): a closed 6 x 5 x 3 m room
    lit only by a small sphere light inside an opaque open-ended lamp shade over a table
    with a glass sphere on it. The light leaves the shade only as two cones (onto the
    ceiling and onto the table and the glass); everything else the camera sees is lit
    indirectly, and the table's caustic only through the glass."""
    new_scene("lamp_room", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    wall, floor = diffuse("wall", (0.75, 0.72, 0.68)), diffuse("floor", (0.45, 0.35, 0.25))
    X, Y, Z = 3.0, 2.5, 3.0
    quads_object("floor", [[(-X, -Y, 0), (X, -Y, 0), (X, Y, 0), (-X, Y, 0)]], floor)
    quads_object("walls", [
        [(-X, -Y, Z), (-X, Y, Z), (X, Y, Z), (X, -Y, Z)],                 # ceiling
        [(-X, Y, 0), (X, Y, 0), (X, Y, Z), (-X, Y, Z)],                   # back
        [(-X, -Y, 0), (-X, -Y, Z), (X, -Y, Z), (X, -Y, 0)],               # front (behind the camera)
        [(-X, -Y, 0), (-X, Y, 0), (-X, Y, Z), (-X, -Y, Z)],               # left
        [(X, -Y, 0), (X, -Y, Z), (X, Y, Z), (X, Y, 0)]], wall)            # right
    table = diffuse("table", (0.6, 0.6, 0.6))
    box("table_top", (0.9, 0.6, 0.72), (2.7, 2.3, 0.78), table)
    for i, (x, y) in enumerate(((1.0, 0.7), (2.6, 0.7), (1.0, 2.2), (2.6, 2.2))):
        box(f"table_leg_{i + 1}", (x - 0.04, y - 0.04, 0.0), (x + 0.04, y + 0.04, 0.72), table)
    uv_sphere("glass_sphere", (1.45, 1.15, 0.78 + 0.22), 0.22, glass("glass", 1.5), segments=48, rings=24)
    lamp = (1.9, 1.6, 1.65)
    tube("lamp_shade", lamp[:2], 0.22, 1.35, 1.95, diffuse("shade", (0.5, 0.45, 0.4)))
    box("lamp_pole", (lamp[0] - 0.015, lamp[1] - 0.015, 1.95), (lamp[0] + 0.015, lamp[1] + 0.015, Z), diffuse("pole", (0.2, 0.2, 0.2)))
    light("POINT", "bulb", lamp, 150.0, color=(1.0, 0.85, 0.65), shadow_soft_size=0.04)
    camera((-1.4, -1.7, 1.5), (1.6, 1.3, 1.1), lens=22.0)


# ----------------------------------------------------------------------------- benchmark scenes
# Built as an artist would: Principled BSDF materials, area and point lights, saved with
# Cycles as the render engine (the Duality settings are stored too). bench/peers.py renders
# them with Duality, Cycles, LuxCore and Mitsuba.

def principled(name, base, roughness, metallic=0.0, transmission=0.0, ior=1.5, distribution="MULTI_GGX"):
    """A Principled BSDF material; inputs by the names of 3.4 or 4.x/5.0 (feature checks)."""
    mat = node_material(name, "ShaderNodeBsdfPrincipled", color=(0.8, 0.8, 0.8), distribution=distribution)
    node = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    node.inputs["Base Color"].default_value = (*base, 1.0)
    node.inputs["Roughness"].default_value = roughness
    node.inputs["Metallic"].default_value = metallic
    node.inputs["IOR"].default_value = ior
    node.inputs["Transmission Weight" if "Transmission Weight" in node.inputs else "Transmission"].default_value = transmission
    if "Transmission Roughness" in node.inputs:          # 3.x: its own input; 4.0+: Roughness
        node.inputs["Transmission Roughness"].default_value = roughness
    mat.diffuse_color = (*base, 1.0)
    return mat


def cycles_engine(sc, samples=256):
    sc.render.engine = "CYCLES"
    sc.cycles.samples = samples
    sc.cycles.use_denoising = False


def closed_room(name, x, y, z, material):
    """A box room from (-x, -y, 0) to (x, y, z), faces wound inwards."""
    return quads_object(name, [
        [(-x, -y, 0), (-x, y, 0), (x, y, 0), (x, -y, 0)][::-1],              # floor (normal +Z)
        [(-x, -y, z), (-x, y, z), (x, y, z), (x, -y, z)],                     # ceiling (-Z)
        [(-x, y, 0), (x, y, 0), (x, y, z), (-x, y, z)][::-1],                 # back (-Y)
        [(-x, -y, 0), (-x, -y, z), (x, -y, z), (x, -y, 0)][::-1],             # front (+Y)
        [(-x, -y, 0), (-x, y, 0), (-x, y, z), (-x, -y, z)][::-1],             # left (+X)
        [(x, -y, 0), (x, -y, z), (x, y, z), (x, y, 0)][::-1]], material)      # right (-X)


def glossy_room():
    """A closed 5 x 4 x 2.6 m room with GGX Principled objects of several roughnesses: three
    metal spheres (roughness 0.1, 0.3, 0.6), a dielectric box (0.15), a glossy floor (0.25),
    lit by a square area light on the ceiling and a point light in a corner."""
    new_scene("glossy_room", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    closed_room("walls", 2.5, 2.0, 2.6, principled("wall", (0.7, 0.7, 0.68), 0.8))
    quads_object("floor", [[(-2.5, -2.0, 0.001), (2.5, -2.0, 0.001), (2.5, 2.0, 0.001), (-2.5, 2.0, 0.001)]],
                 principled("floor", (0.35, 0.25, 0.18), 0.25))
    for i, (x, rough, col) in enumerate(((-1.1, 0.1, (0.95, 0.64, 0.54)), (0.0, 0.3, (0.91, 0.92, 0.92)),
                                         (1.1, 0.6, (1.0, 0.78, 0.34)))):
        uv_sphere(f"metal_sphere_{rough:g}", (x, 0.6, 0.4), 0.4, principled(f"metal_{rough:g}", col, rough, metallic=1.0),
                  segments=24, rings=12)
    box("plastic_box", (-0.4, -0.6, 0.0), (0.4, -0.1, 0.5), principled("red_plastic", (0.6, 0.05, 0.04), 0.15))
    light("AREA", "ceiling_light", (0.0, 0.0, 2.55), 250.0, shape="SQUARE", size=0.8)
    light("POINT", "corner_lamp", (-2.1, 1.6, 2.0), 60.0, color=(1.0, 0.8, 0.6), shadow_soft_size=0.05)
    camera((0.0, -1.9, 1.4), (0.0, 0.5, 0.45), lens=20.0)
    cycles_engine(bpy.context.scene)


def rough_glass():
    """A rough glass sphere (Principled, transmission 1, roughness 0.2, GGX) and a rough glass
    slab on a diffuse floor under a disk area light, a checker of two diffuse tiles behind."""
    new_scene("rough_glass", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    quads_object("floor", [[(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)]], principled("floor", (0.7, 0.7, 0.7), 0.9))
    quads_object("back_wall", [[(-3, 1.5, 0), (3, 1.5, 0), (3, 1.5, 3), (-3, 1.5, 3)][::-1]],
                 principled("back", (0.2, 0.3, 0.6), 0.9))
    glass_mat = principled("rough_glass", (1.0, 1.0, 1.0), 0.2, transmission=1.0, ior=1.5, distribution="GGX")
    uv_sphere("glass_sphere", (-0.5, 0.0, 0.6), 0.6, glass_mat, segments=32, rings=16)
    # 1 mm above the floor: a glass face coplanar with the floor is two surfaces at one
    # distance, which renderers tell apart differently (Cycles renders the floor under the
    # slab dark, Duality lit), so the comparison would measure the tie, not the transport
    box("glass_slab", (0.5, -0.4, 0.001), (1.3, 0.4, 0.901), glass_mat)
    light("AREA", "key_light", (0.3, -0.6, 2.8), 400.0, shape="DISK", size=0.8)
    camera((0.0, -4.0, 1.6), (0.2, 0.0, 0.5), lens=32.0)
    cycles_engine(bpy.context.scene)


def _sky_image(width=128, height=64, patch=8):
    """An HDR-like equirect sky, 8 x 8-texel patches (renderers filter texels differently:
    the patches keep that to their edges): a blue gradient above the horizon, a warm
    ground below, and one bright sun patch. Saved as a float EXR and packed into the file."""
    import tempfile
    img = bpy.data.images.new("sky", width, height, alpha=False, float_buffer=True)
    px = []
    for row in range(height):               # Blender's rows run bottom-up: row 0 is -Z
        v = (row // patch * patch + patch / 2) / height        # 0 bottom .. 1 top
        for col in range(width):
            u = col // patch
            if v < 0.5:
                c = (0.25, 0.2, 0.15)
            else:
                t = (v - 0.5) * 2
                c = (0.3 + 0.3 * t, 0.5 + 0.3 * t, 1.0)
            if u == 5 and row // patch == 5:  # the sun, 40 degrees up
                c = (60.0, 55.0, 45.0)
            px += [*c, 1.0]
    img.pixels.foreach_set(px)
    path = os.path.join(tempfile.mkdtemp(prefix="duality_sky_"), "sky.exr")
    img.filepath_raw = path
    img.file_format = "OPEN_EXR"
    img.save()
    img.pack()
    img.filepath = "//sky.exr"
    return img


def env_sphere():
    """A glossy metal sphere (Principled metallic, roughness 0.2) and a diffuse sphere on a
    floor, lit only by the World: an Environment Texture with an HDR-like sky image."""
    new_scene("env_sphere", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    world = bpy.context.scene.world
    if world.node_tree is None:
        world.use_nodes = True
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = _sky_image()
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 1.0
    quads_object("floor", [[(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)]], principled("floor", (0.5, 0.5, 0.5), 0.7))
    uv_sphere("chrome_sphere", (-0.6, 0.0, 0.6), 0.6, principled("chrome", (0.9, 0.9, 0.9), 0.2, metallic=1.0),
              segments=32, rings=16)
    uv_sphere("clay_sphere", (0.8, 0.3, 0.45), 0.45, principled("clay", (0.7, 0.35, 0.2), 0.6), segments=24, rings=12)
    camera((0.0, -4.5, 1.3), (0.0, 0.0, 0.5), lens=35.0)
    cycles_engine(bpy.context.scene)


def many_lights():
    """A room lit by 64 small lights (48 point lights of radius 0.03 m, 16 small square area
    lights, 2-6 W each, several colours) and one strong area light behind a partition wall,
    whose light comes in through a doorway: many lights for the light selection, one of them
    hidden from most of the room."""
    new_scene("many_lights", 384, 256, dict(samples=64, max_length=8, technique_max_length=4))
    closed_room("walls", 4.0, 3.0, 3.0, principled("wall", (0.75, 0.75, 0.75), 0.9))
    partition = principled("partition", (0.6, 0.6, 0.6), 0.9)
    # partition at y = 1.2, a doorway 1.2 m wide and 2.2 m high at x in [0.6, 1.8]
    box("partition_left", (-4.0, 1.15, 0.0), (0.6, 1.25, 3.0), partition)
    box("partition_right", (1.8, 1.15, 0.0), (4.0, 1.25, 3.0), partition)
    box("partition_top", (0.6, 1.15, 2.2), (1.8, 1.25, 3.0), partition)
    light("AREA", "behind_wall", (-1.5, 2.5, 2.9), 3000.0, shape="SQUARE", size=1.0)
    colours = [(1.0, 0.9, 0.8), (0.8, 0.9, 1.0), (1.0, 0.6, 0.4), (0.6, 1.0, 0.7)]
    k = 0
    for i in range(8):
        for j in range(6):
            x, y = -3.5 + i * 1.0, -2.6 + j * 0.7
            light("POINT", f"bulb_{k:02d}", (x, y, 2.6 + 0.2 * ((i + j) % 2)), 2.0 + (k % 3) * 2.0,
                  color=colours[k % 4], shadow_soft_size=0.03)
            k += 1
    for i in range(8):
        for j in range(2):
            light("AREA", f"panel_{i}_{j}", (-3.5 + i * 1.0, -2.2 + j * 2.4, 2.98), 4.0, color=colours[(i + j) % 4],
                  shape="SQUARE", size=0.2)
    table = principled("table", (0.5, 0.35, 0.2), 0.5)
    box("table", (-1.0, -1.0, 0.7), (1.0, 0.0, 0.76), table)
    for i, (x, y) in enumerate(((-0.9, -0.9), (0.9, -0.9), (-0.9, -0.1), (0.9, -0.1))):
        box(f"table_leg_{i + 1}", (x - 0.04, y - 0.04, 0.0), (x + 0.04, y + 0.04, 0.7), table)
    uv_sphere("vase", (0.3, -0.5, 0.96), 0.2, principled("vase", (0.2, 0.4, 0.8), 0.3), segments=24, rings=12)
    camera((-3.2, -2.7, 1.7), (0.8, 0.6, 0.9), lens=18.0)
    cycles_engine(bpy.context.scene)


SCENES = {"cornell_box": cornell_box, "glass_caustic": glass_caustic, "veach_mis": veach_mis,
          "lamp_room": lamp_room, "dof_caustic": dof_caustic, "glossy_room": glossy_room, "rough_glass": rough_glass,
          "env_sphere": env_sphere, "many_lights": many_lights}


def main(argv):
    import argparse
    ap = argparse.ArgumentParser(prog="build.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--output", default=HERE, help="directory for the .blend files (default: blend_scenes/)")
    ap.add_argument("--only", nargs="*", choices=sorted(SCENES), help="build only these scenes")
    args = ap.parse_args(argv)
    os.makedirs(args.output, exist_ok=True)
    registered = register_addon()
    for name in args.only or SCENES:
        SCENES[name]()
        path = os.path.abspath(os.path.join(args.output, name + ".blend"))
        # compress: smaller files in git; relative_remap keeps no absolute paths
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True, relative_remap=True)
        print(f"build.py: wrote {path} (Blender {bpy.app.version_string}, add-on registered: {registered})")


if __name__ == "__main__":
    # Blender binary: the script's arguments follow "--"; the bpy module: sys.argv[1:]
    argv = sys.argv
    main(argv[argv.index("--") + 1:] if "--" in argv else argv[1:] if argv and argv[0].endswith(".py") else [])
