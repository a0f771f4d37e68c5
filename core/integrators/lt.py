"""Light tracing: one light random walk per camera sample; every vertex is joined to the
pinhole (t = 1) and splatted where it lands on the film."""
from ..paths import Subpath, light_subpath
from . import collect
from .techniques import connect


def render_batch(scene, settings, pixel, rng):
    K = settings.max_length
    light = light_subpath(scene, len(pixel), rng, K, settings.rr_start, None)
    cam = Subpath(1, len(pixel))       # the pinhole alone
    items = []
    for s in range(1, K + 1):
        collect(items, s, 1, connect(scene, cam, light, s, 1, settings.mis, "lt", rng))
    return items
