"""Three integrators over one path space, sharing the walk (core.paths) and the
techniques (techniques.py): path tracing, light tracing and bidirectional path tracing.
Each `render_batch(scene, settings, pixel, rng)` returns (s, t, pixel, value, weight,
dropped) entries for the film."""
from __future__ import annotations

import numpy as np


def collect(items: list, s: int, t: int, c) -> None:
    """Keep a technique's contributions, dropping any non-finite value (never filmed; the
    film counts them)."""
    if c is None:
        return
    if getattr(c, "dropped", -1) >= 0:         # checked by the kernel that compacted it
        if len(c.sample) or c.dropped:
            items.append((s, t, c.pixel, c.value, c.weight, c.dropped))
        return
    if not len(c.sample):
        return
    value, weight, pixel = c.value, c.weight, c.pixel
    f = np.isfinite(value)
    ok = f[:, 0] & f[:, 1] & f[:, 2] & np.isfinite(weight)
    dropped = int(len(ok) - ok.sum())
    if dropped:
        ok = np.flatnonzero(ok)
        pixel, value, weight = pixel[ok], np.take(value, ok, axis=0), weight[ok]
    items.append((s, t, pixel, value.astype(np.float32, copy=False), weight.astype(np.float32), dropped))
