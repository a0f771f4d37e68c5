"""Bidirectional path tracing (Veach & Guibas): a camera and a light subpath per sample,
and every technique (s, t) with s + t - 1 <= max_length, weighted by MIS. With a thin
lens, light paths that cross the lens add technique t = 0 (one extra light bounce so that
t = 0 reaches max_length too)."""
from ..paths import camera_subpath, light_subpath
from . import collect
from .techniques import connect, hit_emitter, hit_lens


def render_batch(scene, settings, pixel, rng):
    K = settings.max_length
    h = settings.mis
    lens = getattr(scene.camera, "hittable", False)
    cam = camera_subpath(scene, pixel, rng, K + 1, settings.rr_start, h)
    light = light_subpath(scene, len(pixel), rng, K + 1 if lens else K, settings.rr_start, h)
    items = []
    for k in range(1, K + 1):
        for s in range(0, k + 1):
            t = k + 1 - s
            if s == 0:
                c = hit_emitter(scene, cam, t, h, "bpt")
            else:
                c = connect(scene, cam, light, s, t, h, "bpt", rng)
            collect(items, s, t, c)
    if lens:
        for s, c in hit_lens(scene, light, K, h):
            collect(items, s, 0, c)
    return items
