"""How soon the rendered viewport shows an edit: the time from a depsgraph update to the
first frame of the new image, in the bpy module. Prints figures, asserts nothing;
docs/performance.md explains the method.

    .venv/bin/python bench/viewport_edits.py                 # ~2 min on 2 cores
    .venv/bin/python bench/viewport_edits.py --subdivisions 9 --reps 2     # ~5 min

The scene is blend_scenes/cornell_box.blend with an icosphere prop (subdivisions 8:
327,680 triangles) in a Principled material with a 4096x4096 colour texture, under a
2048x1024 HDRI world, seen through the scene camera at 200x150 pixels with PT. Each edit
is timed with the viewport keeping what it read and prepared (images, Embree's geometry
moved part by part, the unchanged parts' tables) and, alternating with it, with every
image read and every scene prepared anew (Progressive.reuse off),
so the ratio between the two is measured in one run.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import bpy  # noqa: E402
import numpy as np  # noqa: E402


class _Engine:
    is_preview = False

    def tag_redraw(self):
        pass


class _View:
    view_perspective = "CAMERA"

    def __init__(self, cam, width, height):
        dg = bpy.context.evaluated_depsgraph_get()
        self.view_matrix = cam.matrix_world.inverted()
        self.window_matrix = cam.calc_matrix_camera(dg, x=width, y=height)


class _Region:
    def __init__(self, width, height):
        self.width, self.height = width, height


class _Context:
    """What the session reads of a 3D view in camera view (its region the render's size)."""
    preferences = None
    space_data = None

    def __init__(self, cam, width, height):
        self.region, self.region_data = _Region(width, height), _View(cam, width, height)


def open_scene(subdivisions: int):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "blend_scenes", "cornell_box.blend"))
    import addon
    addon.register()
    scene = bpy.context.scene
    scene.render.engine = "DUALITY"
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, radius=0.25, location=(0.15, -0.1, 0.25))
    prop = bpy.context.active_object
    mat = bpy.data.materials.new("Prop")
    mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Roughness"].default_value = 0.4
    prop.data.materials.append(mat)
    # an artist's textures: a 4K colour map on the prop, a 2K HDRI sky
    rng = np.random.default_rng(1)
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = _image("prop_color", 4096, 4096, rng, float_buffer=False)
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    world = scene.world or bpy.data.worlds.new("sky")
    scene.world = world
    world.use_nodes = True
    env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = _image("sky", 2048, 1024, rng, float_buffer=True)
    world.node_tree.links.new(env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    scene.duality.viewport_start_resolution = 64
    scene.duality.viewport_samples = 1
    bpy.context.view_layer.update()
    return scene, sum(len(p.vertices) - 2 for p in prop.data.polygons), bsdf


def _image(name, w, h, rng, float_buffer):
    img = bpy.data.images.new(name, w, h, float_buffer=float_buffer)
    img.pixels.foreach_set(rng.random(w * h * 4, np.float32))
    return img


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subdivisions", type=int, default=8)
    ap.add_argument("--reps", type=int, default=4, help="edits of each kind in each mode")
    args = ap.parse_args()
    scene, n_prop, bsdf = open_scene(args.subdivisions)
    from addon import viewport
    from core.render import warm_kernels
    warm_kernels(("pt",))
    engine = _Engine()       # held: the loop ends once the engine is gone
    session = viewport.ViewSession(viewport._redraw_of(engine), warn=lambda m: None)
    ctx = _Context(scene.camera, 200, 150)

    def handler(sc, dg):
        session.update(dg, ctx)
    bpy.app.handlers.depsgraph_update_post.append(handler)
    session.update(bpy.context.evaluated_depsgraph_get(), ctx)
    loop = session.loop
    _wait(loop, None)
    print(f"cornell_box.blend with an icosphere of {n_prop} triangles, 200x150 px, PT", flush=True)
    block = bpy.data.objects["short_block"]
    roughness = bsdf.inputs["Roughness"]
    edits = {
        "object moved": lambda k: setattr(block.location, "x", block.location.x + (0.01 if k % 2 else -0.01)),
        "material edited": lambda k: setattr(roughness, "default_value", 0.4 + 0.1 * (k % 2)),
    }
    times = {(e, r): [] for e in edits for r in (True, False)}
    k = 0
    for _ in range(args.reps):
        for reuse in (True, False):
            loop.reuse = reuse
            # one edit unmeasured: what the other mode made (its images, its tables) is not
            # what this one keeps
            for name, edit in [("settle", edits["material edited"])] + list(edits.items()):
                before = loop.frame
                t0 = time.perf_counter()
                edit(k)
                bpy.context.view_layer.update()
                shown = _wait(loop, before) - t0
                if name != "settle":
                    times[(name, reuse)].append(shown)
                k += 1
    bpy.app.handlers.depsgraph_update_post.remove(handler)
    session.stop(5.0)
    print("| edit | kept and moved (s) | prepared anew (s) | ratio of medians |\n|---|---|---|---|")
    for name in edits:
        kept, anew = times[(name, True)], times[(name, False)]
        print(f"| {name} | {min(kept):.2f}–{max(kept):.2f} | {min(anew):.2f}–{max(anew):.2f} | "
              f"{statistics.median(anew) / statistics.median(kept):.1f}× |")


def _wait(loop, before, timeout=60.0) -> float:
    """The time the loop shows a frame other than `before` (then lets it finish)."""
    t0 = time.perf_counter()
    while (loop.frame is before or loop.frame is None) and not loop.error:
        if time.perf_counter() - t0 > timeout:
            raise SystemExit("the viewport showed no frame")
        time.sleep(0.001)
    shown = time.perf_counter()
    while not loop.idle and not loop.error:
        time.sleep(0.01)
    if loop.error:
        raise SystemExit(loop.error)
    return shown


if __name__ == "__main__":
    main()
