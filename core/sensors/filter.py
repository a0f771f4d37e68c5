"""The pixel filter: each pixel's weight over the film, as Cycles' Film > Pixel Filter.

Separable, as Cycles': a pixel p sees film point x (raster units, pixel centres at
integer + 0.5) with weight g(x - c_p) g(y - c_p'), g a 1-D profile over [-R, R] that
integrates to 1:
    box       width w: flat, R = w / 2
    gaussian  width w: exp(-8 d^2 / w^2) (Cycles' exp(-2 v^2), v = 6 d / (3 w)), R = 1.5 w
    blackman_harris  width w: Cycles' 4-term window over [-w, w], R = w
g is tabulated as Cycles tabulates it (N_BINS bins over [-R, R], here the profile at each
bin's centre) and is piecewise constant over the bins: the same g
draws camera samples (offset, the inverse of its piecewise-linear CDF) and weighs the
film points light paths reach (splat_weights), so path tracing, light tracing and BPT
estimate the same filtered pixel. A unit box is exactly the jitter within the pixel, one
pixel per film point, as before there were filters.

Film points of light paths (techniques t = 0 and t = 1) reach the kernels' callers packed
into their pixel number (pack / unpack): the pixel cell of the window widened by
R - 1/2 on every side, and the point within it to 1 / QUANT of a pixel; splat_weights
spreads each over the pixels whose filter covers it."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kernels import _jit

N_BINS = 1024
QUANT = 1024          # a packed film point's position within its cell, in 1/QUANT of a pixel
KINDS = ("box", "gaussian", "blackman_harris")


@dataclass(frozen=True)
class Table:
    radius: float          # R, pixels
    cdf: np.ndarray        # (N_BINS + 1,) float64 over [-R, R], 0 .. 1
    unit_box: bool         # the 1-pixel box: jitter within the pixel, nothing packed


def profile(kind: str, width: float, d: np.ndarray) -> np.ndarray:
    """Cycles' filter functions (scene/film.cpp) at offsets d from the pixel centre."""
    d = np.asarray(d, np.float64)
    if kind == "box":
        return np.ones_like(d)
    if kind == "gaussian":
        v = d * 6.0 / (3.0 * width)
        return np.exp(-2.0 * v * v)
    v = 2.0 * math.pi * (d / (2.0 * width) + 0.5)
    return 0.35875 - 0.48829 * np.cos(v) + 0.14128 * np.cos(2 * v) - 0.01168 * np.cos(3 * v)


def radius(kind: str, width: float) -> float:
    return float(width) * {"box": 0.5, "gaussian": 1.5, "blackman_harris": 1.0}[kind]


def table(kind: str, width: float) -> Table:
    r = radius(kind, width)
    unit = kind == "box" and abs(r - 0.5) < 1e-12
    edges = np.linspace(-r, r, N_BINS + 1)
    g = np.abs(profile(kind, width, 0.5 * (edges[:-1] + edges[1:])))
    cdf = np.concatenate([[0.0], np.cumsum(g)])
    cdf /= cdf[-1]
    cdf[-1] = 1.0
    return Table(r, cdf, unit)


def _offset(cdf, r, u):
    """The film offset from the pixel centre (pixels) of uniform u: g's inverse CDF."""
    n = len(cdf) - 1
    lo, hi = 0, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cdf[mid] <= u:
            lo = mid
        else:
            hi = mid
    span = cdf[lo + 1] - cdf[lo]
    t = (u - cdf[lo]) / span if span > 0 else 0.5
    return -r + 2.0 * r * (lo + min(max(t, 0.0), 1.0)) / n


offset = _jit(_offset, inline="always")


def density(tbl: Table, d: np.ndarray) -> np.ndarray:
    """g at offsets d (pixels): the tabulated profile, 0 beyond R (g_at over an array)."""
    d = np.ascontiguousarray(d, np.float64)
    out = np.empty(d.shape)
    density_rows(tbl.cdf, float(tbl.radius), d.reshape(-1), out.reshape(-1))
    return out


def margin(r: float) -> int:
    """Whole pixels the widened window adds on each side (a film point up to R - 1/2
    beyond the window still reaches its edge pixels)."""
    return int(math.ceil(max(r - 0.5, 0.0) - 1e-12))


def _pack(rx, ry, crop, m, w_ext):
    """The packed film point of raster point (rx, ry), -1 outside the widened window."""
    cx, cy = rx - (crop[0] - m), ry - (crop[1] - m)
    h_ext = crop[3] - crop[1] + 2 * m
    if not (cx >= 0.0 and cx < w_ext and cy >= 0.0 and cy < h_ext):
        return np.int64(-1)
    ix, iy = np.int64(math.floor(cx)), np.int64(math.floor(cy))
    qx = min(np.int64((cx - ix) * QUANT), QUANT - 1)
    qy = min(np.int64((cy - iy) * QUANT), QUANT - 1)
    return ((iy * w_ext + ix) * QUANT + qy) * QUANT + qx


pack = _jit(_pack, inline="always")


def _unpack(c, crop, m, w_ext):
    """Raster coordinates (rx, ry) of packed film point c (its cell of 1/QUANT px, centred)."""
    qx = c % QUANT
    c //= QUANT
    qy = c % QUANT
    c //= QUANT
    return (c % w_ext + (crop[0] - m) + (qx + 0.5) / QUANT, c // w_ext + (crop[1] - m) + (qy + 0.5) / QUANT)


unpack_one = _jit(_unpack, inline="always")


def _unpack_rows(code, crop, m, rx, ry):
    w_ext = crop[2] - crop[0] + 2 * m
    for i in range(len(code)):
        rx[i], ry[i] = unpack_one(code[i], crop, m, w_ext)


unpack_rows = _jit(_unpack_rows)


def unpack(code: np.ndarray, crop, m: int):
    """Raster coordinates (rx, ry) of packed film points (unpack_one over an array)."""
    code = np.ascontiguousarray(code, np.int64)
    rx, ry = np.empty(len(code)), np.empty(len(code))
    unpack_rows(code, np.asarray(crop, np.int64), np.int64(m), rx, ry)
    return rx, ry


def _g(cdf, r, d):
    """The tabulated profile at offset d (pixels): 0 beyond R."""
    n = len(cdf) - 1
    x = (d + r) / (2.0 * r) * n
    if not (x >= 0.0 and x < n):
        return 0.0
    i = int(x)
    return (cdf[i + 1] - cdf[i]) * n / (2.0 * r)


g_at = _jit(_g, inline="always")


def _density_rows(cdf, r, d, out):
    for i in range(len(d)):
        out[i] = g_at(cdf, r, d[i])


density_rows = _jit(_density_rows)


def _spread(cdf, r, code, crop, m, rows, pix, wt):
    """splat_weights' entries for packed film points `code`, into rows / pix / wt (room for
    every pixel of each footprint); returns how many."""
    w_ext = crop[2] - crop[0] + 2 * m
    w = crop[2] - crop[0]
    k = 0
    for e in range(len(code)):
        rx, ry = unpack_one(code[e], crop, m, w_ext)
        x0, x1 = int(math.floor(rx - r - 0.5)) + 1, int(math.floor(rx + r - 0.5))
        y0, y1 = int(math.floor(ry - r - 0.5)) + 1, int(math.floor(ry + r - 0.5))
        for py in range(max(y0, crop[1]), min(y1, crop[3] - 1) + 1):
            gy = g_at(cdf, r, ry - (py + 0.5))
            if gy <= 0.0:
                continue
            for px in range(max(x0, crop[0]), min(x1, crop[2] - 1) + 1):
                g = gy * g_at(cdf, r, rx - (px + 0.5))
                if g > 0.0:
                    rows[k], pix[k], wt[k] = e, (py - crop[1]) * w + (px - crop[0]), g
                    k += 1
    return k


spread = _jit(_spread)


def splat_weights(tbl: Table, code: np.ndarray, crop):
    """For packed film points: (row of each entry, crop pixel, weight), every pixel of the
    crop window whose filter covers the point (weights g(dx) g(dy)), by one compiled loop."""
    code = np.ascontiguousarray(code, np.int64)
    side = int(math.ceil(2 * tbl.radius)) + 1
    n = len(code) * side * side
    rows, pix, wt = np.empty(n, np.intp), np.empty(n, np.int64), np.empty(n)
    k = spread(tbl.cdf, float(tbl.radius), code, np.asarray(crop, np.int64), margin(tbl.radius), rows, pix, wt)
    return rows[:k], pix[:k], wt[:k]
