"""Mitsuba 3 renders a scene package (bench/peer_scene.py): `path` or `ptracer`.

Run in the Mitsuba venv: `python peer_mitsuba.py JOB.json` (bench/peer_job.py). The
mapping, core class -> Mitsuba plugin, closest first:

- Diffuse -> diffuse; Mirror -> conductor (no Fresnel, the colour as reflectance);
  Glass -> dielectric; RoughGlass and Principled with transmission 1 -> roughdielectric
  (GGX, alpha = roughness^2), tinted by the colour; Glossy -> principled with metallic 1
  (GGX, Schlick Fresnel from the colour, as the core's Glossy); Principled -> principled
  (Disney-style: its diffuse has a retro-reflection the Blender 4 base does not, and no
  multiple-scattering compensation); Mix -> blendbsdf. Opaque BSDFs are wrapped in
  `twosided`: Blender shades both faces, Mitsuba only the front.
- PointLight -> point; SphereLight -> an emitting sphere; RectLight / DiskLight ->
  an emitting rectangle / disk (one-sided, as Blender's area light); SunLight ->
  directional; Environment -> constant, or envmap with the image turned into Blender's
  equirect frame. Mitsuba's emitters are shapes: they block and (black) reflect rays,
  where Blender's lights are not geometry; lights hidden from the camera (Blender's
  default) are hidden with the integrator's hide_emitters when all of them are (Mitsuba
  has no per-emitter switch).
- Camera: perspective / thinlens with the core's horizontal field of view, a 1-pixel box
  filter.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from peer_job import Timer, load_job, save_result  # noqa: E402
from peer_scene import as_glass, read_package  # noqa: E402

# core Environment image frame -> Mitsuba's envmap frame (u = atan2(x, -z), v = acos(y)):
# Blender's equirect has u = atan2(y, -x) and v = acos(z), so local (x, y, z) = (y, z, x)
ENV_FRAME = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def _rgb(c):
    return {"type": "rgb", "value": [float(v) for v in c]}


def _alpha(roughness):
    return max(float(roughness) ** 2, 1e-3)


def bsdf(b: dict, notes: list, where: str) -> dict:
    """A Mitsuba BSDF dict for a core BSDF record (peer_scene's JSON)."""
    kind = b["type"]
    if kind == "Diffuse":
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(b["color"])}}
    if kind == "Black":
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb((0, 0, 0))}}
    if kind == "Mirror":
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none",
                                              "specular_reflectance": _rgb(b["color"])}}
    if (glass := as_glass(b, notes, where)) is not None:
        rough, color = glass
        d = {"int_ior": float(b["ior"]), "ext_ior": 1.0, "specular_transmittance": _rgb(color)}
        if rough < 0.03:
            return dict(type="dielectric", **d)
        return dict(type="roughdielectric", distribution="ggx", alpha=_alpha(rough), **d)
    if kind == "Glossy":
        return {"type": "twosided", "bsdf": {"type": "principled", "base_color": _rgb(b["color"]),
                                              "metallic": 1.0, "roughness": max(float(b["roughness"]), 0.03)}}
    if kind == "Principled":
        f0 = ((b["ior"] - 1) / (b["ior"] + 1)) ** 2 * float(b["specular"])
        eta = (1 + math.sqrt(min(f0, 0.99))) / max(1 - math.sqrt(min(f0, 0.99)), 1e-3)
        if b["transmission"] > 0:
            notes.append(f"{where}: Principled transmission {b['transmission']:g} as Mitsuba's spec_trans")
        d = {"type": "principled", "base_color": _rgb(b["base_color"]), "metallic": float(b["metallic"]),
             "roughness": max(float(b["roughness"]), 0.03), "eta": max(eta, 1.0001),
             "spec_trans": float(b["transmission"])}
        return d if b["transmission"] > 0 else {"type": "twosided", "bsdf": d}
    if kind == "Mix":
        parts = [bsdf(p, notes, where) if isinstance(p, dict) else {"type": "ref", "id": f"mat_{p}"}
                 for p in (b["a"], b["b"])]
        return {"type": "blendbsdf", "weight": float(b["factor"]), "a": parts[0], "b": parts[1]}
    notes.append(f"{where}: {kind} rendered diffuse grey")
    return {"type": "twosided", "bsdf": {"type": "diffuse"}}


def _frame(n):
    n = np.asarray(n, float) / np.linalg.norm(n)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(a, n)
    t /= np.linalg.norm(t)
    return t, np.cross(n, t), n


def _matrix(cols, origin):
    m = np.eye(4)
    for i, c in enumerate(cols):
        m[:3, i] = c
    m[:3, 3] = origin
    return m


def light(mi, rec: dict, notes: list) -> tuple:
    """(key, dict) of a Mitsuba emitter or emitting shape for a core light record."""
    kind, name = rec["type"], rec.get("name", "light")
    black = {"type": "diffuse", "reflectance": _rgb((0, 0, 0))}
    if kind == "PointLight":
        return "emitter", {"type": "point", "position": rec["position"], "intensity": _rgb(rec["intensity"])}
    if kind == "SphereLight":
        return "shape", {"type": "sphere", "center": rec["position"], "radius": float(rec["radius"]),
                         "bsdf": black, "emitter": {"type": "area", "radiance": _rgb(rec["radiance"])}}
    if kind == "RectLight":
        eu, ev = np.asarray(rec["edge_u"], float), np.asarray(rec["edge_v"], float)
        n = np.cross(eu, ev)
        centre = np.asarray(rec["corner"], float) + (eu + ev) / 2
        m = _matrix((eu / 2, ev / 2, n / np.linalg.norm(n)), centre)
        return "shape", {"type": "rectangle", "to_world": mi.ScalarTransform4f(m.tolist()), "bsdf": black,
                         "emitter": {"type": "area", "radiance": _rgb(rec["radiance"])}}
    if kind == "DiskLight":
        t, b, n = _frame(rec["normal"])
        r = float(rec["radius"])
        m = _matrix((t * r, b * r, n), rec["center"])
        return "shape", {"type": "disk", "to_world": mi.ScalarTransform4f(m.tolist()), "bsdf": black,
                         "emitter": {"type": "area", "radiance": _rgb(rec["radiance"])}}
    if kind == "SunLight":
        if rec.get("angle", 0) > 0:
            notes.append(f"light '{name}': sun angle {rec['angle']:g} rendered as a delta direction")
        return "emitter", {"type": "directional", "direction": [-float(v) for v in rec["direction"]],
                           "irradiance": _rgb(rec["irradiance"])}
    if kind == "Environment":
        scale = np.asarray(rec["color"], float) * float(rec["strength"])
        if rec.get("image_npy") is None:
            return "emitter", {"type": "constant", "radiance": _rgb(scale)}
        img = np.load(os.path.join(rec["folder"], rec["image_npy"])) * scale.astype(np.float32)
        rot = np.eye(3) if rec.get("rotation") is None else np.asarray(rec["rotation"], float)
        m = np.eye(4)
        m[:3, :3] = (ENV_FRAME @ rot).T          # local = R rot world
        return "emitter", {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(img, np.float32)),
                           "to_world": mi.ScalarTransform4f(m.tolist())}
    notes.append(f"light '{name}': {kind} is not mapped to Mitsuba; left out")
    return None, None


def look_at(mi, origin, target, up):
    t = mi.ScalarTransform4f()
    try:
        return t.look_at(origin=origin, target=target, up=up)       # Mitsuba >= 3.6
    except TypeError:                                                # pragma: no cover
        return mi.ScalarTransform4f.look_at(origin=origin, target=target, up=up)


def sensor(mi, cam: dict, spp: int) -> dict:
    s = {"type": "perspective", "fov": cam["fov_x_deg"], "fov_axis": "x",
         "to_world": look_at(mi, cam["position"], cam["look_at"], cam["up"]),
         "film": {"type": "hdrfilm", "width": cam["width"], "height": cam["height"],
                  "rfilter": {"type": "box"}, "pixel_format": "rgb"},
         "sampler": {"type": "independent", "sample_count": int(spp)}}
    if "aperture_radius" in cam:
        s.update(type="thinlens", aperture_radius=cam["aperture_radius"], focus_distance=cam["focus_distance"])
    return s


def hidden_emitters(pkg: dict, notes: list) -> bool:
    """Mitsuba hides emitters from the camera only all at once (the integrator's
    hide_emitters): True when Blender hides every light from the camera (its default) and
    nothing else emits; otherwise all are seen, and a hidden one is named in the notes."""
    lights = pkg["lights"]
    hidden = [l for l in lights if l.get("camera_visible", True) is False]
    if hidden and len(hidden) == len(lights) and not any(max(m["emission"]) > 0 for m in pkg["materials"]):
        return True
    if hidden:
        notes.append(f"{len(hidden)} light(s) hidden from the camera in Blender are seen by Mitsuba's camera")
    return False


def scene_dict(mi, pkg: dict, method: str, max_length: int, spp: int, notes: list) -> dict:
    """The Mitsuba scene dict of a package, for integrator `method` ('path', 'ptracer')."""
    d = {"type": "scene", "integrator": {"type": method, "max_depth": int(max_length),
                                          "hide_emitters": hidden_emitters(pkg, notes)},
         "sensor": sensor(mi, pkg["camera"], spp)}
    if any(abs(v) > 1e-9 for v in pkg["camera"]["shift"]):
        notes.append("camera shift is not passed to Mitsuba")
    for i, m in enumerate(pkg["materials"]):
        d[f"mat_{i}"] = bsdf(m["bsdf"], notes, f"material '{m['name']}'")
    for k, part in enumerate(pkg["meshes"]):
        m = pkg["materials"][part["material"]]
        shape = {"type": "ply", "filename": os.path.join(pkg["folder"], part["ply"]),
                 "bsdf": {"type": "ref", "id": f"mat_{part['material']}"}}
        if max(m["emission"]) > 0:
            shape["emitter"] = {"type": "area", "radiance": _rgb(m["emission"])}
            if m.get("emission_two_sided", True):
                notes.append(f"material '{m['name']}': emission one-sided in Mitsuba (two-sided in Blender)")
        d[f"shape_{k}"] = shape
    for j, rec in enumerate(pkg["lights"]):
        rec = dict(rec, folder=pkg["folder"])
        key, value = light(mi, rec, notes)
        if key is not None:
            d[f"{key}_light_{j}"] = value
    return d


def render(mi, pkg, method, max_length, spp, seed, notes):
    """(image, seconds): the scene loaded (its BVH built) and rendered, timed together."""
    with Timer() as t:
        scene = mi.load_dict(scene_dict(mi, pkg, method, max_length, spp, notes))
        img = np.array(mi.render(scene, spp=int(spp), seed=int(seed)))
    return img, t.seconds


def main(argv=None) -> int:
    job = load_job(argv)
    import mitsuba as mi
    import drjit as dr
    mi.set_variant(job["variant"])
    if hasattr(dr, "set_thread_count"):
        dr.set_thread_count(int(job["threads"]))
    pkg = read_package(job["package"])
    notes: list = []
    render(mi, pkg, job["method"], job["max_length"], 1, job["seed"] + 1000, [])     # warm-up
    img, seconds = render(mi, pkg, job["method"], job["max_length"], job["spp"], job["seed"], notes)
    cam = pkg["camera"]
    save_result(job, img, {"render_seconds": seconds, "samples": job["spp"] * cam["width"] * cam["height"],
                           "notes": sorted(set(notes)), "variant": job["variant"]})
    return 0


if __name__ == "__main__":
    sys.exit(main())
