"""Running a material's shader program at a surface point, compiled.

    shade(g, prog, t, u, v, p, ns, ng, side) -> (r, g, b)

g: the Geometry record (core.surfaces; borrowed), prog: the program row, t: the triangle,
(u, v): the barycentrics of the hit, p, ns, ng: its world position, shading and geometric
normals (3-tuples), side: -1 where the ray arrives at the back of the triangle's
winding (a Bump works on that side, as Cycles', and Geometry > Backfacing is 1), else 1;
a light path's vertex has the side its light arrived from (for a surface that only
reflects, the side of both its directions; emission and alpha programs see the front). The instructions of every program are rows of g.prog_code (program
`prog`'s from g.prog_start[prog], g.prog_len[prog] of them, its data from
g.prog_dstart[prog] in g.prog_data, its images from g.prog_images[g.prog_istart[prog]:]);
a material's programs are g.mat_prog[mat] (colour, inputs; core.shaders.tables); the object a
triangle belongs to is g.tri_part[t], whose world-to-object transform, normal transform,
texture space and Object Info the part_* arrays hold (core.shaders.tables.part_data). Instructions are core.shaders.program's."""
import math

import numpy as np

from ..bsdfs.vec import borrowed, cross
from ..kernels import njit
from . import color, mathops, noise, textures
from .program import (A, B, BACKFACING, BLACKBODY, BRICK, BRIGHT_CONTRAST, BUMP, C, CHECKER, CLAMP, COLOR_RAMP, COMBINE, CONST, D, E, F,
                      GAMMA, GENERATED, GRADIENT, HSV, IMAGE, IMAGE_BOX, INVERT, K, MAP_RANGE, MAPPING, MATH, MIX_COLOR,
                      MIX_FLOAT, MIX_VECTOR, NOISE, NORMAL, NORMAL_MAP, OBJECT, OBJECT_INFO, OBJECT_NORMAL, OP, OUT,
                      POSITION, RGB_CURVES, RGB_TO_BW, SEPARATE, SUB, TO_FLOAT, TRUE_NORMAL, UV, VECTOR_MATH,
                      VECTOR_MAP_RANGE, VECTOR_ROTATE, VERTEX_COLOR, VORONOI, WAVE, WAVELENGTH, WHITE_NOISE)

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


# a Bump's step along a triangle edge: a thousandth of the edge, at most a millimetre
# (Blender's units: metres), far below the detail of any texture a shading point resolves;
# at least BUMP_STEP_MIN of the coordinates' size, so that float32 points and heights
# still resolve the difference on a dense mesh
BUMP_STEP, BUMP_STEP_MAX, BUMP_STEP_MIN = 1e-3, 1e-3, 2e-5


@njit
def bump_step(g, t, k):
    """The barycentric step of an input's point along triangle t's edge k (1, 2) and that
    step in world space."""
    e = g.e1[t] if k == 1 else g.e2[t]
    length = math.sqrt(np.float64(e[0]) ** 2 + np.float64(e[1]) ** 2 + np.float64(e[2]) ** 2)
    if not length > 0.0:
        return BUMP_STEP, (0.0, 0.0, 0.0)
    size = max(abs(np.float64(g.p0[t, 0])), abs(np.float64(g.p0[t, 1])), abs(np.float64(g.p0[t, 2])), 1.0)
    world = max(min(BUMP_STEP * length, BUMP_STEP_MAX), BUMP_STEP_MIN * size)
    d = world / length
    return d, (e[0] * d, e[1] * d, e[2] * d)


@njit
def _input(g, op, sub, k, t, u, v, p, ns, ng):
    """What the shading point (k = 0; 1, 2: a Bump's step along an edge) gives an input
    operation."""
    if k > 0 and op != NORMAL and op != TRUE_NORMAL and op != OBJECT_NORMAL and op != OBJECT_INFO:
        d, step = bump_step(g, t, k)
        u, v = (u + d, v) if k == 1 else (u, v + d)
        p = (p[0] + step[0], p[1] + step[1], p[2] + step[2])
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
def _vector_map_range(kind, x, a, b, c, d, steps, clamp):
    """One component of Blender's Map Range of vectors (which differs from the float one: a
    zero source range gives factor 0, the smooth kinds clamp the factor, not the range)."""
    f = (x - a) / (b - a) if b != a else 0.0
    if kind == 1:
        f = math.floor(f * (steps + 1.0)) / steps if steps > 0.0 else 0.0
    elif kind >= 2:
        f = min(max(f, 0.0), 1.0)
        f = (3.0 - 2.0 * f) * f * f if kind == 2 else f * f * f * (f * (f * 6.0 - 15.0) + 10.0)
    out = c + f * (d - c)
    if clamp and kind < 2:
        out = min(max(out, d), c) if c > d else min(max(out, c), d)
    return out


@njit
def vector_rotate(kind, invert, x, centre, axis, angle, rot):
    """Blender's Vector Rotate node: x turned about `centre` by angle about an axis (its
    own, normalised; X, Y or Z) or by the Euler rotation (kind 4); `invert` turns it back."""
    p = (x[0] - centre[0], x[1] - centre[1], x[2] - centre[2])
    if kind == 4:
        return tuple_add(_mul(_euler(rot), p, invert), centre)
    if kind == 0:
        n = math.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
        if n == 0.0:
            return x
        a = (axis[0] / n, axis[1] / n, axis[2] / n)
    else:
        a = (1.0 if kind == 1 else 0.0, 1.0 if kind == 2 else 0.0, 1.0 if kind == 3 else 0.0)
    angle = -angle if invert else angle
    c, s = math.cos(angle), math.sin(angle)
    d = (a[0] * p[0] + a[1] * p[1] + a[2] * p[2]) * (1.0 - c)
    return (p[0] * c + (a[1] * p[2] - a[2] * p[1]) * s + a[0] * d + centre[0],
            p[1] * c + (a[2] * p[0] - a[0] * p[2]) * s + a[1] * d + centre[1],
            p[2] * c + (a[0] * p[1] - a[1] * p[0]) * s + a[2] * d + centre[2])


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
        return noise.noise_texture(sub, a, b[0], c[0], d[0], e, f[0])
    if op == WHITE_NOISE:
        return noise.white_noise(sub, a)
    if op == VORONOI:
        return noise.voronoi(sub, a, b[0], c[0], d[0], e[0])
    if op == IMAGE_BOX:
        rgba = textures.image_box(g, k, a, b, c[0], sub & 3, (sub >> 2) & 3, (sub >> 5) & 1 == 1)
        return (rgba[3], 0.0, 0.0) if (sub >> 4) & 1 else (rgba[0], rgba[1], rgba[2])
    if op == WAVE:
        x = textures.wave(sub, (a[0] * b[0], a[1] * b[0], a[2] * b[0]), b[1], b[2], c[0], c[1], c[2])
        return (x, x, x)
    if op == WAVELENGTH:
        return color.wavelength(a[0])
    if op == BRICK:
        x = textures.brick(a, b[0], b[1], b[2], c[0], c[1], d[0], np.int64(d[1]), e[0], np.int64(e[1]))
        return (x[0], x[1], 0.0)
    m = textures.magic(a, b[0], k, c[0])        # MAGIC
    return ((m[0] + m[1] + m[2]) / 3.0, 0.0, 0.0) if sub else m


@njit
def _lerp_corners(a, t, u, v, c):
    """Component c of per-corner table a (T, 3, C) at triangle t's barycentrics (u, v)."""
    return (1.0 - u - v) * a[t, 0, c] + u * a[t, 1, c] + v * a[t, 2, c]


@njit
def _normal_map(g, sub, t, u, v, ns, c, strength):
    """Blender's Normal Map node at the point (Cycles' formulas): the world-space unit normal
    colour c encodes in tangent space (the mesh's tangents; none: ns), object or world
    space, blended towards ns by strength."""
    space, legacy = sub & 7, (sub >> 3) & 1 == 1
    x = (2.0 * (c[0] - 0.5), 2.0 * (c[1] - 0.5), 2.0 * (c[2] - 0.5))
    part = g.tri_part[t]
    if space == 0:
        sign = _lerp_corners(g.tri_tan, t, u, v, 3)
        if sign == 0.0:
            return ns
        tan = (_lerp_corners(g.tri_tan, t, u, v, 0), _lerp_corners(g.tri_tan, t, u, v, 1),
               _lerp_corners(g.tri_tan, t, u, v, 2))
        n = _unit(_mul(g.part_normal[part], ns, False))   # the shading normal in object space, unit
        if not legacy:      # Blender 4: the strength scales the tangent-space offset
            k = min(max(strength, 0.0), 1.0)
            x = (x[0] * strength, x[1] * strength, 1.0 + (x[2] - 1.0) * k)
        b = cross(n, tan)
        x = (x[0] * tan[0] + sign * x[1] * b[0] + x[2] * n[0], x[0] * tan[1] + sign * x[1] * b[1] + x[2] * n[1],
             x[0] * tan[2] + sign * x[1] * b[2] + x[2] * n[2])
        space = 1
    elif space >= 3:        # Blender's own object and world conventions
        x = (x[0], -x[1], -x[2])
        space -= 2
    out = _unit(_mul(g.part_inv[part], x, True)) if space == 1 else _unit(x)
    if (legacy or sub & 7 != 0) and strength != 1.0:
        k = max(strength, 0.0)
        out = _unit((ns[0] + (out[0] - ns[0]) * k, ns[1] + (out[1] - ns[1]) * k, ns[2] + (out[2] - ns[2]) * k))
    ok = out[0] * out[0] + out[1] * out[1] + out[2] * out[2] > 0.0
    return out if ok and math.isfinite(out[0] + out[1] + out[2]) else ns


@njit
def _bump(g, invert, t, hc, hx, hy, strength, distance, normal, side):
    """Cycles' Bump node: the normal tilted by the height's surface gradient (from the
    heights hx, hy a step along the triangle's edges), scaled by distance and blended by
    strength. Cycles works with the normal on the side the ray arrives from (`side` -1:
    the back of the triangle's winding): so does this, returning it to the winding's side."""
    n = (side * normal[0], side * normal[1], side * normal[2])
    out = _bump_towards(g, invert, t, hc, hx, hy, strength, distance, n)
    return (side * out[0], side * out[1], side * out[2])


@njit
def _bump_towards(g, invert, t, hc, hx, hy, strength, distance, n):
    _, dx = bump_step(g, t, 1)
    _, dy = bump_step(g, t, 2)
    rx, ry = cross(dy, n), cross(n, dx)
    det = dx[0] * rx[0] + dx[1] * rx[1] + dx[2] * rx[2]
    scale = -distance if invert else distance
    sgn = 1.0 if det > 0.0 else (-1.0 if det < 0.0 else 0.0)
    gx, gy = hx - hc, hy - hc
    out = _unit((abs(det) * n[0] - scale * sgn * (gx * rx[0] + gy * ry[0]),
                 abs(det) * n[1] - scale * sgn * (gx * rx[1] + gy * ry[1]),
                 abs(det) * n[2] - scale * sgn * (gx * rx[2] + gy * ry[2])))
    if out[0] == 0.0 and out[1] == 0.0 and out[2] == 0.0:
        return n
    k = max(strength, 0.0)
    return _unit((k * out[0] + (1.0 - k) * n[0], k * out[1] + (1.0 - k) * n[1], k * out[2] + (1.0 - k) * n[2]))


@njit
def shade(g, prog, t, u, v, p, ns, ng, side=1.0):
    first, n = g.prog_start[prog], g.prog_len[prog]
    data = g.prog_data[g.prog_dstart[prog]:]
    image_base = g.prog_istart[prog]
    r = np.empty((n, 3), np.float32)
    for i in range(n):
        ins = g.prog_code[first + i]
        op, sub, k = ins[OP], ins[SUB], ins[K]
        if op == CONST:
            x = (np.float64(data[k]), np.float64(data[k + 1]), np.float64(data[k + 2]))
        elif op == BACKFACING:
            x = (1.0 if side < 0.0 else 0.0, 0.0, 0.0)
        elif op < MATH:
            x = _input(g, op, sub, k, t, u, v, p, ns, ng)
        else:
            a, b, c, d, e, f = (_get(r, ins[A]), _get(r, ins[B]), _get(r, ins[C]), _get(r, ins[D]), _get(r, ins[E]),
                                _get(r, ins[F]))
            if op < IMAGE:
                x = _converters(g, op, sub, k, a, b, c, d, e, f, data)
            elif op == NORMAL_MAP:
                x = _normal_map(g, sub, t, u, v, ns, a, b[0])
            elif op == BUMP:
                x = _bump(g, sub, t, a[0], b[0], c[0], d[0], e[0], f, side)
            elif op == VECTOR_MAP_RANGE:
                x = (_vector_map_range(sub, a[0], b[0], c[0], d[0], e[0], f[0], k),
                     _vector_map_range(sub, a[1], b[1], c[1], d[1], e[1], f[1], k),
                     _vector_map_range(sub, a[2], b[2], c[2], d[2], e[2], f[2], k))
            elif op == VECTOR_ROTATE:
                x = vector_rotate(sub & 7, (sub >> 3) & 1 == 1, a, b, c, d[0], e)
            else:
                img = op == IMAGE or op == IMAGE_BOX
                x = _textures(g, op, sub, g.prog_images[image_base + k] if img else k, a, b, c, d, e, f)
        o = ins[OUT]
        r[o, 0], r[o, 1], r[o, 2] = x[0], x[1], x[2]
    last = n - 1
    return r[last, 0], r[last, 1], r[last, 2]


@njit
def valid_reflection(ng, wi, n):
    """Cycles' ensure_valid_specular_reflection: the shading normal n (unit) turned towards
    ng, both on wi's side, just enough that wi's mirror direction stays above the surface."""
    c = wi[0] * n[0] + wi[1] * n[1] + wi[2] * n[2]
    iz = wi[0] * ng[0] + wi[1] * ng[1] + wi[2] * ng[2]
    threshold = min(0.9 * iz, 0.01)
    if 2.0 * c * (n[0] * ng[0] + n[1] * ng[1] + n[2] * ng[2]) - iz >= threshold:
        return n
    nz0 = n[0] * ng[0] + n[1] * ng[1] + n[2] * ng[2]
    x = _unit((n[0] - nz0 * ng[0], n[1] - nz0 * ng[1], n[2] - nz0 * ng[2]))
    ix = wi[0] * x[0] + wi[1] * x[1] + wi[2] * x[2]
    a = ix * ix + iz * iz
    if not a > 0.0:         # wi along the normal's plane: nothing to turn
        return n
    b = 2.0 * (a + iz * threshold)
    cc = (threshold + iz) * (threshold + iz)
    root = math.sqrt(max(b * b - 4.0 * a * cc, 0.0))
    nz2 = 0.25 * (b + root) / a if ix < 0 else 0.25 * (b - root) / a
    nx, nz = math.sqrt(max(1.0 - nz2, 0.0)), math.sqrt(max(nz2, 0.0))
    return (nx * x[0] + nz * ng[0], nx * x[1] + nz * ng[1], nx * x[2] + nz * ng[2])


@njit
def _mapped_normal(g, prog, mat, t, u, v, p, ns, ng, wi, camera):
    """The normal program's shading normal; on camera paths, where the material asks for
    it (g.mat_valid_normal: a lobe other than diffuse, and Cycles' Bump Map Correction),
    kept valid for wi (Cycles' meaning: the direction towards the camera side; Cycles'
    diffuse closures keep the mapped normal)."""
    side = 1.0 if wi[0] * ng[0] + wi[1] * ng[1] + wi[2] * ng[2] >= 0.0 else -1.0
    n = _unit(shade(g, prog, t, u, v, p, ns, ng, side))
    if not (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 0.5):     # zero or not finite: the mesh's normal
        return ns
    if not camera or not g.mat_valid_normal[mat]:
        return n
    gs = (side * ng[0], side * ng[1], side * ng[2])
    m = valid_reflection(gs, wi, (side * n[0], side * n[1], side * n[2]))
    return (side * m[0], side * m[1], side * m[2])


@njit
def bsdf_inputs(x):
    """An inputs program's (roughness, metallic, transmission), or a Mix's (factor, 0, 0),
    as the BSDF reads them: each clamped to [0, 1], as the nodes clamp them."""
    return _unit_interval(x[0]), _unit_interval(x[1]), _unit_interval(x[2])


@njit
def _unit_interval(x):
    """x clamped to [0, 1], NaN to 0 (as Cycles' saturatef)."""
    return min(x, 1.0) if x > 0.0 else 0.0


@njit
def shade_rows(g, h, camera):
    """The hits h (core.surfaces.Hits) whose material has programs: the colour into
    h.color, the BSDF inputs into h.inputs, and the shading normal into h.ns (with
    h.cs = wprev . ns; `camera`: hits of camera paths, whose normal stays valid for wprev).
    The colour and inputs read the mesh's normal, as Cycles' texture nodes do."""
    g, h = borrowed(g), borrowed(h)
    for i in range(len(h.tri)):
        m = h.mat[i]
        pc, pi, pn = g.mat_prog[m, 0], g.mat_prog[m, 1], g.mat_prog[m, 2]
        if pc < 0 and pi < 0 and pn < 0:
            continue
        t, u, v = h.tri[i], h.u[i], h.v[i]
        p, ns, ng = (h.p[i, 0], h.p[i, 1], h.p[i, 2]), (h.ns[i, 0], h.ns[i, 1], h.ns[i, 2]), \
            (h.ng[i, 0], h.ng[i, 1], h.ng[i, 2])
        # the side the path arrived from (a light path's: the light's side)
        side = 1.0 if h.wprev[i, 0] * ng[0] + h.wprev[i, 1] * ng[1] + h.wprev[i, 2] * ng[2] >= 0.0 else -1.0
        if pc >= 0:
            x = shade(g, pc, t, u, v, p, ns, ng, side)
            h.color[i, 0], h.color[i, 1], h.color[i, 2] = x[0], x[1], x[2]
        if pi >= 0:
            x = bsdf_inputs(shade(g, pi, t, u, v, p, ns, ng, side))
            h.inputs[i, 0], h.inputs[i, 1], h.inputs[i, 2] = x[0], x[1], x[2]
        if pn >= 0:
            wi = (h.wprev[i, 0], h.wprev[i, 1], h.wprev[i, 2])
            x = _mapped_normal(g, pn, m, t, u, v, p, ns, ng, wi, camera)
            h.ns[i, 0], h.ns[i, 1], h.ns[i, 2] = x[0], x[1], x[2]
            h.cs[i] = wi[0] * x[0] + wi[1] * x[1] + wi[2] * x[2]


@njit
def constant_rows(g, progs, as_inputs, out):
    """The result of the (constant) programs `progs` (rows), into out (n, 3); `as_inputs`:
    as BSDF inputs (bsdf_inputs)."""
    g = borrowed(g)
    z = (np.float32(0.0), np.float32(0.0), np.float32(0.0))     # the walk's types: one compiled shade
    for i in range(len(progs)):
        x = shade(g, progs[i], np.intp(0), np.float32(0.0), np.float32(0.0), z, z, z, 1.0)
        if as_inputs:
            x = bsdf_inputs(x)
        out[i, 0], out[i, 1], out[i, 2] = x[0], x[1], x[2]


@njit
def shade_at(g, prog, t, u, v):
    """Program `prog` at barycentrics (u, v) of triangle t, with the triangle's own normal
    for both normals: what every path sees there, whichever way it arrived (an emitter's
    radiance, a surface's alpha)."""
    w, e1, e2 = g.p0[t], g.e1[t], g.e2[t]
    p = (w[0] + u * e1[0] + v * e2[0], w[1] + u * e1[1] + v * e2[1], w[2] + u * e1[2] + v * e2[2])
    n = (g.ng[t, 0], g.ng[t, 1], g.ng[t, 2])
    return shade(g, prog, t, u, v, p, n, n, 1.0)


@njit
def emission_at(g, prog, t, u, v):
    """The emission program `prog`'s factor at barycentrics (u, v) of triangle t (shade_at),
    each component at least 0 (NaN: 0)."""
    x = shade_at(g, prog, t, u, v)
    return (x[0] if x[0] > 0.0 else np.float32(0.0), x[1] if x[1] > 0.0 else np.float32(0.0),
            x[2] if x[2] > 0.0 else np.float32(0.0))


@njit
def emission_means(g, progs, tris, count, out):
    """The mean of emission programs progs[i] over triangles tris[i] (the power lights are
    picked by): count x count points uniform over each, stratified, into out (n, 3)."""
    g = borrowed(g)
    for i in range(len(tris)):
        sr = sg = sb = 0.0
        for a in range(count):
            su = math.sqrt((a + 0.5) / count)          # core.emitters.triangles' warp
            for b in range(count):
                x = emission_at(g, progs[i], np.intp(tris[i]), np.float32((b + 0.5) / count * su),
                                np.float32(1.0 - su))
                sr, sg, sb = sr + x[0], sg + x[1], sb + x[2]
        n = count * count
        out[i, 0], out[i, 1], out[i, 2] = sr / n, sg / n, sb / n
