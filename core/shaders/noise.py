"""Blender's Noise, White Noise and Voronoi textures, compiled, with Cycles' own hash and
Perlin noise so that the patterns are Cycles' patterns, point for point.

The hash is Bob Jenkins' lookup3 over 32-bit unsigned words (integer lattice coordinates,
or the bits of float32 coordinates); a float in [0, 1] is the hash / (2^32 - 1). The noise
is 3D Perlin noise with the quintic fade and lookup3 gradients, scaled by 0.982 to about
[-1, 1], and repeated every 100000 on each axis as Cycles does (float precision)."""
import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ..kernels import njit

_MASK = 0xFFFFFFFF
_INV_MAX = 1.0 / 4294967295.0
_SCALE_3D = 0.9820


@njit
def _rot(x, k):
    return ((x << k) | (x >> (32 - k))) & _MASK


@njit
def _final(a, b, c):
    c = ((c ^ b) - _rot(b, 14)) & _MASK
    a = ((a ^ c) - _rot(c, 11)) & _MASK
    b = ((b ^ a) - _rot(a, 25)) & _MASK
    c = ((c ^ b) - _rot(b, 16)) & _MASK
    a = ((a ^ c) - _rot(c, 4)) & _MASK
    b = ((b ^ a) - _rot(a, 14)) & _MASK
    c = ((c ^ b) - _rot(b, 24)) & _MASK
    return c


@njit
def _mix(a, b, c):
    a = ((a - c) & _MASK) ^ _rot(c, 4)
    c = (c + b) & _MASK
    b = ((b - a) & _MASK) ^ _rot(a, 6)
    a = (a + c) & _MASK
    c = ((c - b) & _MASK) ^ _rot(b, 8)
    b = (b + a) & _MASK
    a = ((a - c) & _MASK) ^ _rot(c, 16)
    c = (c + b) & _MASK
    b = ((b - a) & _MASK) ^ _rot(a, 19)
    a = (a + c) & _MASK
    c = ((c - b) & _MASK) ^ _rot(b, 4)
    b = (b + a) & _MASK
    return a, b, c


@njit
def hash1(kx):
    a = b = c = (0xdeadbeef + (1 << 2) + 13) & _MASK
    a = (a + kx) & _MASK
    return _final(a, b, c)


@njit
def hash2(kx, ky):
    a = b = c = (0xdeadbeef + (2 << 2) + 13) & _MASK
    b = (b + ky) & _MASK
    a = (a + kx) & _MASK
    return _final(a, b, c)


@njit
def hash3(kx, ky, kz):
    a = b = c = (0xdeadbeef + (3 << 2) + 13) & _MASK
    c = (c + kz) & _MASK
    b = (b + ky) & _MASK
    a = (a + kx) & _MASK
    return _final(a, b, c)


@njit
def hash4(kx, ky, kz, kw):
    a = b = c = (0xdeadbeef + (4 << 2) + 13) & _MASK
    a = (a + kx) & _MASK
    b = (b + ky) & _MASK
    c = (c + kz) & _MASK
    a, b, c = _mix(a, b, c)
    a = (a + kw) & _MASK
    return _final(a, b, c)


@intrinsic
def _as_uint32(typingctx, x):
    """The bits of float32 x, as a uint32."""
    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.IntType(32))
    return types.uint32(types.float32), codegen


@njit
def bits(x):
    """The bits of x rounded to float32, as an unsigned word (an int64 below 2^32)."""
    return np.int64(_as_uint32(np.float32(x)))


@njit
def float3_to_float(p):
    return hash3(bits(p[0]), bits(p[1]), bits(p[2])) * _INV_MAX


@njit
def float4_to_float(p, w):
    return hash4(bits(p[0]), bits(p[1]), bits(p[2]), bits(w)) * _INV_MAX


@njit
def float3_to_float3(p):
    return (float3_to_float(p), float4_to_float(p, 1.0), float4_to_float(p, 2.0))


@njit
def _offset(seed):
    """The fixed offset Cycles adds to decorrelate a noise's other channels."""
    s = bits(seed)
    return (_offset_axis(s, 0.0), _offset_axis(s, 1.0), _offset_axis(s, 2.0))


@njit
def _offset_axis(s, k):
    return np.float64(np.float32(100.0 + np.float32(hash2(s, bits(k)) * _INV_MAX) * 100.0))


@njit
def _floorfrac(x):
    f = math.floor(x)
    return np.int64(f), x - f


@njit
def _fade(t):
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@njit
def _grad(h, x, y, z):
    h = h & 15
    u = x if h < 8 else y
    v = y if h < 4 else (x if h == 12 or h == 14 else z)
    return (-u if h & 1 else u) + (-v if h & 2 else v)


@njit
def _corner(X, Y, Z, dx, dy, dz, fx, fy, fz):
    return _grad(hash3((X + dx) & _MASK, (Y + dy) & _MASK, (Z + dz) & _MASK), fx - dx, fy - dy, fz - dz)


@njit
def _lerp(a, b, t):
    return (1.0 - t) * a + t * b


@njit
def perlin(x, y, z):
    X, fx = _floorfrac(x)
    Y, fy = _floorfrac(y)
    Z, fz = _floorfrac(z)
    u, v, w = _fade(fx), _fade(fy), _fade(fz)
    z0 = _lerp(_lerp(_corner(X, Y, Z, 0, 0, 0, fx, fy, fz), _corner(X, Y, Z, 1, 0, 0, fx, fy, fz), u),
               _lerp(_corner(X, Y, Z, 0, 1, 0, fx, fy, fz), _corner(X, Y, Z, 1, 1, 0, fx, fy, fz), u), v)
    z1 = _lerp(_lerp(_corner(X, Y, Z, 0, 0, 1, fx, fy, fz), _corner(X, Y, Z, 1, 0, 1, fx, fy, fz), u),
               _lerp(_corner(X, Y, Z, 0, 1, 1, fx, fy, fz), _corner(X, Y, Z, 1, 1, 1, fx, fy, fz), u), v)
    return _lerp(z0, z1, w)


@njit
def _repeat(x):
    """A coordinate of the noise, repeated every 100000 (float32 cannot place the lattice
    farther out; beyond 1e6 shifted by half a cell, as Cycles does)."""
    x = np.float32(x)
    return np.float64(np.float32(np.fmod(x, 100000.0))) + (0.5 if abs(x) >= 1000000.0 else 0.0)


@njit
def snoise(p):
    """Signed 3D noise, about [-1, 1]."""
    r = perlin(_repeat(p[0]), _repeat(p[1]), _repeat(p[2]))
    return _SCALE_3D * r if np.isfinite(r) else 0.0


@njit
def fbm(p, detail, roughness, lacunarity, normalize):
    """Fractal Brownian motion: octaves of snoise, amplitude times roughness and frequency
    times lacunarity each; a fractional detail blends in the last octave."""
    fscale, amp, maxamp, total = 1.0, 1.0, 0.0, 0.0
    for _ in range(int(detail) + 1):
        total += snoise((fscale * p[0], fscale * p[1], fscale * p[2])) * amp
        maxamp += amp
        amp *= roughness
        fscale = np.float64(np.float32(fscale * lacunarity))    # Cycles' float32 octave scale
    rmd = detail - math.floor(detail)
    if rmd == 0.0:
        return 0.5 * total / maxamp + 0.5 if normalize else total
    t = snoise((fscale * p[0], fscale * p[1], fscale * p[2]))
    total2 = total + t * amp
    if normalize:
        return _lerp(0.5 * total / maxamp + 0.5, 0.5 * total2 / (maxamp + amp) + 0.5, rmd)
    return _lerp(total, total2, rmd)


@njit
def _shifted(p, o):
    return (p[0] + o[0], p[1] + o[1], p[2] + o[2])


@njit
def _scaled(p, s):
    """p x s in float32, as Cycles scales a fractal's point octave by octave."""
    return (np.float64(np.float32(p[0] * s)), np.float64(np.float32(p[1] * s)), np.float64(np.float32(p[2] * s)))


# Blender's Noise Texture types (SUB bits 2-4)
NOISE_TYPES = ("FBM", "MULTIFRACTAL", "RIDGED_MULTIFRACTAL", "HYBRID_MULTIFRACTAL", "HETERO_TERRAIN")


@njit
def multi_fractal(p, detail, roughness, lacunarity):
    value, pwr = 1.0, 1.0
    for _ in range(int(detail) + 1):
        value *= pwr * snoise(p) + 1.0
        pwr *= roughness
        p = _scaled(p, lacunarity)
    rmd = detail - math.floor(detail)
    if rmd != 0.0:
        value *= rmd * pwr * snoise(p) + 1.0
    return value


@njit
def hetero_terrain(p, detail, roughness, lacunarity, offset):
    pwr = roughness
    value = offset + snoise(p)          # the first octave unscaled, the later ones by value
    p = _scaled(p, lacunarity)
    for _ in range(1, int(detail) + 1):
        value += (snoise(p) + offset) * pwr * value
        pwr *= roughness
        p = _scaled(p, lacunarity)
    rmd = detail - math.floor(detail)
    if rmd != 0.0:
        value += rmd * (snoise(p) + offset) * pwr * value
    return value


@njit
def hybrid_multi_fractal(p, detail, roughness, lacunarity, offset, gain):
    pwr, value, weight, i = 1.0, 0.0, 1.0, 0
    while weight > 0.001 and i <= int(detail):
        weight = min(weight, 1.0)
        signal = (snoise(p) + offset) * pwr
        pwr *= roughness
        value += weight * signal
        weight *= gain * signal
        p = _scaled(p, lacunarity)
        i += 1
    rmd = detail - math.floor(detail)
    if rmd != 0.0 and weight > 0.001:
        value += rmd * min(weight, 1.0) * (snoise(p) + offset) * pwr
    return value


@njit
def ridged_multi_fractal(p, detail, roughness, lacunarity, offset, gain):
    pwr = roughness
    signal = offset - abs(snoise(p))
    signal *= signal
    value, weight = signal, 1.0
    for _ in range(1, int(detail) + 1):
        p = _scaled(p, lacunarity)
        weight = min(max(signal * gain, 0.0), 1.0)
        signal = offset - abs(snoise(p))
        signal = signal * signal * weight
        value += signal * pwr
        pwr *= roughness
    return value


@njit
def _fractal(kind, p, detail, roughness, lacunarity, offset, gain, normalize):
    if kind == 1:
        return multi_fractal(p, detail, roughness, lacunarity)
    if kind == 2:
        return ridged_multi_fractal(p, detail, roughness, lacunarity, offset, gain)
    if kind == 3:
        return hybrid_multi_fractal(p, detail, roughness, lacunarity, offset, gain)
    if kind == 4:
        return hetero_terrain(p, detail, roughness, lacunarity, offset)
    return fbm(p, detail, roughness, lacunarity, normalize)


@njit
def noise_texture(sub, vec, scale, detail, roughness, shape, distortion):
    """Blender's Noise Texture (3D): SUB bit 0 the Color output (else Fac), bit 1 normalize
    (fBm), bits 2-4 the type (NOISE_TYPES); shape: (lacunarity, offset, gain)."""
    detail = min(max(detail, 0.0), 15.0)
    roughness = max(roughness, 0.0)
    normalize = (sub >> 1) & 1 == 1
    kind = (sub >> 2) & 7
    lacunarity, offset, gain = shape[0], shape[1], shape[2]
    p = (vec[0] * scale, vec[1] * scale, vec[2] * scale)
    if distortion != 0.0:
        p = (p[0] + snoise(_shifted(p, _offset(0.0))) * distortion,
             p[1] + snoise(_shifted(p, _offset(1.0))) * distortion,
             p[2] + snoise(_shifted(p, _offset(2.0))) * distortion)
    value = _fractal(kind, p, detail, roughness, lacunarity, offset, gain, normalize)
    if sub & 1 == 0:
        return (value, 0.0, 0.0)
    return (value, _fractal(kind, _shifted(p, _offset(3.0)), detail, roughness, lacunarity, offset, gain, normalize),
            _fractal(kind, _shifted(p, _offset(4.0)), detail, roughness, lacunarity, offset, gain, normalize))


@njit
def white_noise(sub, p):
    """Blender's White Noise Texture (3D): SUB 0 Value, 1 Color."""
    if sub == 0:
        return (float3_to_float(p), 0.0, 0.0)
    return float3_to_float3(p)


@njit
def _wrap32(x):
    """x as a signed 32-bit integer (two's complement wrap)."""
    x &= _MASK
    return x - (1 << 32) if x >= (1 << 31) else x


@njit
def pcg3d(x, y, z):
    """Blender 5's integer hash of a lattice cell (signed 32-bit, wrapping)."""
    x, y, z = _wrap32(x * 1664525 + 1013904223), _wrap32(y * 1664525 + 1013904223), _wrap32(z * 1664525 + 1013904223)
    for rnd in range(2):
        x = _wrap32(x + y * z)
        y = _wrap32(y + z * x)
        z = _wrap32(z + x * y)
        if rnd == 0:
            x, y, z = x ^ (x >> 16), y ^ (y >> 16), z ^ (z >> 16)
    return x & 0x7FFFFFFF, y & 0x7FFFFFFF, z & 0x7FFFFFFF


@njit
def _cell_hash(cx, cy, cz, legacy):
    """The random point of a Voronoi cell: PCG on its integer corner (Blender >= 5.0), or
    lookup3 on its float coordinates (`legacy`, before)."""
    if legacy:
        return float3_to_float3((np.float64(cx), np.float64(cy), np.float64(cz)))
    h = pcg3d(cx, cy, cz)
    s = np.float32(1.0 / 2147483647.0)
    return (np.float64(np.float32(h[0]) * s), np.float64(np.float32(h[1]) * s), np.float64(np.float32(h[2]) * s))


# Voronoi features and distance metrics, as Blender's node names them (SUB bits 3-5, 6-7)
VORONOI_FEATURES = ("F1", "F2", "SMOOTH_F1", "DISTANCE_TO_EDGE", "N_SPHERE_RADIUS")
VORONOI_METRICS = ("EUCLIDEAN", "MANHATTAN", "CHEBYCHEV", "MINKOWSKI")


@njit
def _vdist(metric, exponent, a, b, bound):
    """Blender's Voronoi distance of a and b by `metric`; `bound`: the cheaper quantity of
    the same order (Euclidean: squared; Minkowski: without the root)."""
    dx, dy, dz = abs(a[0] - b[0]), abs(a[1] - b[1]), abs(a[2] - b[2])
    if metric == 0:
        d2 = dx * dx + dy * dy + dz * dz
        return d2 if bound else math.sqrt(d2)
    if metric == 1:
        return dx + dy + dz
    if metric == 2:
        return max(dx, max(dy, dz))
    sm = dx ** exponent + dy ** exponent + dz ** exponent
    return sm if bound else sm ** (1.0 / exponent)


@njit
def _point(ic, i, j, k, randomness, legacy):
    h = _cell_hash(ic[0] + i, ic[1] + j, ic[2] + k, legacy)
    return (i + h[0] * randomness, j + h[1] * randomness, k + h[2] * randomness)


@njit
def _closest(ic, local, metric, exponent, randomness, legacy, second):
    """(distance, cell offset, point) of the closest feature point, or with `second` of the
    second closest (F2)."""
    d1 = d2 = np.inf
    o1 = o2 = (0, 0, 0)
    q1 = q2 = (0.0, 0.0, 0.0)
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                q = _point(ic, i, j, k, randomness, legacy)
                d = _vdist(metric, exponent, q, local, not second)
                if d < d1:
                    d2, o2, q2 = d1, o1, q1
                    d1, o1, q1 = d, (i, j, k), q
                elif second and d < d2:
                    d2, o2, q2 = d, (i, j, k), q
    if second:
        return d2, o2, q2
    return _vdist(metric, exponent, q1, local, False), o1, q1


@njit
def _smooth_f1(ic, local, metric, exponent, randomness, legacy, smoothness):
    """Blender's Smooth F1: (distance, colour, point) blended over the 5 x 5 x 5 cells."""
    sd, sc, sp, h = 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -1.0
    for k in range(-2, 3):
        for j in range(-2, 3):
            for i in range(-2, 3):
                q = _point(ic, i, j, k, randomness, legacy)
                d = _vdist(metric, exponent, q, local, False)
                if h == -1.0:
                    h = 1.0
                else:
                    x = min(max(0.5 + 0.5 * (sd - d) / smoothness, 0.0), 1.0)
                    h = x * x * (3.0 - 2.0 * x)
                corr = smoothness * h * (1.0 - h)
                sd = sd + (d - sd) * h - corr
                corr /= 1.0 + 3.0 * smoothness
                c = _cell_hash(ic[0] + i, ic[1] + j, ic[2] + k, legacy)
                sc = (sc[0] + (c[0] - sc[0]) * h - corr, sc[1] + (c[1] - sc[1]) * h - corr,
                      sc[2] + (c[2] - sc[2]) * h - corr)
                sp = (sp[0] + (q[0] - sp[0]) * h - corr, sp[1] + (q[1] - sp[1]) * h - corr,
                      sp[2] + (q[2] - sp[2]) * h - corr)
    return sd, sc, sp


@njit
def _edge_distance(ic, local, randomness, legacy):
    """Blender's Distance to Edge (Euclidean whatever the metric, as Blender's)."""
    best, to_closest = np.inf, (0.0, 0.0, 0.0)
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                q = _point(ic, i, j, k, randomness, legacy)
                v = (q[0] - local[0], q[1] - local[1], q[2] - local[2])
                d = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
                if d < best:
                    best, to_closest = d, v
    best = np.inf
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                q = _point(ic, i, j, k, randomness, legacy)
                v = (q[0] - local[0], q[1] - local[1], q[2] - local[2])
                e = (v[0] - to_closest[0], v[1] - to_closest[1], v[2] - to_closest[2])
                n2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
                if n2 > 0.0001:
                    n = math.sqrt(n2)
                    d = ((to_closest[0] + v[0]) * e[0] + (to_closest[1] + v[1]) * e[1] +
                         (to_closest[2] + v[2]) * e[2]) / (2.0 * n)
                    best = min(best, d)
    return best


@njit
def _sphere_radius(ic, local, randomness, legacy):
    """Blender's N-Sphere Radius: half the distance from the closest point to its closest."""
    best, closest, off = np.inf, (0.0, 0.0, 0.0), (0, 0, 0)
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                q = _point(ic, i, j, k, randomness, legacy)
                d = (q[0] - local[0]) ** 2 + (q[1] - local[1]) ** 2 + (q[2] - local[2]) ** 2
                if d < best:
                    best, closest, off = d, q, (i, j, k)
    best, other = np.inf, (0.0, 0.0, 0.0)
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                if i == 0 and j == 0 and k == 0:
                    continue
                q = _point(ic, i + off[0], j + off[1], k + off[2], randomness, legacy)
                d = (closest[0] - q[0]) ** 2 + (closest[1] - q[1]) ** 2 + (closest[2] - q[2]) ** 2
                if d < best:
                    best, other = d, q
    return 0.5 * math.sqrt((other[0] - closest[0]) ** 2 + (other[1] - closest[1]) ** 2 +
                           (other[2] - closest[2]) ** 2)


@njit
def voronoi(sub, vec, scale, randomness, exponent, smoothness):
    """Blender's Voronoi Texture (3D, one octave): SUB bits 0-1: 0 Distance (or Radius),
    1 Color, 2 Position; bit 2: the cell hash before Blender 5.0; bits 3-5: the feature
    (VORONOI_FEATURES), 6-7 the metric (VORONOI_METRICS), bit 8: Normalize."""
    out, legacy = sub & 3, (sub >> 2) & 1 == 1
    feature, metric, normalize = (sub >> 3) & 7, (sub >> 6) & 3, (sub >> 8) & 1 == 1
    randomness = min(max(randomness, 0.0), 1.0)
    smoothness = min(max(smoothness / 2.0, 0.0), 0.5)
    p = (np.float32(vec[0] * scale), np.float32(vec[1] * scale), np.float32(vec[2] * scale))
    cell = (math.floor(p[0]), math.floor(p[1]), math.floor(p[2]))
    ic = (np.int64(cell[0]), np.int64(cell[1]), np.int64(cell[2]))
    local = (p[0] - cell[0], p[1] - cell[1], p[2] - cell[2])
    if feature == 3 or feature == 4:
        if out != 0:
            return (0.0, 0.0, 0.0)
        if feature == 4:
            return (_sphere_radius(ic, local, randomness, legacy), 0.0, 0.0)
        d = _edge_distance(ic, local, randomness, legacy)
        return (d / (0.5 + 0.5 * randomness) if normalize else d, 0.0, 0.0)
    if feature == 2 and smoothness != 0.0:
        d, colour, at = _smooth_f1(ic, local, metric, exponent, randomness, legacy, smoothness)
    else:
        d, off, at = _closest(ic, local, metric, exponent, randomness, legacy, feature == 1)
        colour = _cell_hash(ic[0] + off[0], ic[1] + off[1], ic[2] + off[2], legacy)
    if out == 0:
        if normalize:
            r = 0.5 + 0.5 * randomness
            d /= _vdist(metric, exponent, (0.0, 0.0, 0.0), (r, r, r), False) * (2.0 if feature == 1 else 1.0)
        return (d, 0.0, 0.0)
    if out == 1:
        return colour
    pos = (at[0] + cell[0], at[1] + cell[1], at[2] + cell[2])
    return (pos[0] / scale, pos[1] / scale, pos[2] / scale) if scale != 0.0 else (0.0, 0.0, 0.0)
