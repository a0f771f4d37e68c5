"""Running a material's shader program at a surface point, compiled.

    shade(g, mat, t, u, v, p, ns, ng) -> (r, g, b)

g: the Geometry record (core.surfaces; borrowed), mat: the material row, t: the triangle,
(u, v): the barycentrics of the hit, p, ns, ng: its world position, shading and geometric
normals (3-tuples). The programs of every material are rows of g.prog_code (material
`mat`'s from g.mat_prog[mat], g.mat_prog_len[mat] of them, its data from
g.mat_prog_data[mat] in g.prog_data, its images from g.prog_images[g.mat_prog_image[mat]:]); the object a
triangle belongs to is g.tri_part[t], whose world-to-object transform, normal transform,
texture space and Object Info the part_* arrays hold (core.shaders.tables.part_data). Instructions are core.shaders.program's."""
import math

import numpy as np

from ..bsdfs.vec import borrowed
from ..kernels import njit
from . import color, mathops, noise, textures
from .program import (A, B, BLACKBODY, BRIGHT_CONTRAST, C, CHECKER, CLAMP, COLOR_RAMP, COMBINE, CONST, D, E, F, GAMMA,
                      GENERATED, GRADIENT, HSV, IMAGE, IMAGE_BOX, INVERT, K, MAP_RANGE, MAPPING, MATH, MIX_COLOR, MIX_FLOAT,
                      MIX_VECTOR, NOISE, NORMAL, OBJECT, OBJECT_NORMAL, OP, OUT, POSITION, RGB_CURVES, RGB_TO_BW,
                      SEPARATE, SUB, TO_FLOAT, TRUE_NORMAL, UV, VECTOR_MATH, VERTEX_COLOR, VORONOI, WAVE,
                      WHITE_NOISE)

ZERO = (0.0, 0.0, 0.0)


@njit
def _get(r, j):
    if j < 0:
        return ZERO
    return (np.float64(r[j, 0]), np.float64(r[j, 1]), np.float64(r[j, 2]))


@njit
def _corners(a, t, u, v):
    """The barycentric interpolation of per-corner (T, 3, C) table a at triangle t."""
    w0 = 1.0 - u - v
    return (w0 * a[t, 0, 0] + u * a[t, 1, 0] + v * a[t, 2, 0], w0 * a[t, 0, 1] + u * a[t, 1, 1] + v * a[t, 2, 1],
            w0 * a[t, 0, 2] + u * a[t, 1, 2] + v * a[t, 2, 2] if a.shape[2] > 2 else 0.0)


@njit
def _to_object(g, part, x, translate):
    m = g.part_inv[part]
    w = 1.0 if translate else 0.0
    return (m[0, 0] * x[0] + m[0, 1] * x[1] + m[0, 2] * x[2] + m[0, 3] * w,
            m[1, 0] * x[0] + m[1, 1] * x[1] + m[1, 2] * x[2] + m[1, 3] * w,
            m[2, 0] * x[0] + m[2, 1] * x[1] + m[2, 2] * x[2] + m[2, 3] * w)


@njit
def _unit(x):
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return (x[0] / n, x[1] / n, x[2] / n) if n > 0.0 else x


@njit
def _input(g, op, sub, t, u, v, p, ns, ng):
    """What the shading point gives an input operation."""
    part = g.tri_part[t]
    if op == UV:
        return _corners(g.tri_uv, t, u, v)
    if op == POSITION:
        return p
    if op == NORMAL:
        return ns
    if op == TRUE_NORMAL:
        return ng
    if op == VERTEX_COLOR:
        return _corners(g.tri_col, t, u, v) if g.tri_has_col[t] else (1.0, 1.0, 1.0)
    if op == OBJECT:
        return _to_object(g, part, p, True)
    if op == GENERATED:
        o = _to_object(g, part, p, True)
        s = g.part_texspace[part]
        return ((o[0] - s[0, 0]) * s[1, 0], (o[1] - s[0, 1]) * s[1, 1], (o[2] - s[0, 2]) * s[1, 2])
    if op == OBJECT_NORMAL:     # normals go to object space by the transposed object matrix
        m = g.part_normal[part]
        return _unit((m[0, 0] * ns[0] + m[0, 1] * ns[1] + m[0, 2] * ns[2],
                      m[1, 0] * ns[0] + m[1, 1] * ns[1] + m[1, 2] * ns[2],
                      m[2, 0] * ns[0] + m[2, 1] * ns[1] + m[2, 2] * ns[2]))
    info = g.part_info[part]
    if sub == 0:
        return (np.float64(info[0]), np.float64(info[1]), np.float64(info[2]))
    if sub == 1:
        return (np.float64(info[3]), np.float64(info[4]), np.float64(info[5]))
    return (np.float64(info[6]), 0.0, 0.0)


@njit
def _smooth(kind, e0, e1, x):
    """smoothstep (kind 2) or smootherstep (3) of x from e0 to e1 (e0 < e1)."""
    u = min(max(mathops.safe_divide(x - e0, e1 - e0), 0.0), 1.0)
    return (3.0 - 2.0 * u) * u * u if kind == 2 else u * u * u * (u * (u * 6.0 - 15.0) + 10.0)


@njit
def _map_range(kind, x, a, b, c, d, steps, clamp):
    if a == b:
        return 0.0
    if kind >= 2:
        f = 1.0 - _smooth(kind, b, a, x) if a > b else _smooth(kind, a, b, x)
    else:
        f = (x - a) / (b - a)
        if kind == 1:
            f = math.floor(f * (steps + 1.0)) / steps if steps > 0.0 else 0.0
    out = c + f * (d - c)
    if clamp and kind < 2:
        out = min(max(out, c), d) if c <= d else min(max(out, d), c)
    return out


@njit
def _euler(rot):
    """Blender's XYZ Euler rotation matrix (rows)."""
    cx, cy, cz = math.cos(rot[0]), math.cos(rot[1]), math.cos(rot[2])
    sx, sy, sz = math.sin(rot[0]), math.sin(rot[1]), math.sin(rot[2])
    return ((cy * cz, sy * sx * cz - cx * sz, sy * cx * cz + sx * sz),
            (cy * sz, sy * sx * sz + cx * cz, sy * cx * sz - sx * cz),
            (-sy, cy * sx, cy * cx))


@njit
def _mul(m, x, transpose):
    if transpose:
        return (m[0][0] * x[0] + m[1][0] * x[1] + m[2][0] * x[2], m[0][1] * x[0] + m[1][1] * x[1] + m[2][1] * x[2],
                m[0][2] * x[0] + m[1][2] * x[1] + m[2][2] * x[2])
    return (m[0][0] * x[0] + m[0][1] * x[1] + m[0][2] * x[2], m[1][0] * x[0] + m[1][1] * x[1] + m[1][2] * x[2],
            m[2][0] * x[0] + m[2][1] * x[1] + m[2][2] * x[2])


@njit
def mapping(kind, x, loc, rot, scale):
    """Blender's Mapping node: POINT (0) scales, rotates, moves; TEXTURE (1) the inverse;
    VECTOR (2) without the move; NORMAL (3) by the inverse scale, normalised."""
    m = _euler(rot)
    if kind == 0:
        return tuple_add(_mul(m, (x[0] * scale[0], x[1] * scale[1], x[2] * scale[2]), False), loc)
    if kind == 1:
        y = _mul(m, (x[0] - loc[0], x[1] - loc[1], x[2] - loc[2]), True)
        return (mathops.safe_divide(y[0], scale[0]), mathops.safe_divide(y[1], scale[1]),
                mathops.safe_divide(y[2], scale[2]))
    if kind == 2:
        return _mul(m, (x[0] * scale[0], x[1] * scale[1], x[2] * scale[2]), False)
    return _unit(_mul(m, (mathops.safe_divide(x[0], scale[0]), mathops.safe_divide(x[1], scale[1]),
                          mathops.safe_divide(x[2], scale[2])), False))


@njit
def tuple_add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def _separate(sub, x):
    if sub >= 6:
        return color.rgb_to_hsl(x)[sub - 6]
    if sub >= 3:
        return color.rgb_to_hsv(x)[sub - 3]
    return x[sub]


@njit
def _combine(sub, a, b, c):
    if sub == 1:
        return color.hsv_to_rgb((a, b, c))
    if sub == 2:
        return color.hsl_to_rgb((a, b, c))
    return (a, b, c)


@njit
def _converters(g, op, sub, k, a, b, c, d, e, f, data):
    """The Converter and Color nodes' operations."""
    if op == MATH:
        x = mathops.math_op(sub, a[0], b[0], c[0])
        return (min(max(x, 0.0), 1.0) if k else x, 0.0, 0.0)
    if op == VECTOR_MATH:
        vec, s = mathops.vector_op(sub, a, b, c, d[0])
        return (s, 0.0, 0.0) if k else vec
    if op == MIX_FLOAT:
        t = min(max(a[0], 0.0), 1.0) if k else a[0]
        return (b[0] + (c[0] - b[0]) * t, 0.0, 0.0)
    if op == MIX_VECTOR:
        t = a if sub else (a[0], a[0], a[0])
        if k:
            t = (min(max(t[0], 0.0), 1.0), min(max(t[1], 0.0), 1.0), min(max(t[2], 0.0), 1.0))
        return (b[0] + (c[0] - b[0]) * t[0], b[1] + (c[1] - b[1]) * t[1], b[2] + (c[2] - b[2]) * t[2])
    if op == MIX_COLOR:
        t = min(max(a[0], 0.0), 1.0) if k & 1 else a[0]
        out = color.blend(sub, t, b, c)
        if k & 2:
            return (min(max(out[0], 0.0), 1.0), min(max(out[1], 0.0), 1.0), min(max(out[2], 0.0), 1.0))
        return out
    if op == COLOR_RAMP:
        rgba = color.ramp(data, k, a[0], sub & 2 == 0)
        return (rgba[3], 0.0, 0.0) if sub & 1 else (rgba[0], rgba[1], rgba[2])
    if op == BLACKBODY:
        return color.blackbody(a[0])
    if op == RGB_CURVES:
        return color.rgb_curves(data, k, a[0], b, sub == 1)
    if op == MAP_RANGE:
        return (_map_range(sub, a[0], b[0], c[0], d[0], e[0], f[0], k), 0.0, 0.0)
    if op == CLAMP:
        lo, hi = (min(b[0], c[0]), max(b[0], c[0])) if sub == 1 else (b[0], c[0])
        return (min(max(a[0], lo), hi), 0.0, 0.0)
    if op == INVERT:
        return color.invert(a[0], b)
    if op == GAMMA:
        return color.gamma(a, b[0])
    if op == BRIGHT_CONTRAST:
        return color.bright_contrast(a, b[0], c[0])
    if op == HSV:
        return color.hue_saturation_value(a[0], b[0], c[0], d[0], e)
    if op == RGB_TO_BW:
        return (color.luminance(a), 0.0, 0.0)
    if op == SEPARATE:
        return (_separate(sub, a), 0.0, 0.0)
    if op == COMBINE:
        return _combine(sub, a[0], b[0], c[0])
    if op == MAPPING:
        return mapping(sub, a, b, c, d)
    if op == TO_FLOAT:
        return (color.luminance(a) if sub == 0 else (a[0] + a[1] + a[2]) / 3.0, 0.0, 0.0)
    return (a[0], a[0], a[0])       # TO_VECTOR


@njit
def _textures(g, op, sub, k, a, b, c, d, e, f):
    if op == IMAGE:
        rgba = textures.image(g, k, a[0], a[1], sub & 3, (sub >> 2) & 3, (sub >> 5) & 1 == 1)
        return (rgba[3], 0.0, 0.0) if (sub >> 4) & 1 else (rgba[0], rgba[1], rgba[2])
    if op == CHECKER:
        on = textures.checker(a, d[0])
        if sub:
            return (on, 0.0, 0.0)
        return b if on > 0.0 else c
    if op == GRADIENT:
        x = textures.gradient(sub, a)
        return (x, x, x)
    if op == NOISE:
        return noise.noise_texture(sub, a, b[0], c[0], d[0], e[0], f[0])
    if op == WHITE_NOISE:
        return noise.white_noise(sub, a)
    if op == VORONOI:
        return noise.voronoi(sub, a, b[0], c[0])
    if op == IMAGE_BOX:
        rgba = textures.image_box(g, k, a, b, c[0], sub & 3, (sub >> 2) & 3, (sub >> 5) & 1 == 1)
        return (rgba[3], 0.0, 0.0) if (sub >> 4) & 1 else (rgba[0], rgba[1], rgba[2])
    if op == WAVE:
        x = textures.wave(sub, (a[0] * b[0], a[1] * b[0], a[2] * b[0]), b[1], b[2], c[0], c[1], c[2])
        return (x, x, x)
    m = textures.magic(a, b[0], k, c[0])        # MAGIC
    return ((m[0] + m[1] + m[2]) / 3.0, 0.0, 0.0) if sub else m


@njit
def shade(g, mat, t, u, v, p, ns, ng):
    first, n = g.mat_prog[mat], g.mat_prog_len[mat]
    data = g.prog_data[g.mat_prog_data[mat]:]
    image_base = g.mat_prog_image[mat]
    r = np.empty((n, 3), np.float32)
    for i in range(n):
        ins = g.prog_code[first + i]
        op, sub, k = ins[OP], ins[SUB], ins[K]
        if op == CONST:
            x = (np.float64(data[k]), np.float64(data[k + 1]), np.float64(data[k + 2]))
        elif op < MATH:
            x = _input(g, op, sub, t, u, v, p, ns, ng)
        else:
            a, b, c, d, e, f = (_get(r, ins[A]), _get(r, ins[B]), _get(r, ins[C]), _get(r, ins[D]), _get(r, ins[E]),
                                _get(r, ins[F]))
            if op < IMAGE:
                x = _converters(g, op, sub, k, a, b, c, d, e, f, data)
            else:
                img = op == IMAGE or op == IMAGE_BOX
                x = _textures(g, op, sub, g.prog_images[image_base + k] if img else k, a, b, c, d, e, f)
        o = ins[OUT]
        r[o, 0], r[o, 1], r[o, 2] = x[0], x[1], x[2]
    last = n - 1
    return r[last, 0], r[last, 1], r[last, 2]


@njit
def shade_rows(g, tri, u, v, mat, p, ns, ng, color):
    """Rows i on triangle tri[i] at barycentrics (u[i], v[i]), material mat[i], point p[i]
    and normals: the colour of those whose material has a program, into color[i]."""
    g = borrowed(g)
    for i in range(len(tri)):
        m = mat[i]
        if g.mat_prog[m] < 0:
            continue
        x = shade(g, m, tri[i], u[i], v[i], (p[i, 0], p[i, 1], p[i, 2]), (ns[i, 0], ns[i, 1], ns[i, 2]),
                  (ng[i, 0], ng[i, 1], ng[i, 2]))
        color[i, 0], color[i, 1], color[i, 2] = x[0], x[1], x[2]


@njit
def constant_rows(g, mats, out):
    """The result of the (constant) programs of materials `mats`, into out (n, 3)."""
    g = borrowed(g)
    z = (np.float32(0.0), np.float32(0.0), np.float32(0.0))     # the walk's types: one compiled shade
    for i in range(len(mats)):
        x = shade(g, mats[i], np.intp(0), np.float32(0.0), np.float32(0.0), z, z, z)
        out[i, 0], out[i, 1], out[i, 2] = x[0], x[1], x[2]
