"""A Scene made ready to render: world-space triangle arrays, material tables, the emitter
list, the sensor and one Embree scene, plus the surface-interaction lookup every walk uses."""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, fields, replace

import numpy as np

from . import bsdfs, surfaces
from .shaders import run as shader_run, tables as shader_tables
from .accel import Accel
from .emitters import Emitters
from .emitters.triangles import EmissiveTriangles
from .geometry import columns, offset_rays, vectors
from .parts import TABLES, Part, TriangleTables, check_coordinates, same_fields
from .scene import Black, Diffuse, DiskLight, Glass, Material, Mirror, PointLight, RectLight, Scene, SceneError
from .scene import Environment, OrthographicCamera, SphereLight, SpotLight, SunLight, ThinLensCamera
from .sensors import Orthographic, Pinhole, ThinLens
from .transparency import TransparentAccel

DISK_SEGMENTS = 96
# the emission program evaluations a scene spends on its textured emitters' mean radiance
EMISSION_SAMPLES = 1 << 16

def sensor(camera):
    """The core sensor of a scene camera."""
    if isinstance(camera, ThinLensCamera):
        return ThinLens(camera)
    if isinstance(camera, OrthographicCamera):
        return Orthographic(camera)
    return Pinhole(camera)


@dataclass
class Surface:
    """Surface points hit by rays (structure of arrays)."""
    tri: np.ndarray     # (N,) scene triangle
    p: np.ndarray       # (N, 3)
    ng: np.ndarray      # (N, 3) unit geometric normal (triangle winding)
    ns: np.ndarray      # (N, 3) unit shading normal, in ng's hemisphere
    mat: np.ndarray     # (N,) material index
    color: np.ndarray = None   # (N, 3) shading colour (material x texture x vertex colour)
    inputs: np.ndarray = None  # (N, 3) BSDF inputs where the material computes them (BsdfParams.inputs)


class _Table:
    """Per-material BSDF parameters (the rows of bsdfs.BsdfParams). Each material maps to
    the simplest kind that describes it (a smooth Glossy is a MIRROR, a Principled with
    metallic 1 a CONDUCTOR, ...), so pure-delta materials have delta kinds; inline Mix
    components become extra rows after the scene's materials. A material whose roughness,
    metallic or transmission a node graph computes (Material.input_program) keeps its
    general rough kind, whatever the values at hand: they change from point to point."""

    def __init__(self, materials):
        self.rows = []
        self.n_scene = len(materials)
        for m in materials:
            self.rows.append(None)
        for i, m in enumerate(materials):
            _check_components(m, materials)
            textured = getattr(m, "color_program", None) is not None or \
                getattr(m, "base_color_texture", None) is not None or bool(getattr(m, "use_vertex_color", False))
            self.rows[i] = self.row(m.bsdf, getattr(m, "input_program", None) is not None,
                                    getattr(m, "color_side", None), textured)

    def add(self, bsdf) -> int:
        self.rows.append(None)
        i = len(self.rows) - 1
        self.rows[i] = self.row(bsdf)
        return i

    def row(self, b, point_inputs=False, color_side=None, textured=False):
        from .scene import Glossy, Mix, Principled, RoughGlass
        from .bsdfs.microfacet import ALPHA_DELTA
        r = dict(kind=bsdfs.DIFFUSE, color=(0.0, 0.0, 0.0), ior=1.0, alpha=0.0, metallic=0.0,
                 transmission=0.0, specular=1.0, transmission_only=False, mix_a=0, mix_b=0, mix_factor=0.0,
                 multiscatter=False, principled_v1=False, point_inputs=point_inputs, color_side=-1, coat=0.0,
                 coat_alpha=0.0,
                 coat_ior=1.5, coat_tint=(1.0, 1.0, 1.0))
        rough_kind = lambda alpha: point_inputs or alpha >= ALPHA_DELTA
        if isinstance(b, Black):
            return r    # a black diffuse surface: one BSDF kind less to dispatch over
        if isinstance(b, Mix):
            a = int(b.a) if isinstance(b.a, (int, np.integer)) else self.add(b.a)
            c = int(b.b) if isinstance(b.b, (int, np.integer)) else self.add(b.b)
            # colour 1: the per-hit colour of a Mix row is its material's texture x vertex
            # colour, which bsdfs.mix multiplies into both components' colours
            r.update(kind=bsdfs.MIX, mix_a=a, mix_b=c, mix_factor=float(b.factor), color=(1.0, 1.0, 1.0),
                     color_side=-1 if color_side is None else int(color_side))
            return r
        r["color"] = tuple(np.asarray(b.color, np.float64))
        if isinstance(b, Diffuse):
            pass
        elif isinstance(b, Mirror):
            r["kind"] = bsdfs.MIRROR
        elif isinstance(b, Glass):
            r.update(kind=bsdfs.GLASS, ior=float(b.ior))
        elif isinstance(b, Glossy):
            alpha = float(b.roughness) ** 2
            r.update(kind=bsdfs.CONDUCTOR if rough_kind(alpha) else bsdfs.MIRROR, alpha=alpha)
        elif isinstance(b, RoughGlass):
            alpha = float(b.roughness) ** 2
            r.update(kind=bsdfs.DIELECTRIC if rough_kind(alpha) else bsdfs.GLASS, alpha=alpha,
                     ior=float(b.ior), transmission_only=bool(b.refraction_only))
        elif isinstance(b, Principled):
            alpha = float(b.roughness) ** 2
            met, tr = float(b.metallic), float(b.transmission)
            r.update(kind=bsdfs.PRINCIPLED, alpha=alpha, ior=float(b.ior), metallic=met,
                     transmission=tr, specular=float(b.specular), multiscatter=bool(b.multiscatter),
                     principled_v1=bool(b.v1), coat=float(b.coat),
                     coat_alpha=max(float(b.coat_roughness) ** 2, ALPHA_DELTA), coat_ior=float(b.coat_ior),
                     coat_tint=tuple(np.asarray(b.coat_tint, np.float64)))
            rough = alpha >= ALPHA_DELTA
            if point_inputs or b.coat > 0:      # a coat keeps the layered kind
                pass
            elif met == 1.0 and not b.v1:   # the pure lobes have their own kinds (cheaper, delta when smooth)
                # the mirror's metallic 1: the Principled metal's Schlick tint
                r.update(kind=bsdfs.CONDUCTOR if rough else bsdfs.MIRROR, metallic=0.0 if rough else 1.0)
            elif tr == 1.0 and (b.v1 or np.allclose(r["color"], 1.0) and not textured):
                # (a tinted glass keeps the Principled kind: its reflection is untinted, its
                # refraction tinted by sqrt(c), which the pure glass kinds do not model)
                r.update(kind=bsdfs.DIELECTRIC if rough else bsdfs.GLASS, transmission=0.0,
                         color=tuple(np.asarray(r["color"]) * 1.0))
            elif tr == 1.0 and met == 0.0 and not rough:
                r["delta_only"] = True      # smooth glass alone: no non-delta lobe
        return r

    def params(self) -> bsdfs.BsdfParams:
        R = self.rows
        col = lambda k, dt: np.array([r[k] for r in R], dt)
        p = bsdfs.BsdfParams(col("kind", np.int8), col("color", np.float32).reshape(-1, 3), col("ior", np.float32),
                             col("alpha", np.float32), col("metallic", np.float32), col("transmission", np.float32),
                             col("specular", np.float32), col("transmission_only", bool), col("mix_a", np.int32),
                             col("mix_b", np.int32), col("mix_factor", np.float32),
                             multiscatter=col("multiscatter", bool), principled_v1=col("principled_v1", bool),
                             point_inputs=col("point_inputs", bool), color_side=col("color_side", np.int8),
                             coat=col("coat", np.float32),
                             coat_alpha=col("coat_alpha", np.float32), coat_ior=col("coat_ior", np.float32),
                             coat_tint=col("coat_tint", np.float32).reshape(-1, 3))
        # pure delta: delta kinds, smooth Principled glass, and Mixes whose weighted components
        # are all pure delta
        d = p.delta_only | np.array([bool(r.get("delta_only", False)) for r in R], bool)
        for _ in range(len(R)):
            point = p.point_inputs      # a factor per point: both components count
            mixd = (p.kind == bsdfs.MIX) & np.where((p.mix_factor < 1) | point, d[p.mix_a], True) & \
                np.where((p.mix_factor > 0) | point, d[p.mix_b], True)
            new = np.where(p.kind == bsdfs.MIX, mixd, d)
            if np.array_equal(new, d):
                break
            d = new
        p.delta_only = d
        return p


def _check_components(material, materials) -> None:
    """A Mix component given as another material's index takes that material's BSDF, not
    its per-point programs: refuse one that has them rather than render it otherwise."""
    from .scene import Mix
    b = material.bsdf
    if not isinstance(b, Mix):
        return
    for c in (b.a, b.b):
        if isinstance(c, (int, np.integer)) and 0 <= int(c) < len(materials):
            other = materials[int(c)]
            progs = [n for n in ("input_program", "normal_program") if getattr(other, n, None) is not None]
            if progs:
                raise SceneError(f"material '{material.name}': its Mix component is material '{other.name}', whose "
                                 f"{' and '.join(progs)} the core runs only for a material's own BSDF; give the Mix "
                                 f"that material's BSDF without them, or render it on its own")


def _bsdf_table(materials):
    t = _Table(materials).params()
    return t.kind, t.color, t.ior


def _rect_triangles(light: RectLight):
    c = np.asarray(light.corner, np.float64)
    u = np.asarray(light.edge_u, np.float64)
    v = np.asarray(light.edge_v, np.float64)
    pts = np.array([c, c + u, c + u + v, c + v])
    return pts, np.array([[0, 1, 2], [0, 2, 3]])


def _disk_triangles(light: DiskLight):
    n = np.asarray(light.normal, np.float64)
    n /= np.linalg.norm(n)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(n, a)
    t /= np.linalg.norm(t)
    b = np.cross(n, t)
    k = DISK_SEGMENTS
    # the polygon's radius is enlarged so its area is exactly pi r^2 (power is preserved)
    r = float(light.radius) * np.sqrt(2 * np.pi / (k * np.sin(2 * np.pi / k)))
    phi = 2 * np.pi * np.arange(k) / k
    ring = np.asarray(light.center, np.float64) + r * (np.cos(phi)[:, None] * t + np.sin(phi)[:, None] * b)
    pts = np.vstack([np.asarray(light.center, np.float64), ring])
    idx = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    return pts, idx


def _same_lights(a, b) -> bool:
    """Whether two lists of analytic lights (dataclasses) hold the same values."""
    return len(a) == len(b) and all(
        type(x) is type(y) and same_fields(x, y, [f.name for f in fields(x)]) for x, y in zip(a, b))


class PreparedScene:
    """`reuse`: a PreparedScene made before with `reusable` (the rendered viewport, whose
    scene changes edit by edit). The scene's triangles come in parts (core.parts: a mesh
    instance, a light shape); where `reuse` had the same parts with the same triangle
    counts (and a movable Embree scene, when geometry moved), its tables pass on to the new
    scene, which writes the rows of the parts that differ only, and Embree's scenes are
    kept (a material, light colour or world edit) or moved part by part (a moved object).
    A scene is reused once; it and its with_camera views render only until a scene moves
    parts in the Embree scene they share (the viewport renders its latest scene alone). A
    reusable scene holds on to its parts' arrays to compare them: change them by new
    arrays, not in place."""

    def __init__(self, scene: Scene, reuse: "PreparedScene" = None, reusable: bool = False):
        t_start = time.perf_counter()
        scene.validate()
        self.scene = scene
        materials = list(scene.materials)
        parts = [Part(m.positions, m.indices, m.material, f"mesh '{m.name}'", m.normals, m.transform, m.uvs, m.colors,
                      m.texture_space, m.object_color, m.object_random, m.tangents) for m in scene.meshes]
        # lights the emitter list handles analytically (points, spheres, spots, sun, world)
        analytic = [l for l in scene.lights if isinstance(l, (PointLight, SphereLight, SpotLight, SunLight, Environment))]
        # light shapes (rectangles, disks) come after all geometry: the Embree scene of the
        # geometry is the first n_blockers triangles, the light shapes have their own
        self.n_blockers = sum(p.count for p in parts)
        self.n_geometry_parts = len(parts)
        shapes = [l for l in scene.lights if isinstance(l, (RectLight, DiskLight))]
        self.black_material = -1
        if analytic or shapes:   # what an escaped camera path's last vertex is: it absorbs
            materials.append(Material(name="(lights)", bsdf=Black()))
            self.black_material = len(materials) - 1
        shape_visible = []
        for light in shapes:
            materials.append(Material(name=f"{light.name} (emitter)", bsdf=Black(),
                                      emission=light.radiance, emission_two_sided=False))
            pts, idx = _rect_triangles(light) if isinstance(light, RectLight) else _disk_triangles(light)
            parts.append(Part(pts, idx, len(materials) - 1, f"light '{light.name}'"))
            shape_visible.append(np.full(len(idx), bool(getattr(light, "camera_visible", True))))
        self.n_triangles = sum(p.count for p in parts)
        if self.n_triangles == 0 and not analytic:
            raise SceneError("scene is empty: no geometry and no lights")

        changed = self._changed_parts(reuse, parts)
        like = None
        if changed is not None:     # taken first: a scene whose rows a failure left half written is not reused
            like, reuse.tables = reuse.tables, None
        tables = TriangleTables(parts, like, changed)
        tri, tables.tri = tables.tri, None
        self._take_tables(tables, keep=reusable or reuse is not None)
        self.materials = materials
        self._material_tables(materials, reuse)
        self.tri_part, *self.part_arrays = shader_tables.part_data(parts, [p.count for p in parts])
        # what the data passes read of each part and material (light shapes: 0, no UVs)
        self.part_pass_index = np.array([m.pass_index for m in scene.meshes] + [0] * (len(parts) - len(scene.meshes)),
                                        np.float32)
        self.part_has_uv = np.array([p.uvs is not None for p in parts], bool)
        # triangles of holdout meshes (Mesh.holdout); None: the scene has none
        hold = np.array([bool(m.holdout) for m in scene.meshes] + [False] * (len(parts) - len(scene.meshes)), bool)
        self.tri_holdout = hold[self.tri_part] if hold.any() else None
        # triangles camera rays pass (Mesh.camera_visible off); None: the scene has none
        hidden = np.array([not m.camera_visible for m in scene.meshes] + [False] * (len(parts) - len(scene.meshes)),
                          bool)
        self.tri_camera_hidden = hidden[self.tri_part] if hidden.any() else None
        self.mat_pass_index = np.array([m.pass_index for m in materials], np.float32)
        self.geometry = surfaces.geometry(self, like=reuse)
        self._fold_constant_programs()
        # a mapped normal differs from the triangle's: the walks keep both
        self.any_normals = self.any_normals or bool((self.shaders.mat_prog[:, shader_tables.NORMAL] >= 0).any())
        lo, hi = self._bounds(tables.box(), analytic, scene.camera)
        accel = self._kept_accel(tri, reuse, changed)
        lights_like = reuse.emitters if reuse is not None and _same_lights(analytic, reuse._emitter_parts[1]) else None
        self._emitters_camera_accel(scene, tri, analytic, shape_visible, lo, hi, t_start, accel, reusable, lights_like)

    def _take_tables(self, tables: TriangleTables, keep: bool) -> None:
        """The per-triangle arrays as attributes (what the walks read); `keep`: the tables
        themselves too, for a later scene of the same parts."""
        for name in TABLES:
            setattr(self, name, getattr(tables, name))
        self.any_normals = bool(self.has_normals.any())
        self.part_start = tables.start
        self.tables = tables if keep else None

    def _changed_parts(self, reuse, parts) -> "list | None":
        """The parts that differ from `reuse`'s, or None where they cannot be followed part
        by part (no reuse, another count of parts or of triangles in one, or moved geometry
        in an Embree scene that is not movable). A changed light shape brings all of them
        (Embree's scene of the light shapes is made again of all)."""
        if reuse is None or reuse.tables is None or reuse.accel is None:
            return None
        old = reuse.tables.parts
        if reuse.n_geometry_parts != self.n_geometry_parts or len(old) != len(parts) or \
                any(a.count != b.count for a, b in zip(parts, old)):
            return None
        changed = [k for k, (a, b) in enumerate(zip(parts, old)) if not a.same(b)]
        shapes = range(self.n_geometry_parts, len(parts))
        if any(k >= self.n_geometry_parts for k in changed):
            changed = [k for k in changed if k < self.n_geometry_parts] + list(shapes)
        if any(k < self.n_geometry_parts for k in changed) and not reuse.accel.movable:
            return None      # Embree is built anew, of every part's triangles
        return changed

    def _kept_accel(self, tri, reuse, changed):
        """Embree's scenes of `reuse`, moved to this scene's triangles, or None (build
        anew). Sets accel_reused (the scenes are kept) and accel_moved (parts moved)."""
        self.accel_reused = self.accel_moved = False
        if changed is None:         # (_changed_parts: not None only where reuse's Embree can follow)
            return None
        geometry = [k for k in changed if k < self.n_geometry_parts]
        accel = reuse.accel.accel if isinstance(reuse.accel, TransparentAccel) else reuse.accel
        if changed:          # moved under it: `reuse` renders no more
            reuse.accel = None
            accel.move(tri, self.tables.ranges(geometry), lights=len(geometry) < len(changed))
        self.accel_reused, self.accel_moved = True, bool(changed)
        return accel

    def _fold_constant_programs(self) -> None:
        """Programs that read nothing of the shading point run once, here: their result
        becomes the material's colour, its table's alpha, metallic and transmission, a
        factor of its emission, or its coverage (alpha)."""
        sh = self.shaders
        mats, progs = sh.constant_rows(shader_tables.COLOR)
        if len(mats):
            out = np.empty((len(mats), 3), np.float32)
            shader_run.constant_rows(self.geometry, progs, False, out)
            self.mat_color[mats] = out
            sh.mat_prog[mats, shader_tables.COLOR] = -1
        mats, progs = sh.constant_rows(shader_tables.INPUTS)
        if len(mats):
            out = np.empty((len(mats), 3), np.float32)
            shader_run.constant_rows(self.geometry, progs, True, out)
            t = self.table      # new arrays: the compiled record notices them
            alpha, met, tr, point = t.alpha.copy(), t.metallic.copy(), t.transmission.copy(), t.point_inputs.copy()
            factor = t.mix_factor.copy()
            from .bsdfs.microfacet import ALPHA_DELTA
            kind, a = t.kind[mats], out[:, 0] ** 2
            # a lone rough lobe stays rough (leaf.row's rule); a Mix takes its factor
            alpha[mats] = np.where(kind == bsdfs.PRINCIPLED, a, np.maximum(a, ALPHA_DELTA))
            met[mats], tr[mats], point[mats] = out[:, 1], out[:, 2], False
            factor[mats] = np.where(kind == bsdfs.MIX, out[:, 0], factor[mats])
            t.alpha, t.metallic, t.transmission, t.point_inputs, t.mix_factor = alpha, met, tr, point, factor
            sh.mat_prog[mats, shader_tables.INPUTS] = -1
        mats, progs = sh.constant_rows(shader_tables.ALPHA)
        if len(mats):
            out = np.empty((len(mats), 3), np.float32)
            shader_run.constant_rows(self.geometry, progs, False, out)
            self.mat_alpha[mats] = np.clip(np.nan_to_num(out[:, 0]), 0, 1)    # in place: the Geometry holds it
            sh.mat_prog[mats, shader_tables.ALPHA] = -1
        mats, progs = sh.constant_rows(shader_tables.EMISSION)
        if len(mats):
            out = np.empty((len(mats), 3), np.float32)
            shader_run.constant_rows(self.geometry, progs, False, out)
            self.mat_emission[mats] = self.mat_emission[mats] * np.maximum(np.nan_to_num(out), 0)
            sh.mat_prog[mats, shader_tables.EMISSION] = -1

    def _material_tables(self, materials, reuse=None):
        table = _Table(materials)
        self.table = table.params()
        self.table.table = self.table
        self.table.color = columns(self.table.color)
        self.mat_kind, self.mat_color, self.mat_ior = self.table.kind, self.table.color, self.table.ior
        self.mat_delta = self.table.delta_only          # no non-delta lobe: not connectable
        progs = shader_tables.programs(materials, np.asarray(self.mat_color))
        self.shaders = shader_tables.build(progs, reuse.shaders if reuse is not None else None)
        self.mat_emission = np.array([np.asarray(m.emission, np.float32) for m in materials], np.float32).reshape(-1, 3)
        self.mat_emission = columns(self.mat_emission)
        self.mat_two_sided = np.array([m.emission_two_sided for m in materials], bool)
        self.mat_alpha = np.array([float(getattr(m, "alpha", 1.0)) for m in materials], np.float32)
        self.mat_holdout = np.array([bool(getattr(m, "holdout", False)) for m in materials], bool)
        # a mapped normal is kept valid for the view where a lobe is not diffuse (as Cycles)
        self.mat_valid_normal = np.array([getattr(m, "valid_normals", True) for m in materials], bool) & \
            (np.asarray(self.mat_kind[:len(materials)]) != bsdfs.DIFFUSE)

    def _bounds(self, box, analytic, camera):
        """The box around the geometry (`box`: lo, hi or None), the camera and the
        point-like lights (refusing coordinates the float32 geometry cannot hold). An
        orthographic camera stays out of it: no light at infinity reaches it directly, and
        its film plane may lie far out (a free orthographic view starts half its clip end
        behind the view point)."""
        lo, hi = box if box is not None else (np.zeros(3), np.zeros(3))
        cam = np.asarray(camera.position, np.float64)
        check_coordinates(cam[None], "camera", "its position is")
        if not isinstance(camera, OrthographicCamera):
            lo, hi = np.minimum(lo, cam), np.maximum(hi, cam)
        for l in analytic:     # point and sphere lights belong to the scene's extent
            if hasattr(l, "position"):
                check_coordinates(np.asarray(l.position, np.float64)[None], f"light '{l.name}'", "its position is")
                r = float(getattr(l, "radius", 0.0))
                lo = np.minimum(lo, np.asarray(l.position, np.float64) - r)
                hi = np.maximum(hi, np.asarray(l.position, np.float64) + r)
        if box is None and not any(hasattr(l, "position") for l in analytic):
            lo, hi = cam - 1, cam + 1
        self._set_bounds(lo, hi)
        return lo, hi

    def _set_bounds(self, lo, hi) -> None:
        self.bounds, self.extent = (lo, hi), float(np.linalg.norm(hi - lo))

    def _emitters_camera_accel(self, scene, tri, analytic, shape_visible, lo, hi, t_start, accel=None,
                               movable=False, lights_like=None):
        """Emitters, camera and Embree (`accel`: the Embree scenes of these triangles,
        kept; else built, `movable` part by part; `lights_like`: emitters of the same
        analytic lights, whose tables are kept)."""
        emits = self.mat_emission.max(1) > 0
        # (a degenerate triangle has no normal: it emits nothing)
        emissive = np.nonzero(emits[self.tri_mat] & (self.area > 0))[0]
        # the light shape (rectangle, disk) of each emissive triangle, -1 for geometry (the light tree)
        group = np.searchsorted(self.part_start[self.n_geometry_parts:-1], emissive, side="right") - 1
        scale = self.mat_emission[self.tri_mat[emissive]]
        prog = self.shaders.mat_prog[self.tri_mat[emissive], shader_tables.EMISSION]
        em_tris = EmissiveTriangles(
            emissive, self.p0[emissive], self.e1[emissive], self.e2[emissive], self.ng[emissive],
            self.area[emissive], self._mean_emission(emissive, prog, scale),
            self.mat_two_sided[self.tri_mat[emissive]], self.n_triangles, group=group, prog=prog, scale=scale,
            shading=self.geometry)
        self._emitter_parts = (em_tris, analytic, np.concatenate([np.ones(self.n_blockers, bool)] + shape_visible))
        self._build_emitters(lo, hi, like=lights_like)
        # camera rays may cross lights (shapes or spheres) on their way: the walk looks
        self.has_light_shapes = len(tri) > self.n_blockers or len(self.emitters.spheres) > 0
        self.warnings = []
        if self.emitters.empty:
            self.warnings.append("scene has no light: no emitter with positive power, the image is black")

        self.camera = sensor(scene.camera)
        if accel is None:
            accel = Accel(tri, self.n_blockers, parts=self.part_start[:-1] if movable else None)
        self.accel = accel
        # surfaces rays may pass through: every query follows them (core.transparency)
        self.has_alpha = bool((self.mat_alpha < 1).any() or (self.shaders.mat_prog[:, shader_tables.ALPHA] >= 0).any())
        if self.has_alpha or self.tri_camera_hidden is not None:
            self.accel = TransparentAccel(accel, self.geometry, self.tri_bound, scene.transparent_max_bounces,
                                          alpha=self.has_alpha, hidden=self.tri_camera_hidden)
        if self.tri_camera_hidden is not None and getattr(self.camera, "hittable", False):
            # light paths cross the lens from the surface they leave, which may be one the
            # camera does not see: technique t = 0 is off (every other technique samples
            # those paths, and the MIS weights count t = 0 out)
            self.camera.hittable = False
            self.warnings.append("depth of field with objects hidden from the camera: light paths do not hit "
                                 "the lens (technique t = 0 is off; the image is unbiased without it)")
        # what a worker process pays to hold this scene (render.py weighs it against the render)
        self.build_seconds = time.perf_counter() - t_start

    def _mean_emission(self, emissive, prog, scale) -> np.ndarray:
        """The mean radiance of each emissive triangle (its power and the light tree's
        weight): scale, x the mean of its emission program where it has one."""
        out = np.array(scale, np.float32)
        textured = np.flatnonzero(prog >= 0)
        if len(textured):
            # about EMISSION_SAMPLES points per scene, 4 .. 16 per side of each triangle
            side = int(np.clip(np.sqrt(EMISSION_SAMPLES / len(textured)), 4, 16))
            mean = np.empty((len(textured), 3), np.float32)
            shader_run.emission_means(self.geometry, prog[textured], emissive[textured].astype(np.int64), side, mean)
            out[textured] = out[textured] * mean
        return out

    def _build_emitters(self, lo, hi, like=None) -> None:
        """The emitters of the scene in the box lo .. hi: lights at infinity start their
        paths from its (slightly enlarged) bounding sphere (`like`: the emitters of another
        box, whose light tables are kept)."""
        em_tris, analytic, tri_camera_visible = self._emitter_parts
        self._set_bounds(lo, hi)
        self.bound_center = 0.5 * (lo + hi)
        self.bound_radius = max(0.5 * self.extent * 1.01, 1e-3)
        self.emitters = Emitters(tris=em_tris, lights=analytic, center=self.bound_center, radius=self.bound_radius,
                                 like=like)
        # which scene triangles camera rays see (all geometry; light shapes by their flag)
        self.emitters.tri_camera_visible = tri_camera_visible

    def with_camera(self, camera) -> "PreparedScene":
        """This scene seen through another camera (a moved viewport): the tables and Embree
        are shared. A camera outside the box the scene was prepared for (not an orthographic
        one, see _bounds) grows the box, and with lights at infinity, which start their paths
        around it, the emitters are made again for the new box."""
        camera.validate()
        pos = np.asarray(camera.position, np.float64)
        check_coordinates(pos[None], "camera", "its position is")
        lo, hi = self.bounds
        out = copy.copy(self)
        if not isinstance(camera, OrthographicCamera) and (np.any(pos < lo) or np.any(pos > hi)):
            lo, hi = np.minimum(lo, pos), np.maximum(hi, pos)
            if self.emitters.has_infinite:
                out._build_emitters(lo, hi, like=self.emitters)
            else:
                out._set_bounds(lo, hi)
        out.scene = replace(self.scene, camera=camera)
        out.camera = sensor(camera)
        out.tables = None        # a view renders; the scene it was made of is the one to reuse
        return out

    # ------------------------------------------------------------------ surface lookup
    def surface(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> Surface:
        """Surface points of triangles tri at barycentrics (u, v) (core.surfaces), shaded
        as a light path's hits (no direction to keep a mapped normal valid for)."""
        n = len(tri)
        h = surfaces.hits_out(n)
        tri = np.asarray(tri, np.intp)
        h.tri[:], h.u[:], h.v[:] = tri, u, v
        surfaces.surface_rows(self.geometry, tri, h.u, h.v, h.p, h.ng, h.ns, h.mat, h.color)
        if self.shaders.active:
            h.wprev[:] = h.ns
            shader_run.shade_rows(self.geometry, h, False)
        return Surface(tri, h.p, h.ng, h.ns, h.mat, h.color, h.inputs)

    def surface_points(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Points of triangles tri at barycentrics (u, v), float32 (as the walk's hits)."""
        p = vectors(len(tri))
        surfaces.point_rows(self.geometry, np.asarray(tri, np.intp), u, v, p)
        return p

    def connectable(self, mat: np.ndarray) -> np.ndarray:
        """Vertices whose material has a non-delta part (a connection can end there)."""
        return ~self.mat_delta[mat.astype(np.intp, copy=False)]    # int32 indices are slow

    def offset(self, p: np.ndarray, ng: np.ndarray, d: np.ndarray, tri=None) -> np.ndarray:
        """Move ray origins off the surface, each by its own float32 bound (geometry.offset_rays;
        tri: the points' triangles, -1 for none), to the side direction d leaves towards (a
        reflection's or a transmission's)."""
        return offset_rays(p, ng, d, None if tri is None else self.tri_bound[tri])

    def bsdf_params(self, mat: np.ndarray, color=None, inputs=None) -> bsdfs.BsdfParams:
        """Material parameters of surface points; `color` and `inputs` override the
        materials' own (the subpaths store each vertex's shading colour and BSDF inputs)."""
        m = self.table.take(mat)
        if color is not None:
            m.color = color
        if inputs is not None:
            m.inputs = inputs
        return m
