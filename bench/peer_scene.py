"""One scene for every renderer: a .blend file exported by Duality's add-on, written out as
a package the peer renderers read.

The add-on's exporter (`addon.export.export_scene`, what `duality render` runs) turns the
evaluated depsgraph into a core Scene: world-space triangles of every instance, materials,
emitters in radiance units (Blender's Watts converted as Cycles does, light-transport doc
section 6), and the camera. That Scene is the single source: Duality renders it as it is
(pickled), Mitsuba and LuxCore read the package written from it, so every peer gets the
same triangles and the same radiance numbers. Cycles renders the .blend itself.

The package (a folder): `scene.pkl` (the core Scene), `scene.json` (camera, materials,
lights, one entry per mesh part) and one binary PLY per (mesh, material) part, positions
and shading normals in world space. The JSON keeps the core's own class names and fields,
so each peer's mapping reads what the core renders; it needs only numpy to read.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle

import numpy as np

PACKAGE_VERSION = 1


# ----------------------------------------------------------------------------- PLY

def write_ply(path: str, positions, indices, normals=None) -> None:
    """A binary little-endian PLY of triangles (float32 positions, optional normals)."""
    pos = np.asarray(positions, "<f4").reshape(-1, 3)
    idx = np.asarray(indices, "<i4").reshape(-1, 3)
    props = "property float x\nproperty float y\nproperty float z\n"
    cols = [pos]
    if normals is not None:
        props += "property float nx\nproperty float ny\nproperty float nz\n"
        cols.append(np.asarray(normals, "<f4").reshape(-1, 3))
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pos)}\n{props}"
            f"element face {len(idx)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(len(idx), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, idx
    with open(path, "wb") as f:
        f.write(head.encode("ascii"))
        f.write(np.ascontiguousarray(np.hstack(cols), "<f4").tobytes())
        f.write(faces.tobytes())


def read_ply(path: str):
    """(positions, indices, normals or None) of a PLY that write_ply wrote."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").splitlines()
    nv = int(next(l.split()[2] for l in head if l.startswith("element vertex")))
    nf = int(next(l.split()[2] for l in head if l.startswith("element face")))
    ncol = sum(l.startswith("property float") for l in head)
    v = np.frombuffer(data, "<f4", nv * ncol, end).reshape(nv, ncol)
    faces = np.frombuffer(data, [("n", "u1"), ("i", "<i4", (3,))], nf, end + v.nbytes)
    return v[:, :3].copy(), faces["i"].copy(), (v[:, 3:6].copy() if ncol >= 6 else None)


# ----------------------------------------------------------------------------- core Scene -> package

def _plain(value):
    """JSON-ready copy of a core dataclass field (arrays to lists, nested BSDFs to dicts)."""
    if dataclasses.is_dataclass(value):
        out = {"type": type(value).__name__}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if isinstance(v, np.ndarray) and v.ndim >= 2 and v.size > 16:
                continue                     # images travel as .npy files
            out[f.name] = _plain(v)
        return out
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def world_mesh(mesh):
    """(positions, normals or None) of a core Mesh in world space (its transform applied;
    normals by the inverse transpose, renormalised)."""
    p = np.asarray(mesh.positions, np.float64)
    n = None if mesh.normals is None else np.asarray(mesh.normals, np.float64)
    if mesh.transform is not None:
        t = np.asarray(mesh.transform, np.float64)
        p = p @ t[:3, :3].T + t[:3, 3]
        if n is not None:
            n = n @ np.linalg.inv(t[:3, :3])
    if n is not None:
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    return p, n


def camera_record(cam) -> dict:
    """The core camera as both full fields of view (tangents of the half angles), the same
    for every peer: fov spans `fov_axis` ('auto': the larger side, pixel aspect counted)."""
    w, h, pa = int(cam.width), int(cam.height), float(cam.pixel_aspect)
    axis = cam.fov_axis
    if axis == "auto":
        axis = "x" if w * pa >= h else "y"
    t = math.tan(float(cam.fov) / 2)
    tan_x, tan_y = (t, t * h / (w * pa)) if axis == "x" else (t * w * pa / h, t)
    rec = {"type": type(cam).__name__, "position": _plain(np.asarray(cam.position, float)),
           "look_at": _plain(np.asarray(cam.look_at, float)), "up": _plain(np.asarray(cam.up, float)),
           "width": w, "height": h, "fov_x_deg": math.degrees(2 * math.atan(tan_x)),
           "fov_y_deg": math.degrees(2 * math.atan(tan_y)), "shift": _plain(np.asarray(cam.shift, float))}
    if hasattr(cam, "aperture_radius"):
        rec.update(aperture_radius=float(cam.aperture_radius), focus_distance=float(cam.focus_distance))
    return rec


def write_package(scene, folder: str, name: str, warnings=()) -> dict:
    """Write the core `scene` as a package into `folder`; returns the JSON record."""
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "scene.pkl"), "wb") as f:
        pickle.dump(scene, f, protocol=pickle.HIGHEST_PROTOCOL)
    notes = []
    parts = []
    for i, mesh in enumerate(scene.meshes):
        p, n = world_mesh(mesh)
        idx = np.asarray(mesh.indices, np.int64)
        mat = np.asarray(mesh.material).reshape(-1)
        mat = np.full(len(idx), int(mat[0])) if mat.size == 1 else mat
        if mesh.uvs is not None or mesh.colors is not None:
            notes.append(f"mesh '{mesh.name}': UVs / vertex colours are not passed to the peers")
        for m in np.unique(mat):
            tri = idx[mat == m]
            used, inverse = np.unique(tri, return_inverse=True)
            fname = f"mesh_{i}_{int(m)}.ply"
            write_ply(os.path.join(folder, fname), p[used], inverse.reshape(-1, 3),
                      None if n is None else n[used])
            parts.append({"ply": fname, "material": int(m), "name": f"{mesh.name}.{int(m)}", "triangles": len(tri)})
    lights = []
    for j, light in enumerate(scene.lights):
        rec = _plain(light)
        img = getattr(light, "image", None)
        if img is not None:
            rec["image_npy"] = f"light_{j}.npy"
            np.save(os.path.join(folder, rec["image_npy"]), np.asarray(img, np.float32))
        lights.append(rec)
    for mat in scene.materials:
        if mat.base_color_texture is not None:
            notes.append(f"material '{mat.name}': its base colour texture is not passed to the peers")
    doc = {"version": PACKAGE_VERSION, "name": name, "camera": camera_record(scene.camera),
           "materials": [_plain(m) for m in scene.materials], "lights": lights, "meshes": parts,
           "triangles": int(sum(p["triangles"] for p in parts)), "notes": notes,
           "duality_warnings": list(warnings)}
    with open(os.path.join(folder, "scene.json"), "w") as f:
        json.dump(doc, f, indent=1)
    return doc


def read_package(folder: str) -> dict:
    with open(os.path.join(folder, "scene.json")) as f:
        doc = json.load(f)
    doc["folder"] = folder
    return doc


def export_blend(blend: str, folder: str, width: int, height: int) -> dict:
    """Open `blend` in the bpy module, export it with the add-on at width x height and
    write the package. Runs in the project's venv (bpy 5.0)."""
    import bpy
    from addon.export import export_scene
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend))
    scene = bpy.context.scene
    scene.cycles.pixel_filter_type = "BOX"      # every renderer's 1-pixel box (docs/performance.md)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    result = export_scene(depsgraph, resolution=(width, height))
    return write_package(result.scene, folder, scene.name, result.warnings)


def as_glass(b: dict, notes: list, where: str):
    """(roughness, transmission colour) when the core BSDF record `b` is rendered by a peer
    as (rough) glass: Glass, RoughGlass, or a Principled of transmission 1 and no metal;
    None otherwise. A Refraction BSDF (no reflection lobe) is named in `notes`."""
    kind = b["type"]
    if not (kind in ("Glass", "RoughGlass") or (kind == "Principled" and b["transmission"] >= 0.999
                                                and b["metallic"] <= 1e-3)):
        return None
    if kind == "RoughGlass" and b.get("refraction_only"):
        notes.append(f"{where}: Refraction BSDF rendered as rough glass (with reflection)")
    color = b.get("base_color", b.get("color"))
    if kind == "Principled" and not b.get("v1", False):
        # Blender 4's Principled glass tints each refraction by sqrt(base colour), the
        # peers' kt / specular_transmittance per interface (core.bsdfs.principled.glass_tint)
        color = [math.sqrt(max(float(c), 0.0)) for c in color]
    return 0.0 if kind == "Glass" else float(b["roughness"]), color
