"""Duality and Cycles set alike for renders side by side inside Blender (docs/performance.md,
"Inside Blender"): path tracing, 32 samples per pixel, paths of up to 8 edges, 2 threads,
no technique passes; Cycles on the CPU with 6 bounces of every kind (its light sampled
at the last bounce makes 8 edges), no adaptive sampling, denoising or clamping, caustics
on and a box filter.

In a Blender binary (the add-on installed and enabled there):
    blender -b FILE.blend --python bench/engine_settings.py -E DUALITY -o /tmp/d_#### -F OPEN_EXR -f 1
In the bpy module of the project's venv (the add-on of this checkout, registered here):
    .venv/bin/python bench/engine_settings.py FILE.blend DUALITY|CYCLES OUT.exr
"""
import os
import sys

import bpy

SAMPLES, MAX_LENGTH, THREADS = 32, 8, 2


def apply(scene) -> None:
    if hasattr(scene, "duality"):
        d = scene.duality
        d.integrator, d.samples, d.max_length, d.threads, d.technique_passes = "PT", SAMPLES, MAX_LENGTH, THREADS, False
    c = scene.cycles
    c.device, c.samples, c.use_adaptive_sampling, c.use_denoising = "CPU", SAMPLES, False, False
    for name in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces", "volume_bounces",
                 "transparent_max_bounces"):
        setattr(c, name, MAX_LENGTH - 2)
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.caustics_reflective = c.caustics_refractive = True
    c.blur_glossy = 0.0
    c.pixel_filter_type = "BOX"
    scene.render.threads_mode, scene.render.threads = "FIXED", THREADS


def bpy_module_render(path: str, engine: str, out: str) -> None:
    """Open `path` in the bpy module, set the engines alike and render one still to `out`."""
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    import addon
    addon.register()
    bpy.ops.wm.open_mainfile(filepath=path)
    scene = bpy.context.scene
    apply(scene)
    scene.render.engine = engine
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    if bpy.app.background and bpy.data.filepath:      # `blender -b FILE --python this`
        apply(bpy.context.scene)
    else:
        bpy_module_render(*argv)
