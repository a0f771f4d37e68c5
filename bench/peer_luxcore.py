"""LuxCore renders a scene package (bench/peer_scene.py): PATHCPU or BIDIRCPU.

Run in the LuxCore venv: `python peer_luxcore.py JOB.json` (bench/peer_job.py). The
mapping, core class -> LuxCore, closest first:

- Diffuse -> matte; Mirror -> mirror; Glass -> glass; RoughGlass and Principled with
  transmission 1 -> roughglass (u/vroughness = Blender roughness^2: LuxCore's microfacet
  density with parameter u v is GGX's with alpha^2 = u v; its masking term is Schlick's
  approximation, not Smith's); Glossy -> disney with metallic 1 (GGX, Schlick Fresnel from
  the colour); Principled -> disney (a Disney diffuse with retro-reflection, specular
  F0 = 0.08 x specular, matched to the core's F0); Mix -> mix.
- PointLight -> point (colour = 4 pi x intensity: 2.11 divides it by 4 pi); SphereLight -> sphere (its radiance is
  colour / (4 pi^2 r^2), so colour = L 4 pi^2 r^2; not hit by camera rays); RectLight /
  DiskLight -> a mesh with a one-sided emission of the same radiance (it blocks rays,
  Blender's area light does not); SunLight -> sharpdistant; Environment -> constantinfinite,
  or infinite with the image as a PFM file in Blender's equirect frame.
- Depth: PATHCPU's path.pathdepth.total = max length - 1 (depth 0 is the first hit; next
  event estimation adds the last edge). BIDIRCPU bounds the eye and light subpaths
  separately (path.maxdepth, light.maxdepth = max length - 1): a connection can make a
  longer path than the others render.
- Camera: perspective with LuxCore's field of view along the shorter image side, a box
  filter of one pixel.
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from peer_job import Timer, load_job, save_result  # noqa: E402
from peer_scene import as_glass, read_package, write_ply  # noqa: E402

# Blender's equirect (u = atan2(y, -x), v = acos(z)) in LuxCore's lat-long frame
# (u = atan2(y, x), v = acos(z)): local = diag(-1, 1, 1) world
ENV_FRAME = np.diag([-1.0, 1.0, 1.0])


def _v(values):
    return " ".join(f"{float(x):.9g}" for x in values)


def _f0(ior, specular):
    return ((ior - 1) / (ior + 1)) ** 2 * specular


def material(name: str, b: dict, out: list, notes: list, where: str) -> None:
    """Append the properties of LuxCore material `name` for a core BSDF record."""
    p = f"scene.materials.{name}"
    kind = b["type"]
    if kind == "Diffuse" or kind == "Black":
        out += [f"{p}.type = matte", f"{p}.kd = {_v(b.get('color', (0, 0, 0)))}"]
    elif kind == "Mirror":
        out += [f"{p}.type = mirror", f"{p}.kr = {_v(b['color'])}"]
    elif (glass := as_glass(b, notes, where)) is not None:
        rough, color = glass
        out += [f"{p}.kr = 1 1 1", f"{p}.kt = {_v(color)}", f"{p}.interiorior = {b['ior']:.9g}",
                f"{p}.exteriorior = 1"]
        if rough < 0.03:
            out.append(f"{p}.type = glass")
        else:
            out += [f"{p}.type = roughglass", f"{p}.uroughness = {rough ** 2:.9g}", f"{p}.vroughness = {rough ** 2:.9g}"]
    elif kind in ("Glossy", "Principled"):
        metallic = 1.0 if kind == "Glossy" else float(b["metallic"])
        color = b["color"] if kind == "Glossy" else b["base_color"]
        spec = 0.5 if kind == "Glossy" else _f0(b["ior"], b["specular"]) / 0.08
        if kind == "Principled" and b["transmission"] > 0:
            notes.append(f"{where}: Principled transmission {b['transmission']:g} is not mapped (LuxCore's disney has none)")
        out += [f"{p}.type = disney", f"{p}.basecolor = {_v(color)}", f"{p}.metallic = {metallic:.9g}",
                f"{p}.roughness = {max(float(b['roughness']), 0.03):.9g}", f"{p}.specular = {spec:.9g}",
                f"{p}.subsurface = 0", f"{p}.speculartint = 0", f"{p}.clearcoat = 0", f"{p}.sheen = 0",
                f"{p}.anisotropic = 0"]
    elif kind == "Mix":
        names = []
        for k, part in enumerate((b["a"], b["b"])):
            if isinstance(part, dict):
                names.append(f"{name}_{k}")
                material(names[-1], part, out, notes, where)
            else:
                names.append(f"mat_{part}")
        out += [f"{p}.type = mix", f"{p}.material1 = {names[0]}", f"{p}.material2 = {names[1]}",
                f"{p}.amount = {float(b['factor']):.9g}"]
    else:
        notes.append(f"{where}: {kind} rendered matte grey")
        out += [f"{p}.type = matte", f"{p}.kd = 0.8 0.8 0.8"]


def _emitter_mesh(folder, name, verts, tris, radiance, visible, out):
    path = os.path.join(folder, f"{name}.ply")
    write_ply(path, verts, tris)
    out += [f"scene.materials.{name}_m.type = matte", f"scene.materials.{name}_m.kd = 0 0 0",
            f"scene.materials.{name}_m.emission = {_v(radiance)}",
            f"scene.shapes.{name}_s.type = mesh", f"scene.shapes.{name}_s.ply = {path}",
            f"scene.objects.{name}.shape = {name}_s", f"scene.objects.{name}.material = {name}_m"]
    if not visible:
        out.append(f"scene.objects.{name}.camerainvisible = 1")


def light(rec: dict, j: int, folder: str, out: list, notes: list) -> None:
    kind, p = rec["type"], f"scene.lights.light_{j}"
    if kind == "PointLight":
        # pyluxcore 2.11 divides a point light's colour by 4 pi (measured: a diffuse floor
        # under colour = I came out at 1 / (4 pi) of I / d^2), so colour = 4 pi I
        out += [f"{p}.type = point", f"{p}.position = {_v(rec['position'])}",
                f"{p}.color = {_v(np.asarray(rec['intensity'], float) * 4 * math.pi)}"]
    elif kind == "SphereLight":
        r = float(rec["radius"])
        out += [f"{p}.type = sphere", f"{p}.position = {_v(rec['position'])}", f"{p}.radius = {r:.9g}",
                f"{p}.color = {_v(np.asarray(rec['radiance']) * 4 * math.pi ** 2 * r * r)}"]
    elif kind == "RectLight":
        c, eu, ev = (np.asarray(rec[k], float) for k in ("corner", "edge_u", "edge_v"))
        _emitter_mesh(folder, f"arealight_{j}", [c, c + eu, c + eu + ev, c + ev], [(0, 1, 2), (0, 2, 3)],
                      rec["radiance"], rec.get("camera_visible", True), out)
    elif kind == "DiskLight":
        n = np.asarray(rec["normal"], float)
        n /= np.linalg.norm(n)
        a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
        t = np.cross(a, n)
        t /= np.linalg.norm(t)
        b = np.cross(n, t)
        seg = 48
        ang = 2 * np.pi * np.arange(seg) / seg
        # the polygon of the same area as the disk
        r = float(rec["radius"]) * math.sqrt(2 * math.pi / (seg * math.sin(2 * math.pi / seg)))
        ring = np.asarray(rec["center"], float) + r * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * b)
        verts = np.vstack([rec["center"], ring])
        tris = [(0, 1 + k, 1 + (k + 1) % seg) for k in range(seg)]
        _emitter_mesh(folder, f"arealight_{j}", verts, tris, rec["radiance"], rec.get("camera_visible", True), out)
    elif kind == "SunLight":
        if rec.get("angle", 0) > 0:
            notes.append(f"light '{rec.get('name')}': sun angle rendered as a delta direction")
        out += [f"{p}.type = sharpdistant", f"{p}.color = {_v(rec['irradiance'])}",
                f"{p}.direction = {_v(-np.asarray(rec['direction'], float))}"]
    elif kind == "Environment":
        scale = np.asarray(rec["color"], float) * float(rec["strength"])
        if rec.get("image_npy") is None:
            out += [f"{p}.type = constantinfinite", f"{p}.color = {_v(scale)}"]
        else:
            img = np.load(os.path.join(rec["folder"], rec["image_npy"])) * scale.astype(np.float32)
            path = os.path.join(folder, f"env_{j}.pfm")
            write_pfm(path, img)
            rot = np.eye(3) if rec.get("rotation") is None else np.asarray(rec["rotation"], float)
            m = np.eye(4)
            m[:3, :3] = (ENV_FRAME @ rot).T        # light to world
            out += [f"{p}.type = infinite", f"{p}.file = {path}", f"{p}.gamma = 1",
                    f"{p}.transformation = {_v(m.T.reshape(-1))}"]
    else:
        notes.append(f"light '{rec.get('name')}': {kind} is not mapped to LuxCore; left out")


def write_pfm(path: str, img) -> None:
    """A colour PFM (rows bottom-up, little-endian float32)."""
    img = np.asarray(img, "<f4")
    h, w = img.shape[:2]
    with open(path, "wb") as f:
        f.write(f"PF\n{w} {h}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(img[::-1, :, :3]).tobytes())


def screen_window(w: int, h: int):
    """LuxCore's default screen window (the shorter side spans [-1, 1]) moved down by one
    pixel: LuxCore 2.11's film comes out one row off against every other renderer here
    (measured on the Cornell box against Cycles: the light's edge a full row lower, and
    the squared difference 200x smaller with this window than with the default)."""
    if w >= h:
        x, y, pixel = w / h, 1.0, 2.0 / h
    else:
        x, y, pixel = 1.0, h / w, 2.0 / w
    return (-x, x, -y - pixel, y - pixel)


def scene_properties(pkg: dict, work: str, notes: list) -> str:
    cam = pkg["camera"]
    w, h = cam["width"], cam["height"]
    fov_short = cam["fov_y_deg"] if w >= h else cam["fov_x_deg"]
    out = ["scene.camera.type = perspective", f"scene.camera.lookat.orig = {_v(cam['position'])}",
           f"scene.camera.lookat.target = {_v(cam['look_at'])}", f"scene.camera.up = {_v(cam['up'])}",
           f"scene.camera.fieldofview = {fov_short:.9g}", f"scene.camera.screenwindow = {_v(screen_window(w, h))}"]
    if "aperture_radius" in cam:
        out += [f"scene.camera.lensradius = {cam['aperture_radius']:.9g}",
                f"scene.camera.focaldistance = {cam['focus_distance']:.9g}"]
    for i, m in enumerate(pkg["materials"]):
        material(f"mat_{i}", m["bsdf"], out, notes, f"material '{m['name']}'")
        if max(m["emission"]) > 0:
            out.append(f"scene.materials.mat_{i}.emission = {_v(m['emission'])}")
            if m.get("emission_two_sided", True):
                notes.append(f"material '{m['name']}': emission one-sided in LuxCore (two-sided in Blender)")
    for k, part in enumerate(pkg["meshes"]):
        out += [f"scene.shapes.shape_{k}.type = mesh",
                f"scene.shapes.shape_{k}.ply = {os.path.join(pkg['folder'], part['ply'])}",
                f"scene.objects.obj_{k}.shape = shape_{k}", f"scene.objects.obj_{k}.material = mat_{part['material']}"]
    for j, rec in enumerate(pkg["lights"]):
        light(dict(rec, folder=pkg["folder"]), j, work, out, notes)
    return "\n".join(out) + "\n"


def config_properties(method: str, cam: dict, spp: int, max_length: int, threads: int, seed: int) -> str:
    depth = max(int(max_length) - 1, 1)
    lines = [f"renderengine.type = {method}", "sampler.type = RANDOM", f"renderengine.seed = {int(seed) + 1}",
             f"film.width = {cam['width']}", f"film.height = {cam['height']}",
             "film.filter.type = BOX", "film.filter.width = 0.5",
             f"native.threads.count = {int(threads)}", f"batch.haltspp = {int(spp)}",
             "film.outputs.0.type = RGB", "film.outputs.0.filename = unused.exr",
             "path.clamping.variance.maxvalue = 0", "path.russianroulette.depth = 3",
             "film.imagepipelines.0.0.type = NOP"]
    if method == "BIDIRCPU":
        lines += [f"path.maxdepth = {depth}", f"light.maxdepth = {depth}"]
    else:
        lines += [f"path.pathdepth.total = {depth}", f"path.pathdepth.diffuse = {depth}",
                  f"path.pathdepth.glossy = {depth}", f"path.pathdepth.specular = {depth}"]
    return "\n".join(lines) + "\n"


def render(lux, pkg, job, spp, seed, notes):
    """(image, seconds, stats): the scene parsed (its BVH built) and rendered, timed together."""
    cam = pkg["camera"]
    work = os.path.abspath(job["out"]) + "_work"          # the area lights' meshes, the sky image
    os.makedirs(work, exist_ok=True)
    with Timer() as t:
        scene = lux.Scene()
        scene.Parse(lux.Properties().SetFromString(scene_properties(pkg, work, notes)))
        cfg = lux.RenderConfig(lux.Properties().SetFromString(
            config_properties(job["method"], cam, spp, job["max_length"], job["threads"], seed)), scene)
        session = lux.RenderSession(cfg)
        session.Start()
        while not session.HasDone():
            time.sleep(0.005)
            session.UpdateStats()
        session.UpdateStats()
    st = session.GetStats()
    stats = {k: st.Get(k).GetFloat() for k in ("stats.renderengine.total.raysec", "stats.renderengine.total.samplecount",
                                                 "stats.renderengine.time")}
    img = np.zeros((cam["height"], cam["width"], 3), np.float32)
    session.GetFilm().GetOutputFloat(lux.FilmOutputType.RGB, img)
    session.Stop()
    return img[::-1], t.seconds, stats          # LuxCore's rows run bottom-up


def main(argv=None) -> int:
    job = load_job(argv)
    import pyluxcore as lux
    lux.Init(lambda msg: None)
    pkg = read_package(job["package"])
    notes: list = []
    render(lux, pkg, job, 1, job["seed"] + 1000, [])        # warm-up
    img, seconds, st = render(lux, pkg, job, job["spp"], job["seed"], notes)
    samples = st["stats.renderengine.total.samplecount"]
    engine_time = max(st["stats.renderengine.time"], 1e-9)
    save_result(job, img, {"render_seconds": seconds, "samples": samples,
                           # LuxCore reports rays/s over its own render time; scaled to our timer
                           "rays": st["stats.renderengine.total.raysec"] * engine_time,
                           "notes": sorted(set(notes))})
    sys.stdout.flush()
    os._exit(0)          # pyluxcore's log callback crashes the interpreter's shutdown


if __name__ == "__main__":
    sys.exit(main())
