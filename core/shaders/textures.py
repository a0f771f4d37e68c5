"""Blender's Image (flat and box projected), Checker, Gradient, Wave and Magic textures,
compiled, as Cycles evaluates them.

Images are the Geometry record's texels (core.surfaces): RGBA float32, rows from v = 0,
texture k at tex_start[k] with its width and height; `tex_decode[k]` marks sRGB byte images,
decoded after filtering as Cycles does (float sRGB images are decoded when loaded)."""
import math

import numpy as np

from ..kernels import njit
from . import noise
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


@njit
def _box_weights(n, blend):
    """The weights of the X, Y and Z faces of a box projection for the object-space
    normal n (Cycles' triangle of the normal's absolute components)."""
    ax, ay, az = abs(n[0]), abs(n[1]), abs(n[2])
    s = ax + ay + az
    if not s > 0.0:
        return 1.0, 0.0, 0.0
    nx, ny, nz = ax / s, ay / s, az / s
    limit = 0.5 * (1.0 + blend)
    if nx > limit * (nx + ny) and nx > limit * (nx + nz):
        return 1.0, 0.0, 0.0
    if ny > limit * (nx + ny) and ny > limit * (ny + nz):
        return 0.0, 1.0, 0.0
    if nz > limit * (nx + nz) and nz > limit * (ny + nz):
        return 0.0, 0.0, 1.0
    if not blend > 0.0:
        return 1.0, 0.0, 0.0
    if nz < (1.0 - limit) * (ny + nx):
        wx = min(max((nx / (nx + ny) - 0.5 * (1.0 - blend)) / blend, 0.0), 1.0)
        return wx, 1.0 - wx, 0.0
    if nx < (1.0 - limit) * (ny + nz):
        wy = min(max((ny / (ny + nz) - 0.5 * (1.0 - blend)) / blend, 0.0), 1.0)
        return 0.0, wy, 1.0 - wy
    if ny < (1.0 - limit) * (nx + nz):
        wx = min(max((nx / (nx + nz) - 0.5 * (1.0 - blend)) / blend, 0.0), 1.0)
        return wx, 0.0, 1.0 - wx
    d = 2.0 * limit - 1.0
    return ((2.0 - limit) * nx + (limit - 1.0)) / d, ((2.0 - limit) * ny + (limit - 1.0)) / d, \
        ((2.0 - limit) * nz + (limit - 1.0)) / d


@njit
def image_box(g, k, co, n, blend, interpolation, extension, unassociate):
    """Image k projected from the six sides of the object's box (Blender's Box
    projection): co the coordinates, n the object-space normal; (r, g, b, alpha)."""
    wx, wy, wz = _box_weights(n, blend)
    out = (0.0, 0.0, 0.0, 0.0)
    for face in range(3):
        w = wx if face == 0 else (wy if face == 1 else wz)
        if not w > 0.0:
            continue
        if face == 0:
            u, v = (1.0 - co[1] if n[0] < 0.0 else co[1]), co[2]
        elif face == 1:
            u, v = (1.0 - co[0] if n[1] > 0.0 else co[0]), co[2]
        else:
            u, v = (1.0 - co[1] if n[2] > 0.0 else co[1]), co[0]
        c = image(g, k, u, v, interpolation, extension, unassociate)
        out = (out[0] + w * c[0], out[1] + w * c[1], out[2] + w * c[2], out[3] + w * c[3])
    return out


@njit
def wave(kind, p, distortion, detail, dscale, droughness, phase):
    """Blender's Wave Texture factor: `kind` bit 0 rings (else bands), bits 1-2 the
    direction (X, Y, Z, diagonal / spherical), bits 3-4 the profile (sine, saw, triangle);
    p already scaled."""
    x, y, z = (p[0] + 0.000001) * 0.999999, (p[1] + 0.000001) * 0.999999, (p[2] + 0.000001) * 0.999999
    direction, profile = (kind >> 1) & 3, (kind >> 3) & 3
    if kind & 1 == 0:
        n = (x * 20.0 if direction == 0 else y * 20.0 if direction == 1 else z * 20.0 if direction == 2
             else (x + y + z) * 10.0)
    else:
        rx, ry, rz = (0.0 if direction == 0 else x), (0.0 if direction == 1 else y), (0.0 if direction == 2 else z)
        n = math.sqrt(rx * rx + ry * ry + rz * rz) * 20.0
    n += phase
    if distortion != 0.0:
        n += distortion * (noise.fbm((x * dscale, y * dscale, z * dscale), detail, droughness, 2.0, True) * 2.0 - 1.0)
    if profile == 0:
        return 0.5 + 0.5 * math.sin(n - 0.5 * math.pi)
    n /= 2.0 * math.pi
    if profile == 1:
        return n - math.floor(n)
    return abs(n - math.floor(n + 0.5)) * 2.0


@njit
def magic(p, scale, depth, d):
    """Blender's Magic Texture colour (turbulence depth `depth`, distortion d)."""
    tau = 2.0 * math.pi
    px, py, pz = np.fmod(p[0], tau), np.fmod(p[1], tau), np.fmod(p[2], tau)
    x = math.sin((px + py + pz) * 5.0 * scale)
    y = math.cos((-px + py - pz) * 5.0 * scale)
    z = -math.cos((-px - py + pz) * 5.0 * scale)
    if depth > 0:
        x, y, z = x * d, y * d, z * d
        y = -math.cos(x - y + z) * d
        if depth > 1:
            x = math.cos(x - y - z) * d
        if depth > 2:
            z = math.sin(-x - y - z) * d
        if depth > 3:
            x = -math.cos(-x + y - z) * d
        if depth > 4:
            y = -math.sin(-x + y + z) * d
        if depth > 5:
            y = -math.cos(-x + y + z) * d
        if depth > 6:
            x = math.cos(x + y + z) * d
        if depth > 7:
            z = math.sin(x + y - z) * d
        if depth > 8:
            x = -math.cos(-x - y + z) * d
        if depth > 9:
            y = -math.sin(x - y + z) * d
    if d != 0.0:
        x, y, z = x / (2.0 * d), y / (2.0 * d), z / (2.0 * d)
    return 0.5 - x, 0.5 - y, 0.5 - z


_M32 = 0xFFFFFFFF


@njit
def _brick_noise(n):
    """Blender's fast integer noise of the Brick Texture (32-bit unsigned arithmetic), in [0, 1)."""
    n = (n + 1013) & 0x7FFFFFFF
    n = ((n >> 13) ^ n) & _M32
    t = (n * n) & _M32
    t = (t * 60493 + 19990303) & _M32
    nn = (n * t + 1376312589) & 0x7FFFFFFF
    return 0.5 * (nn / 1073741824.0)


@njit
def brick(p, mortar_size, mortar_smooth, bias, brick_width, row_height, offset_amount, offset_frequency,
          squash_amount, squash_frequency):
    """Blender's Brick Texture at scaled point p: (tint, mortar), the brick's random tint in
    [0, 1] and the mortar's share (1 in the mortar, smoothed towards the brick)."""
    rownum = np.int64(math.floor(p[1] / row_height))
    offset = 0.0
    if offset_frequency != 0 and squash_frequency != 0:
        brick_width *= 1.0 if rownum % squash_frequency != 0 else squash_amount
        offset = 0.0 if rownum % offset_frequency != 0 else brick_width * offset_amount
    bricknum = np.int64(math.floor((p[0] + offset) / brick_width))
    x = (p[0] + offset) - brick_width * bricknum
    y = p[1] - row_height * rownum
    tint = min(max(_brick_noise(((rownum << 16) + (bricknum & 0xFFFF)) & _M32) + bias, 0.0), 1.0)
    min_dist = min(min(x, y), min(brick_width - x, row_height - y))
    if min_dist >= mortar_size:
        mortar = 0.0
    elif mortar_smooth == 0.0:
        mortar = 1.0
    else:
        q = (1.0 - min_dist / mortar_size) / mortar_smooth
        mortar = 0.0 if q <= 0.0 else 1.0 if q >= 1.0 else q * q * (3.0 - 2.0 * q)
    return tint, mortar
