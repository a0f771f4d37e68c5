"""Films: the combined image and, on request, one MIS-weighted and one unweighted image per
technique (s, t). Sums are float64 (float32 sums over thousands of samples drift by ~1e-4)
and are added in batch order, so the image does not depend on the thread count.
Every film is divided by the samples per pixel: camera samples and light-tracing splats
alike (one light path per camera sample)."""
from __future__ import annotations

import numpy as np


def _bincount3(pixel, rgb, n, weight=None):
    """Per-pixel sums of rgb (times weight), one channel at a time (numpy is slow on
    (N, 3) arrays broadcast against an (N,) column)."""
    out = np.empty((n, 3))
    for c in range(3):
        w = rgb[:, c] if weight is None else rgb[:, c] * weight
        out[:, c] = np.bincount(pixel, weights=w, minlength=n)
    return out


class Film:
    def __init__(self, width: int, height: int, techniques=(), unweighted: bool = False):
        self.width, self.height = width, height
        self.n = width * height
        self.combined = np.zeros((self.n, 3))
        self.weighted = {st: np.zeros((self.n, 3)) for st in techniques}
        self.unweighted = {st: np.zeros((self.n, 3)) for st in techniques} if unweighted else {}
        self.alpha = np.zeros(self.n)  # coverage sums (when the render estimates them)
        self.samples = 0              # camera samples (= light paths) accumulated
        self.dropped = 0              # non-finite contributions discarded

    def add(self, batch) -> None:
        """batch: (n_samples, [(s, t, pixel, value, weight, dropped)][, (pixel, coverage)])
        from one render batch."""
        n_samples, items = batch[0], batch[1]
        if len(batch) > 2:
            pix, cov = batch[2]
            self.alpha += np.bincount(pix, weights=cov, minlength=self.n)
        if items:
            pix = np.concatenate([it[2] for it in items])
            for c in range(3):
                w = np.concatenate([it[3][:, c] * it[4] for it in items])
                self.combined[:, c] += np.bincount(pix, weights=w, minlength=self.n)
        for s, t, pixel, value, weight, dropped in items:
            self.dropped += dropped
            if (s, t) in self.weighted:
                self.weighted[(s, t)] += _bincount3(pixel, value, self.n, weight)
            if (s, t) in self.unweighted:
                self.unweighted[(s, t)] += _bincount3(pixel, value, self.n)
        self.samples += n_samples

    def alpha_image(self) -> np.ndarray:
        spp = self.samples / self.n if self.samples else 1.0
        return np.clip(self.alpha / spp, 0, 1).reshape(self.height, self.width).astype(np.float32)

    def image(self, data: np.ndarray) -> np.ndarray:
        spp = self.samples / self.n if self.samples else 1.0
        return (data / spp).reshape(self.height, self.width, 3).astype(np.float32)
