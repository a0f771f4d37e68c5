"""The sampling techniques (s, t) of the lecture and their MIS weights.

A technique joins the first s vertices of a light subpath with the first t vertices of a
camera subpath into a path of k = s + t - 1 edges:
    s = 0        the camera subpath hits an emitter                    (`hit_emitter`)
    s = 1, t > 1 next-event estimation: a fresh point on an emitter    (`connect`)
    t = 1        the light subpath is joined to the sensor and splatted (`connect`)
    s, t > 1     a shadow ray between two subpath vertices             (`connect`)
Light path i belongs to camera sample i, so the t = 1 technique needs no extra factor.

The weight is 1 / (1 + SC + SL): SC sums m(p_other / p_this) over the techniques that move
the joint towards the camera, SL towards the light. Only the two vertices at each end of
the new edge change their reverse densities; the rest of each sum is the subpath's
running S (core.paths). `scope` restricts the competing techniques to the integrator's
own: 'bpt' all of them, 'pt' s in {0, 1}, 'lt' t = 1 alone."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import bsdfs, connections, emitter_hits, kernels, lens_hits
from ..emitters import cos_at, emitted_cos, pdf_dir, take
from ..geometry import dot, max3, rows, scale, shadow_segment, spawn, vectors, where3
from .. import sampling
from ..sampling import uniform
from ..paths import ESCAPED, _live_pos, at, live_inverse, mis_power, vertex_bsdf, vertex_cos, vertex_rows


@dataclass
class Contribution:
    sample: np.ndarray     # (M,) camera sample (= light path) within the batch
    pixel: np.ndarray      # (M,) crop pixel it lands in
    value: np.ndarray      # (M, 3) unweighted estimate f / p of the technique
    weight: np.ndarray     # (M,) MIS weight
    dropped: int = -1      # non-finite rows already taken out (by a kernel), or -1: not checked


def _unit(a, b):
    w = (b - a).astype(np.float32, copy=False)
    d2 = dot(w, w)
    return scale(w, np.float32(1) / np.sqrt(np.maximum(d2, np.float32(1e-30)))), d2.astype(np.float64)


def _camera_sum(cam, idx, t, m_z, m_zp):
    """SC: techniques with fewer camera vertices (t-1, t-2, ...)."""
    if t == 1:
        return m_z * cam.hittable0[idx]
    v_last = ~at(cam.delta, t - 2, idx)
    if m_zp is None:                       # path tracing: only s + 1 competes
        return m_z * v_last
    inner = at(cam.v, t - 2, idx) + (at(cam.S, t - 3, idx) if t >= 3 else 0.0)
    return m_z * (v_last + m_zp * inner)


def _light_sum(light, idx, s, m_y, m_yp, hittable_y, scope):
    """SL: techniques with fewer light vertices (s-1, s-2, ...)."""
    if scope == "lt":
        return 0.0
    if s == 1:
        return m_y * hittable_y
    v_last = ~at(light.delta, s - 2, idx)
    inner = at(light.v, s - 2, idx) + (at(light.S, s - 3, idx) if s >= 3 else 0.0)
    return m_y * (v_last + m_yp * inner)


FAR = 1e30     # shadow rays towards lights at infinity


def _concat(parts):
    parts = [c for c in parts if c is not None and (len(c.sample) or c.dropped > 0)]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    # the kernels' counts of non-finite rows add up (-1: some part was not checked)
    dropped = sum(c.dropped for c in parts) if all(c.dropped >= 0 for c in parts) else -1
    fields = ("sample", "pixel", "value", "weight")
    return Contribution(*(np.concatenate([getattr(c, f) for c in parts]) for f in fields), dropped)


def hit_emitter(scene, cam, t: int, heuristic: str, scope: str):
    """s = 0: camera vertex t-1 lies on an emitter (an emissive triangle; a sphere light in
    hand-built subpaths; at infinity the environment or a sun with a non-zero angle), or
    the ray to it crossed a light (`cam.crossings`: lights block nothing); each group of
    rows by one kernel (core.emitter_hits)."""
    em = scene.emitters
    hits = cam.__dict__.get("emissive", {}).get(t - 1)
    if hits is not None and not len(em.spheres) and not em.escape_lights:
        # the walk noted which vertices landed on emissive triangles; the light shapes it
        # crossed are its crossings (nothing else emits)
        parts = _crossed(scene, cam, t, heuristic, scope)
        if len(hits):
            parts.insert(0, _stored_hit(scene, cam, t, hits, at(cam.tri, t - 1, hits), None, heuristic, scope))
        return _concat(parts)
    idx = np.nonzero(cam.length >= t)[0]
    if not len(idx):
        return None
    tri = at(cam.tri, t - 1, idx)
    lid = at(cam.light_id, t - 1, idx)
    parts = []
    on_tri = np.nonzero((tri >= 0) & (lid == -1))[0]
    if len(on_tri):
        i = on_tri[em.tri_select[tri[on_tri]] > 0]
        if len(i):
            parts.append(_stored_hit(scene, cam, t, idx[i], tri[i], None, heuristic, scope))
    i = np.nonzero(lid >= 0)[0]
    if len(i):
        parts.append(_stored_hit(scene, cam, t, idx[i], None, lid[i], heuristic, scope))
    i = np.nonzero(lid == ESCAPED)[0]
    if len(i):
        e = idx[i]
        w = vertex_rows(cam, "p", t - 1, e)          # the direction the ray left along
        vertex = _stored_vertex(cam, t, e)
        for li in em.escape_lights:      # each light at infinity is its own emitter
            if t == 2 and not em.camera_visible[li]:
                continue                 # the sky or sun straight from the camera: hidden
            parts.append(_emitter_hit(scene, cam, t, e, None, np.full(len(e), li), w, w, heuristic, scope, vertex))
    return _concat(parts + _crossed(scene, cam, t, heuristic, scope))


def _stored_vertex(cam, t, idx):
    """(wprev, d2prev, beta, pdf_fwd) of the stored camera vertex t-1 of paths idx."""
    return (vertex_rows(cam, "wprev", t - 1, idx), at(cam.d2prev, t - 1, idx), vertex_rows(cam, "beta", t - 1, idx),
            at(cam.pdf_fwd, t - 1, idx))


def _stored_hit(scene, cam, t, idx, tri, light, heuristic, scope):
    """s = 0 where the stored camera vertex t-1 of paths idx lies on scene triangles tri or
    analytic lights `light` (None: not those)."""
    return _emitter_hit(scene, cam, t, idx, tri, light, vertex_rows(cam, "p", t - 1, idx),
                        vertex_rows(cam, "ng", t - 1, idx), heuristic, scope, _stored_vertex(cam, t, idx))


def _crossed(scene, cam, t, heuristic, scope):
    """s = 0 parts of the lights crossed on the way to camera vertex t-1."""
    return [_emitter_hit(scene, cam, t, c.idx, c.tri, c.light, c.p, c.n, heuristic, scope,
                         (c.wprev, c.d2prev, c.beta, c.pdf_fwd)) for c in cam.crossings if c.slot == t - 1]


def _ids(a, n):
    return np.full(n, -1, np.int64) if a is None else np.array(a, np.int64)


def _prev_vertex(cam, t, idx, weighted):
    """core.emitter_hits.Prev: camera vertex t-2 of paths idx (when `weighted` reads it)."""
    if not weighted:
        z = emitter_hits.batch(np.zeros((0, 3), np.float32))
        return emitter_hits.Prev(z, z, z, False)
    f = [emitter_hits.batch(vertex_rows(cam, name, t - 2, idx)) for name in ("p", "ng", "ns")]
    return emitter_hits.Prev(*f, t >= 3 or bool(cam.area0))


def _emitter_hit(scene, cam, t, idx, tri, light, p, n, heuristic, scope, vertex=None):
    """s = 0 for paths idx whose camera vertex t-1 is a point p (normal n; at infinity n is
    the direction towards the light) of the emitters on scene triangles tri or analytic
    lights `light` (either None: none), by one kernel (core.emitter_hits.emitter_hits).
    vertex = (wprev, d2prev, beta, pdf_fwd) of that point: the stored vertex's
    (_stored_vertex, the default), or a crossed light's, which is not stored (the
    prefix 0..t-2 is the stored subpath either way)."""
    m = len(idx)
    if not m:
        return None
    w, d2, beta, fwd = _stored_vertex(cam, t, idx) if vertex is None else vertex
    f64 = lambda a: np.ascontiguousarray(a, np.float64)
    hit = emitter_hits.Hit(_ids(tri, m), _ids(light, m), emitter_hits.batch(p), emitter_hits.batch(n),
                           emitter_hits.batch(w), f64(d2), emitter_hits.batch(beta), f64(fwd))
    weighted = scope == "bpt" or (scope == "pt" and t >= 3)    # PT has no t = 1 to compete with
    bpt = scope == "bpt"
    out = emitter_hits.outputs(m)
    idx = np.ascontiguousarray(idx, np.intp)
    mz = _mis_slots(cam, t - 1) if bpt else _pt_slots(cam, t - 1)
    kept, dropped = emitter_hits.emitter_hits(hit, _prev_vertex(cam, t, idx, weighted), idx, scene.emitters.table,
                                              kernels.HEURISTIC_CODE[heuristic], weighted, bpt, t >= 3,
                                              t == 2 and bool(scene.camera.inf), mz, out)
    if kept == 0 and dropped == 0:
        return None
    sample = idx[out.i[:kept]]
    return Contribution(sample, cam.pixel[sample], out.value[:kept], out.weight[:kept], dropped)


def _delta_light(rec):
    """Lights whose vertex 0 cannot be joined straight to the camera (nor hit the lens):
    delta positions and delta directions, invisible to the camera as in Cycles."""
    return rec.is_point | rec.delta_dir


def connect(scene, cam, light, s: int, t: int, heuristic: str, scope: str, rng):
    """s >= 1, t >= 1: join light vertex s-1 (or a fresh emitter point when s = 1, t > 1)
    to camera vertex t-1 (a fresh sensor point when t = 1) with a shadow ray."""
    N = cam.N
    # escaped vertices (directions) and emitter vertices of hand-built subpaths are not
    # joined; elsewhere a connection uses the non-delta part of the endpoint's material,
    # whatever lobe the walk sampled there to continue (mixtures have both)
    if t >= 2 and s == 1:
        idx = _joinable(scene, cam, t - 1)[1]
    elif s >= 2 and t == 1:
        idx = _joinable(scene, light, s - 1)[1]
    else:
        if s >= 2 and t >= 2 and scope == "bpt":
            c = _fused_join(scene, cam, light, s, t, heuristic)
            if c is not False:
                return c
        sel = np.ones(N, bool)
        if t >= 2:
            sel &= _joinable(scene, cam, t - 1)[0]
        if s >= 2:
            sel &= _joinable(scene, light, s - 1)[0]
        elif t == 1:
            # one edge from a light to the camera: not for delta lights, nor lights hidden from it
            sel &= ~_delta_light(light.light) & light.light.camera_visible
            if scene.camera.inf:                  # a direction meets the ortho camera's: never
                sel &= ~light.light.inf
        idx = np.nonzero(sel)[0]
    if not len(idx):
        return None
    rec = None
    if s == 1:
        if t == 1:
            c = _fused_emitter_splat(scene, light, idx, heuristic, scope != "lt", rng)
            if c is not False:
                return c
            rec = take(light.light, idx)
        else:
            u = uniform(rng, len(idx), 3, sampling.camera_nee(t - 1), sampling.PICK_POINT, idx)
            if scope != "lt":
                c = _fused_nee(scene, cam, t, idx, u, heuristic, scope)
                if c is not False:
                    return c
            rec = scene.emitters.sample_direct(vertex_rows(cam, "p", t - 1, idx), u, vertex_rows(cam, "ns", t - 1, idx))
    return join(scene, cam, light, s, t, idx, rec, heuristic, scope, rng)


def _joinable(scene, sub, j):
    """(mask, indices) of the paths whose vertex j exists, has a non-delta part and is a
    surface point (not a direction, nor a hand-built sphere-light vertex); the indices are
    the walk's own array for slot j when they are all of its paths (vertex_rows then reads its rows as they are). Kept per subpath."""
    memo = sub.__dict__.setdefault("_joinable", {})
    if j not in memo:
        if hasattr(scene, "mat_delta"):       # the two lines below, in one pass
            mask, idx = np.empty(sub.N, bool), np.empty(sub.N, np.intp)
            idx = idx[:kernels.joinable(sub.length, sub.mat[j], sub.light_id[j], scene.mat_delta, j, mask, idx)]
        else:
            mask = (sub.length > j) & scene.connectable(sub.mat[j]) & (sub.light_id[j] == -1)
            idx = np.flatnonzero(mask)
        live = sub.live.get(j)
        if live is not None and len(live[0]) == len(idx) and np.array_equal(live[0], idx):
            idx = live[0]
        memo[j] = (mask, idx)
    return memo[j]


_EDGE_ROWS = ("idx", "pixel", "d2", "c_y", "cg_y", "cg_z", "pdf_y_to_z", "pdf_y_to_l", "pdf_z_to_y", "pdf_z_to_c")
_EDGE_VECTORS = ("w_zy", "w_yz")


class _Edge:
    """The new edge of technique (s, t) for paths idx, filled step by step by join: its
    light end y and camera end z (points, normals, whether y is at infinity), the unit
    direction w_zy and squared length d2 (1 towards infinity), and per end the factor
    the estimate takes there, the densities MIS needs and the cosines it converts them
    with."""

    def __init__(self, s, t, idx):
        self.s, self.t, self.idx = s, t, idx
        self.inf_y, self.any_inf, self.conn, self.rec = None, False, None, None

    def take(self, kk):
        """Keep rows kk of the edge's per-path fields."""
        for name in _EDGE_ROWS:
            a = getattr(self, name, None)
            if a is not None:
                setattr(self, name, a[kk])
        for name in _EDGE_VECTORS:
            a = getattr(self, name, None)
            if a is not None:
                setattr(self, name, rows(a, kk))
        if self.rec is not None:
            self.rec = take(self.rec, kk)
        if self.conn is not None:
            self.conn = {k: v[kk] for k, v in self.conn.items() if k in ("pdf_dir", "cos", "pdf_pos")}


def join(scene, cam, light, s: int, t: int, idx, rec, heuristic: str, scope: str, rng=None, lens_z=None):
    """Evaluate technique (s, t) for paths `idx` whose endpoints are connectable; for s = 1
    `rec` is the emitter point (a next-event sample, or light vertex 0 when t = 1). For
    t = 1 the sensor point is sampled (thin lens) unless `lens_z` gives it."""
    if s >= 2 and t == 1 and lens_z is None:
        c = _fused_splat(scene, light, s, idx, heuristic, scope != "lt", rng)
        if c is not False:
            return c
    e = _Edge(s, t, idx)
    e.rec = rec
    # shading normals are the geometric ones on both subpaths (no smooth meshes)
    flat = cam.flat_normals and (light is None or light.flat_normals)
    _light_point(e, light, flat)
    if t == 1:
        _sensor_point(e, scene.camera, rng, lens_z)
    else:
        _camera_point(e, cam, flat)
    rgb_z = _camera_end(e, scene, cam)
    rgb_y = _light_end(e, scene, light)
    rgb = rgb_y if rgb_z is None else rgb_z * rgb_y
    value = scale(rgb, (e.fac_z * e.fac_y / e.d2).astype(np.float32))
    keep = (max3(value) > 0) & (e.pixel >= 0)
    _shadow_test(e, scene, cam, light, keep)
    if not keep.any():
        return None
    kk = np.flatnonzero(keep)
    if len(kk) < len(idx):
        e.take(kk)
        value = rows(value, kk)
    if scope == "lt":
        return Contribution(e.idx, e.pixel, value, np.ones(len(e.idx)))
    return Contribution(e.idx, e.pixel, value, _join_weight(e, scene, cam, light, heuristic, scope))


def _light_point(e, light, flat):
    """y, its normals and whether it is a direction at infinity."""
    if e.s == 1:
        e.y, e.ng_y = e.rec.p, e.rec.n
        e.inf_y = e.rec.inf
        e.any_inf = bool(e.inf_y.any())
    else:
        j = e.s - 1
        e.y, e.ng_y = vertex_rows(light, "p", j, e.idx), vertex_rows(light, "ng", j, e.idx)
        e.ns_y = e.ng_y if flat else vertex_rows(light, "ns", j, e.idx)


def _sensor_point(e, camera, rng, lens_z):
    """t = 1: the sensor point z joined to y (camera.connect), the edge and the sensor's
    importance; a y at infinity is aimed at along its direction."""
    target = e.y
    if e.any_inf:    # a direction: aim at a far point along it, then make it exact
        target = where3(e.inf_y, camera.position + e.rec.n.astype(np.float64) * 1e6, e.y)
    conn = camera.connect(target, rng if rng is not None else np.random.default_rng(0), e.idx,
                          sampling.light_lens(e.s - 1))
    if lens_z is not None:
        conn = _camera_at(camera, target, lens_z)
    e.z, e.w_zy, e.d2 = conn["z"], conn["w"], conn["d2"]
    if e.any_inf:
        e.w_zy = where3(e.inf_y, e.rec.n, e.w_zy)
        e.d2 = np.where(e.inf_y, 1.0, e.d2)
        we, pixel, cos_cam = camera.importance_at(e.z, e.w_zy)
        conn["we"] = np.where(e.inf_y, we, conn["we"])
        conn["pixel"] = np.where(e.inf_y, pixel, conn["pixel"])
        conn["cos"] = np.where(e.inf_y, cos_cam, conn["cos"])
        conn["pdf_dir"] = np.where(e.inf_y, camera.pdf_dir_at(e.z, e.w_zy), conn["pdf_dir"])
    e.conn = conn


def _camera_point(e, cam, flat):
    """t >= 2: camera vertex z and the edge towards y (towards infinity: y's direction,
    with no distance in G)."""
    j = e.t - 1
    e.z, e.ng_z = vertex_rows(cam, "p", j, e.idx), vertex_rows(cam, "ng", j, e.idx)
    e.ns_z = e.ng_z if flat else vertex_rows(cam, "ns", j, e.idx)
    e.w_zy, e.d2 = _unit(e.z, e.y)
    if e.any_inf:
        e.w_zy = where3(e.inf_y, e.rec.n, e.w_zy)
        e.d2 = np.where(e.inf_y, 1.0, e.d2)


def _camera_end(e, scene, cam):
    """The camera end's factor: the importance at the sensor point (t = 1, returns None),
    or the BSDF at z in radiance mode times the throughput there (returned) and |cos|;
    with the densities of sampling y from z and z's predecessor from z."""
    if e.t == 1:
        conn = e.conn
        e.pixel = conn["pixel"]
        e.fac_z = conn["we"] * np.maximum(conn["cos"], 0) / conn["pdf_pos"]
        return None
    j = e.t - 1
    e.pixel = cam.pixel[e.idx]
    e.cg_z = dot(e.w_zy, e.ng_z)      # with ng: ray offsets and MIS
    mz = vertex_bsdf(scene, cam, j, e.idx)
    f_z, e.pdf_z_to_y, e.pdf_z_to_c = bsdfs.eval_pdf(mz, vertex_rows(cam, "wprev", j, e.idx), e.w_zy, e.ns_z, e.ng_z,
                                                     bsdfs.RADIANCE)
    e.fac_z = np.abs(dot(e.w_zy, e.ns_z))
    return vertex_rows(cam, "beta", j, e.idx) * f_z


def _light_end(e, scene, light):
    """The light end's factor: the emitted radiance over the density that picked y
    (s = 1), or the BSDF at y in importance mode times the throughput there with Veach's
    adjoint factor (s >= 2); with the densities of sampling z from y and y's
    predecessor from y."""
    e.w_yz = -e.w_zy
    if e.s == 1:
        rec = e.rec
        pick = rec.pdf_nee if e.t >= 2 else rec.pdf_origin     # how y was chosen
        ok = pick > 0
        e.fac_y = ok / np.where(ok, pick, 1)
        e.c_y = dot(rec.n, e.w_yz)         # the cosine at y, for MIS too
        return emitted_cos(rec, e.w_yz, e.c_y)
    j = e.s - 1
    e.cg_y = dot(e.w_zy, e.ng_y)
    w_yl = vertex_rows(light, "wprev", j, e.idx)
    my = vertex_bsdf(scene, light, j, e.idx)
    f_y, e.pdf_y_to_z, e.pdf_y_to_l = bsdfs.eval_pdf(my, w_yl, e.w_yz, e.ns_y, e.ng_y, bsdfs.IMPORTANCE)
    den = np.abs(dot(w_yl, e.ng_y))
    corr = np.abs(dot(w_yl, e.ns_y)) * np.abs(e.cg_y) / np.where(den > 0, den, 1)
    e.fac_y = corr * (den > 0)
    return vertex_rows(light, "beta", j, e.idx) * f_y


def _shadow_test(e, scene, cam, light, keep):
    """Clear `keep` where the shadow ray from z to y is blocked; both ends are nudged off
    their surfaces (the sensor needs none), y towards the side w_yz leaves it from."""
    k = np.flatnonzero(keep)
    if not len(k):
        return
    sub = (lambda a: a) if len(k) == len(e.idx) else (lambda a: rows(a, k))
    sub1 = (lambda a: a) if len(k) == len(e.idx) else (lambda a: a[k])
    bound = scene.tri_bound
    reach = None
    if e.t == 1:
        o, reach = scene.camera.clip_rays(sub(e.z), sub(e.w_zy))
    else:
        o = spawn(sub(e.z), sub(e.ng_z), sub1(e.cg_z) >= 0, bound[at(cam.tri, e.t - 1, e.idx[k])])
    if e.s >= 2:
        tgt = spawn(sub(e.y), sub(e.ng_y), sub1(e.cg_y) <= 0, bound[at(light.tri, e.s - 1, e.idx[k])])
    else:
        tri = sub1(e.rec.tri)        # -1: not on a triangle (no triangle's bound)
        tgt = spawn(sub(e.y), sub(e.ng_y), sub1(e.c_y) >= 0, np.where(tri >= 0, bound[tri], np.float32(0)))
    dirs, dist = shadow_segment(o, tgt)
    if e.any_inf:          # towards infinity: as far as the sensor sees (clip end), FAR at most
        fin = ~e.inf_y[k]
        dirs = where3(fin, dirs, rows(e.w_zy, k))
        dist = np.where(fin, dist, FAR if reach is None else np.minimum(reach, FAR)).astype(np.float32)
    vis = scene.accel.visible(o, dirs, dist)        # lights block nothing
    if not vis.all():
        keep[k[~vis]] = False


def _join_weight(e, scene, cam, light, heuristic, scope):
    """The MIS weight 1 / (1 + SC + SL) from the densities with which the other side
    would generate each endpoint (area measure) and the subpaths' running sums."""
    idx, d2, s, t = e.idx, e.d2, e.s, e.t
    corr_z = 1.0
    if s == 1:
        rec = e.rec
        pdf_y_to_z = pdf_dir(rec, e.w_yz, e.c_y)
        cos_y = cos_at(rec, e.w_zy, e.c_y)
        pdf_fwd_y = rec.pdf_nee if t >= 2 else rec.pdf_origin
        hittable_y = ~_delta_light(rec)
        if t >= 2:       # the rival s = 2 starts the light path by area, not by the cone
            corr_z = np.divide(rec.pdf_origin, rec.pdf_nee, out=np.zeros(len(idx)), where=rec.pdf_nee > 0)
    else:
        pdf_y_to_z = e.pdf_y_to_z
        cos_y = np.abs(e.cg_y).astype(np.float64)
        pdf_fwd_y = at(light.pdf_fwd, s - 1, idx)
        hittable_y = None
    if t == 1:
        pdf_z_to_y = e.conn["pdf_dir"]
        cos_z = np.abs(e.conn["cos"]).astype(np.float64) if scene.camera.area0 else np.ones(len(idx))
        pdf_fwd_z = e.conn["pdf_pos"]
    else:
        pdf_z_to_y = e.pdf_z_to_y
        cos_z = np.abs(e.cg_z).astype(np.float64)
        pdf_fwd_z = at(cam.pdf_fwd, t - 1, idx)
    m_z = mis_power(pdf_y_to_z * cos_z / d2 / pdf_fwd_z * corr_z, heuristic)
    m_y = mis_power(pdf_z_to_y * cos_y / d2 / pdf_fwd_y, heuristic)
    sc = 0.0
    if scope == "bpt":                     # path tracing's s = 1 has no camera-side rival
        m_zp = None
        if t >= 2:
            rev_c = e.pdf_z_to_c * _g_rev(cam, t - 1, idx)
            m_zp = mis_power(rev_c / at(cam.pdf_fwd, t - 2, idx), heuristic)
        sc = _camera_sum(cam, idx, t, m_z, m_zp)
    m_yp = None
    if s >= 2:
        rev_l = e.pdf_y_to_l * _g_rev(light, s - 1, idx)
        m_yp = mis_power(rev_l / at(light.pdf_fwd, s - 2, idx), heuristic)
    sl = _light_sum(light, idx, s, m_y, m_yp, hittable_y, scope)
    return 1.0 / (1.0 + sc + sl)


def _vertex(scene, sub, j, pos):
    """Vertex slot j as the connection kernels read it (core.connections.Vertex), with
    the rows of the listed paths at `pos`; None when the walk's rows are not all kept there
    (hand-built subpaths, fields read since)."""
    live = sub.live.get(j)
    if live is None:
        return None
    f = live[1]
    if not all(k in f for k in ("p", "ng", "ns", "wprev", "beta", "color")):
        return None
    return connections.Vertex(f["p"], f["ng"], f["ns"], f["wprev"], f["beta"], f["color"], pos, sub.mat[j], sub.tri[j])


def _listed_vertex(scene, sub, j, idx):
    """_vertex for paths idx, or None when some of them have no row in slot j."""
    pos = _live_pos(sub, j, idx) if j in sub.live else None
    if pos is None:
        return None
    return _vertex(scene, sub, j, np.arange(len(idx)) if isinstance(pos, str) else pos)


def _zeros(sub):
    """An (N,) float64 zero row, made once per subpath: a kernel's stand-in for a slot a
    technique does not read."""
    z = sub.__dict__.get("_zero_row")
    if z is None:
        z = sub.__dict__["_zero_row"] = np.zeros(sub.N)
    return z


def _mis_slots(sub, j):
    """core.connections.Mis of vertex slot j."""
    zeros = _zeros(sub)
    return connections.Mis(sub.pdf_fwd[j], sub.pdf_fwd[j - 1], sub.g_rev[j], sub.delta[j - 1], sub.v[j - 1],
                           sub.S[j - 2] if j >= 2 else zeros, j >= 2)


def _pt_slots(sub, j):
    """The Mis path tracing reads (pdf_fwd at j; the rest: stand-ins of the same types,
    one compilation for both integrators)."""
    zeros, flags = _zeros(sub), sub.delta[j - 1]
    return connections.Mis(sub.pdf_fwd[j], zeros, zeros, flags, flags, zeros, False)


def _fused_visible(scene, cam, idx, m, out, own_pixels=False):
    """The Contribution of the m rows a connection kernel kept whose shadow ray is clear
    and whose value and weight are finite (own_pixels: the kernel's pixels, else the camera
    paths'), compacted by core.kernels.clear_rows; `dropped` counts the non-finite ones."""
    if m == 0:
        return None
    # the first m rows of each output (views: Embree reads strided batches)
    clear = scene.accel.occlusion(out.ray_o[:m], out.ray_d[:m], out.ray_t[:m])
    sample, px, val, wt = np.empty(m, np.intp), np.empty(m, np.int64), vectors(m), np.empty(m, np.float32)
    none = np.empty(0, np.int64)
    n, dropped = kernels.clear_rows(clear, out.i, out.value, out.weight, idx, none if own_pixels else cam.pixel,
                                    out.px[:m] if own_pixels else none, sample, px, val, wt)
    if n == 0 and dropped == 0:
        return None
    return Contribution(sample[:n], px[:n], val[:n], wt[:n], dropped)


def _sensor_uniforms(scene, idx, rng, s):
    """The uniforms of the sensor points of connections t = 1 from light vertex s - 1 of
    paths idx, drawn as the sensor's connect draws them (a thin lens: two per point;
    others: none, an empty array)."""
    camera = scene.camera
    u = camera.connect_uniforms(rng if rng is not None else np.random.default_rng(0), len(idx), idx,
                                sampling.light_lens(s - 1))
    return np.zeros((0, 2), np.float32) if u is None else u


def _fused_splat(scene, light, s, idx, heuristic, weighted, rng):
    """join for s >= 2, t = 1 (a light vertex to the sensor), by one kernel
    (core.connections.splat); False when the kernel cannot read the light vertices."""
    if weighted and light.g_rev is None:
        return False
    y = _listed_vertex(scene, light, s - 1, idx)
    if y is None:
        return False
    slots = _mis_slots(light, s - 1) if weighted else _pt_slots(light, s - 1)
    out = connections.outputs(len(idx))
    m = connections.splat(y, idx, scene.camera.table, _sensor_uniforms(scene, idx, rng, s), scene.table.compiled(),
                          kernels.HEURISTIC_CODE[heuristic], weighted, scene.tri_bound, slots, out)
    return _fused_visible(scene, light, idx, m, out, own_pixels=True)


def _light_zero(rec):
    """A light subpath's vertex 0 records as core.connections.Light0 (broadcast fields
    made whole: one compiled signature)."""
    a = np.ascontiguousarray
    return connections.Light0(rec.p, rec.n, rec.L, a(rec.two_sided), a(rec.pdf_origin, np.float64), a(rec.kind),
                              a(rec.light, np.int64), a(rec.inf), a(rec.tri, np.int64))


def _fused_emitter_splat(scene, light, idx, heuristic, weighted, rng):
    """connect for s = t = 1: light vertex 0 of paths idx (no delta light, none hidden
    from the camera) to the sensor, by one kernel (core.connections.emitter_splat:
    join's formulas for them)."""
    n = len(idx)
    out = connections.outputs(n)
    m = connections.emitter_splat(_light_zero(light.light), np.asarray(idx, np.intp), _sensor_uniforms(scene, idx, rng, 1),
                                  scene.camera.table, scene.emitters.table, kernels.HEURISTIC_CODE[heuristic], weighted,
                                  scene.tri_bound, out)
    return _fused_visible(scene, light, idx, m, out, own_pixels=True)


def _fused_nee(scene, cam, t, idx, u, heuristic, scope):
    """Next-event estimation (s = 1, t >= 2), the emitter point included (u: its
    uniforms), by one kernel (core.connections.nee: Emitters.sample_direct and join's
    formulas); False when the kernel cannot read the camera vertices."""
    bpt = scope == "bpt"
    if bpt and cam.g_rev is None:
        return False
    z = _listed_vertex(scene, cam, t - 1, idx)
    if z is None:
        return False
    slots = _mis_slots(cam, t - 1) if bpt else _pt_slots(cam, t - 1)
    out = connections.outputs(len(idx))
    m = connections.nee(z, idx, u, scene.emitters.table, cam.pixel, scene.table.compiled(),
                        kernels.HEURISTIC_CODE[heuristic], bpt, scene.tri_bound, slots, out)
    return _fused_visible(scene, cam, idx, m, out)


def _fused_join(scene, cam, light, s, t, heuristic):
    """connect for s, t >= 2: the paths whose two vertices can be joined, and the
    technique evaluated by one kernel (core.connections.join); False when the kernel
    cannot read the vertices (the general code then runs)."""
    if cam.g_rev is None or light.g_rev is None or (t - 1) not in cam.live or (s - 1) not in light.live:
        return False
    (zmask, zidx), (ymask, yidx) = _joinable(scene, cam, t - 1), _joinable(scene, light, s - 1)
    first, other = (zidx, ymask) if len(zidx) <= len(yidx) else (yidx, zmask)    # the shorter list
    n = len(first)
    idx, zpos, ypos = np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n, np.intp)
    n = kernels.pair_rows(first, other, live_inverse(cam, t - 1), live_inverse(light, s - 1), idx, zpos, ypos)
    if n <= 0:
        return None if n == 0 else False
    idx = idx[:n]
    z, y = _vertex(scene, cam, t - 1, zpos[:n]), _vertex(scene, light, s - 1, ypos[:n])
    if z is None or y is None:
        return False
    out = connections.outputs(n)
    m = connections.join(z, y, idx, cam.pixel, scene.table.compiled(), kernels.HEURISTIC_CODE[heuristic],
                         scene.tri_bound, _mis_slots(cam, t - 1), _mis_slots(light, s - 1), out)
    return _fused_visible(scene, cam, idx, m, out)


def _g_rev(sub, j, idx):
    """|cos| at vertex j-1 towards vertex j over their squared distance: turns a solid-angle
    density at j into an area density at j-1 (cached by finish, else computed)."""
    if sub.g_rev is not None:
        return at(sub.g_rev, j, idx)
    return vertex_cos(sub, j - 1, idx, vertex_rows(sub, "wprev", j, idx)) / at(sub.d2prev, j, idx)


def _camera_at(camera, y, z):
    """camera.connect with a given sensor point z (thin lens; tests rebuild paths)."""
    w = (y - z).astype(np.float32)
    d2 = dot(w, w).astype(np.float64)
    w = w / np.sqrt(np.maximum(d2, 1e-30)).astype(np.float32)[:, None]
    we, pixel, cos = camera.importance_at(z, w)
    return dict(z=z, w=w, d2=d2, dist=np.sqrt(d2), we=we, cos=cos, pixel=pixel,
                pdf_pos=np.full(len(y), 1 / camera.lens_area), pdf_dir=camera.pdf_dir_at(z, w))


def hit_lens(scene, light, j_max: int, heuristic: str):
    """t = 0: light paths crossing the thin lens (recorded by the walk at slot j: the light
    vertices 0..j-1 and the lens point z make technique (j + 1, 0), path length j), by one
    kernel per slot (core.lens_hits). Returns [(s, Contribution)]."""
    if light.g_rev is None:
        raise ValueError("hit_lens reads the light subpath's MIS sums: run paths.finish on it first")
    out = []
    y0 = seen0 = None
    for j, idx, z, beta, pdf_d, d in light.lens_hits:
        if j > j_max:
            continue
        if y0 is None:      # light vertex 0, and whether the camera may see it (t = 0 with j = 1)
            y0, seen0 = _light_zero(light.light), ~_delta_light(light.light) & light.light.camera_visible
        idx = np.asarray(idx, np.intp)
        if j == 1:
            y, my = _no_vertex(light), _pt_slots(light, 1)      # stand-ins: the kernel reads y0
        else:
            y, my = _lens_vertex(light, j - 1, idx), _mis_slots(light, j - 1)
        cross = lens_hits.Crossings(idx, _c_rows(z), _c_rows(beta), np.asarray(pdf_d, np.float64), _c_rows(d))
        end = lens_hits.LightEnd(j, light.delta[j - 1], light.v[j - 1], seen0)
        res = lens_hits.outputs(len(idx))
        m, dropped = lens_hits.lens_hits(cross, y, y0, my, end, scene.camera.table, scene.emitters.table,
                                         scene.table.compiled(), kernels.HEURISTIC_CODE[heuristic], res)
        if m or dropped:
            value = np.asfortranarray(res.value[:m])     # the films' layout, as the other techniques'
            out.append((j + 1, Contribution(res.sample[:m], res.px[:m], value, res.weight[:m], dropped)))
    return out


def _lens_vertex(sub, j, idx):
    """Vertex slot j of the crossing paths idx as core.lens_hits reads it: their rows
    gathered (crossings are few) in C order, so that the kernel has one compiled signature
    whatever their count (numba types a one-row batch as C-ordered)."""
    f = [_c_rows(vertex_rows(sub, name, j, idx)) for name in ("p", "ng", "ns", "wprev", "beta", "color")]
    return connections.Vertex(*f, np.arange(len(idx)), sub.mat[j], sub.tri[j])


def _c_rows(a):
    """(n, 3) float32 rows in C order (see _lens_vertex)."""
    return np.ascontiguousarray(a, np.float32)


def _no_vertex(sub):
    """A Vertex of _lens_vertex's types that the kernel does not read (t = 0 from light
    vertex 0)."""
    z = np.zeros((0, 3), np.float32)
    return connections.Vertex(z, z, z, z, z, z, np.zeros(0, np.intp), sub.mat[0], sub.tri[0])
