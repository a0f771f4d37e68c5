"""Films: the combined image and, on request, one MIS-weighted and one unweighted image per
technique (s, t). Sums are float64 (float32 sums over thousands of samples drift by ~1e-4)
and are added in batch order, so the image does not depend on the thread count.
Every film is divided by the samples per pixel: camera samples and light-tracing splats
alike (one light path per camera sample).

A batch is first reduced to its per-pixel sums (`batch_sums`, where the batch was rendered:
a worker thread or process), over the pixels it touched only; `Film.add` then adds them.
Both halves do the same float64 additions in the same order wherever a batch was rendered,
so threads and processes give the same image bit for bit."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import data_passes, kernels


def _pixel_sums(pixel, columns, n):
    """(touched pixels, their (m, k) sums of k weight columns) over a film of n pixels.
    Either way a pixel's values are added in the same order as a bincount over the whole film
    adds them: where the batch covers the film, by that bincount (then dropping pixels that
    got nothing); where it is sparse, over the indices of np.unique (sorting costs more than
    a film-sized bincount, but allocates only what the batch touched)."""
    dense = 4 * len(pixel) >= n
    if dense:
        slot, m = pixel, n
    else:
        touched, slot = np.unique(pixel, return_inverse=True)
        m = len(touched)
    out = np.empty((m, len(columns)))
    for c, w in enumerate(columns):
        out[:, c] = np.bincount(slot, weights=w, minlength=m)
    if dense:
        touched = np.flatnonzero(np.any(out != 0, axis=1))
        out = out[touched]
    return touched, out


def _rgb(value, weight=None):
    """The three channels (times weight) as columns: numpy is slow on (N, 3) arrays
    broadcast against an (N,) column."""
    return [value[:, c] if weight is None else value[:, c] * weight for c in range(3)]


@dataclass
class BatchSums:
    """One batch reduced to per-pixel sums: each film entry is (touched pixels, sums)."""
    samples: int
    combined: tuple
    weighted: dict = field(default_factory=dict)
    unweighted: dict = field(default_factory=dict)
    alpha: Optional[tuple] = None
    dropped: int = 0
    data: dict = field(default_factory=dict)     # averaged data passes: name -> (touched, sums)
    first: dict = field(default_factory=dict)    # one-sample data passes: name -> (pixels, values)


def batch_sums(n: int, n_samples: int, items, weighted=(), unweighted=(), coverage=None, data=None) -> BatchSums:
    """Reduce one render batch on a film of n pixels: items are (s, t, pixel, value, weight,
    dropped) entries (see core.integrators); weighted / unweighted name the techniques that
    have films; coverage is (pixel, 0/1 per sample) when the render estimates alpha; data
    the batch's data pass values (core.data_passes.Samples)."""
    if items and 4 * sum(len(it[2]) for it in items) >= n:
        # _pixel_sums's dense case by kernel: the same additions in the same order, without
        # concatenating the items
        acc = np.zeros((n, 3))
        for it in items:
            kernels.rgb_accumulate(it[2], it[3], it[4], acc)
        touched = kernels.nonzero_rows(acc)
        combined = (touched, acc[touched])
    elif items:
        pix = np.concatenate([it[2] for it in items])
        value = np.concatenate([it[3] for it in items])
        weight = np.concatenate([it[4] for it in items])
        combined = _pixel_sums(pix, _rgb(value, weight), n)
    else:
        combined = (np.zeros(0, np.int64), np.zeros((0, 3)))
    out = BatchSums(n_samples, combined, dropped=sum(it[5] for it in items))
    for s, t, pixel, value, weight, _ in items:
        if (s, t) in weighted:
            out.weighted[(s, t)] = _pixel_sums(pixel, _rgb(value, weight), n)
        if (s, t) in unweighted:
            out.unweighted[(s, t)] = _pixel_sums(pixel, _rgb(value), n)
    if coverage is not None:
        out.alpha = _pixel_sums(coverage[0], [coverage[1]], n)
    if data is not None:
        _data_sums(out, n, data)
    return out


def _data_sums(out: BatchSums, n: int, data) -> None:
    first = np.flatnonzero(data.first)
    for name, v in data.values.items():
        if name in data_passes.FIRST_SAMPLE:
            out.first[name] = (data.pixel[first], v[first])
        else:
            out.data[name] = _pixel_sums(data.pixel, [v[:, c] for c in range(v.shape[1])], n)


def estimate_bytes(width: int, height: int, n_films: int = 1, alpha: bool = False, data_channels: int = 0) -> int:
    """Bytes a render's films take at their peak: Film's float64 sums (n_films images of
    three channels, the coverage sums and the data passes' channels), the float32 images a
    RenderResult keeps of them (and of the coverage with alpha), and the float64 image
    being divided."""
    n = int(width) * int(height)
    sums = n_films * n * 3 * 8 + n * 8 + data_channels * n * 8
    images = n_films * n * 3 * 4 + (n * 4 if alpha else 0) + data_channels * n * 4
    return sums + images + n * 3 * 8


class Film:
    def __init__(self, width: int, height: int, techniques=(), unweighted: bool = False, data=()):
        self.width, self.height = width, height
        self.n = width * height
        self.combined = np.zeros((self.n, 3))
        # data passes (core.data_passes): sums, or the one-sample passes' values as written
        self.data = {name: np.full((self.n, data_passes.CHANNELS[name]),
                                   data_passes.BACKGROUND.get(name, 0.0) if name in data_passes.FIRST_SAMPLE else 0.0)
                     for name in data}
        self.weighted = {st: np.zeros((self.n, 3)) for st in techniques}
        self.unweighted = {st: np.zeros((self.n, 3)) for st in techniques} if unweighted else {}
        self.alpha = np.zeros(self.n)  # coverage sums (when the render estimates them)
        self.samples = 0              # camera samples (= light paths) accumulated
        self.dropped = 0              # non-finite contributions discarded
        # the pixels whose one-sample data passes a batch wrote (merge takes those)
        self.first_written = np.zeros(self.n, bool) if any(n in data_passes.FIRST_SAMPLE for n in data) else None

    def add(self, sums: BatchSums) -> None:
        """Add one batch's sums (batches in order: see the module docstring)."""
        idx, val = sums.combined
        self.combined[idx] += val
        for films, part in ((self.weighted, sums.weighted), (self.unweighted, sums.unweighted)):
            for st, (idx, val) in part.items():
                films[st][idx] += val
        if sums.alpha is not None:
            idx, val = sums.alpha
            self.alpha[idx] += val[:, 0]
        for name, (idx, val) in sums.data.items():
            self.data[name][idx] += val
        for name, (idx, val) in sums.first.items():
            self.data[name][idx] = val
            self.first_written[idx] = True
        self.dropped += sums.dropped
        self.samples += sums.samples

    def merge(self, other: "Film") -> None:
        """Add the sums of another film of the same render (films of consecutive batches,
        merged in their order: core.cluster). A pixel's one-sample data passes come from
        the film whose batches hold that pixel's first sample."""
        self.combined += other.combined
        for mine, theirs in ((self.weighted, other.weighted), (self.unweighted, other.unweighted)):
            for st, a in theirs.items():
                mine[st] += a
        self.alpha += other.alpha
        for name, a in other.data.items():
            if name in data_passes.FIRST_SAMPLE:
                m = other.first_written
                self.data[name][m] = a[m]
                self.first_written |= m
            else:
                self.data[name] += a
        self.dropped += other.dropped
        self.samples += other.samples

    def alpha_image(self) -> np.ndarray:
        spp = self.samples / self.n if self.samples else 1.0
        return np.clip(self.alpha / spp, 0, 1).reshape(self.height, self.width).astype(np.float32)

    def image(self, data: np.ndarray) -> np.ndarray:
        spp = self.samples / self.n if self.samples else 1.0
        return (data / spp).reshape(self.height, self.width, 3).astype(np.float32)

    def data_image(self, name: str) -> np.ndarray:
        """Data pass `name` as an (H, W, channels) float32 image."""
        a = self.data[name]
        if name not in data_passes.FIRST_SAMPLE:
            a = a / (self.samples / self.n if self.samples else 1.0)
        return a.reshape(self.height, self.width, -1).astype(np.float32)
