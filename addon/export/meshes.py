"""Evaluated Blender geometry to core Meshes: loop triangles, shading normals, materials.

Per-vertex work is numpy over foreach_get buffers. Each distinct evaluated geometry is read
once and shared by all its instances (the core receives one Mesh per instance, with the
instance's world matrix; it re-winds mirrored instances itself).

Normals follow what Blender shades: an all-flat mesh is passed without normals (the core
shades flat); a mesh shaded by vertex normals only shares vertices; anything else (sharp
edges, auto smooth, custom normals, mixed flat and smooth faces) is split per triangle
corner with the corner normals, flat triangles getting their own triangle normal as in
Cycles.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

CONVERTED = {"CURVE", "SURFACE", "FONT", "META"}     # turned into meshes with to_mesh()
MESH_LIKE = {"MESH"} | CONVERTED
NOT_YET = {"CURVES": "hair curves", "POINTCLOUD": "point clouds", "VOLUME": "volumes"}


@dataclass
class MeshArrays:
    positions: np.ndarray            # (N, 3) float32, object space
    indices: np.ndarray              # (M, 3) int64
    normals: Optional[np.ndarray]    # (N, 3) float32 or None (flat)
    material_slot: np.ndarray        # (M,) material slot index per triangle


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


def mesh_arrays(mesh) -> Optional[MeshArrays]:
    """Triangles of an evaluated mesh; None when it has none."""
    mesh.calc_loop_triangles()
    tris = mesh.loop_triangles
    n_tri = len(tris)
    if n_tri == 0:
        return None
    n_vert = len(mesh.vertices)
    co = _get(mesh.vertices, "co", n_vert, np.float32, 3)
    tv = _get(tris, "vertices", n_tri, np.int32, 3).astype(np.int64)
    slot = _get(tris, "material_index", n_tri, np.int32)
    smooth = _get(tris, "use_smooth", n_tri, bool)
    custom = bool(getattr(mesh, "has_custom_normals", False))
    if not smooth.any() and not custom:
        return MeshArrays(co, tv, None, slot)
    if smooth.all() and _shaded_by_vertex_normals(mesh):
        vn = _get(mesh.vertices, "normal", n_vert, np.float32, 3)
        return MeshArrays(co, tv, vn, slot)
    n_loops = len(mesh.loops)
    cn = _corner_normals(mesh, n_loops)
    pos = co[tv].reshape(-1, 3)
    if cn is None:
        return MeshArrays(co, tv, None, slot)
    tl = _get(tris, "loops", n_tri, np.int32, 3)
    nrm = cn[tl].reshape(n_tri, 3, 3)
    flat = ~smooth
    if flat.any():
        p = pos.reshape(n_tri, 3, 3)[flat].astype(np.float64)
        fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        nrm[flat] = fn[:, None, :].astype(np.float32)       # the core normalises
    idx = np.arange(3 * n_tri, dtype=np.int64).reshape(n_tri, 3)
    return MeshArrays(pos, idx, nrm.reshape(-1, 3), slot)


class GeometryCache:
    """Reads each evaluated geometry once and makes a core Mesh per instance of it."""

    def __init__(self, materials, warn):
        self.materials = materials
        self.warn = warn
        self._arrays = {}

    def _key(self, obj):
        data = obj.data
        mats = tuple(s.material.name_full if s.material else "" for s in obj.material_slots)
        if obj.type == "MESH":
            return ("MESH", data.as_pointer(), mats)
        # converted geometry belongs to the evaluated object (its modifiers), not only its data
        return (obj.type, obj.original.as_pointer(), data.as_pointer() if data else 0, mats)

    def _read(self, obj):
        if obj.type == "MESH":
            arrays = mesh_arrays(obj.data)
            mat_ids = self._material_ids(obj, obj.data)
            return arrays, mat_ids
        mesh = obj.to_mesh()
        try:
            if mesh is None:
                return None, None
            return mesh_arrays(mesh), self._material_ids(obj, mesh)
        finally:
            obj.to_mesh_clear()

    def _material_ids(self, obj, mesh):
        slots = [s.material for s in obj.material_slots]
        if not slots:
            slots = list(mesh.materials)
        if not slots:
            slots = [None]
        return np.array([self.materials.index(m) for m in slots], np.int64)

    def add_instance(self, obj, matrix, out: list):
        """Append the core Mesh of one instance of `obj` (world matrix `matrix`) to `out`."""
        from core.scene import Mesh

        if obj.type in NOT_YET:
            self.warn(f"object '{obj.name}': {NOT_YET[obj.type]} are not supported by the core yet; skipped")
            return
        if obj.type not in MESH_LIKE:
            return
        key = self._key(obj)
        if key not in self._arrays:
            arrays, mat_ids = self._read(obj)
            if arrays is not None:
                slot = np.clip(arrays.material_slot, 0, len(mat_ids) - 1)
                arrays = (arrays, mat_ids[slot])
            self._arrays[key] = arrays
        entry = self._arrays[key]
        if entry is None:
            return
        arrays, materials = entry
        m = np.array(matrix, np.float64)
        if not np.all(np.isfinite(m)) or abs(np.linalg.det(m[:3, :3])) < 1e-300:
            self.warn(f"object '{obj.name}': degenerate transform (zero scale); skipped")
            return
        out.append(Mesh(arrays.positions, arrays.indices, materials, normals=arrays.normals,
                        transform=m, name=obj.name))
