"""Blender's Image, Checker and Gradient textures, compiled, as Cycles evaluates them.

Images are the Geometry record's texels (core.surfaces): RGBA float32, rows from v = 0,
texture k at tex_start[k] with its width and height; `tex_decode[k]` marks sRGB byte images,
decoded after filtering as Cycles does (float sRGB images are decoded when loaded)."""
import math

import numpy as np

from ..kernels import njit
from .program import CLIP, CLOSEST, CUBIC, EXTEND, MIRROR

GRADIENT_TYPES = ("LINEAR", "QUADRATIC", "EASING", "DIAGONAL", "SPHERICAL", "QUADRATIC_SPHERE", "RADIAL")


@njit
def srgb_decode(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


@njit
def _wrap(i, n, extension):
    """Texel index i of n along one axis by the image's extension; -1: outside (CLIP)."""
    if extension == EXTEND:
        return min(max(i, 0), n - 1)
    if extension == CLIP:
        return i if 0 <= i < n else -1
    if extension == MIRROR:
        period = 2 * n
        j = i % period
        return j if j < n else period - 1 - j
    return i % n


@njit
def _texel(g, k, x, y, c):
    if x < 0 or y < 0:
        return 0.0
    return np.float64(g.tex_texels[g.tex_start[k] + (y * g.tex_w[k] + x) * 4 + c])


@njit
def _bspline(t):
    """Cubic B-spline weights of the four texels around a point at fraction t."""
    t2, t3 = t * t, t * t * t
    return ((1 - t) ** 3 / 6.0, (3 * t3 - 6 * t2 + 4) / 6.0, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0, t3 / 6.0)


@njit
def _filtered(g, k, x, y, interpolation, extension, c):
    """Channel c of image k at texel coordinates (x, y) (texel centres at i + 0.5)."""
    w, h = g.tex_w[k], g.tex_h[k]
    if interpolation == CLOSEST:
        return _texel(g, k, _wrap(np.int64(math.floor(x)), w, extension), _wrap(np.int64(math.floor(y)), h, extension), c)
    x, y = x - 0.5, y - 0.5
    fx, fy = math.floor(x), math.floor(y)
    tx, ty = x - fx, y - fy
    ix, iy = np.int64(fx), np.int64(fy)
    if interpolation == CUBIC:
        wx, wy = _bspline(tx), _bspline(ty)
        s = 0.0
        for j in range(4):
            row = _wrap(iy - 1 + j, h, extension)
            for i in range(4):
                s += wx[i] * wy[j] * _texel(g, k, _wrap(ix - 1 + i, w, extension), row, c)
        return s
    x0, x1 = _wrap(ix, w, extension), _wrap(ix + 1, w, extension)
    y0, y1 = _wrap(iy, h, extension), _wrap(iy + 1, h, extension)
    return ((_texel(g, k, x0, y0, c) * (1 - tx) + _texel(g, k, x1, y0, c) * tx) * (1 - ty)
            + (_texel(g, k, x0, y1, c) * (1 - tx) + _texel(g, k, x1, y1, c) * tx) * ty)


@njit
def image(g, k, u, v, interpolation, extension, unassociate):
    """Image k at (u, v): (r, g, b, alpha), linear; outside a CLIP image transparent black.
    Colours are stored with alpha associated (premultiplied) as Cycles stores them;
    `unassociate` divides it out again (Cycles does where the Alpha output is used)."""
    x, y = u * g.tex_w[k], v * g.tex_h[k]
    r, gg, b, a = (_filtered(g, k, x, y, interpolation, extension, 0), _filtered(g, k, x, y, interpolation, extension, 1),
                   _filtered(g, k, x, y, interpolation, extension, 2), _filtered(g, k, x, y, interpolation, extension, 3))
    if unassociate and a != 1.0 and a != 0.0:
        r, gg, b = r / a, gg / a, b / a
    if g.tex_decode[k]:
        r, gg, b = srgb_decode(r), srgb_decode(gg), srgb_decode(b)
    return r, gg, b, a


@njit
def checker(p, scale):
    """1 where Color1 shows, 0 where Color2 (Blender's Checker Texture)."""
    x = (p[0] * scale + 0.000001) * 0.999999
    y = (p[1] * scale + 0.000001) * 0.999999
    z = (p[2] * scale + 0.000001) * 0.999999
    xi, yi, zi = abs(np.int64(math.floor(x))), abs(np.int64(math.floor(y))), abs(np.int64(math.floor(z)))
    return 1.0 if ((xi % 2) == (yi % 2)) == (zi % 2 == 1) else 0.0


@njit
def gradient(kind, p):
    """Blender's Gradient Texture factor, by `kind` (an index of GRADIENT_TYPES), in [0, 1]."""
    x, y, z = p
    if kind == 0:
        f = x
    elif kind == 1:
        r = max(x, 0.0)
        f = r * r
    elif kind == 2:
        r = min(max(x, 0.0), 1.0)
        t = r * r
        f = 3.0 * t - 2.0 * t * r
    elif kind == 3:
        f = (x + y) * 0.5
    elif kind == 4:
        f = max(0.999999 - math.sqrt(x * x + y * y + z * z), 0.0)
    elif kind == 5:
        r = max(0.999999 - math.sqrt(x * x + y * y + z * z), 0.0)
        f = r * r
    else:
        f = math.atan2(y, x) / (2.0 * math.pi) + 0.5
    return min(max(f, 0.0), 1.0)
