"""Blender's colour nodes, compiled, as Cycles computes them: Mix (every blend mode),
Hue/Saturation/Value, Bright/Contrast, Gamma, Invert, RGB to BW, the colour ramp's table
lookup and the RGB <-> HSV / HSL conversions. Colours are RGB tuples of float64."""
import math

import numpy as np

from ..kernels import njit

BLEND_MODES = ("MIX", "DARKEN", "MULTIPLY", "BURN", "LIGHTEN", "SCREEN", "DODGE", "ADD", "OVERLAY", "SOFT_LIGHT",
               "LINEAR_LIGHT", "DIFFERENCE", "EXCLUSION", "SUBTRACT", "DIVIDE", "HUE", "SATURATION", "COLOR",
               "VALUE")
(MIX, DARKEN, MULTIPLY, BURN, LIGHTEN, SCREEN, DODGE, ADD, OVERLAY, SOFT_LIGHT, LINEAR_LIGHT, DIFFERENCE,
 EXCLUSION, SUBTRACT, DIVIDE, HUE, SATURATION, COLOR, VALUE) = range(19)
# Rec. 709 luminance: Cycles' colour-to-scalar conversion in Blender's default scene space
LUMA = (0.2126729, 0.7151522, 0.0721750)


@njit
def luminance(c):
    return LUMA[0] * c[0] + LUMA[1] * c[1] + LUMA[2] * c[2]


@njit
def rgb_to_hsv(c):
    r, g, b = c
    cmax, cmin = max(r, g, b), min(r, g, b)
    delta = cmax - cmin
    s = delta / cmax if cmax != 0.0 else 0.0
    if s == 0.0:
        return (0.0, 0.0, cmax)
    cr, cg, cb = (cmax - r) / delta, (cmax - g) / delta, (cmax - b) / delta
    if r == cmax:
        h = cb - cg
    elif g == cmax:
        h = 2.0 + cr - cb
    else:
        h = 4.0 + cg - cr
    h /= 6.0
    if h < 0.0:
        h += 1.0
    return (h, s, cmax)


@njit
def hsv_to_rgb(c):
    h, s, v = c
    if s == 0.0:
        return (v, v, v)
    if h == 1.0:
        h = 0.0
    h *= 6.0
    i = math.floor(h)
    f = h - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    if i == 0.0:
        return (v, t, p)
    if i == 1.0:
        return (q, v, p)
    if i == 2.0:
        return (p, v, t)
    if i == 3.0:
        return (p, q, v)
    if i == 4.0:
        return (t, p, v)
    return (v, p, q)


@njit
def rgb_to_hsl(c):
    cmax, cmin = max(c[0], c[1], c[2]), min(c[0], c[1], c[2])
    l = min(1.0, (cmax + cmin) / 2.0)
    if cmax == cmin:
        return (0.0, 0.0, l)
    d = cmax - cmin
    s = d / (2.0 - cmax - cmin) if l > 0.5 else d / (cmax + cmin)
    if cmax == c[0]:
        h = (c[1] - c[2]) / d + (6.0 if c[1] < c[2] else 0.0)
    elif cmax == c[1]:
        h = (c[2] - c[0]) / d + 2.0
    else:
        h = (c[0] - c[1]) / d + 4.0
    return (h / 6.0, s, l)


@njit
def hsl_to_rgb(c):
    h, s, l = c
    nr = min(max(abs(h * 6.0 - 3.0) - 1.0, 0.0), 1.0)
    ng = min(max(2.0 - abs(h * 6.0 - 2.0), 0.0), 1.0)
    nb = min(max(2.0 - abs(h * 6.0 - 4.0), 0.0), 1.0)
    chroma = (1.0 - abs(2.0 * l - 1.0)) * s
    return ((nr - 0.5) * chroma + l, (ng - 0.5) * chroma + l, (nb - 0.5) * chroma + l)


@njit
def _lerp(a, b, t):
    return (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t)


@njit
def _hsv_blend(mode, t, a, b):
    """HUE, SATURATION, COLOR, VALUE: a's colour with b's hue / saturation / both / value."""
    hb, ha = rgb_to_hsv(b), rgb_to_hsv(a)
    if mode == VALUE:
        return hsv_to_rgb((ha[0], ha[1], ha[2] + (hb[2] - ha[2]) * t))
    if mode == SATURATION:
        return hsv_to_rgb((ha[0], ha[1] + (hb[1] - ha[1]) * t, ha[2])) if ha[1] != 0.0 else a
    if hb[1] == 0.0:                 # HUE, COLOR from a grey: unchanged
        return a
    if mode == HUE:
        return _lerp(a, hsv_to_rgb((hb[0], ha[1], ha[2])), t)
    return _lerp(a, hsv_to_rgb((hb[0], hb[1], ha[2])), t)


@njit
def _channel(mode, t, a, b):
    """One channel of the per-channel blend modes."""
    tm = 1.0 - t
    if mode == MULTIPLY:
        return a * (tm + t * b)
    if mode == SCREEN:
        return 1.0 - (tm + t * (1.0 - b)) * (1.0 - a)
    if mode == OVERLAY:
        return a * (tm + 2.0 * t * b) if a < 0.5 else 1.0 - (tm + 2.0 * t * (1.0 - b)) * (1.0 - a)
    if mode == SUBTRACT:
        return a - t * b
    if mode == ADD:
        return a + t * b
    if mode == DIVIDE:
        return tm * a + t * a / b if b != 0.0 else a
    if mode == DIFFERENCE:
        return a + (abs(a - b) - a) * t
    if mode == EXCLUSION:
        return max(a + (a + b - 2.0 * a * b - a) * t, 0.0)
    if mode == DARKEN:
        return a + (min(a, b) - a) * t
    if mode == LIGHTEN:
        return a + (max(a, b) - a) * t
    if mode == DODGE:
        if a == 0.0:
            return a
        d = 1.0 - t * b
        return 1.0 if d <= 0.0 else min(a / d, 1.0)
    if mode == BURN:
        d = tm + t * b
        return 0.0 if d <= 0.0 else min(max(1.0 - (1.0 - a) / d, 0.0), 1.0)
    if mode == SOFT_LIGHT:
        scr = 1.0 - (1.0 - b) * (1.0 - a)
        return tm * a + t * ((1.0 - a) * b * a + a * scr)
    if mode == LINEAR_LIGHT:
        return a + t * (2.0 * b - 1.0)
    return a + (b - a) * t


@njit
def blend(mode, t, a, b):
    """Blender's Mix (colour) node: blend mode `mode` (an index of BLEND_MODES) of a with b
    by factor t."""
    if mode >= HUE:
        return _hsv_blend(mode, t, a, b)
    return (_channel(mode, t, a[0], b[0]), _channel(mode, t, a[1], b[1]), _channel(mode, t, a[2], b[2]))


# Cycles' fit of the Planck locus in Rec. 709 (800 K .. 12000 K), in seven temperature bands:
# R, G = a / T + b T + c, B = ((a T + b) T + c) T + d
_BB_EDGES = (965.0, 1167.0, 1449.0, 1902.0, 3315.0, 6365.0)
_BB_R = ((1.61919106e+03, -2.05010916e-03, 5.02995757e+00), (2.48845471e+03, -1.11330907e-03, 3.22621544e+00),
         (3.34143193e+03, -4.86551192e-04, 1.76486769e+00), (4.09461742e+03, -1.27446582e-04, 7.25731635e-01),
         (4.67028036e+03, 2.91258199e-05, 1.26703442e-01), (4.59509185e+03, 2.87495649e-05, 1.50345020e-01),
         (3.78717450e+03, 9.35907826e-06, 3.99075871e-01))
_BB_G = ((-4.88999748e+02, 6.04330754e-04, -7.55807526e-02), (-7.55994277e+02, 3.16730098e-04, 4.78306139e-01),
         (-1.02363977e+03, 1.20223470e-04, 9.36662319e-01), (-1.26571316e+03, 4.87340896e-06, 1.27054498e+00),
         (-1.42529332e+03, -4.01150431e-05, 1.43972784e+00), (-1.17554822e+03, -2.16378048e-05, 1.30408023e+00),
         (-5.00799571e+02, -4.59832026e-06, 1.09098763e+00))
_BB_B = ((5.96945309e-11, -4.85742887e-08, -9.70622247e-05, -4.07936148e-03),
         (2.40430366e-11, 5.55021075e-08, -1.98503712e-04, 2.89312858e-02),
         (-1.40949732e-11, 1.89878968e-07, -3.56632824e-04, 9.10767778e-02),
         (-3.61460868e-11, 2.84822009e-07, -4.93211319e-04, 1.56723440e-01),
         (-1.97075738e-11, 1.75359352e-07, -2.50542825e-04, -2.22783266e-02),
         (-1.61997957e-13, -1.64216008e-08, 3.86216271e-04, -7.38077418e-01),
         (6.72650283e-13, -2.73078809e-08, 4.24098264e-04, -7.52335691e-01))


@njit
def blackbody(t):
    """Blender's Blackbody node: the linear Rec. 709 colour of temperature t (kelvin),
    negative components clamped."""
    if t >= 12000.0:
        c = (0.8262954810464208, 0.9945080501520986, 1.566307710274283)
    elif t < 800.0:
        c = (5.413294490189271, -0.20319390035873933, -0.0822535242887164)
    else:
        i = 0
        for e in _BB_EDGES:
            if t >= e:
                i += 1
        r, g, b = _BB_R[i], _BB_G[i], _BB_B[i]
        c = (r[0] / t + r[1] * t + r[2], g[0] / t + g[1] * t + g[2], ((b[0] * t + b[1]) * t + b[2]) * t + b[3])
    return (max(c[0], 0.0), max(c[1], 0.0), max(c[2], 0.0))


@njit
def hue_saturation_value(h, s, v, fac, c):
    hsv = rgb_to_hsv(c)
    x = hsv[0] + h + 0.5
    rgb = hsv_to_rgb((x - math.floor(x), min(max(hsv[1] * s, 0.0), 1.0), hsv[2] * v))
    out = _lerp(c, rgb, fac)
    return (max(out[0], 0.0), max(out[1], 0.0), max(out[2], 0.0))


@njit
def bright_contrast(c, bright, contrast):
    a = 1.0 + contrast
    b = bright - contrast * 0.5
    return (max(a * c[0] + b, 0.0), max(a * c[1] + b, 0.0), max(a * c[2] + b, 0.0))


@njit
def gamma(c, g):
    if g == 0.0:
        return (1.0, 1.0, 1.0)
    return (c[0] ** g if c[0] > 0.0 else c[0], c[1] ** g if c[1] > 0.0 else c[1], c[2] ** g if c[2] > 0.0 else c[2])


@njit
def invert(fac, c):
    return _lerp(c, (1.0 - c[0], 1.0 - c[1], 1.0 - c[2]), fac)


@njit
def _curve_entry(data, o, i, c, n, extrapolate, x):
    """Channel c of the curves' table (n RGB entries from data[o]) at relative position x."""
    if extrapolate and (x < 0.0 or x > 1.0):
        if x < 0.0:
            t0 = data[o + c]
            return t0 + (t0 - data[o + 3 + c]) * (-x) * (n - 1)
        t0 = data[o + 3 * (n - 1) + c]
        return t0 + (t0 - data[o + 3 * (n - 2) + c]) * (x - 1.0) * (n - 1)
    f = min(max(x, 0.0), 1.0) * (n - 1)
    j = min(max(int(f), 0), n - 1)
    t = f - j
    a = data[o + 3 * j + c]
    return (1.0 - t) * a + t * data[o + 3 * (j + 1) + c] if t > 0.0 else np.float64(a)


@njit
def rgb_curves(data, at, fac, c, extrapolate):
    """Blender's RGB Curves as Blender bakes them for Cycles: the table at data[at:] (its
    entry count n, the x range, n RGB entries: each channel's curve after the combined
    one), looked up per channel, mixed with the input by fac."""
    n, lo, hi = int(data[at]), data[at + 1], data[at + 2]
    o = at + 3
    out = (_curve_entry(data, o, 0, 0, n, extrapolate, (c[0] - lo) / (hi - lo)),
           _curve_entry(data, o, 0, 1, n, extrapolate, (c[1] - lo) / (hi - lo)),
           _curve_entry(data, o, 0, 2, n, extrapolate, (c[2] - lo) / (hi - lo)))
    return _lerp(c, out, fac)


@njit
def ramp(data, at, fac, interpolate):
    """The colour ramp's table at data[at:] (its entry count n, then n RGBA entries: the
    ramp as Blender bakes it for Cycles) at factor fac: the entry below, or linearly
    between the two around when `interpolate` (every mode but Constant). (r, g, b, alpha)."""
    n = int(data[at])
    f = min(max(fac, 0.0), 1.0) * (n - 1)
    i = min(max(int(f), 0), n - 1)
    t = f - i
    o = at + 1 + 4 * i
    if not interpolate or t <= 0.0 or i == n - 1:
        return (float(data[o]), float(data[o + 1]), float(data[o + 2]), float(data[o + 3]))
    n = o + 4
    return (data[o] * (1 - t) + data[n] * t, data[o + 1] * (1 - t) + data[n + 1] * t,
            data[o + 2] * (1 - t) + data[n + 2] * t, data[o + 3] * (1 - t) + data[n + 3] * t)


# CIE 1931 2-degree colour-matching functions x, y, z from 380 to 780 nm every 5 nm (four
# decimals, as Cycles tabulates them)
_CIE = np.array([
    (0.0014, 0.0000, 0.0065), (0.0022, 0.0001, 0.0105), (0.0042, 0.0001, 0.0201), (0.0076, 0.0002, 0.0362),
    (0.0143, 0.0004, 0.0679), (0.0232, 0.0006, 0.1102), (0.0435, 0.0012, 0.2074), (0.0776, 0.0022, 0.3713),
    (0.1344, 0.0040, 0.6456), (0.2148, 0.0073, 1.0391), (0.2839, 0.0116, 1.3856), (0.3285, 0.0168, 1.6230),
    (0.3483, 0.0230, 1.7471), (0.3481, 0.0298, 1.7826), (0.3362, 0.0380, 1.7721), (0.3187, 0.0480, 1.7441),
    (0.2908, 0.0600, 1.6692), (0.2511, 0.0739, 1.5281), (0.1954, 0.0910, 1.2876), (0.1421, 0.1126, 1.0419),
    (0.0956, 0.1390, 0.8130), (0.0580, 0.1693, 0.6162), (0.0320, 0.2080, 0.4652), (0.0147, 0.2586, 0.3533),
    (0.0049, 0.3230, 0.2720), (0.0024, 0.4073, 0.2123), (0.0093, 0.5030, 0.1582), (0.0291, 0.6082, 0.1117),
    (0.0633, 0.7100, 0.0782), (0.1096, 0.7932, 0.0573), (0.1655, 0.8620, 0.0422), (0.2257, 0.9149, 0.0298),
    (0.2904, 0.9540, 0.0203), (0.3597, 0.9803, 0.0134), (0.4334, 0.9950, 0.0087), (0.5121, 1.0000, 0.0057),
    (0.5945, 0.9950, 0.0039), (0.6784, 0.9786, 0.0027), (0.7621, 0.9520, 0.0021), (0.8425, 0.9154, 0.0018),
    (0.9163, 0.8700, 0.0017), (0.9786, 0.8163, 0.0014), (1.0263, 0.7570, 0.0011), (1.0567, 0.6949, 0.0010),
    (1.0622, 0.6310, 0.0008), (1.0456, 0.5668, 0.0006), (1.0026, 0.5030, 0.0003), (0.9384, 0.4412, 0.0002),
    (0.8544, 0.3810, 0.0002), (0.7514, 0.3210, 0.0001), (0.6424, 0.2650, 0.0000), (0.5419, 0.2170, 0.0000),
    (0.4479, 0.1750, 0.0000), (0.3608, 0.1382, 0.0000), (0.2835, 0.1070, 0.0000), (0.2187, 0.0816, 0.0000),
    (0.1649, 0.0610, 0.0000), (0.1212, 0.0446, 0.0000), (0.0874, 0.0320, 0.0000), (0.0636, 0.0232, 0.0000),
    (0.0468, 0.0170, 0.0000), (0.0329, 0.0119, 0.0000), (0.0227, 0.0082, 0.0000), (0.0158, 0.0057, 0.0000),
    (0.0114, 0.0041, 0.0000), (0.0081, 0.0029, 0.0000), (0.0058, 0.0021, 0.0000), (0.0041, 0.0015, 0.0000),
    (0.0029, 0.0010, 0.0000), (0.0020, 0.0007, 0.0000), (0.0014, 0.0005, 0.0000), (0.0010, 0.0004, 0.0000),
    (0.0007, 0.0002, 0.0000), (0.0005, 0.0002, 0.0000), (0.0003, 0.0001, 0.0000), (0.0002, 0.0001, 0.0000),
    (0.0002, 0.0001, 0.0000), (0.0001, 0.0000, 0.0000), (0.0001, 0.0000, 0.0000), (0.0001, 0.0000, 0.0000),
    (0.0000, 0.0000, 0.0000)
], np.float64)


def _xyz_to_rec709():
    """The XYZ (D65) to linear Rec. 709 matrix, from the Rec. 709 primaries and D65 white."""
    xy = np.array([[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]])
    prim = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1 - xy[:, 0] - xy[:, 1]) / xy[:, 1]])
    w = np.array([0.3127 / 0.3290, 1.0, (1 - 0.3127 - 0.3290) / 0.3290])
    return np.linalg.inv(prim * np.linalg.solve(prim, w))


_XYZ_RGB = _xyz_to_rec709()


@njit
def wavelength(nm):
    """Blender's Wavelength node: the CIE colour of wavelength nm (linear interpolation at 5 nm
    steps, black outside 375-780 nm) in linear Rec. 709, scaled by 1 / 2.52 (Cycles' scale
    that keeps every component <= 1), negative components 0."""
    x = (nm - 380.0) / 5.0
    i = int(x)          # truncated, as Cycles' (just below 380 nm extrapolates the first step)
    if i < 0 or i >= 80:
        return (0.0, 0.0, 0.0)
    t = x - i
    c = (_CIE[i, 0] + (_CIE[i + 1, 0] - _CIE[i, 0]) * t, _CIE[i, 1] + (_CIE[i + 1, 1] - _CIE[i, 1]) * t,
         _CIE[i, 2] + (_CIE[i + 1, 2] - _CIE[i, 2]) * t)
    m = _XYZ_RGB
    r = (m[0, 0] * c[0] + m[0, 1] * c[1] + m[0, 2] * c[2]) / 2.52
    g = (m[1, 0] * c[0] + m[1, 1] * c[1] + m[1, 2] * c[2]) / 2.52
    b = (m[2, 0] * c[0] + m[2, 1] * c[1] + m[2, 2] * c[2]) / 2.52
    return (max(r, 0.0), max(g, 0.0), max(b, 0.0))
