"""Scalar 3-vectors for the BSDFs' compiled code: tuples (x, y, z) of float64.

Directions arrive as float32 (the renderer's batches) and are widened on reading; a
sampled direction is rounded to float32 (`f32`) before its validity tests, so those tests
judge the direction the renderer will store and trace."""
import math

import numpy as np
from numba.core import cgutils, types
from numba.core.imputils import impl_ret_borrowed
from numba.core.typing.templates import AttributeTemplate
from numba.extending import infer_getattr, intrinsic, lower_getattr_generic, models, register_model

from ..kernels import njit


@intrinsic
def runtime(typingctx, x):
    """x, typed as a run-time value: a constant argument (a mode, a flag) would compile
    its own copy of the callee and of everything it calls."""
    def codegen(context, builder, sig, args):
        return context.cast(builder, args[0], sig.args[0], sig.return_type)
    return types.unliteral(x)(x), codegen


class Borrowed(types.Type):
    """A record (a namedtuple of arrays, scalars and records) held by a pointer to the copy
    borrowed made, its arrays uncounted. numba passes a tuple as its members, an array as
    seven values: a record of 50 arrays made every function that takes or holds it cost
    about a second to compile, however short; by pointer it costs what one argument does.
    Valid while the kernel that called borrowed runs (the copy lives in its frame)."""

    def __init__(self, record):
        self.record = record
        super().__init__(name=f"Borrowed({record})")

    @property
    def key(self):
        return self.record


@register_model(Borrowed)
class _BorrowedModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, dmm.lookup(fe_type.record).get_value_type().as_pointer())


@infer_getattr
class _BorrowedFields(AttributeTemplate):
    key = Borrowed

    def generic_resolve(self, ty, attr):
        rec = ty.record
        if attr in rec.fields:
            t = rec.types[rec.fields.index(attr)]
            return Borrowed(t) if isinstance(t, types.BaseNamedTuple) else t
        return None


@lower_getattr_generic(Borrowed)
def _borrowed_field(context, builder, ty, val, attr):
    rec = ty.record
    i = rec.fields.index(attr)
    ptr = cgutils.gep_inbounds(builder, val, 0, i)
    if isinstance(rec.types[i], types.BaseNamedTuple):     # a nested record: its address
        return ptr
    return impl_ret_borrowed(context, builder, rec.types[i], builder.load(ptr))


def _countless(ty):
    """Whether borrowed can hold a value of type ty without counts: an array, a scalar,
    a borrowed record, or a tuple of such (records nest records)."""
    if isinstance(ty, (types.Array, types.Number, types.Boolean, Borrowed)):
        return True
    return isinstance(ty, types.BaseTuple) and all(_countless(t) for t in ty.types)


@intrinsic
def borrowed(typingctx, x):
    """x (an array, or a tuple such as the material table record, nested records and
    scalar fields included) with no reference count on its arrays: compiled code pays
    two atomic counts per array for every function that holds one. A namedtuple comes
    back as a Borrowed pointer to its uncounted copy. Valid while the caller's x is alive
    (the caller's arguments are); a Borrowed record must not outlive the caller's frame."""
    if isinstance(x, Borrowed):
        return x(x), lambda context, builder, sig, args: args[0]
    if not (isinstance(x, (types.Array, types.BaseTuple)) and _countless(x)):
        return None

    def unowned(context, builder, ty, val):
        if isinstance(ty, types.Array):
            a = context.make_array(ty)(context, builder, value=val)
            a.meminfo = a.meminfo.type(None)
            return a._getvalue()
        if isinstance(ty, types.BaseTuple):
            for i, t in enumerate(ty.types):
                val = builder.insert_value(val, unowned(context, builder, t, builder.extract_value(val, i)), i)
        return val

    if isinstance(x, types.BaseNamedTuple):
        def by_pointer(context, builder, sig, args):
            return cgutils.alloca_once_value(builder, unowned(context, builder, sig.args[0], args[0]))
        return Borrowed(x)(x), by_pointer
    return x(x), lambda context, builder, sig, args: unowned(context, builder, sig.args[0], args[0])


@njit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@njit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def normalize(a):
    """a / |a|, and |a| (a itself when |a| is 0)."""
    n = math.sqrt(dot(a, a))
    return (scale(a, 1.0 / n) if n > 0 else a), n


@njit
def f64(a):
    return (np.float64(a[0]), np.float64(a[1]), np.float64(a[2]))


@njit
def f32(a):
    return (np.float64(np.float32(a[0])), np.float64(np.float32(a[1])), np.float64(np.float32(a[2])))


@njit
def reflect(w, n):
    """Mirror direction of w (pointing away from the surface) about n."""
    c = 2.0 * dot(w, n)
    return (n[0] * c - w[0], n[1] * c - w[1], n[2] * c - w[2])


@njit
def frame(n):
    """Orthonormal tangents (t, b) of unit normal n, branch-free (Duff et al. 2017)."""
    sign = 1.0 if n[2] >= 0 else -1.0
    a = -1.0 / (sign + n[2])
    bxy = n[0] * n[1] * a
    return (1.0 + sign * n[0] * n[0] * a, sign * bxy, -sign * n[0]), (bxy, sign + n[1] * n[1] * a, -n[1])


@njit
def to_local(w, t, b, n):
    return (dot(w, t), dot(w, b), dot(w, n))


@njit
def to_world(l, t, b, n):
    return (l[0] * t[0] + l[1] * b[0] + l[2] * n[0], l[0] * t[1] + l[1] * b[1] + l[2] * n[1],
            l[0] * t[2] + l[1] * b[2] + l[2] * n[2])


@njit
def side_frame(wg, ns, ng):
    """side (+1 when wg is on the geometric normal's side), the shading normal on that
    side and its tangents: the local frame every BSDF works in."""
    side = 1.0 if dot(wg, ng) >= 0 else -1.0
    n = scale(ns, side)
    t, b = frame(n)
    return side, n, t, b


@njit
def adjoint_cosines(csi, cgi, cg):
    """Veach's shading-normal factor of an adjoint BSDF (light paths) times the new
    direction's shading cosine: |wi.ns| |wo.ng| / |wi.ng|, with wi the arriving direction
    and wo the new one (cosines csi = wi.ns, cgi = wi.ng, cg = wo.ng); 0 when wi lies in
    the geometric plane."""
    den = abs(cgi)
    if not den > 0:
        return 0.0
    return abs(csi) * abs(cg) / den


@njit
def adjoint_weight(wg, ws, ns, ng):
    """The factor a light walk's sample weight f |ws.ns| / pdf takes for the adjoint BSDF:
    |wg.ns| |ws.ng| / (|wg.ng| |ws.ns|), 0 where a cosine is; exactly 1 on flat shading
    (ns = ng) where none is."""
    cgi, cg = dot(wg, ng), dot(ws, ng)
    if ns[0] == ng[0] and ns[1] == ng[1] and ns[2] == ng[2]:
        return 1.0 if cgi != 0 and cg != 0 else 0.0
    cs = abs(dot(ws, ns))
    if not cs > 0:
        return 0.0
    return adjoint_cosines(dot(wg, ns), cgi, cg) / cs

