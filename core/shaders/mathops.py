"""Blender's Math and Vector Math nodes, compiled, with Cycles' safe variants (a division
by zero gives 0, the logarithm of a non-positive number 0, ...), so a graph computes what it
computes in Cycles. Operation codes are the positions of Blender's enum names in
MATH_OPS / VECTOR_OPS (the add-on passes the name's index)."""
import math

import numpy as np

from ..kernels import njit

MATH_OPS = ("ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD", "POWER", "LOGARITHM", "SQRT",
            "INVERSE_SQRT", "ABSOLUTE", "EXPONENT", "MINIMUM", "MAXIMUM", "LESS_THAN", "GREATER_THAN", "SIGN",
            "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX", "ROUND", "FLOOR", "CEIL", "TRUNC", "FRACT", "MODULO",
            "FLOORED_MODULO", "WRAP", "SNAP", "PINGPONG", "SINE", "COSINE", "TANGENT", "ARCSINE", "ARCCOSINE",
            "ARCTANGENT", "ARCTAN2", "SINH", "COSH", "TANH", "RADIANS", "DEGREES")
VECTOR_OPS = ("ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD", "CROSS_PRODUCT", "PROJECT", "REFLECT",
              "REFRACT", "FACEFORWARD", "DOT_PRODUCT", "DISTANCE", "LENGTH", "SCALE", "NORMALIZE", "ABSOLUTE",
              "POWER", "SIGN", "MINIMUM", "MAXIMUM", "FLOOR", "CEIL", "FRACTION", "MODULO", "WRAP", "SNAP",
              "SINE", "COSINE", "TANGENT")
# the vector operations whose result is a scalar (Vector Math's Value output)
VECTOR_SCALAR_OPS = frozenset({"DOT_PRODUCT", "DISTANCE", "LENGTH"})
(M_ADD, M_SUBTRACT, M_MULTIPLY, M_DIVIDE, M_MULTIPLY_ADD, M_POWER, M_LOGARITHM, M_SQRT, M_INVERSE_SQRT,
 M_ABSOLUTE, M_EXPONENT, M_MINIMUM, M_MAXIMUM, M_LESS_THAN, M_GREATER_THAN, M_SIGN, M_COMPARE, M_SMOOTH_MIN,
 M_SMOOTH_MAX, M_ROUND, M_FLOOR, M_CEIL, M_TRUNC, M_FRACT, M_MODULO, M_FLOORED_MODULO, M_WRAP, M_SNAP,
 M_PINGPONG, M_SINE, M_COSINE, M_TANGENT, M_ARCSINE, M_ARCCOSINE, M_ARCTANGENT, M_ARCTAN2, M_SINH, M_COSH,
 M_TANH, M_RADIANS, M_DEGREES) = range(41)
(V_ADD, V_SUBTRACT, V_MULTIPLY, V_DIVIDE, V_MULTIPLY_ADD, V_CROSS_PRODUCT, V_PROJECT, V_REFLECT, V_REFRACT,
 V_FACEFORWARD, V_DOT_PRODUCT, V_DISTANCE, V_LENGTH, V_SCALE, V_NORMALIZE, V_ABSOLUTE, V_POWER, V_SIGN,
 V_MINIMUM, V_MAXIMUM, V_FLOOR, V_CEIL, V_FRACTION, V_MODULO, V_WRAP, V_SNAP, V_SINE, V_COSINE, V_TANGENT) = range(29)


@njit
def safe_divide(a, b):
    return a / b if b != 0.0 else 0.0


@njit
def safe_modulo(a, b):
    """C's fmod (the sign of a), 0 for b = 0."""
    return np.fmod(a, b) if b != 0.0 else 0.0


@njit
def floored_modulo(a, b):
    return a - math.floor(a / b) * b if b != 0.0 else 0.0


@njit
def wrap(v, hi, lo):
    r = hi - lo
    return v - r * math.floor((v - lo) / r) if r != 0.0 else lo


@njit
def snap(a, b):
    return math.floor(safe_divide(a, b)) * b


@njit
def pingpong(a, b):
    if b == 0.0:
        return 0.0
    x = (a - b) / (2.0 * b)
    return abs((x - math.floor(x)) * 2.0 * b - b)


@njit
def safe_power(a, b):
    if a < 0.0 and b != math.floor(b):
        return 0.0
    if b == 0.0:
        return 1.0
    if a == 0.0:
        return 0.0
    return math.pow(a, b)


@njit
def safe_log(a, b):
    return math.log(a) / math.log(b) if a > 0.0 and b > 0.0 and b != 1.0 else 0.0


@njit
def smoothmin(a, b, c):
    if c == 0.0:
        return min(a, b)
    h = max(c - abs(a - b), 0.0) / c
    return min(a, b) - h * h * h * c / 6.0


@njit
def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


@njit
def _trig(op, a, b):
    if op == M_SINE:
        return math.sin(a)
    if op == M_COSINE:
        return math.cos(a)
    if op == M_TANGENT:
        return math.tan(a)
    if op == M_ARCSINE:
        return math.asin(min(max(a, -1.0), 1.0))
    if op == M_ARCCOSINE:
        return math.acos(min(max(a, -1.0), 1.0))
    if op == M_ARCTANGENT:
        return math.atan(a)
    if op == M_ARCTAN2:
        return math.atan2(a, b)
    if op == M_SINH:
        return math.sinh(a)
    if op == M_COSH:
        return math.cosh(a)
    if op == M_TANH:
        return math.tanh(a)
    if op == M_RADIANS:
        return a * (math.pi / 180.0)
    return a * (180.0 / math.pi)


@njit
def _rounding(op, a, b, c):
    if op == M_ROUND:
        return math.floor(a + 0.5)
    if op == M_FLOOR:
        return math.floor(a)
    if op == M_CEIL:
        return math.ceil(a)
    if op == M_TRUNC:
        return float(math.trunc(a))
    if op == M_FRACT:
        return a - math.floor(a)
    if op == M_MODULO:
        return safe_modulo(a, b)
    if op == M_FLOORED_MODULO:
        return floored_modulo(a, b)
    if op == M_WRAP:
        return wrap(a, b, c)
    if op == M_SNAP:
        return snap(a, b)
    return pingpong(a, b)


@njit
def math_op(op, a, b, c):
    """Blender's Math node: operation `op` (an index of MATH_OPS) of a, b, c."""
    if op <= M_MULTIPLY_ADD:
        if op == M_ADD:
            return a + b
        if op == M_SUBTRACT:
            return a - b
        if op == M_MULTIPLY:
            return a * b
        if op == M_DIVIDE:
            return safe_divide(a, b)
        return a * b + c
    if op <= M_COMPARE:
        if op == M_POWER:
            return safe_power(a, b)
        if op == M_LOGARITHM:
            return safe_log(a, b)
        if op == M_SQRT:
            return math.sqrt(max(a, 0.0))
        if op == M_INVERSE_SQRT:
            return 1.0 / math.sqrt(a) if a > 0.0 else 0.0
        if op == M_ABSOLUTE:
            return abs(a)
        if op == M_EXPONENT:
            return math.exp(a)
        if op == M_MINIMUM:
            return min(a, b)
        if op == M_MAXIMUM:
            return max(a, b)
        if op == M_LESS_THAN:
            return 1.0 if a < b else 0.0
        if op == M_GREATER_THAN:
            return 1.0 if a > b else 0.0
        if op == M_SIGN:
            return _sign(a)
        return 1.0 if a == b or abs(a - b) <= max(c, 1.1920929e-7) else 0.0
    if op == M_SMOOTH_MIN:
        return smoothmin(a, b, c)
    if op == M_SMOOTH_MAX:
        return -smoothmin(-a, -b, c)
    if op <= M_PINGPONG:
        return _rounding(op, a, b, c)
    return _trig(op, a, b)


@njit
def _vec_unary(op, a, b):
    """The per-component vector operations of one argument (and b for POWER / MODULO ...)."""
    if op == V_ABSOLUTE:
        return abs(a)
    if op == V_SIGN:
        return _sign(a)
    if op == V_MINIMUM:
        return min(a, b)
    if op == V_MAXIMUM:
        return max(a, b)
    if op == V_FLOOR:
        return math.floor(a)
    if op == V_CEIL:
        return math.ceil(a)
    if op == V_FRACTION:
        return a - math.floor(a)
    if op == V_MODULO:
        return safe_modulo(a, b)
    if op == V_SNAP:
        return snap(a, b)
    if op == V_SINE:
        return math.sin(a)
    if op == V_COSINE:
        return math.cos(a)
    if op == V_TANGENT:
        return math.tan(a)
    if op == V_POWER:
        return safe_power(a, b)
    return a


@njit
def _arith(op, a, b, c):
    if op == V_ADD:
        return a + b
    if op == V_SUBTRACT:
        return a - b
    if op == V_MULTIPLY:
        return a * b
    if op == V_DIVIDE:
        return safe_divide(a, b)
    return a * b + c


@njit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def _safe_normalize(a):
    n = math.sqrt(_dot(a, a))
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    return (a[0] / n, a[1] / n, a[2] / n)


@njit
def _refract(i, n, eta):
    d = _dot(n, i)
    k = 1.0 - eta * eta * (1.0 - d * d)
    if k < 0.0:
        return (0.0, 0.0, 0.0)
    s = eta * d + math.sqrt(k)
    return (eta * i[0] - s * n[0], eta * i[1] - s * n[1], eta * i[2] - s * n[2])


@njit
def _vec_geometric(op, a, b, c, s):
    """The vector operations that are not per component: (vector, scalar)."""
    z = (0.0, 0.0, 0.0)
    if op == V_CROSS_PRODUCT:
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]), 0.0
    if op == V_PROJECT:
        bb = _dot(b, b)
        f = _dot(a, b) / bb if bb != 0.0 else 0.0
        return (b[0] * f, b[1] * f, b[2] * f), 0.0
    if op == V_REFLECT:
        n = _safe_normalize(b)
        d = 2.0 * _dot(n, a)
        return (a[0] - d * n[0], a[1] - d * n[1], a[2] - d * n[2]), 0.0
    if op == V_REFRACT:
        return _refract(a, _safe_normalize(b), s), 0.0
    if op == V_FACEFORWARD:
        f = 1.0 if _dot(c, b) < 0.0 else -1.0
        return (a[0] * f, a[1] * f, a[2] * f), 0.0
    if op == V_DOT_PRODUCT:
        return z, _dot(a, b)
    if op == V_DISTANCE:
        d = (a[0] - b[0], a[1] - b[1], a[2] - b[2])
        return z, math.sqrt(_dot(d, d))
    if op == V_LENGTH:
        return z, math.sqrt(_dot(a, a))
    if op == V_SCALE:
        return (a[0] * s, a[1] * s, a[2] * s), 0.0
    return _safe_normalize(a), 0.0


@njit
def vector_op(op, a, b, c, s):
    """Blender's Vector Math node: operation `op` (an index of VECTOR_OPS) of vectors a, b,
    c and scale s; (vector, scalar) (the scalar of DOT_PRODUCT, DISTANCE, LENGTH)."""
    if op <= V_MULTIPLY_ADD:
        return (_arith(op, a[0], b[0], c[0]), _arith(op, a[1], b[1], c[1]), _arith(op, a[2], b[2], c[2])), 0.0
    if op == V_WRAP:
        return (wrap(a[0], b[0], c[0]), wrap(a[1], b[1], c[1]), wrap(a[2], b[2], c[2])), 0.0
    if V_CROSS_PRODUCT <= op <= V_NORMALIZE:
        return _vec_geometric(op, a, b, c, s)
    return (_vec_unary(op, a[0], b[0]), _vec_unary(op, a[1], b[1]), _vec_unary(op, a[2], b[2])), 0.0
