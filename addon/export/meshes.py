"""Evaluated Blender geometry to core Meshes: loop triangles, shading normals, materials.

Per-vertex work is numpy over foreach_get buffers. Each distinct evaluated geometry is read
once and shared by all its instances (the core receives one Mesh per instance, with the
instance's world matrix; it re-winds mirrored instances itself).

Normals follow what Blender shades: an all-flat mesh is passed without normals (the core
shades flat); a mesh shaded by vertex normals only shares vertices; anything else (sharp
edges, auto smooth, custom normals, mixed flat and smooth faces) is split per triangle
corner with the corner normals, flat triangles getting their own triangle normal as in
Cycles.

UVs and vertex colours are read only for meshes whose materials use them (an Image Texture
or a Color Attribute / Attribute node): the core takes them per vertex, while Blender's UVs
(and corner-domain colours) live on face corners, so such meshes are split per triangle
corner, each corner carrying its own UV, colour and normal.

A shading normal more than 90 degrees from its face (custom normals bent too far) would
shade the face black; it is mirrored into the face's side, with a warning. Faces whose
material has no surface (volume only, transparent) are left out, as Cycles lets rays pass.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .._core import core_import

CONVERTED = {"CURVE", "SURFACE", "FONT", "META"}     # turned into meshes with to_mesh()
MESH_LIKE = {"MESH"} | CONVERTED
NOT_YET = {"CURVES": "hair curves", "POINTCLOUD": "point clouds", "VOLUME": "volumes"}


@dataclass
class MeshArrays:
    positions: np.ndarray            # (N, 3) float32, object space
    indices: np.ndarray              # (M, 3) int64
    normals: Optional[np.ndarray]    # (N, 3) float32 or None (flat)
    material_slot: np.ndarray        # (M,) material slot index per triangle
    uvs: Optional[np.ndarray] = None     # (N, 2) float32 per vertex
    colors: Optional[np.ndarray] = None  # (N, 3) float32 linear, per vertex
    tangents: Optional[np.ndarray] = None  # (N, 4) float32 per vertex: the UV map's tangent and sign


def _get(collection, attr, n, dtype, width=1):
    buf = np.empty(n * width, dtype)
    if n:
        collection.foreach_get(attr, buf)
    return buf.reshape(n, width) if width > 1 else buf


def _corner_normals(mesh, n_loops):
    """Per-corner (loop) normals as Blender shades them, for every Blender version."""
    if hasattr(mesh, "corner_normals"):                     # Blender >= 4.1
        return _get(mesh.corner_normals, "vector", n_loops, np.float32, 3)
    if hasattr(mesh, "calc_normals_split"):                 # Blender < 4.1
        mesh.calc_normals_split()
        return _get(mesh.loops, "normal", n_loops, np.float32, 3)
    return None


def _shaded_by_vertex_normals(mesh) -> bool:
    """True when every face is shaded by plain vertex normals (no sharp edges or custom normals)."""
    domain = getattr(mesh, "normals_domain", None)          # Blender >= 4.1
    if domain is not None:
        return domain == "POINT"
    if getattr(mesh, "use_auto_smooth", False) or getattr(mesh, "has_custom_normals", False):
        return False
    return True     # callers check that every face is smooth


def _uv_corners(mesh, name, n_loops, where, warn):
    """(n_loops, 2) float32 UVs of the named UV map ('' = the active render one), or None."""
    layers = getattr(mesh, "uv_layers", None)
    if layers is None or len(layers) == 0:
        warn(f"{where}: has no UV map but its material uses an image texture; the texture is read at UV (0, 0)")
        return np.zeros((n_loops, 2), np.float32)
    layer = layers.get(name) if name else None
    if name and layer is None:
        warn(f"{where}: has no UV map '{name}'; using the default one")
    if layer is None:
        layer = next((l for l in layers if getattr(l, "active_render", False)), None) or layers.active or layers[0]
    return _get(layer.data, "uv", n_loops, np.float32, 2)


def _uv_layer(mesh, name):
    """The UV layer named `name` ('' or missing: the active render one), or None."""
    layers = getattr(mesh, "uv_layers", None)
    if layers is None or len(layers) == 0:
        return None
    layer = layers.get(name) if name else None
    return layer or next((l for l in layers if getattr(l, "active_render", False)), None) or layers.active or layers[0]


def _corner_tangents(mesh, arrays, uv_map, where, warn):
    """(3 M, 4) per-corner tangents and bitangent signs of `arrays` (per-corner rows, as
    mesh_arrays makes them with a UV map): Blender's MikkTSpace ones, as Cycles reads them;
    where Blender cannot compute those (faces of more than four corners), each triangle's
    own from its UV derivatives, with a warning."""
    layer = _uv_layer(mesh, uv_map)
    n_loops = len(mesh.loops)
    tl = _get(mesh.loop_triangles, "loops", len(mesh.loop_triangles), np.int32, 3).reshape(-1)
    if layer is not None:
        try:
            mesh.calc_tangents(uvmap=layer.name)
            t = _get(mesh.loops, "tangent", n_loops, np.float32, 3)
            sign = _get(mesh.loops, "bitangent_sign", n_loops, np.float32)
            return np.concatenate([t, sign[:, None]], 1)[tl]
        except RuntimeError as exc:
            warn(f"{where}: Blender cannot compute its tangents for the normal map ({exc}); using each "
                 f"triangle's own (faceted where Cycles' are smooth)")
    return _triangle_tangents(arrays.positions.reshape(-1, 3, 3), arrays.uvs.reshape(-1, 3, 2),
                              None if arrays.normals is None else arrays.normals.reshape(-1, 3, 3))


def _triangle_tangents(p, uv, n):
    """(3 M, 4) tangents (the direction of increasing u) and signs of triangles p (M, 3, 3)
    with UVs uv (M, 3, 2) and corner normals n (None: the face normal)."""
    p, uv = p.astype(np.float64), uv.astype(np.float64)
    dp1, dp2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    du1, dv1 = uv[:, 1, 0] - uv[:, 0, 0], uv[:, 1, 1] - uv[:, 0, 1]
    du2, dv2 = uv[:, 2, 0] - uv[:, 0, 0], uv[:, 2, 1] - uv[:, 0, 1]
    det = du1 * dv2 - du2 * dv1
    r = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1.0, det), 0.0)[:, None]
    t = (dp1 * dv2[:, None] - dp2 * dv1[:, None]) * r
    b = (dp2 * du1[:, None] - dp1 * du2[:, None]) * r
    face = np.cross(dp1, dp2)
    nrm = np.repeat(face[:, None], 3, 1) if n is None else n.astype(np.float64)
    tt = np.repeat(t[:, None], 3, 1)
    tt = tt - nrm * (np.sum(tt * nrm, 2, keepdims=True) / np.maximum(np.sum(nrm * nrm, 2, keepdims=True), 1e-30))
    tt /= np.maximum(np.linalg.norm(tt, axis=2, keepdims=True), 1e-30)
    sign = np.where(np.sum(np.cross(nrm, tt) * b[:, None], 2) < 0, -1.0, 1.0)
    # no UV gradient (a triangle degenerate in UV, a mesh without UVs): sign 0, no tangent
    # (the normal map then leaves the mesh's normal, as Cycles without tangents)
    sign = np.where((r[:, 0] == 0)[:, None] | (np.linalg.norm(tt, axis=2) < 0.5), 0.0, sign)
    return np.concatenate([tt, sign[..., None]], 2).reshape(-1, 4).astype(np.float32)


def _default_color_name(mesh):
    ca = getattr(mesh, "color_attributes", None)
    if ca is None:
        return None
    name = getattr(ca, "default_color_name", None)      # Blender >= 3.5
    if name:
        return name
    idx = getattr(ca, "render_color_index", -1)
    if 0 <= idx < len(ca):
        return ca[idx].name
    return ca[0].name if len(ca) else None


def _color_attribute(mesh, name, n_vert, n_loops, where, warn):
    """('POINT' | 'CORNER', (n, 3) float32 linear colours) of a colour attribute ('' = the
    default colour attribute), or None with a warning."""
    if not name:
        name = _default_color_name(mesh)
    attrs = getattr(mesh, "attributes", None)
    attr = attrs.get(name) if (attrs is not None and name) else None
    if attr is None:
        warn(f"{where}: has no colour attribute '{name or ''}' that its material reads; black, as in Cycles")
        return "POINT", np.zeros((n_vert, 3), np.float32)
    domain = attr.domain
    n = {"POINT": n_vert, "CORNER": n_loops}.get(domain)
    if n is None:
        warn(f"{where}: attribute '{name}' on the {domain.lower()} domain is not supported; using white")
        return None
    dt = attr.data_type
    if dt in ("FLOAT_COLOR", "BYTE_COLOR"):
        col = _get(attr.data, "color", n, np.float32, 4)[:, :3]      # scene linear in both cases
    elif dt == "FLOAT_VECTOR":
        col = _get(attr.data, "vector", n, np.float32, 3)
    elif dt == "FLOAT":
        col = np.repeat(_get(attr.data, "value", n, np.float32)[:, None], 3, axis=1)
    else:
        warn(f"{where}: attribute '{name}' of type {dt.lower()} is not supported as a colour; using white")
        return None
    return domain, np.clip(np.nan_to_num(col, nan=0.0, posinf=0.0), 0, None)


BENT_COS = -1e-3      # cosine to the face below which a normal is behind it (90 deg: quantised normals)
# triangles per block of the per-triangle numpy steps (cancel is checked between blocks)
BLOCK = 200_000


def _face_dots(pos, nrm, check=lambda: None):
    """(T, 3) cosines of the corner normals `nrm` to their triangle's unit face normal, and
    those face normals (T, 3); pos, nrm: (T, 3, 3). Degenerate triangles give 0. Computed
    BLOCK triangles at a time, check() before each block."""
    d, fn = np.empty((len(pos), 3)), np.empty((len(pos), 3))
    for a in range(0, len(pos), BLOCK):
        check()
        p = np.asarray(pos[a:a + BLOCK], np.float64)
        n = np.asarray(nrm[a:a + BLOCK], np.float64)
        f = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        f /= np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-300)
        n = n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-300)
        d[a:a + BLOCK], fn[a:a + BLOCK] = np.einsum("tij,tj->ti", n, f), f
    return d, fn


def _into_face_side(pos, nrm, where, mesh_name, warn, check=lambda: None):
    """Corner normals (T, 3, 3) with those pointing away from their face mirrored across the
    face plane: behind the face they shade it black (light on its side is below them)."""
    d, fn = _face_dots(pos, nrm, check)
    check()
    bad = d < BENT_COS
    if not bad.any():
        return nrm
    warn(f"{where}: {int(bad.sum())} shading normals of mesh '{mesh_name}' point more than 90 deg away from "
         f"their face (custom normals?) and would shade black; mirrored into the face's side")
    n = nrm / np.maximum(np.linalg.norm(nrm, axis=2, keepdims=True), 1e-30)
    return np.where(bad[..., None], n - (2 * d)[..., None] * fn[:, None, :], nrm).astype(np.float32)


def mesh_arrays(mesh, uv_map=None, color_attr=None, where="mesh", warn=lambda m: None,
                check=lambda: None, tangents=False) -> Optional[MeshArrays]:
    """Triangles of an evaluated mesh; None when it has none. uv_map / color_attr: names
    ('' = default) of the UVs / colour attribute to export, None: not needed; `tangents`:
    the UV map's tangents too (a normal map reads them). check: called between the steps
    (each a fraction of a second for millions of triangles), may raise to stop the export."""
    if tangents and uv_map is None:
        uv_map = ""
    arrays = _mesh_arrays(mesh, uv_map, color_attr, where, warn, check)
    if arrays is None or not tangents:
        return arrays
    check()
    return replace(arrays, tangents=_corner_tangents(mesh, arrays, uv_map, where, warn))


def _mesh_arrays(mesh, uv_map, color_attr, where, warn, check) -> Optional[MeshArrays]:
    mesh.calc_loop_triangles()
    tris = mesh.loop_triangles
    n_tri = len(tris)
    if n_tri == 0:
        return None
    n_vert = len(mesh.vertices)
    check()
    co = _get(mesh.vertices, "co", n_vert, np.float32, 3)
    tv = _get(tris, "vertices", n_tri, np.int32, 3).astype(np.int64)
    check()
    slot = _get(tris, "material_index", n_tri, np.int32)
    check()
    smooth = _get(tris, "use_smooth", n_tri, bool)
    check()
    custom = bool(getattr(mesh, "has_custom_normals", False))
    n_loops = len(mesh.loops)
    colors = None
    if color_attr is not None:
        colors = _color_attribute(mesh, color_attr, n_vert, n_loops, where, warn)
        check()
    per_corner = uv_map is not None or (colors is not None and colors[0] == "CORNER")
    all_flat = not smooth.any() and not custom
    by_vertex = smooth.all() and _shaded_by_vertex_normals(mesh)
    if not per_corner:
        vcol = colors[1] if colors is not None else None
        if all_flat:
            return MeshArrays(co, tv, None, slot, None, vcol)
        if by_vertex:
            vn = _get(mesh.vertices, "normal", n_vert, np.float32, 3)
            check()
            if not (_face_dots(co[tv], vn[tv], check)[0] < BENT_COS).any():
                return MeshArrays(co, tv, vn, slot, None, vcol)
        check()
    tl = _get(tris, "loops", n_tri, np.int32, 3)
    check()
    pos = co[tv].reshape(-1, 3)
    idx = np.arange(3 * n_tri, dtype=np.int64).reshape(n_tri, 3)
    uvs = _uv_corners(mesh, uv_map, n_loops, where, warn)[tl].reshape(-1, 2) if uv_map is not None else None
    check()
    vcol = None
    if colors is not None:
        domain, col = colors
        vcol = (col[tl] if domain == "CORNER" else col[tv]).reshape(-1, 3)
    if all_flat:
        return MeshArrays(pos, idx, None, slot, uvs, vcol)
    if by_vertex:
        vn = _get(mesh.vertices, "normal", n_vert, np.float32, 3)[tv]
        check()
        vn = _into_face_side(pos.reshape(n_tri, 3, 3), vn, where, mesh.name, warn, check)
        return MeshArrays(pos, idx, vn.reshape(-1, 3), slot, uvs, vcol)
    cn = _corner_normals(mesh, n_loops)
    if cn is None:
        return MeshArrays(pos, idx, None, slot, uvs, vcol)
    check()
    nrm = cn[tl].reshape(n_tri, 3, 3)
    flat = ~smooth
    if flat.any():
        p = pos.reshape(n_tri, 3, 3)[flat].astype(np.float64)
        fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        nrm[flat] = fn[:, None, :].astype(np.float32)       # the core normalises
        check()
    nrm = _into_face_side(pos.reshape(n_tri, 3, 3), nrm, where, mesh.name, warn, check)
    return MeshArrays(pos, idx, nrm.reshape(-1, 3), slot, uvs, vcol)


class MeshStore:
    """The arrays read from each geometry, kept from one export to the next (the rendered
    viewport): an export reads only the geometries that are not in it. `forget(name)`
    drops what the object of that name had read (its mesh was edited)."""

    def __init__(self):
        self._arrays = {}        # (geometry key, UV map, colour attribute, tangents) -> (MeshArrays or None,)
        self._users = {}         # object name -> the keys it read

    def get(self, name, key):
        """(MeshArrays or None,) as read before (object `name` now uses it too), or None."""
        kept = self._arrays.get(key)
        if kept is not None:
            self._users.setdefault(name, set()).add(key)
        return kept

    def put(self, name, key, arrays) -> None:
        self._arrays[key] = arrays
        self._users.setdefault(name, set()).add(key)

    def forget(self, name) -> None:
        for key in self._users.pop(name, ()):
            self._arrays.pop(key, None)

    def keep_only(self, names) -> None:
        """Drop what no object of `names` (the last export's) uses: deleted objects and
        replaced material slots, whose keys (addresses) a new mesh could take."""
        self._users = {n: keys for n, keys in self._users.items() if n in names}
        used = set().union(*self._users.values()) if self._users else set()
        self._arrays = {k: v for k, v in self._arrays.items() if k in used}


class GeometryCache:
    """Reads each evaluated geometry once and makes a core Mesh per instance of it
    (`store`: a MeshStore that outlives the export)."""

    def __init__(self, materials, warn, check=lambda: None, store: MeshStore = None, uv_pass: bool = False,
                 override=None):
        self.materials = materials
        self.uv_pass = uv_pass  # the UV pass is written: every mesh's UV map is read
        self.override = override  # View Layer > Material Override: every slot's material
        self.warn = warn
        self.check = check      # raises to stop the export, also inside a large mesh
        self._arrays = {}
        self.store = store
        self.read = []          # the objects whose geometry this export read
        self.users = set()      # the objects whose geometry this export used
        self._store_keys = {}   # geometry key -> its MeshStore key

    def _key(self, obj):
        data = obj.data
        mats = tuple(s.material.name_full if s.material else "" for s in obj.material_slots)
        if obj.type == "MESH":
            return ("MESH", data.as_pointer(), mats)
        # converted geometry belongs to the evaluated object (its modifiers), not only its data
        return (obj.type, obj.original.as_pointer(), data.as_pointer() if data else 0, mats)

    def _needs(self, obj, mat_ids):
        """The UV map and colour attribute this object's materials read (None: none), and
        whether one reads the UV map's tangents."""
        uv, col, tan = None, None, False
        for i in np.unique(mat_ids):
            u, c, t = self.materials.needs[int(i)]
            tan = tan or t
            for want, have, what in ((u, uv, "UV map"), (c, col, "colour attribute")):
                if want is not None and have is not None and want != have:
                    self.warn(f"object '{obj.name}': its materials read different {what}s ('{have}', '{want}'); "
                              f"using '{have}' for all")
            uv = u if uv is None else uv
            col = c if col is None else col
        return uv, col, tan

    def _read(self, obj):
        if obj.type == "MESH":
            return self._arrays_of(obj, obj.data)
        mesh = obj.to_mesh()
        try:
            if mesh is None:
                return None, None
            return self._arrays_of(obj, mesh)
        finally:
            obj.to_mesh_clear()

    def _arrays_of(self, obj, mesh):
        self.users.add(obj.name)
        mat_ids = self._material_ids(obj, mesh)
        uv, col, tan = self._needs(obj, mat_ids)
        if uv is None and self.uv_pass and _uv_layer(mesh, "") is not None:
            uv = ""
        key = (self._key(obj), uv, col, tan)
        self._store_keys[key[0]] = key
        kept = self.store.get(obj.name, key) if self.store is not None else None
        if kept is not None:
            return kept[0], mat_ids
        arrays = mesh_arrays(mesh, uv, col, f"object '{obj.name}'", self.warn, self.check, tan)
        self.read.append(obj.name)
        if self.store is not None:
            self.store.put(obj.name, key, (arrays,))
        return arrays, mat_ids

    def _material_ids(self, obj, mesh):
        slots = [s.material for s in obj.material_slots]
        if not slots:
            slots = list(mesh.materials)
        if not slots:
            slots = [None]
        if self.override is not None:
            slots = [self.override] * len(slots)
        return np.array([self.materials.index(m) for m in slots], np.int64)

    def _with_surface(self, arrays, materials):
        """(arrays, per-triangle materials) without the faces of materials that have no
        surface; None when no face is left."""
        drop = list(self.materials.no_surface)
        keep = ~np.isin(materials, drop) if drop else np.ones(len(materials), bool)
        if keep.all():
            return arrays, materials
        if not keep.any():
            return None
        return replace(arrays, indices=arrays.indices[keep], material_slot=arrays.material_slot[keep]), materials[keep]

    def _warn_no_surface(self, obj, mat_ids):
        from .materials import NO_SURFACE
        from .report import grouped
        for i in np.unique(mat_ids) if mat_ids is not None else ():
            why = self.materials.no_surface.get(int(i))
            if why and why != NO_SURFACE:
                grouped(self.warn, "object", obj.name, why)

    def add_instance(self, obj, matrix, out: list, random: float = 0.0, holdout: bool = False,
                     camera_visible: bool = True):
        """Append the core Mesh of one instance of `obj` (world matrix `matrix`, Object
        Info's Random `random`; `holdout`: the object, or a collection it is in, is a
        Holdout; `camera_visible`: its Ray Visibility > Camera) to `out`."""
        Mesh = core_import("scene", "Mesh")

        if obj.type in NOT_YET:
            self.warn(f"object '{obj.name}': {NOT_YET[obj.type]} are not supported by the core yet; skipped")
            return
        if obj.type not in MESH_LIKE:
            return
        key = self._key(obj)
        if key in self._arrays and self.store is not None and key in self._store_keys:
            self.users.add(obj.name)                       # another instance of a geometry read
            self.store.get(obj.name, self._store_keys[key])
        if key not in self._arrays:
            arrays, mat_ids = self._read(obj)
            if arrays is not None:
                slot = np.clip(arrays.material_slot, 0, len(mat_ids) - 1)
                arrays = self._with_surface(arrays, mat_ids[slot])
            self._arrays[key] = arrays, mat_ids
        entry, mat_ids = self._arrays[key]
        self._warn_no_surface(obj, mat_ids)
        if entry is None:
            return
        arrays, materials = entry
        m = np.array(matrix, np.float64)
        if not np.all(np.isfinite(m)) or abs(np.linalg.det(m[:3, :3])) < 1e-300:
            self.warn(f"object '{obj.name}': degenerate transform (zero scale); skipped")
            return
        space = None
        if obj.type == "MESH" and hasattr(obj.data, "texspace_location"):
            space = (tuple(obj.data.texspace_location), tuple(obj.data.texspace_size))
        out.append(Mesh(arrays.positions, arrays.indices, materials, normals=arrays.normals,
                        transform=m, name=obj.name, uvs=arrays.uvs, colors=arrays.colors, tangents=arrays.tangents,
                        texture_space=space,
                        object_color=np.clip(np.array(obj.color[:3], np.float64), 0, None), object_random=random,
                        pass_index=int(getattr(obj, "pass_index", 0)), holdout=bool(holdout),
                        camera_visible=bool(camera_visible)))


INT_MAX = 2 ** 31 - 1


def _hash_string(name: str) -> int:
    h = 0
    for c in name.encode("utf-8"):
        h = (h * 37 + (c - 256 if c >= 128 else c)) & 0xFFFFFFFF     # C's signed char
    return h


def object_random(inst) -> float:
    """Object Info > Random of a depsgraph instance, as Blender computes it: a hash of the
    object's name, and for an instance of its persistent id and of its instancer's name."""
    from .._core import core_module
    noise = core_module("shaders.noise")
    rid = _hash_string(inst.object.name)
    if getattr(inst, "is_instance", False):
        for pid in inst.persistent_id:
            if pid == INT_MAX:
                break
            rid = noise.hash2(rid, pid & 0xFFFFFFFF)
        parent = getattr(inst, "parent", None)
        if parent is not None and parent.original != inst.object.original:
            rid ^= noise.hash1(_hash_string(parent.name))
    else:
        rid = noise.hash2(rid, 0)
    return float(np.float32(rid) * np.float32(1.0 / 0xFFFFFFFF))
