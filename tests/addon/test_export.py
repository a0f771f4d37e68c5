"""Depsgraph export: light units (light-transport doc section 6), geometry, normals,
instances, materials and warnings. Scenes are exported through a real (tiny) render so the
render depsgraph decides visibility; the engine keeps the exported core Scene in
LAST_RENDER["export"]."""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402


def export(scene, expect_ok=True):
    from addon.engine import LAST_RENDER
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.duality.samples = 1
    scene.duality.max_length = 2
    bpy.ops.render.render()
    assert LAST_RENDER["ok"] == expect_ok, LAST_RENDER["error"]
    return LAST_RENDER["export"]


def by_name(items, name):
    found = [x for x in items if x.name == name]
    assert found, f"{name} not in {[x.name for x in items]}"
    return found


# ----------------------------------------------------------------------------- light units

def test_unit_formulas():
    """The conversion functions against the doc's formulas, written out independently."""
    from addon.export import lights as L
    P = np.array([100.0, 50.0, 25.0])
    assert np.allclose(L.point_intensity(P), P / (4 * np.pi))
    assert np.allclose(L.sphere_radiance(P, 0.5), P / (4 * np.pi ** 2 * 0.25))
    assert np.allclose(L.area_radiance(P, 2.0), P / (np.pi * 2.0))
    assert np.allclose(L.area_radiance(P, 2.0, legacy=True), P / (4 * 2.0))
    assert np.allclose(L.sun_radiance(P, np.radians(10)), P / (np.pi * np.sin(np.radians(5)) ** 2))
    assert L.sun_radiance(P, 0.0) is None
    assert L.area_of("SQUARE", 2, 2) == 4 and L.area_of("RECTANGLE", 2, 3) == 6
    assert np.isclose(L.area_of("DISK", 2, 2), np.pi) and np.isclose(L.area_of("ELLIPSE", 2, 4), 2 * np.pi)
    from addon.export.camera import aperture_radius
    assert np.isclose(aperture_radius(50.0, 2.0), 0.05 / 4)       # lens 1e-3 / (2 fstop), metres
    # a sphere light has the intensity of the point light of equal power, seen from afar
    r = 0.3
    assert np.allclose(L.sphere_radiance(P, r) * np.pi * r ** 2, L.point_intensity(P))


def test_point_and_area_lights_in_cycles_units(scene):
    from core.scene import DiskLight, PointLight, RectLight
    P = 120.0
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.camera((0, -8, 3), (0, 0, 0))
    pt = S.light("POINT", (1, 2, 3), P, "pt", shadow_soft_size=0.0, color=(1.0, 0.5, 0.25))
    sq = S.light("AREA", (0, 0, 4), P, "sq", shape="SQUARE", size=0.5)
    sq.scale = (2.0, 1.0, 1.0)                    # the object scale sizes the light
    sq.rotation_euler = (math.radians(90), 0, 0)  # emits along the object's -Z: here +Y
    S.light("AREA", (0, 0, 5), P, "rect", shape="RECTANGLE", size=1.0, size_y=0.25)
    S.light("AREA", (0, 1, 5), P, "disk", shape="DISK", size=0.8)
    if hasattr(pt.data, "exposure"):
        pt.data.exposure = 1.0                    # strength x 2^exposure
    ex = export(scene)
    lights = ex.scene.lights
    exposure = 2.0 if hasattr(pt.data, "exposure") else 1.0
    (p,) = by_name(lights, "pt")
    assert isinstance(p, PointLight)
    assert np.allclose(p.position, (1, 2, 3))
    assert np.allclose(p.intensity, exposure * P * np.array([1.0, 0.5, 0.25]) / (4 * np.pi))
    legacy = bpy.app.version < (4, 0, 0)
    def area_L(a):
        return P / (4 * a) if legacy else P / (np.pi * a)
    (q,) = by_name(lights, "sq")
    assert isinstance(q, RectLight)
    eu, ev = np.asarray(q.edge_u), np.asarray(q.edge_v)
    area = np.linalg.norm(np.cross(eu, ev))
    assert np.isclose(area, 1.0 * 0.5)
    assert np.allclose(q.radiance, area_L(0.5))
    n = np.cross(eu, ev) / area
    assert np.allclose(n, (0, 1, 0), atol=1e-6)   # -Z of a light rotated 90 deg about X
    assert np.allclose(np.asarray(q.corner) + 0.5 * (eu + ev), (0, 0, 4), atol=1e-6)
    (r,) = by_name(lights, "rect")
    assert np.allclose(r.radiance, area_L(0.25))
    assert np.allclose(np.cross(r.edge_u, r.edge_v) / 0.25, (0, 0, -1))
    (d,) = by_name(lights, "disk")
    assert isinstance(d, DiskLight)
    assert np.isclose(d.radius, 0.4) and np.allclose(d.normal, (0, 0, -1))
    assert np.allclose(d.radiance, area_L(np.pi * 0.16))


def _world(name, color, strength):
    """A node world: Background of `color` x `strength`."""
    world = bpy.data.worlds.new(name)
    if world.node_tree is None:                   # Blender < 5 creates worlds without nodes
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*color, 1.0)
    bg.inputs["Strength"].default_value = strength
    return world


def test_sphere_spot_sun_world_in_cycles_units(scene):
    """Point with a radius -> SphereLight (L = P / (4 pi^2 r^2)); spot -> SpotLight with a point's
    on-axis intensity P / (4 pi) (radius 0) or the sphere radiance; sun -> SunLight of
    irradiance = strength, pointing at the sun; world colour x strength -> Environment."""
    from core.scene import DiskLight, Environment, SphereLight, SpotLight, SunLight
    from addon.export.lights import legacy_spot_cosine
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.camera((0, -8, 3), (0, 0, 0))
    tilt = (math.radians(30), 0, 0)                       # -Z turned towards +Y
    axis = np.array([0, math.sin(math.radians(30)), -math.cos(math.radians(30))])
    S.light("SPOT", (0, 0, 3), 80.0, "spot", rotation=tilt, shadow_soft_size=0.0,
            spot_size=math.radians(50), spot_blend=0.3, color=(1.0, 0.5, 0.25))
    soft_spot = S.light("SPOT", (1, 0, 3), 80.0, "soft_spot", shadow_soft_size=0.25, spot_size=math.radians(70))
    if hasattr(soft_spot.data, "use_soft_falloff"):
        soft_spot.data.use_soft_falloff = False       # Cycles' true sphere: what the core models
    S.light("POINT", (0, 1, 3), 80.0, "ball", shadow_soft_size=0.2)   # soft falloff on (or Blender < 4): warns
    S.light("SUN", (0, 0, 9), 3.0, "sun", rotation=tilt, angle=math.radians(4), color=(1.0, 0.9, 0.8))
    sharp_obj = S.light("SUN", (0, 0, 9), 2.0, "sharp_sun", angle=0.0)
    if hasattr(sharp_obj, "visible_camera"):
        sharp_obj.visible_camera = False
    oval = S.light("AREA", (0, 0, 4), 50.0, "oval", shape="ELLIPSE", size=1.0, size_y=0.5)
    if hasattr(oval, "visible_camera"):
        oval.visible_camera = False
    scene.world = _world("sky", (0.2, 0.3, 0.4), 2.0)
    ex = export(scene)
    text = "\n".join(ex.warnings)
    spot_warned = [w for w in ex.warnings if "cosine" in w]
    assert bool(spot_warned) == legacy_spot_cosine()
    # lights with the same warning share one line naming them
    assert len([w for w in ex.warnings if "'ball'" in w and "true sphere" in w]) == 1
    soft_warned = [w for w in ex.warnings if "'soft_spot'" in w and "true sphere" in w]
    assert bool(soft_warned) == (not hasattr(soft_spot.data, "use_soft_falloff"))
    others = [w for w in ex.warnings if "cosine" not in w and "true sphere" not in w
              and "light 'oval'" not in w and "world 'sky'" not in w]
    assert not others, others
    (spot,) = by_name(ex.scene.lights, "spot")
    assert isinstance(spot, SpotLight) and spot.radius == 0
    assert np.allclose(spot.intensity, 80 * np.array([1.0, 0.5, 0.25]) / (4 * np.pi))
    assert np.allclose(spot.direction, axis, atol=1e-6) and np.allclose(spot.position, (0, 0, 3))
    assert np.isclose(spot.spot_size, math.radians(50)) and np.isclose(spot.spot_blend, 0.3)
    (soft,) = by_name(ex.scene.lights, "soft_spot")
    assert isinstance(soft, SpotLight) and np.isclose(soft.radius, 0.25)
    assert np.allclose(soft.radiance, 80 / (4 * np.pi ** 2 * 0.25 ** 2))
    assert np.allclose(soft.direction, (0, 0, -1), atol=1e-6)
    (ball,) = by_name(ex.scene.lights, "ball")
    assert isinstance(ball, SphereLight) and np.isclose(ball.radius, 0.2)
    assert np.allclose(ball.radiance, 80 / (4 * np.pi ** 2 * 0.04))
    assert np.allclose(ball.position, (0, 1, 3))
    (sun,) = by_name(ex.scene.lights, "sun")
    assert isinstance(sun, SunLight)
    assert np.allclose(sun.irradiance, 3.0 * np.array([1.0, 0.9, 0.8]))
    assert np.allclose(sun.direction, -axis, atol=1e-6) and np.isclose(sun.angle, math.radians(4))
    (sharp,) = by_name(ex.scene.lights, "sharp_sun")
    assert sharp.angle == 0 and np.allclose(sharp.direction, (0, 0, 1), atol=1e-6)
    assert sun.camera_visible and sharp.camera_visible is (not hasattr(sharp_obj, "visible_camera"))
    (oval,) = by_name(ex.scene.lights, "oval")     # a disk of the ellipse's area and radiance
    assert isinstance(oval, DiskLight) and np.isclose(np.pi * oval.radius ** 2, np.pi * 0.5 * 0.25)
    assert "elliptical" in text
    assert "hidden from the camera" not in text
    assert oval.camera_visible is (not hasattr(bpy.data.objects["oval"], "visible_camera"))   # Ray Visibility > Camera
    assert ball.camera_visible and soft.camera_visible
    (env,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert env.image is None and np.allclose(np.asarray(env.color) * env.strength, (0.4, 0.6, 0.8))
    assert "world 'sky'" not in text


def test_emission_mesh_radiance(scene):
    S.quad("lamp", [(-1, -1, 2), (1, -1, 2), (1, 1, 2), (-1, 1, 2)], S.emission_material("glow", (1.0, 0.5, 0.2), 7.0))
    S.camera((0, -6, 1), (0, 0, 1))
    ex = export(scene)
    (m,) = by_name(ex.scene.materials, "glow")
    assert np.allclose(m.emission, 7.0 * np.array([1.0, 0.5, 0.2]))
    assert m.emission_two_sided
    assert type(m.bsdf).__name__ == "Black"     # an Emission shader alone does not reflect


# ----------------------------------------------------------------------------- geometry

def _mesh(ex, name):
    (m,) = by_name(ex.scene.meshes, name)
    return m


def test_flat_smooth_sharp_and_custom_normals(scene):
    S.camera((0, -10, 2), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    bpy.ops.mesh.primitive_cube_add(location=(-3, 0, 0))
    bpy.context.object.name = "flat"
    S.sphere_mesh("smooth", location=(0, 0, 0))
    S.sphere_mesh("mixed", location=(3, 0, 0))
    mixed = bpy.data.objects["mixed"].data
    for i, p in enumerate(mixed.polygons):
        p.use_smooth = i % 2 == 0
    bpy.ops.mesh.primitive_cube_add(location=(0, 3, 0))
    cube = bpy.context.object
    cube.name = "custom"
    me = cube.data
    for p in me.polygons:
        p.use_smooth = True
    if hasattr(me, "use_auto_smooth"):           # Blender < 4.1 needs auto smooth for custom normals
        me.use_auto_smooth = True
    me.normals_split_custom_set([(0.0, 0.0, 1.0)] * len(me.loops))
    ex = export(scene)

    flat = _mesh(ex, "flat")
    assert flat.normals is None and len(flat.indices) == 12
    smooth = _mesh(ex, "smooth")
    assert smooth.normals is not None and len(smooth.normals) == len(smooth.positions)
    blender_vn = np.array([v.normal[:] for v in bpy.data.objects["smooth"].data.vertices])
    n = np.asarray(smooth.normals, np.float64)
    assert np.allclose(n / np.linalg.norm(n, axis=1, keepdims=True), blender_vn, atol=1e-5)
    m = _mesh(ex, "mixed")                       # split per corner; flat triangles get their own normal
    pos = np.asarray(m.positions, np.float64).reshape(-1, 3, 3)
    nrm = np.asarray(m.normals, np.float64).reshape(-1, 3, 3)
    tri_n = np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0])
    tri_n /= np.linalg.norm(tri_n, axis=1, keepdims=True)
    unit = nrm / np.linalg.norm(nrm, axis=2, keepdims=True)
    flat_tris = np.all(np.isclose(unit, tri_n[:, None, :], atol=1e-5), axis=(1, 2))
    assert 0 < flat_tris.sum() < len(flat_tris)
    c = _mesh(ex, "custom")
    cn = np.asarray(c.normals, np.float64)
    cn /= np.linalg.norm(cn, axis=1, keepdims=True)
    # up everywhere (stored quantised), except on the bottom face, where up points away from
    # the face (it would shade black): mirrored into the face's side, with one warning
    p = np.asarray(c.positions, np.float64).reshape(-1, 3, 3)
    bottom = np.repeat(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] < -1e-9, 3)
    assert bottom.sum() == 6
    assert np.allclose(cn[~bottom], (0, 0, 1), atol=2e-3) and np.allclose(cn[bottom], (0, 0, -1), atol=2e-3)
    bent = [w for w in ex.warnings if "more than 90 deg" in w]
    assert len(bent) == 1 and bent[0].startswith("object 'custom': 6 shading normals of mesh 'Cube.001'"), ex.warnings


def test_sharp_edges_split_normals(scene):
    S.camera((0, -10, 2), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.object
    cube.name = "sharp"
    me = cube.data
    for p in me.polygons:
        p.use_smooth = True
    if hasattr(me, "use_auto_smooth"):
        me.use_auto_smooth = True
    me.edges.foreach_set("use_edge_sharp", np.ones(len(me.edges), bool))
    me.update()
    ex = export(scene)
    m = _mesh(ex, "sharp")
    pos = np.asarray(m.positions, np.float64).reshape(-1, 3, 3)
    nrm = np.asarray(m.normals, np.float64).reshape(-1, 3, 3)
    tri_n = np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0])
    tri_n /= np.linalg.norm(tri_n, axis=1, keepdims=True)
    unit = nrm / np.linalg.norm(nrm, axis=2, keepdims=True)
    assert np.allclose(unit, tri_n[:, None, :], atol=1e-5)     # all edges sharp: shaded flat


def test_instances_negative_scale_modifiers_and_hidden(scene):
    S.camera((0, -12, 3), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    coll = bpy.data.collections.new("parts")
    bpy.ops.mesh.primitive_cube_add()
    part = bpy.context.object
    part.name = "part"
    for c in part.users_collection:
        c.objects.unlink(part)
    coll.objects.link(part)
    scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["parts"].exclude = True   # only its instances render
    for i, x in enumerate((-3.0, 3.0)):
        e = bpy.data.objects.new(f"inst{i}", None)
        e.instance_type = "COLLECTION"
        e.instance_collection = coll
        e.location = (x, 0, 0)
        S.link(e)
    bpy.ops.mesh.primitive_cube_add(location=(0, 3, 0))
    mirrored = bpy.context.object
    mirrored.name = "mirrored"
    mirrored.scale = (-1.0, 1.0, 1.0)
    bpy.ops.mesh.primitive_cube_add(location=(0, 6, 0))
    sub = bpy.context.object
    sub.name = "subdivided"
    mod = sub.modifiers.new("sub", "SUBSURF")
    mod.levels = mod.render_levels = 2
    bpy.ops.mesh.primitive_cube_add(location=(0, -3, 0))
    hidden = bpy.context.object
    hidden.name = "hidden"
    hidden.hide_render = True
    bpy.ops.object.text_add(location=(0, 0, 3))
    bpy.context.object.name = "label"
    # vertex instancing: a child cube on each of a plane's 4 vertices; the plane itself hidden
    carrier = S.quad("carrier", [(-1, -1, 5), (1, -1, 5), (1, 1, 5), (-1, 1, 5)])
    carrier.instance_type = "VERTS"
    carrier.show_instancer_for_render = False
    bpy.ops.mesh.primitive_cube_add(size=0.2)
    pip = bpy.context.object
    pip.name = "pip"
    pip.parent = carrier
    ex = export(scene)
    pips = by_name(ex.scene.meshes, "pip")
    corners = sorted(tuple(np.round(np.asarray(p.transform)[:3, 3], 6)) for p in pips)
    assert corners == sorted((x, y, 5.0) for x in (-1.0, 1.0) for y in (-1.0, 1.0))
    assert not [x for x in ex.scene.meshes if x.name == "carrier"]
    parts = by_name(ex.scene.meshes, "part")
    assert len(parts) == 2
    xs = sorted(np.asarray(p.transform)[0, 3] for p in parts)
    assert np.allclose(xs, (-3, 3))
    assert parts[0].positions is parts[1].positions          # one geometry, read once
    m = _mesh(ex, "mirrored")
    assert np.linalg.det(np.asarray(m.transform)[:3, :3]) < 0
    assert len(_mesh(ex, "subdivided").indices) == 6 * 16 * 2   # subdivision level 2 (render level)
    assert not [x for x in ex.scene.meshes if x.name == "hidden"]
    assert len(_mesh(ex, "label").indices) > 0                # text converted to a mesh


def _node_group(name, tree_type, inp, out):
    """A node group with one input and one output socket, each (name, socket type)."""
    group = bpy.data.node_groups.new(name, tree_type)
    if hasattr(group, "interface"):                      # Blender >= 4.0
        group.interface.new_socket(inp[0], in_out="INPUT", socket_type=inp[1])
        group.interface.new_socket(out[0], in_out="OUTPUT", socket_type=out[1])
    else:
        group.inputs.new(inp[1], inp[0])
        group.outputs.new(out[1], out[0])
    return group


def _instance_on_grid_group(instance_obj):
    """Geometry nodes: a 2 x 2 grid's points, each carrying an instance of `instance_obj`
    (Object Info), replacing the modifier's input geometry."""
    group = _node_group("scatter", "GeometryNodeTree", ("Geometry", "NodeSocketGeometry"), ("Geometry", "NodeSocketGeometry"))
    group.nodes.new("NodeGroupInput")
    gout = group.nodes.new("NodeGroupOutput")
    grid = group.nodes.new("GeometryNodeMeshGrid")
    grid.inputs["Size X"].default_value = grid.inputs["Size Y"].default_value = 2.0
    grid.inputs["Vertices X"].default_value = grid.inputs["Vertices Y"].default_value = 2
    info = group.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = instance_obj
    place = group.nodes.new("GeometryNodeInstanceOnPoints")
    group.links.new(grid.outputs["Mesh"], place.inputs["Points"])
    group.links.new(info.outputs["Geometry"], place.inputs["Instance"])
    group.links.new(place.outputs["Instances"], gout.inputs[0])
    return group


def test_curves_metaballs_geometry_nodes_and_particle_instances(scene):
    """Mesh-like objects other than meshes become triangles (a bevelled curve, a metaball);
    geometry-nodes instances and hair particles rendered as objects come through the
    depsgraph's instances with their world matrices."""
    S.camera((0, -14, 4), (0, 0, 0))
    S.light("POINT", (0, -3, 6), 100.0, "pt", shadow_soft_size=0.0)
    curve = bpy.data.curves.new("tube", "CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = 0.1
    spline = curve.splines.new("POLY")
    spline.points.add(2)
    for p, co in zip(spline.points, [(-1, 0, 0, 1), (0, 0, 1, 1), (1, 0, 0, 1)]):
        p.co = co
    tube = bpy.data.objects.new("tube", curve)
    S.link(tube)
    meta = bpy.data.metaballs.new("blob")
    meta.elements.new().radius = 1.0
    meta.render_resolution = 0.2
    blob = bpy.data.objects.new("blob", meta)
    blob.location = (-4, 0, 0)
    S.link(blob)
    # the object the instances copy: a small cube, itself not rendered at the origin
    # (excluded collection), so every 'seed' in the export is an instance
    coll = bpy.data.collections.new("library")
    scene.collection.children.link(coll)
    bpy.ops.mesh.primitive_cube_add(size=0.2)
    seed = bpy.context.object
    seed.name = "seed"
    for c in seed.users_collection:
        c.objects.unlink(seed)
    coll.objects.link(seed)
    bpy.context.view_layer.layer_collection.children["library"].exclude = True
    bpy.ops.mesh.primitive_plane_add(location=(4, 0, 0))
    scatter = bpy.context.object
    scatter.name = "scatter"
    scatter.modifiers.new("gn", "NODES").node_group = _instance_on_grid_group(seed)
    bpy.ops.mesh.primitive_plane_add(size=2, location=(0, 4, 0))
    lawn = bpy.context.object
    lawn.name = "lawn"
    lawn.modifiers.new("hair", "PARTICLE_SYSTEM")
    ps = lawn.particle_systems[0].settings
    ps.type = "HAIR"
    ps.count = 7
    ps.render_type = "OBJECT"
    ps.instance_object = seed
    ps.particle_size = 1.0
    lawn.show_instancer_for_render = True
    ex = export(scene)
    assert len(_mesh(ex, "tube").indices) > 0 and len(_mesh(ex, "blob").indices) > 0
    blob_pos = np.asarray(_mesh(ex, "blob").positions, np.float64)
    assert np.allclose(blob_pos.mean(0) + np.asarray(_mesh(ex, "blob").transform)[:3, 3], (-4, 0, 0), atol=0.1)
    # geometry-nodes instances carry the instancer's name (as Cycles' object info does)
    # and the instanced cube's 12 triangles; the plane they replace is gone
    origin = lambda m: tuple(np.round(np.asarray(m.transform)[:3, 3], 6))
    grid = [m for m in ex.scene.meshes if m.name in ("scatter", "seed") and abs(origin(m)[0] - 4) <= 1 + 1e-6]
    assert sorted(origin(m) for m in grid) == sorted((4 + x, y, 0.0) for x in (-1.0, 1.0) for y in (-1.0, 1.0))
    assert all(len(m.indices) == 12 for m in grid)
    hairs = [m for m in by_name(ex.scene.meshes, "seed") if abs(origin(m)[1] - 4) <= 1 + 1e-6]
    assert len(hairs) == 7 and all(abs(origin(m)[2]) < 1e-5 and len(m.indices) == 12 for m in hairs)
    assert len(grid) + len(hairs) == len([m for m in ex.scene.meshes if len(m.indices) == 12 and m.name != "lawn"])
    assert len(_mesh(ex, "lawn").indices) == 2                      # the emitter shown as well
    assert not ex.warnings, ex.warnings


# ----------------------------------------------------------------------------- materials

def _node_material(name, build):
    return S.node_material(name, build)


def _principled(nt, **inputs):
    node = nt.nodes.new("ShaderNodeBsdfPrincipled")
    aliases = {"Transmission": ("Transmission Weight", "Transmission")}
    for k, v in inputs.items():
        for name in aliases.get(k, (k,)):
            if name in node.inputs:
                node.inputs[name].default_value = v
                break
    return node.outputs[0]


def _glossy_node(nt, distribution="GGX"):
    node = nt.nodes.new("ShaderNodeBsdfGlossy" if hasattr(bpy.types, "ShaderNodeBsdfGlossy") else "ShaderNodeBsdfAnisotropic")
    node.distribution = distribution
    return node


def test_material_mapping_and_warnings(scene):
    from core.scene import Black, Diffuse, Glass, Glossy, Mirror, Mix, Principled, RoughGlass
    S.camera((0, -12, 3), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)

    def glass(nt):
        return _principled(nt, **{"Base Color": (0.9, 0.9, 1.0, 1.0), "Transmission": 1.0, "IOR": 1.45,
                                  "Roughness": 0.0})

    def metal(nt):
        return _principled(nt, **{"Base Color": (0.9, 0.6, 0.2, 1.0), "Metallic": 1.0, "Roughness": 0.05})

    def plastic(nt):
        return _principled(nt, **{"Base Color": (0.2, 0.4, 0.6, 1.0), "Roughness": 0.3, "Metallic": 0.25,
                                  "Transmission": 0.5, "IOR": 1.6, "Emission Color": (1.0, 0.5, 0.0, 1.0),
                                  "Emission": (1.0, 0.5, 0.0, 1.0), "Emission Strength": 2.0})

    def mixed(nt):
        mix = nt.nodes.new("ShaderNodeMixShader")
        mix.inputs[0].default_value = 0.3
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        rgb = nt.nodes.new("ShaderNodeRGB")
        rgb.outputs[0].default_value = (0.7, 0.1, 0.1, 1.0)
        nt.links.new(rgb.outputs[0], d.inputs["Color"])
        g = _glossy_node(nt)
        g.name = "Gloss"
        g.inputs["Roughness"].default_value = 0.4
        g.inputs["Color"].default_value = (0.9, 0.8, 0.7, 1.0)
        nt.links.new(d.outputs[0], mix.inputs[1])
        nt.links.new(g.outputs[0], mix.inputs[2])
        return mix.outputs[0]

    def half_glow(nt):             # Mix of a BSDF and an emission: Mix(Diffuse, Black), emission scaled
        mix = nt.nodes.new("ShaderNodeMixShader")
        mix.inputs[0].default_value = 0.25
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        e = nt.nodes.new("ShaderNodeEmission")
        e.inputs["Strength"].default_value = 4.0
        nt.links.new(d.outputs[0], mix.inputs[1])
        nt.links.new(e.outputs[0], mix.inputs[2])
        return mix.outputs[0]

    def diffuse_pair(nt):          # two Lambertian lobes merge exactly: no warning
        mix = nt.nodes.new("ShaderNodeMixShader")
        mix.inputs[0].default_value = 0.25
        a, b = nt.nodes.new("ShaderNodeBsdfDiffuse"), nt.nodes.new("ShaderNodeBsdfDiffuse")
        a.inputs["Color"].default_value = (0.8, 0.0, 0.0, 1.0)
        b.inputs["Color"].default_value = (0.0, 0.4, 0.0, 1.0)
        nt.links.new(a.outputs[0], mix.inputs[1])
        nt.links.new(b.outputs[0], mix.inputs[2])
        return mix.outputs[0]

    def rough_gloss(nt):
        g = _glossy_node(nt)
        g.inputs["Roughness"].default_value = 0.35
        g.inputs["Color"].default_value = (0.5, 0.6, 0.7, 1.0)
        return g.outputs[0]

    def sharp_gloss(nt):
        g = _glossy_node(nt)
        g.inputs["Roughness"].default_value = 0.0
        return g.outputs[0]

    def rough_glass(nt):
        g = nt.nodes.new("ShaderNodeBsdfGlass")
        g.inputs["Roughness"].default_value = 0.2
        g.inputs["IOR"].default_value = 1.33
        if "SHARP" in [i.identifier for i in g.bl_rna.properties["distribution"].enum_items]:
            g.distribution = "GGX"           # Blender < 4 defaults to Sharp
        return g.outputs[0]

    def refraction(nt):
        g = nt.nodes.new("ShaderNodeBsdfRefraction")
        g.inputs["Roughness"].default_value = 0.1
        g.inputs["IOR"].default_value = 1.5
        g.distribution = "GGX"
        return g.outputs[0]

    def textured(nt):
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        d.inputs["Color"].default_value = (0.3, 0.3, 0.3, 1.0)
        tex = nt.nodes.new("ShaderNodeWireframe")     # a node the core does not compute
        tex.name = "Checks"
        nt.links.new(tex.outputs[0], d.inputs["Color"])
        return d.outputs[0]

    def glowing(nt):
        e = nt.nodes.new("ShaderNodeEmission")
        val = nt.nodes.new("ShaderNodeValue")
        val.outputs[0].default_value = 3.0
        nt.links.new(val.outputs[0], e.inputs["Strength"])
        return e.outputs[0]

    def toon(nt):
        node = nt.nodes.new("ShaderNodeBsdfToon") if hasattr(bpy.types, "ShaderNodeBsdfToon") else nt.nodes.new("ShaderNodeBsdfTranslucent")
        node.name = "Odd"
        return node.outputs[0]

    def multiscatter(nt):          # Blender's default distribution: the core's GGX is darker, warns
        g = _glossy_node(nt, "MULTI_GGX")
        g.name = "Frosted"
        g.inputs["Roughness"].default_value = 0.5
        return g.outputs[0]

    builders = dict(glass=glass, metal=metal, plastic=plastic, mixed=mixed, half_glow=half_glow,
                    multiscatter=multiscatter,
                    diffuse_pair=diffuse_pair, rough_gloss=rough_gloss, sharp_gloss=sharp_gloss,
                    rough_glass=rough_glass, refraction=refraction, textured=textured, glowing=glowing, toon=toon)
    for i, (name, build) in enumerate(builders.items()):
        bpy.ops.mesh.primitive_cube_add(location=(3 * i - 10, 0, 0))
        bpy.context.object.data.materials.append(_node_material(name, build))
    ex = export(scene)
    mats = {m.name: m for m in ex.scene.materials}
    text = "\n".join(ex.warnings)
    g = mats["glass"].bsdf
    assert isinstance(g, Principled) and g.transmission == 1 and np.isclose(g.ior, 1.45) and g.roughness == 0
    m = mats["metal"].bsdf
    assert isinstance(m, Principled) and m.metallic == 1 and np.isclose(m.roughness, 0.05)
    assert np.allclose(m.base_color, (0.9, 0.6, 0.2), atol=1e-6)
    p = mats["plastic"].bsdf
    assert isinstance(p, Principled) and np.allclose(p.base_color, (0.2, 0.4, 0.6), atol=1e-6)
    assert np.isclose(p.roughness, 0.3) and np.isclose(p.metallic, 0.25) and np.isclose(p.transmission, 0.5)
    assert np.isclose(p.ior, 1.6) and np.isclose(p.specular, 1.0)       # Specular (IOR Level) 0.5 -> 1
    assert np.allclose(mats["plastic"].emission, (2.0, 1.0, 0.0), atol=1e-6)
    # tinted glass parts render as Cycles' (untinted reflection, sqrt(base) per refraction): nothing to say
    for name in ("plastic", "glass", "metal"):
        assert f"material '{name}'" not in text, text
    mx = mats["mixed"].bsdf
    assert isinstance(mx, Mix) and np.isclose(mx.factor, 0.3)
    assert isinstance(mx.a, Diffuse) and np.allclose(mx.a.color, (0.7, 0.1, 0.1), atol=1e-6)
    assert isinstance(mx.b, Glossy) and np.isclose(mx.b.roughness, 0.4) and np.allclose(mx.b.color, (0.9, 0.8, 0.7), atol=1e-6)
    assert "material 'mixed'" not in text
    hg = mats["half_glow"]
    assert isinstance(hg.bsdf, Mix) and isinstance(hg.bsdf.b, Black) and np.isclose(hg.bsdf.factor, 0.25)
    assert np.allclose(hg.emission, 0.25 * 4.0)
    assert isinstance(mats["diffuse_pair"].bsdf, Diffuse)
    assert np.allclose(mats["diffuse_pair"].bsdf.color, (0.6, 0.1, 0.0), atol=1e-6)
    assert "material 'diffuse_pair'" not in text
    rg = mats["rough_gloss"].bsdf
    assert isinstance(rg, Glossy) and np.isclose(rg.roughness, 0.35) and np.allclose(rg.color, (0.5, 0.6, 0.7), atol=1e-6)
    assert isinstance(mats["sharp_gloss"].bsdf, Mirror)
    assert isinstance(mats["multiscatter"].bsdf, Glossy) and np.isclose(mats["multiscatter"].bsdf.roughness, 0.5)
    assert len([w for w in ex.warnings if w.startswith("material 'multiscatter', node 'Frosted': Multiscatter GGX")]) == 1
    rgl = mats["rough_glass"].bsdf
    assert isinstance(rgl, RoughGlass) and np.isclose(rgl.roughness, 0.2) and np.isclose(rgl.ior, 1.33)
    assert not rgl.refraction_only
    rf = mats["refraction"].bsdf
    assert isinstance(rf, RoughGlass) and rf.refraction_only and np.isclose(rf.roughness, 0.1)
    for name in ("rough_gloss", "sharp_gloss", "rough_glass", "refraction", "half_glow"):
        assert f"material '{name}'" not in text, text
    assert np.allclose(mats["textured"].bsdf.color, (0.3, 0.3, 0.3), atol=1e-6)
    assert "material 'textured', node 'Checks': Wireframe" in text
    assert np.allclose(mats["glowing"].emission, 3.0)
    assert "material 'glowing'" not in text
    assert isinstance(mats["toon"].bsdf, Diffuse) and "material 'toon', node 'Odd'" in text


def _image(name, pixels, float_buffer, colorspace=None):
    """A generated Blender image holding `pixels` (H, W, 4), rows bottom-up."""
    h, w = pixels.shape[:2]
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=float_buffer)
    if colorspace is not None:
        img.colorspace_settings.name = colorspace
    img.pixels.foreach_set(np.ascontiguousarray(pixels, np.float32).reshape(-1))
    return img


def test_image_texture_uvs_and_color_attributes(scene):
    """Image Texture into Base Color / Color -> the material's colour program reading the
    image (Blender's pixels, rows bottom-up = the core's row 0 at v = 0; sRGB bytes kept as
    bytes, Non-Color float); the mesh's UV map per triangle corner as per-vertex uvs; Color
    Attribute / Attribute -> Mesh.colors, read by the program."""
    from core.shaders.program import IMAGE, UV, VERTEX_COLOR
    from core.scene import Diffuse, Mix, Principled
    S.camera((0, -12, 3), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    rng = np.random.default_rng(3)
    px = np.concatenate([rng.random((2, 4, 3)), np.ones((2, 4, 1))], 2)
    srgb_img = _image("paint", px, False)
    data_img = _image("data", px, True, "Non-Color")

    def textured(img, uv_node=None):
        def build(nt):
            b = nt.nodes.new("ShaderNodeBsdfPrincipled")
            t = nt.nodes.new("ShaderNodeTexImage")
            t.image = img
            nt.links.new(t.outputs["Color"], b.inputs["Base Color"])
            if uv_node is not None:
                uvm = nt.nodes.new("ShaderNodeUVMap")
                uvm.uv_map = uv_node
                nt.links.new(uvm.outputs[0], t.inputs["Vector"])
            return b.outputs[0]
        return build

    def by_attribute(nt):
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        a = nt.nodes.new("ShaderNodeAttribute")
        a.attribute_name = "tint"
        nt.links.new(a.outputs["Color"], d.inputs["Color"])
        return d.outputs[0]

    def by_color_attribute(nt):
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        a = nt.nodes.new("ShaderNodeVertexColor")
        a.layer_name = "tint"
        nt.links.new(a.outputs["Color"], d.inputs["Color"])
        return d.outputs[0]

    def mixed_texture(nt):         # a texture on one side of the top Mix: that side's colour program
        mix = nt.nodes.new("ShaderNodeMixShader")
        d = nt.nodes.new("ShaderNodeBsdfDiffuse")
        t = nt.nodes.new("ShaderNodeTexImage")
        t.image = data_img
        t.name = "Inside"
        nt.links.new(t.outputs["Color"], d.inputs["Color"])
        nt.links.new(d.outputs[0], mix.inputs[1])
        nt.links.new(_glossy_node(nt).outputs[0], mix.inputs[2])
        return mix.outputs[0]

    def two_textures(nt):          # a texture on both sides: each stands in by its mean colour
        mix = nt.nodes.new("ShaderNodeMixShader")
        for i, name in ((1, "Inside"), (2, "Other")):
            d = nt.nodes.new("ShaderNodeBsdfDiffuse")
            t = nt.nodes.new("ShaderNodeTexImage")
            t.image, t.name = data_img, name
            nt.links.new(t.outputs["Color"], d.inputs["Color"])
            nt.links.new(d.outputs[0], mix.inputs[i])
        return mix.outputs[0]

    specs = dict(srgb=textured(srgb_img), linear=textured(data_img, "second"), attr=by_attribute,
                 vcol=by_color_attribute, mixed_texture=mixed_texture, two_textures=two_textures)
    for i, (name, build) in enumerate(specs.items()):
        obj = S.quad(name, [(3 * i, 0, 0), (3 * i + 1, 0, 0), (3 * i + 1, 0, 1), (3 * i, 0, 1)],
                     _node_material(name, build))
        me = obj.data
        for k, layer in enumerate(("first", "second")):
            uv = me.uv_layers.new(name=layer)
            uv.data.foreach_set("uv", (np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32) * (k + 1)).reshape(-1))
        me.uv_layers.active = me.uv_layers["first"]
        ca = me.color_attributes.new("tint", "FLOAT_COLOR", "POINT")
        ca.data.foreach_set("color", np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [1, 1, 1, 1]], np.float32).reshape(-1))
    ex = export(scene)
    mats = {m.name: m for m in ex.scene.materials}
    text = "\n".join(ex.warnings)
    prog = mats["srgb"].color_program
    assert isinstance(mats["srgb"].bsdf, Principled) and prog.reads(IMAGE) and prog.reads(UV)
    (t,) = prog.images
    assert t.srgb and t.pixels.shape == (2, 4, 4) and t.pixels.dtype == np.uint8
    assert np.allclose(t.pixels / 255.0, px, atol=0.5 / 255 + 1e-6)      # byte image: quantised
    (tl,) = mats["linear"].color_program.images
    assert not tl.srgb and tl.alpha == "NONE" and np.allclose(tl.pixels, px, atol=1e-6)
    for name, scale in (("srgb", 1), ("linear", 2)):                     # active UV map / named 'second'
        m = _mesh(ex, name)
        pos = np.asarray(m.positions, np.float64)[:, [0, 2]] - [3 * list(specs).index(name), 0]
        assert m.uvs is not None and m.uvs.shape == (len(m.positions), 2)
        assert np.allclose(m.uvs, pos * scale, atol=1e-6)                # this quad's UV = its position x scale
    for name in ("attr", "vcol"):
        assert mats[name].color_program.reads(VERTEX_COLOR) and isinstance(mats[name].bsdf, Diffuse)
        m = _mesh(ex, name)
        pos = np.asarray(m.positions, np.float64)[:, [0, 2]] - [3 * list(specs).index(name), 0]
        expect = {(0, 0): (1, 0, 0), (1, 0): (0, 1, 0), (1, 1): (0, 0, 1), (0, 1): (1, 1, 1)}
        for p, c in zip(np.round(pos).astype(int), np.asarray(m.colors)):
            assert np.allclose(c, expect[tuple(p)], atol=1e-6)
        assert _mesh(ex, name).uvs is None
    mt = mats["mixed_texture"]
    assert isinstance(mt.bsdf, Mix) and mt.color_program.reads(IMAGE) and mt.color_side == 0
    assert np.allclose(mt.bsdf.a.color, 1.0) and "'mixed_texture'" not in text
    two = mats["two_textures"]
    assert two.color_program is None and np.allclose(two.bsdf.a.color, px[..., :3].reshape(-1, 3).mean(0), atol=1e-5)
    assert "material 'two_textures', node 'Mix Shader': texture 'Inside' inside a mix" in text
    assert "material 'srgb'" not in text and "material 'linear'" not in text and "'attr'" not in text and "'vcol'" not in text


def test_world_environment_texture(scene):
    """An Environment Texture on the Background -> Environment with the image's pixels, top
    row first (Blender's rows run bottom-up), times the strength; byte sRGB images decoded."""
    from core.scene import Environment
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.camera((0, -8, 3), (0, 0, 0))
    rng = np.random.default_rng(5)
    px = np.concatenate([rng.random((4, 8, 3)) * 3, np.ones((4, 8, 1))], 2)
    world = _world("hdri", (1, 1, 1), 1.5)
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = _image("sky.exr", px, True)
    world.node_tree.links.new(env.outputs["Color"], bg.inputs["Color"])
    scene.world = world
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert e.strength == pytest.approx(1.5) and np.allclose(e.color, 1)
    assert e.image.shape == (4, 8, 3) and e.image.dtype == np.float32
    assert np.allclose(e.image, px[::-1, :, :3], atol=1e-6)
    assert not ex.warnings, ex.warnings
    # a byte image in sRGB is decoded to linear
    px8 = np.concatenate([rng.random((4, 8, 3)), np.ones((4, 8, 1))], 2)
    env.image = _image("sky.png", px8, False)
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    q = np.round(px8[::-1, :, :3] * 255) / 255
    lin = np.where(q <= 0.04045, q / 12.92, ((q + 0.055) / 1.055) ** 2.4)
    assert np.allclose(e.image, lin, atol=1e-5)
    # no image (magenta, as in Cycles), or a projection other than equirectangular (the
    # constant colour): one warning
    for what, setup, color in (("no image", lambda: setattr(env, "image", None), (1.5, 0, 1.5)),
                               ("mirror_ball projection", lambda: setattr(env, "projection", "MIRROR_BALL"), 1.5)):
        keep = env.image
        setup()
        ex = export(scene)
        (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
        assert e.image is None and np.allclose(np.asarray(e.color) * e.strength, color), what
        assert len([w for w in ex.warnings if "world 'hdri'" in w and what in w]) == 1, (what, ex.warnings)
        env.image, env.projection = keep, "EQUIRECTANGULAR"
    # an unsupported colour source: one warning, the constant colour
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    sky.name = "Sky"
    world.node_tree.links.new(sky.outputs[0], bg.inputs["Color"])
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert e.image is None and np.allclose(np.asarray(e.color) * e.strength, 1.5)
    assert len([w for w in ex.warnings if "world 'hdri'" in w and "'Sky'" in w]) == 1


def test_world_mapping_rotation_and_mixed_backgrounds(scene):
    """A Mapping node on the sky's vector becomes Environment.rotation (Blender's XYZ Euler,
    Rz Ry Rx; the Texture type applies the inverse); a location offset warns. A Mix Shader of
    two Backgrounds (a light-path trick) renders with its first Background and one warning."""
    from addon.export.world import euler_xyz
    from core.scene import Environment
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.camera((0, -8, 3), (0, 0, 0))
    world = _world("hdri", (1, 1, 1), 1.0)
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = _image("sky.exr", np.ones((4, 8, 4)), True)
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    coords, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
    nt.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    rot = (0.3, -0.2, 1.1)
    mapping.inputs["Rotation"].default_value = rot
    scene.world = world
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert np.allclose(e.rotation, euler_xyz(*rot)) and not ex.warnings, ex.warnings
    # Rz Ry Rx: a quarter turn about Z takes +X to +Y
    assert np.allclose(euler_xyz(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    mapping.vector_type = "TEXTURE"
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert np.allclose(e.rotation, euler_xyz(*rot).T)
    mapping.vector_type = "POINT"
    mapping.inputs["Location"].default_value = (1.0, 0.0, 0.0)
    ex = export(scene)
    assert len([w for w in ex.warnings if "location offset" in w]) == 1
    # Mix Shader of two Backgrounds: the first one stands for the world
    out = next(n for n in nt.nodes if n.type == "OUTPUT_WORLD")
    second = nt.nodes.new("ShaderNodeBackground")
    second.inputs["Color"].default_value = (0.0, 0.0, 5.0, 1.0)
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.nodes.remove(env)
    nt.links.new(bg.outputs[0], mix.inputs[1])
    nt.links.new(second.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])
    bg.inputs["Color"].default_value = (0.25, 0.5, 0.75, 1.0)
    ex = export(scene)
    (e,) = [l for l in ex.scene.lights if isinstance(l, Environment)]
    assert e.image is None and np.allclose(np.asarray(e.color) * e.strength, (0.25, 0.5, 0.75))
    assert len([w for w in ex.warnings if "first background" in w]) == 1, ex.warnings


def test_depth_of_field_and_orthographic_cameras(scene):
    from core.scene import OrthographicCamera, PinholeCamera, ThinLensCamera
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    cam = S.camera((0, -8, 3), (0, 0, 0), lens=50.0)
    cam.data.dof.use_dof = True
    cam.data.dof.aperture_fstop = 2.8
    cam.data.dof.focus_distance = 6.5
    ex = export(scene)
    c = ex.scene.camera
    assert isinstance(c, ThinLensCamera) and not ex.warnings, ex.warnings
    assert np.isclose(c.aperture_radius, 50e-3 / (2 * 2.8)) and np.isclose(c.focus_distance, 6.5)
    assert np.isclose(c.fov, 2 * math.atan(18 / 50))
    target = bpy.data.objects.new("target", None)
    S.link(target)
    target.location = (0, 0, 0)
    cam.data.dof.focus_object = target
    ex = export(scene)
    assert np.isclose(ex.scene.camera.focus_distance, math.sqrt(8 ** 2 + 3 ** 2), atol=1e-5)   # on the view axis
    assert (c.clip_start, c.clip_end) == (0.0, math.inf)       # a thin lens does not clip
    cam.data.dof.use_dof = False
    cam.data.clip_start, cam.data.clip_end = 0.25, 40.0
    c = export(scene).scene.camera
    assert type(c) is PinholeCamera and np.isclose(c.clip_start, 0.25) and np.isclose(c.clip_end, 40.0)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 7.5
    cam.data.sensor_fit = "VERTICAL"
    ex = export(scene)
    c = ex.scene.camera
    assert isinstance(c, OrthographicCamera) and np.isclose(c.ortho_scale, 7.5) and c.fov_axis == "y"
    assert np.isclose(c.clip_start, 0.25) and np.isclose(c.clip_end, 40.0)
    assert not ex.warnings, ex.warnings


def test_bad_input_names_the_object(scene):
    S.camera((0, -6, 1), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    obj = S.quad("broken", [(-1, 0, -1), (1, 0, -1), (1, 0, 1), (-1, 0, 1)])
    obj.data.vertices[0].co = (float("nan"), 0.0, 0.0)
    from addon.engine import LAST_RENDER
    with pytest.raises(RuntimeError, match="mesh 'broken'"):
        bpy.ops.render.render()
    assert "broken" in LAST_RENDER["error"]


def test_far_coordinates_name_the_object(scene):
    """A vertex at Blender's float max (what typing "inf" into a coordinate field stores)
    is finite, and an object moved 2e7 out is too, but float32 rays cannot resolve them:
    the render is refused, naming the object, the limit and why."""
    S.camera((0, -6, 1), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    S.quad("floor", [(-1, 0, -1), (1, 0, -1), (1, 0, 1), (-1, 0, 1)])
    obj = S.quad("typed_inf", [(-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1)])
    obj.data.vertices[0].co = (3.4028234663852886e38, 0.0, 0.0)
    from addon.engine import LAST_RENDER
    with pytest.raises(RuntimeError, match="mesh 'typed_inf'"):
        bpy.ops.render.render()
    assert "1e+07" in LAST_RENDER["error"] and "float32" in LAST_RENDER["error"], LAST_RENDER["error"]
    obj.data.vertices[0].co = (-1.0, 1.0, -1.0)
    obj.location = (2e7, 0.0, 0.0)
    with pytest.raises(RuntimeError, match="mesh 'typed_inf'"):
        bpy.ops.render.render()


def test_world_radiance_is_color_times_strength(scene):
    from addon.export.world import world_radiance
    world = bpy.data.worlds.new("sky")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (0.2, 0.3, 0.4, 1.0)
    bg.inputs["Strength"].default_value = 2.0
    assert np.allclose(world_radiance(world, lambda m: None), (0.4, 0.6, 0.8))
    tex = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(tex.outputs[0], bg.inputs["Color"])
    assert world_radiance(world, lambda m: None) is None          # not a constant colour


def _shader_group(name):
    """A node group: Diffuse BSDF whose colour is the group input 'Tint', out as 'BSDF'."""
    group = _node_group(name, "ShaderNodeTree", ("Tint", "NodeSocketColor"), ("BSDF", "NodeSocketShader"))
    gin = group.nodes.new("NodeGroupInput")
    gout = group.nodes.new("NodeGroupOutput")
    d = group.nodes.new("ShaderNodeBsdfDiffuse")
    reroute = group.nodes.new("NodeReroute")
    group.links.new(gin.outputs[0], reroute.inputs[0])
    group.links.new(reroute.outputs[0], d.inputs["Color"])
    group.links.new(d.outputs[0], gout.inputs[0])
    return group


def test_node_groups_reroutes_and_muted_nodes(scene):
    from core.scene import Diffuse
    S.camera((0, -12, 3), (0, 0, 0))
    S.light("POINT", (0, -3, 4), 100.0, "pt", shadow_soft_size=0.0)
    group = _shader_group("tinted")

    def plain(nt):
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = group
        g.inputs[0].default_value = (0.1, 0.6, 0.3, 1.0)
        return g.outputs[0]

    def fed(nt):
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = group
        rgb = nt.nodes.new("ShaderNodeRGB")
        rgb.outputs[0].default_value = (0.5, 0.25, 0.125, 1.0)
        nt.links.new(rgb.outputs[0], g.inputs[0])
        return g.outputs[0]

    def muted_mix(nt):             # a muted Mix Shader passes its first shader input through
        mix = nt.nodes.new("ShaderNodeMixShader")
        a = nt.nodes.new("ShaderNodeBsdfDiffuse")
        a.inputs["Color"].default_value = (0.2, 0.2, 0.9, 1.0)
        b = nt.nodes.new("ShaderNodeEmission")
        nt.links.new(a.outputs[0], mix.inputs[1])
        nt.links.new(b.outputs[0], mix.inputs[2])
        mix.mute = True
        return mix.outputs[0]

    for i, (name, build) in enumerate(dict(plain=plain, fed=fed, muted_mix=muted_mix).items()):
        bpy.ops.mesh.primitive_cube_add(location=(3 * i - 3, 0, 0))
        bpy.context.object.data.materials.append(_node_material(name, build))
    ex = export(scene)
    mats = {m.name: m for m in ex.scene.materials}
    assert not ex.warnings, ex.warnings
    assert isinstance(mats["plain"].bsdf, Diffuse) and np.allclose(mats["plain"].bsdf.color, (0.1, 0.6, 0.3), atol=1e-6)
    assert np.allclose(mats["fed"].bsdf.color, (0.5, 0.25, 0.125), atol=1e-6)
    assert np.allclose(mats["muted_mix"].bsdf.color, (0.2, 0.2, 0.9), atol=1e-6)
    assert np.allclose(mats["muted_mix"].emission, 0)


def test_light_node_emission_multiplies(scene):
    S.quad("floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)])
    S.camera((0, -8, 3), (0, 0, 0))
    lamp = S.light("POINT", (0, 0, 3), 100.0, "lamp", shadow_soft_size=0.0)
    lamp.data.use_nodes = True
    em = next(n for n in lamp.data.node_tree.nodes if n.type == "EMISSION")
    em.inputs["Strength"].default_value = 2.0
    em.inputs["Color"].default_value = (1.0, 0.5, 1.0, 1.0)
    ex = export(scene)
    (p,) = by_name(ex.scene.lights, "lamp")
    assert np.allclose(p.intensity, 100 * 2 * np.array([1.0, 0.5, 1.0]) / (4 * np.pi))


def test_a_kept_image_is_read_again_once_reloaded(scene, tmp_path):
    """What the viewport keeps of an image is read again when Blender let go of its pixels
    (a reload, which tags no image update: a file changed on disk comes in so); an image of
    the same name made anew is another image; a movie is read by every export."""
    from addon.export.images import Images, ImageStore, image_key
    path = str(tmp_path / "wood.png")
    src = S.image_from_pixels("wood_src", np.full((4, 8, 4), 0.5, np.float32), float_buffer=False)
    src.filepath_raw, src.file_format = path, "PNG"
    src.save()
    image = bpy.data.images.load(path)
    store, made = ImageStore(), []

    def export():
        store.forget_released(bpy.data.images.get)     # as the viewport does before an export
        images = Images(store)
        images.get("texture", image, lambda: made.append(1) or len(made))
        images.finish()
        return images.read
    assert export() == [image.name] and export() == []
    image.reload()
    assert export() == [image.name] and export() == []
    key = image_key(image)
    bpy.data.images.remove(image)
    image = bpy.data.images.new(key[0], 8, 4)
    assert image_key(image)[0] == key[0] and image_key(image) != key
    image.source = "MOVIE"
    assert export() == [image.name] and export() == [image.name]
