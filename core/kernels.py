"""Compiled loops over batches of paths, and the one way core compiles code (`njit`).

numpy evaluates an expression one operation at a time, each a pass over the whole batch,
so a connection (a few dozen operations on gathered rows) spends most of its time
reading and writing memory. A kernel does the same arithmetic in one pass per path,
gathering its inputs as it goes. This file holds the walk's and the film's kernels and
the small scalar helpers the others share (MIS, ray offsets, shadow rays); the BSDFs
(core.bsdfs), emitters (core.emitters) and connections (core.connections) have theirs.

numba is a hard dependency. Kernels are batch functions (loops over paths inside compiled
code, never Python loops over rays), release the GIL (two worker threads), follow IEEE
arithmetic (a division by zero gives inf or NaN, as in numpy, and the film drops
non-finite samples) and are cached on disk after their first compilation (the folder:
core.cachedir)."""
from __future__ import annotations

import functools
import hashlib
import os

import numpy as np

from . import cachedir

cachedir.configure()            # before numba's first import: it reads NUMBA_CACHE_DIR then
try:
    import numba
except ImportError as e:
    raise ImportError(f"Duality's renderer needs numba, which compiles its kernels (core/kernels.py), "
                      f"and numba does not import: {e}. Install it (pip install numba), or reinstall "
                      f"the add-on package, which bundles it", name="numba") from e
numba.core.config.reload_config()   # a numba imported earlier (by other code) reads the folder too


HEURISTIC_CODE = {"balance": 0, "power": 1, "uniform": 2}


def njit(fn=None, **options):
    """numba.njit with the project's options (no GIL, IEEE arithmetic, cached on disk).
    Usable as @njit, @njit(inline="always") or njit(fn)."""
    if fn is None:
        return lambda f: njit(f, **options)
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", **options)(fn)
    except RuntimeError:       # no writable cache folder: compile in each process instead
        return numba.njit(nogil=True, error_model="numpy", **options)(fn)


_jit = njit


@functools.lru_cache(maxsize=None)
def _compiled_sources_stamp(root):
    """A hash of every core source file that holds compiled code. numba's disk cache checks
    only the file of the function it compiled, but a kernel carries what it calls from
    other files (and their constants) in its machine code: an edit in any of them must
    recompile it."""
    h = hashlib.sha256()
    for folder, dirs, files in sorted(os.walk(root)):
        dirs.sort()
        for name in sorted(f for f in files if f.endswith(".py")):
            with open(os.path.join(folder, name), "rb") as f:
                text = f.read()
            if b"_jit(" in text or b"njit" in text:
                h.update(os.path.relpath(os.path.join(folder, name), root).encode() + text)
    return h.hexdigest()


def _stamp_core_caches():
    """Puts cache locators for core's files in front of numba's: the same cache folders,
    with _compiled_sources_stamp added to the freshness numba checks (numba's private
    caching API: without it caches go stale across files, nothing else breaks)."""
    root = os.path.dirname(os.path.abspath(__file__))
    try:
        from numba.core import caching
        bases = [getattr(caching, n) for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")]
        # the implementation class is public from numba 0.59 on (CacheImpl), private before
        classes = getattr(caching, "CacheImpl", None) or caching._CacheImpl
        classes = classes._locator_classes
    except (ImportError, AttributeError):
        return

    def stamped(base):
        class CoreLocator(base):
            @classmethod
            def from_function(cls, py_func, py_file):
                if not os.path.abspath(py_file).startswith(root + os.sep):
                    return None
                return super().from_function(py_func, py_file)

            def get_source_stamp(self):
                return super().get_source_stamp(), _compiled_sources_stamp(root)
        return CoreLocator

    classes[:0] = [stamped(b) for b in bases]


_stamp_core_caches()


# --- shared


def _mis(r, h):
    """The MIS heuristic of one density ratio: r (balance, h = 0), r² (power, 1), [r > 0] (uniform, 2)."""
    if h == 0:
        return r
    if h == 1:
        return r * r
    return 1.0 if r > 0 else 0.0


mis = _jit(_mis, inline="always")


def _emitter_point(cdf, select, p0, e1, e2, area, u0, u1, u2):
    """Emitters.sample_position for emissive triangles: the triangle picked by power (u0,
    by emitters.warps.cdf_index), a uniform point on it (emitters.triangles.triangle_point)
    and the density of both."""
    k = cdf_index(cdf, 0, len(cdf), np.float64(u0))
    px, py, pz = triangle_point(p0, e1, e2, k, u1, u2)
    return k, px, py, pz, select[k] * (1.0 / area[k])


emitter_point = _jit(_emitter_point)


# --- ray offsets (the one rule, for kernels here and elsewhere and, over rows, for numpy
# callers: offset_bounds, offset_rows)

# Embree intersects in float32: a coordinate x is known to half an ulp, 2^-24 |x|, and
# Embree's test of a ray leaving a point rounds the point and the triangle's vertices
# alike. The bound on that error along a normal n is OFFSET_REL dot(|n|, |p|), 32 ulps of
# each coordinate (Cycles' ray_offset steps 32 ulps; pbrt-v4's OffsetRayOrigin takes
# dot(|n|, pError)), plus OFFSET_FLOOR for points near the origin. A point on a triangle
# is bounded by its triangle's vertices too (PreparedScene.tri_bound: the same bound at
# their largest coordinates), which a triangle far larger than the point's distance from
# the origin needs: Embree rounds the vertices, not the point.
OFFSET_REL = np.float32(2.0 ** -18)
OFFSET_FLOOR = np.float32(1e-6)


def _offset_bound(px, py, pz, nx, ny, nz):
    """The float32 error bound of point p along unit normal n: OFFSET_REL dot(|n|, |p|) +
    OFFSET_FLOOR. Each point its own magnitude: a far-away object leaves the offsets near
    the origin as they were."""
    return (abs(nx) * abs(px) + abs(ny) * abs(py) + abs(nz) * abs(pz)) * OFFSET_REL + OFFSET_FLOOR


offset_bound = _jit(_offset_bound, inline="always")


def _spawn_step(px, py, pz, nx, ny, nz, c, floor):
    """The signed distance along n a ray leaving p moves its origin: the bound (at least
    `floor`, its triangle's), on the side of n where the ray's direction has cosine c >= 0
    with it."""
    e = max(offset_bound(px, py, pz, nx, ny, nz), floor)
    return e if c >= 0 else -e


spawn_step = _jit(_spawn_step, inline="always")


def _offset_bounds(p, n, out):
    """offset_bound of each row of points p and unit normals n."""
    for i in range(len(p)):
        out[i] = offset_bound(p[i, 0], p[i, 1], p[i, 2], n[i, 0], n[i, 1], n[i, 2])


offset_bounds = _jit(_offset_bounds)


def _offset_rows(p, n, d, floor, out):
    """Ray origins leaving surface points p along directions d: each p moved along its
    normal n by spawn_step (floor: each point's triangle bound, or an empty array: none),
    as the walk's next rays leave (extend)."""
    for i in range(len(p)):
        c = d[i, 0] * n[i, 0] + d[i, 1] * n[i, 1] + d[i, 2] * n[i, 2]
        e = spawn_step(p[i, 0], p[i, 1], p[i, 2], n[i, 0], n[i, 1], n[i, 2], c,
                       floor[i] if len(floor) else np.float32(0.0))
        for j in range(3):
            out[i, j] = p[i, j] + n[i, j] * e


offset_rows = _jit(_offset_rows)


# --- the walk: hits to vertices, Lambert sampling, the next rays (primary rays: core.sensors)


def _survivors(weight, pdf, u, rr, alive):
    """Paths that go on after sampling a direction: a non-zero weight and density and, with
    Russian roulette (rr), u below the survival probability min(max weight, 1). Fills
    alive and returns the count."""
    m = 0
    for i in range(len(pdf)):
        w = max(weight[i, 0], weight[i, 1], weight[i, 2])
        ok = w > 0 and pdf[i] > 0
        if rr:
            ok = ok and u[i] < min(w, np.float32(1.0))
        alive[i] = ok
        m += ok
    return m


survivors = _jit(_survivors)


def _extend(alive, idx, ws, weight, pdf, beta, p, ng, tri, tri_bound, rr, out_idx, out_pdf, out_beta, out_d, out_p,
            out_o):
    """The walk's next rays for the paths `alive` keeps: throughput beta x weight (over the
    survival probability with Russian roulette), the sampled direction, the origin nudged
    off the surface to the side the direction leaves towards (spawn_step; tri: the
    triangles of p, tri_bound: their bounds), and the vertex it leaves."""
    m = 0
    for i in range(len(alive)):
        if not alive[i]:
            continue
        out_idx[m], out_pdf[m] = idx[i], pdf[i]
        inv_q = np.float32(1.0)
        if rr:
            inv_q = np.float32(1.0) / min(max(weight[i, 0], weight[i, 1], weight[i, 2]), np.float32(1.0))
        c = ws[i, 0] * ng[i, 0] + ws[i, 1] * ng[i, 1] + ws[i, 2] * ng[i, 2]
        e = spawn_step(p[i, 0], p[i, 1], p[i, 2], ng[i, 0], ng[i, 1], ng[i, 2], c, tri_bound[tri[i]])
        for j in range(3):
            b = beta[i, j] * weight[i, j]
            out_beta[m, j] = b * inv_q if rr else b
            out_d[m, j] = ws[i, j]
            out_p[m, j] = p[i, j]
            out_o[m, j] = p[i, j] + ng[i, j] * e
        m += 1


extend = _jit(_extend)


# --- MIS bookkeeping of finished subpaths (paths.finish)


def _mis_sums(fwd, rev, v, S, J, h):
    """paths.finish's running MIS sums S[j] = m(pdf_rev[j] / pdf_fwd[j]) (v[j] + S[j-1])
    for slots j < J (the ratio 0 where pdf_fwd is 0)."""
    N = fwd.shape[1]
    for j in range(J):
        for k in range(N):
            f = fwd[j, k]
            pos = f > 0
            r = rev[j, k] * (1.0 if pos else 0.0) / (f + (0.0 if pos else 1.0))
            prev = S[j - 1, k] if j > 0 else 0.0
            S[j, k] = mis(r, h) * ((1.0 if v[j, k] else 0.0) + prev)


mis_sums = _jit(_mis_sums)


# --- connections (techniques.connect and join)


def _joinable(length, mat_row, light_row, mat_delta, j, mask, idx):
    """Paths whose vertex j exists, is a surface point (light_row -1) and has a non-delta
    part (mat_delta false): the mask and, compacted, the indices; returns their count."""
    n = 0
    for k in range(len(length)):
        ok = length[k] > j and light_row[k] == -1 and not mat_delta[mat_row[k]]
        mask[k] = ok
        if ok:
            idx[n] = k
            n += 1
    return n


joinable = _jit(_joinable)


def _pair_rows(first, other_mask, zinv, yinv, idx, zpos, ypos):
    """Paths whose camera and light vertices can both be joined: those of `first` (the
    sorted joinable paths of one side) that other_mask admits, with the row of each vertex
    among its slot's rows (zinv, yinv: path -> row); returns the count, or -1 when a vertex
    has no row there."""
    m = 0
    for i in range(len(first)):
        k = first[i]
        if other_mask[k]:
            if zinv[k] < 0 or yinv[k] < 0:
                return -1
            idx[m], zpos[m], ypos[m] = k, zinv[k], yinv[k]
            m += 1
    return m


pair_rows = _jit(_pair_rows)


def _edge(ax, ay, az, bx, by, bz):
    """The unit direction from a to b and their squared distance (float32, returned as
    float64)."""
    wx, wy, wz = bx - ax, by - ay, bz - az
    d2 = wx * wx + wy * wy + wz * wz
    inv = np.float32(1.0) / np.sqrt(max(d2, np.float32(1e-30)))
    return wx * inv, wy * inv, wz * inv, np.float64(d2)


edge = _jit(_edge, inline="always")


def _rivals(m_near, m_far, delta_prev, v_prev, s_prev, has_s):
    """One side's MIS sum (SC or SL of core.integrators.techniques): the technique one vertex
    shorter on that side (m_near, if the edge before is not delta) and, through it, the
    rest (m_far times v and the subpath's running S)."""
    inner = (1.0 if v_prev else 0.0) + (s_prev if has_s else 0.0)
    return m_near * ((0.0 if delta_prev else 1.0) + m_far * inner)


rivals = _jit(_rivals, inline="always")


def _keep(m, i, vr, vg, vb, w, out_i, out_value, out_weight):
    """Row m of a connection kernel's outputs: path i (of idx), its value and MIS weight."""
    out_i[m] = i
    out_value[m, 0], out_value[m, 1], out_value[m, 2] = vr, vg, vb
    out_weight[m] = w


keep = _jit(_keep, inline="always")


def _finite(vr, vg, vb, w):
    """A contribution no film may see unless all four are finite (value RGB, weight)."""
    return np.isfinite(vr) and np.isfinite(vg) and np.isfinite(vb) and np.isfinite(w)


finite = _jit(_finite, inline="always")


def _shadow_ray(ox, oy, oz, tx, ty, tz, m, ray_o, ray_d, ray_t):
    """Row m of a shadow-ray batch from o to the target t, both already off their surfaces
    (the direction seg / max(|seg|, 1e-30), and tmax short of t by the float32
    bound of a point as far out as |o| + |seg|: Embree's distances along the ray are only
    that exact)."""
    sx, sy, sz = tx - ox, ty - oy, tz - oz
    dist = np.sqrt(sx * sx + sy * sy + sz * sz)
    r = np.float32(1.0) / max(dist, np.float32(1e-30))
    ray_o[m, 0], ray_o[m, 1], ray_o[m, 2] = ox, oy, oz
    ray_d[m, 0], ray_d[m, 1], ray_d[m, 2] = sx * r, sy * r, sz * r
    ray_t[m] = dist - ((max(abs(ox), abs(oy), abs(oz)) + dist) * OFFSET_REL + OFFSET_FLOOR)


shadow_ray = _jit(_shadow_ray, inline="always")


def _shadow_between(ax, ay, az, anx, any_, anz, ca, fa, bx, by, bz, bnx, bny, bnz, cb, fb, m, ray_o, ray_d, ray_t):
    """Row m of a shadow-ray batch between surface points a and b, each moved off its
    surface by its own bound (spawn_step; fa, fb: their triangles' bounds) to the side the
    segment leaves it from (ca, cb: the cosines of the segment's direction away from a, b
    with their normals)."""
    ea = spawn_step(ax, ay, az, anx, any_, anz, ca, fa)
    eb = spawn_step(bx, by, bz, bnx, bny, bnz, cb, fb)
    shadow_ray(ax + anx * ea, ay + any_ * ea, az + anz * ea, bx + bnx * eb, by + bny * eb, bz + bnz * eb,
               m, ray_o, ray_d, ray_t)


shadow_between = _jit(_shadow_between, inline="always")


def _clear_rows(clear, out_i, value, weight, idx, pixel_of, px, sample, pixel, val, wt):
    """The rows of a connection kernel's outputs whose shadow ray is clear (Embree's
    occlusion answer `clear` non-zero) and whose value and weight are finite (the film
    never sees others: integrators.collect), compacted: the camera sample idx[out_i], its
    pixel (px: the kernel's own, if any; else pixel_of[sample]), the value and the weight
    as float32. Returns the count kept and the count dropped as non-finite."""
    n = 0
    dropped = 0
    own = len(px) > 0
    for r in range(len(clear)):
        if clear[r] == 0:
            continue
        vr, vg, vb, w = value[r, 0], value[r, 1], value[r, 2], weight[r]
        if not finite(vr, vg, vb, w):
            dropped += 1
            continue
        k = idx[out_i[r]]
        sample[n] = k
        pixel[n] = px[r] if own else pixel_of[k]
        val[n, 0], val[n, 1], val[n, 2] = vr, vg, vb
        wt[n] = np.float32(w)
        n += 1
    return n, dropped


clear_rows = _jit(_clear_rows)


# --- the film


def _rgb_accumulate(pixel, value, weight, out):
    """out[pixel[i]] += value[i] * weight[i] in sample order, as film._pixel_sums's
    bincount adds them (float32 products, float64 sums)."""
    for i in range(len(pixel)):
        q = pixel[i]
        for c in range(3):
            out[q, c] += np.float64(value[i, c] * weight[i])


rgb_accumulate = _jit(_rgb_accumulate)


def _nonzero_rows(out):
    """Indices of the rows of out with a non-zero entry."""
    keep = np.empty(out.shape[0], np.int64)
    m = 0
    for q in range(out.shape[0]):
        if out[q, 0] != 0 or out[q, 1] != 0 or out[q, 2] != 0:
            keep[m] = q
            m += 1
    return keep[:m]


nonzero_rows = _jit(_nonzero_rows)


# --- ray queries


def _hit_triangles(prim, geom, first, tri):
    """Embree's closest hits as scene triangles: prim plus the first triangle of the
    geometry hit (accel.CHUNK triangles a geometry), else -1 (embreex leaves a stale primID
    on misses)."""
    for i in range(len(prim)):
        tri[i] = prim[i] + first[geom[i]] if geom[i] >= 0 else -1


hit_triangles = _jit(_hit_triangles)


def _facing_rays(o, d, tmax, normals, offsets, sel, oo, ds, far):
    """paths._may_face_light_shape and the gathers after it: the rays moving against one
    of the planes' normals from in front of it (offsets include the tolerance), compacted
    with their origin, direction and how far they go (tmax); returns the count."""
    m = 0
    for i in range(o.shape[0]):
        for q in range(normals.shape[0]):
            nx, ny, nz = normals[q, 0], normals[q, 1], normals[q, 2]
            if d[i, 0] * nx + d[i, 1] * ny + d[i, 2] * nz < 0 and o[i, 0] * nx + o[i, 1] * ny + o[i, 2] * nz > offsets[q]:
                sel[m] = i
                for j in range(3):
                    oo[m, j] = o[i, j]
                    ds[m, j] = d[i, j]
                far[m] = tmax[i]
                m += 1
                break
    return m


facing_rays = _jit(_facing_rays)


# the emitters' own selection and point sampling, for lambert_nee (imported last:
# core.emitters imports this module's _jit; numba looks the names up when it first compiles)
from .emitters.triangles import triangle_point  # noqa: E402
from .emitters.warps import cdf_index  # noqa: E402
