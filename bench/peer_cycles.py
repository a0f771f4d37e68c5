"""Cycles (the bpy 5.0 module in the project's venv) renders the .blend file itself.

Run as `python peer_cycles.py JOB.json`. Unbiased settings: CPU, no adaptive sampling, no
denoising, no clamping, no light threshold, caustics on, Filter Glossy 0, a 1-pixel box
filter, the light tree on (its default), max bounces = max path length - 2 (camera ->
surface -> light is 0 bounces) for every bounce kind, and point lights' Soft Falloff off
(the sphere light Duality exports; on, Cycles darkens surfaces near the light). The timed
render is `bpy.ops.render.render` (scene sync, BVH build, sampling) writing a float EXR;
a 1-sample render before it is the warm-up.
"""
from __future__ import annotations

import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from peer_job import Timer, load_job, save_result  # noqa: E402

BOUNCE_KINDS = ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                "volume_bounces", "transparent_max_bounces")


def configure(scene, job, spp, seed):
    scene.render.engine = "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = job["width"], job["height"]
    scene.render.resolution_percentage = 100
    scene.render.use_border = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = int(job["threads"])
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(spp)
    c.seed, c.use_animated_seed = int(seed), False
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0
    c.caustics_reflective = c.caustics_refractive = True
    c.blur_glossy = 0.0
    c.pixel_filter_type = "BOX"
    if hasattr(c, "use_light_tree"):
        c.use_light_tree = True
    if hasattr(c, "use_fast_gi"):
        c.use_fast_gi = False
    for name in BOUNCE_KINDS:
        setattr(c, name, max(int(job["max_length"]) - 2, 0))
    for light in (o.data for o in scene.objects if o.type == "LIGHT"):
        if hasattr(light, "use_soft_falloff"):
            light.use_soft_falloff = False
    s = scene.render.image_settings
    if hasattr(s, "media_type"):
        s.media_type = "IMAGE"
    s.file_format, s.color_depth, s.color_mode = "OPEN_EXR", "32", "RGB"
    scene.render.use_file_extension = False


def render(bpy, scene, job, spp, seed, path):
    configure(scene, job, spp, seed)
    scene.render.filepath = path
    with Timer() as t:
        bpy.ops.render.render(write_still=True)
    return t.seconds


def main(argv=None) -> int:
    job = load_job(argv)
    import bpy
    import numpy as np
    from core.imageio import read_image
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(job["blend"]))
    scene = bpy.context.scene
    folder = tempfile.mkdtemp(prefix="peer_cycles_")
    path = os.path.join(folder, "render.exr")
    render(bpy, scene, job, 1, job["seed"] + 1000, path)              # warm-up
    seconds = render(bpy, scene, job, job["spp"], job["seed"], path)
    ch = read_image(path)
    img = np.stack([ch["R"], ch["G"], ch["B"]], -1)
    os.remove(path)
    os.rmdir(folder)
    save_result(job, img, {"render_seconds": seconds, "samples": job["spp"] * job["width"] * job["height"],
                           "notes": []})
    return 0


if __name__ == "__main__":
    sys.exit(main())
