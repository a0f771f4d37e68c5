"""Path tracing: one camera random walk; at every vertex next-event estimation (s = 1)
and, where the walk hits an emitter, s = 0; the two combined by MIS."""
from ..paths import camera_subpath
from . import collect
from .techniques import connect, hit_emitter


def render_batch(scene, settings, pixel, rng):
    K = settings.max_length
    cam = camera_subpath(scene, pixel, rng, K + 1, settings.rr_start, None)
    items = []
    for t in range(2, K + 2):          # path length k = t - 1
        collect(items, 0, t, hit_emitter(scene, cam, t, settings.mis, "pt"))
        if t <= K:
            collect(items, 1, t, connect(scene, cam, None, 1, t, settings.mis, "pt", rng))
    return items
