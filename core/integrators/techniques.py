"""The sampling techniques (s, t) of the lecture and their MIS weights.

A technique joins the first s vertices of a light subpath with the first t vertices of a
camera subpath into a path of k = s + t - 1 edges:
    s = 0        the camera subpath hits an emitter                    (`hit_emitter`)
    s = 1, t > 1 next-event estimation: a fresh point on an emitter    (`connect`)
    t = 1        the light subpath is joined to the pinhole and splatted (`connect`)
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

from .. import bsdfs, kernels
from ..emitters import cos_at, emitted_cos, is_plain, light_tree, pdf_dir, radiance, take
from ..geometry import dot, max3, rows, scale, shadow_segment, spawn, vectors, where3
from ..sampling import uniform
from ..sensors.pinhole import Pinhole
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
    parts = [c for c in parts if c is not None and len(c.sample)]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    return Contribution(*(np.concatenate([getattr(c, f) for c in parts]) for f in ("sample", "pixel", "value", "weight")))


def hit_emitter(scene, cam, t: int, heuristic: str, scope: str):
    """s = 0: camera vertex t-1 lies on an emitter (an emissive triangle; a sphere light in
    hand-built subpaths; at infinity the environment or a sun with a non-zero angle), or
    the ray to it crossed a light (`cam.crossings`: lights block nothing)."""
    em = scene.emitters
    hits = cam.__dict__.get("emissive", {}).get(t - 1)
    if hits is not None and not len(em.spheres) and not em.escape_lights:
        # the walk noted which vertices landed on emissive triangles; the light shapes it
        # crossed are its crossings (nothing else emits)
        parts = _crossed(scene, cam, t, heuristic, scope)
        if len(hits):
            rec = em.at_hit(at(cam.tri, t - 1, hits), vertex_rows(cam, "p", t - 1, hits), vertex_rows(cam, "ng", t - 1, hits))
            parts.insert(0, _emitter_hit(scene, cam, t, hits, rec, heuristic, scope))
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
            rec = em.at_hit(tri[i], vertex_rows(cam, "p", t - 1, idx[i]), vertex_rows(cam, "ng", t - 1, idx[i]))
            parts.append(_emitter_hit(scene, cam, t, idx[i], rec, heuristic, scope))
    i = np.nonzero(lid >= 0)[0]
    if len(i):
        rec = em.at_light_hit(lid[i].astype(np.int64), vertex_rows(cam, "p", t - 1, idx[i]),
                              vertex_rows(cam, "ng", t - 1, idx[i]))
        parts.append(_emitter_hit(scene, cam, t, idx[i], rec, heuristic, scope))
    i = np.nonzero(lid == ESCAPED)[0]
    if len(i):
        for li in em.escape_lights:      # each light at infinity is its own emitter
            if t == 2 and not em.camera_visible[li]:
                continue                 # the sky or sun straight from the camera: hidden
            rec = em.at_escape(li, vertex_rows(cam, "p", t - 1, idx[i]))
            parts.append(_emitter_hit(scene, cam, t, idx[i], rec, heuristic, scope))
    return _concat(parts + _crossed(scene, cam, t, heuristic, scope))


def _crossed(scene, cam, t, heuristic, scope):
    """s = 0 parts of the lights crossed on the way to camera vertex t-1."""
    em = scene.emitters
    parts = []
    for c in cam.crossings:
        if c.slot != t - 1:
            continue
        rec = em.at_hit(c.tri, c.p, c.n) if c.tri is not None else em.at_light_hit(c.light, c.p, c.n)
        parts.append(_emitter_hit(scene, cam, t, c.idx, rec, heuristic, scope,
                                  vertex=(c.wprev, c.d2prev, c.beta, c.pdf_fwd)))
    return parts


def _emitter_hit(scene, cam, t, idx, rec, heuristic, scope, vertex=None):
    """s = 0 with emitter point `rec` as camera vertex t-1: the stored vertex, or `vertex`
    = (wprev, d2prev, beta, pdf_fwd) of a light crossed on the way to it (the prefix
    0..t-2 is the stored subpath either way)."""
    if vertex is None:
        w_zc, d2c = vertex_rows(cam, "wprev", t - 1, idx), None
        beta, fwd = vertex_rows(cam, "beta", t - 1, idx), at(cam.pdf_fwd, t - 1, idx)
    else:
        w_zc, d2c, beta, fwd = vertex
    value = beta * radiance(rec, w_zc)
    keep = max3(value) > 0
    if not keep.any():
        return None
    if not keep.all():
        keep = np.flatnonzero(keep)
        idx, value, w_zc, fwd = idx[keep], rows(value, keep), rows(w_zc, keep), fwd[keep]
        d2c = None if d2c is None else d2c[keep]
        rec = take(rec, keep)
    if scope == "lt" or (scope == "pt" and t == 2):   # PT has no t = 1 to compete with
        w = np.ones(len(idx))
    else:
        # the rival s = 1 picks this point by next-event estimation from vertex t-2 (t >= 3)
        # or, for t = 2, as a light path's origin joined to the camera
        if t >= 3:
            pick = scene.emitters.nee_density(rec, vertex_rows(cam, "p", t - 2, idx), vertex_rows(cam, "ns", t - 2, idx))
        else:
            pick = rec.pdf_origin
        m_z = mis_power(np.divide(pick, fwd), heuristic)
        if t == 2 and scene.camera.inf:       # a direction joined to the ortho camera: never
            m_z = m_z * ~rec.inf
        m_zp = None
        if scope != "pt":
            # a crossed light is not stored: its edge's geometry factor comes from `vertex`
            g = _g_rev(cam, t - 1, idx) if d2c is None else vertex_cos(cam, t - 2, idx, w_zc) / d2c
            rev_c = pdf_dir(rec, w_zc) * g
            rev_c = rev_c * np.divide(rec.pdf_origin, pick, out=np.zeros(len(idx)), where=pick > 0)
            m_zp = mis_power(rev_c / at(cam.pdf_fwd, t - 2, idx), heuristic)
        w = 1.0 / (1.0 + _camera_sum(cam, idx, t, m_z, m_zp))
    return Contribution(idx, cam.pixel[idx], value, w)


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
        if s >= 2 and t >= 2 and scope == "bpt" and kernels.ENABLED and getattr(scene, "all_diffuse", False):
            c = _fused_lambert_join(scene, cam, light, s, t, heuristic)
            if c is not False:
                return c
        if s == 1 and t == 1 and kernels.ENABLED and type(scene.camera) is Pinhole and is_plain(light.light):
            return _fused_emitter_splat(scene, light, heuristic, scope != "lt")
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
            rec = take(light.light, idx)
        else:
            u = uniform(rng, len(idx), 3)
            if scope != "lt" and getattr(scene, "all_diffuse", False) and _nee_kernel(scene):
                c = _fused_lambert_nee(scene, cam, t, idx, u, heuristic, scope)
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
        if kernels.ENABLED and hasattr(scene, "mat_delta"):       # the two lines below, in one pass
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


def join(scene, cam, light, s: int, t: int, idx, rec, heuristic: str, scope: str, rng=None, lens_z=None):
    """Evaluate technique (s, t) for paths `idx` whose endpoints are connectable; for s = 1
    `rec` is the emitter point (a next-event sample, or light vertex 0 when t = 1). For
    t = 1 the sensor point is sampled (thin lens) unless `lens_z` gives it."""
    camera = scene.camera
    mis = scope != "lt"
    n = len(idx)
    diffuse = getattr(scene, "all_diffuse", False)
    # shading normals are the geometric ones on both subpaths (no smooth meshes): the
    # cosines with ns are those with ng
    flat = cam.flat_normals and (light is None or light.flat_normals)
    if diffuse and s >= 2 and t == 1 and type(camera) is Pinhole and kernels.ENABLED:
        c = _fused_lambert_splat(scene, light, s, idx, heuristic, mis)
        if c is not False:
            return c
    # light end y, camera end z, and the new edge between them
    if s == 1:
        y, ng_y = rec.p, rec.n
        inf_y = rec.inf
    else:
        y, ng_y = vertex_rows(light, "p", s - 1, idx), vertex_rows(light, "ng", s - 1, idx)
        ns_y = ng_y if flat else vertex_rows(light, "ns", s - 1, idx)
        inf_y = None
    any_inf = inf_y is not None and bool(inf_y.any())
    if t == 1:
        target = y
        if any_inf:    # a direction: aim at a far point along it, then make it exact
            target = where3(inf_y, camera.position + rec.n.astype(np.float64) * 1e6, y)
        conn = camera.connect(target, rng if rng is not None else np.random.default_rng(0))
        if lens_z is not None:
            conn = _camera_at(camera, target, lens_z)
        z = conn["z"]
        w_zy, d2 = conn["w"], conn["d2"]
        if any_inf:
            w_zy = where3(inf_y, rec.n, w_zy)
            d2 = np.where(inf_y, 1.0, d2)
            we, pixel, cos_cam = camera.importance_at(z, w_zy)
            conn["we"] = np.where(inf_y, we, conn["we"])
            conn["pixel"] = np.where(inf_y, pixel, conn["pixel"])
            conn["cos"] = np.where(inf_y, cos_cam, conn["cos"])
            conn["pdf_dir"] = np.where(inf_y, camera.pdf_dir_at(z, w_zy), conn["pdf_dir"])
    else:
        z, ng_z = vertex_rows(cam, "p", t - 1, idx), vertex_rows(cam, "ng", t - 1, idx)
        ns_z = ng_z if flat else vertex_rows(cam, "ns", t - 1, idx)
        w_zy, d2 = _unit(z, y)
        if any_inf:    # a light at infinity: the edge is its direction, G has no distance
            w_zy = where3(inf_y, rec.n, w_zy)
            d2 = np.where(inf_y, 1.0, d2)
    w_yz = -w_zy if s == 1 or not diffuse else None
    # cosines with the geometric normals: ray offsets, Veach's adjoint factor and MIS
    cg_z = dot(w_zy, ng_z) if t >= 2 else None
    cg_y = dot(w_zy, ng_y) if s >= 2 else None

    # camera end: importance at the sensor point, or the BSDF (radiance mode) at z
    if t == 1:
        pixel = conn["pixel"]
        fac_z = conn["we"] * np.maximum(conn["cos"], 0) / conn["pdf_pos"]     # (n,) scalar factor
        cam_beta = None
    elif diffuse:      # Lambert inline, with the cosines the walk kept at z
        pixel = cam.pixel[idx]
        side, cos_g, cos_s, ok = _lambert(_cosines(cam, t - 1, idx, flat), cg_z, cg_z if flat else dot(w_zy, ns_z))
        pdf_z_to_y, pdf_z_to_c = _cos_pdf(cos_s), _cos_pdf(cos_g)
        fac_z = np.abs(cos_s) * (INV_PI * ok)
        cam_beta = _beta_color(cam, t - 1, idx)
    else:
        pixel = cam.pixel[idx]
        w_zc = vertex_rows(cam, "wprev", t - 1, idx)
        mz = vertex_bsdf(scene, cam, t - 1, idx)
        f_z, pdf_z_to_y, pdf_z_to_c = bsdfs.eval_pdf(mz, w_zc, w_zy, ns_z, ng_z, bsdfs.RADIANCE)
        fac_z = np.abs(dot(w_zy, ns_z))
        cam_beta = vertex_rows(cam, "beta", t - 1, idx) * f_z
    # light end: emitted radiance, or the BSDF (importance mode) with Veach's adjoint factor
    if s == 1:
        pick = rec.pdf_nee if t >= 2 else rec.pdf_origin     # how y was chosen
        ok = pick > 0
        fac_y = ok / np.where(ok, pick, 1)
        c_y = dot(rec.n, w_yz)         # the cosine at y, for MIS too
        light_rgb = emitted_cos(rec, w_yz, c_y)
    elif diffuse:      # Lambert inline (symmetric), wg = w_yl, ws = w_yz = -w_zy
        cgl, csl = _cosines(light, s - 1, idx, flat)
        side, cos_g, cos_s, ok = _lambert((cgl, csl), -cg_y, -cg_y if flat else -dot(w_zy, ns_y))
        pdf_y_to_z, pdf_y_to_l = _cos_pdf(cos_s), _cos_pdf(cos_g)
        den = np.abs(cgl)
        corr = np.abs(csl) * np.abs(cg_y) / np.where(den > 0, den, 1)
        fac_y = corr * ((den > 0) & ok) * INV_PI
        light_rgb = _beta_color(light, s - 1, idx)
    else:
        w_yl = vertex_rows(light, "wprev", s - 1, idx)
        my = vertex_bsdf(scene, light, s - 1, idx)
        f_y, pdf_y_to_z, pdf_y_to_l = bsdfs.eval_pdf(my, w_yl, w_yz, ns_y, ng_y, bsdfs.IMPORTANCE)
        den = np.abs(dot(w_yl, ng_y))
        corr = np.abs(dot(w_yl, ns_y)) * np.abs(cg_y) / np.where(den > 0, den, 1)
        fac_y = corr * (den > 0)
        light_rgb = vertex_rows(light, "beta", s - 1, idx) * f_y
    rgb = light_rgb if cam_beta is None else cam_beta * light_rgb
    value = scale(rgb, (fac_z * fac_y / d2).astype(np.float32))

    keep = (max3(value) > 0) & (pixel >= 0)
    # shadow ray from z to y, both ends nudged off their surfaces (the sensor needs none)
    k = np.flatnonzero(keep)
    if len(k):
        all_k = len(k) == n
        sub = (lambda a: a) if all_k else (lambda a: rows(a, k))
        sub1 = (lambda a: a) if all_k else (lambda a: a[k])
        bound = scene.tri_bound
        o = sub(z) if t == 1 else spawn(sub(z), sub(ng_z), sub1(cg_z) >= 0, bound[at(cam.tri, t - 1, idx[k])])
        # y moves to the side w_yz = -w_zy leaves it from (c_y: their cosine, for s = 1)
        if s >= 2:
            tgt = spawn(sub(y), sub(ng_y), sub1(cg_y) <= 0, bound[at(light.tri, s - 1, idx[k])])
        else:
            tgt = spawn(sub(y), sub(ng_y), sub1(c_y) >= 0, bound[sub1(rec.tri)])
        dirs, dist = shadow_segment(o, tgt)
        if any_inf:
            fin = ~inf_y[k]
            dirs = where3(fin, dirs, rows(w_zy, k))
            dist = np.where(fin, dist, FAR).astype(np.float32)
        vis = scene.accel.visible(o, dirs, dist)        # lights block nothing
        if not vis.all():
            keep[k[~vis]] = False
    if not keep.any():
        return None
    kk = np.flatnonzero(keep)
    all_kk = len(kk) == n
    g3 = (lambda a: a) if all_kk else (lambda a: rows(a, kk))
    g1 = (lambda a: a) if all_kk else (lambda a: a[kk])
    idx, value, pixel = g1(idx), g3(value), g1(pixel)
    if not mis:
        return Contribution(idx, pixel, value, np.ones(len(idx)))

    # MIS: densities with which the other side would generate each endpoint (area measure)
    d2 = g1(d2)
    corr_z = 1.0
    if s == 1:
        rec = rec if all_kk else take(rec, kk)
        c_y = g1(c_y)
        if not is_plain(rec):          # spots and lights at infinity need the direction
            w_zy, w_yz = g3(w_zy), g3(w_yz)
        pdf_y_to_z = pdf_dir(rec, w_yz, c_y)
        cos_y = cos_at(rec, w_zy, c_y)
        pdf_fwd_y = rec.pdf_nee if t >= 2 else rec.pdf_origin
        hittable_y = ~_delta_light(rec)
        if t >= 2:       # the rival s = 2 starts the light path by area, not by the cone
            corr_z = np.divide(rec.pdf_origin, rec.pdf_nee, out=np.zeros(len(kk)), where=rec.pdf_nee > 0)
    else:
        pdf_y_to_z, pdf_y_to_l = g1(pdf_y_to_z), g1(pdf_y_to_l)
        cos_y = np.abs(g1(cg_y)).astype(np.float64)
        pdf_fwd_y = at(light.pdf_fwd, s - 1, idx)
        hittable_y = None
    if t == 1:
        pdf_z_to_y = g1(conn["pdf_dir"])
        cos_z = np.abs(g1(conn["cos"])).astype(np.float64) if camera.area0 else np.ones(len(idx))
        pdf_fwd_z = g1(conn["pdf_pos"])
    else:
        pdf_z_to_y, pdf_z_to_c = g1(pdf_z_to_y), g1(pdf_z_to_c)
        cos_z = np.abs(g1(cg_z)).astype(np.float64)
        pdf_fwd_z = at(cam.pdf_fwd, t - 1, idx)
    m_z = mis_power(pdf_y_to_z * cos_z / d2 / pdf_fwd_z * corr_z, heuristic)
    m_y = mis_power(pdf_z_to_y * cos_y / d2 / pdf_fwd_y, heuristic)

    sc = 0.0
    if scope == "bpt":                     # path tracing's s = 1 has no camera-side rival
        m_zp = None
        if t >= 2:
            rev_c = pdf_z_to_c * _g_rev(cam, t - 1, idx)
            m_zp = mis_power(rev_c / at(cam.pdf_fwd, t - 2, idx), heuristic)
        sc = _camera_sum(cam, idx, t, m_z, m_zp)
    m_yp = None
    if s >= 2:
        rev_l = pdf_y_to_l * _g_rev(light, s - 1, idx)
        m_yp = mis_power(rev_l / at(light.pdf_fwd, s - 2, idx), heuristic)
    sl = _light_sum(light, idx, s, m_y, m_yp, hittable_y, scope)
    w = 1.0 / (1.0 + sc + sl)
    return Contribution(idx, pixel, value, w)


def _kernel_rows(sub, j, idx):
    """The walk's own rows of vertex j (p, ng, ns, beta x colour, wprev.ng, wprev.ns) and
    the position of each of paths idx among them, for a kernel that gathers as it goes;
    None when some are not kept there (hand-built subpaths, fields read since)."""
    fields = _kernel_fields(sub, j)
    pos = _live_pos(sub, j, idx) if fields is not None else None
    if pos is None:
        return None
    return fields + (np.arange(len(idx)) if isinstance(pos, str) else pos,)


def _kernel_fields(sub, j):
    """The rows of live[j] a connection kernel reads (p, ng, ns, beta x colour, wprev.ng,
    wprev.ns; flat shading: ng and wprev.ng twice), or None when some are not kept there."""
    live = sub.live.get(j)
    if live is None:
        return None
    names = ("p", "ng", "ng", "bc", "cg", "cg") if sub.flat_normals else ("p", "ng", "ns", "bc", "cg", "cs")
    f = live[1]
    return tuple(f[k] for k in names) if all(k in f for k in names) else None


def _zeros(sub):
    """An (N,) float64 zero row, made once per subpath: a kernel's stand-in for a slot a
    technique does not read."""
    z = sub.__dict__.get("_zero_row")
    if z is None:
        z = sub.__dict__["_zero_row"] = np.zeros(sub.N)
    return z


def _mis_slots(sub, j, zeros):
    """Per-vertex scalars a connection at vertex j reads for MIS: pdf_fwd at j and j-1,
    g_rev at j, delta and v at j-1, and S at j-2 (with whether it exists)."""
    return (sub.pdf_fwd[j], sub.pdf_fwd[j - 1], sub.g_rev[j], sub.delta[j - 1], sub.v[j - 1],
            sub.S[j - 2] if j >= 2 else zeros, j >= 2)


def _fused_outputs(n):
    """Outputs of a connection kernel: (index into idx, value, weight, shadow ray o, d, t)."""
    return (np.empty(n, np.intp), vectors(n), np.empty(n), vectors(n), vectors(n), np.empty(n, np.float32))


def _fused_visible(scene, cam, idx, m, out, pixel=None):
    """The Contribution of the m rows a connection kernel kept whose shadow ray is clear
    and whose value and weight are finite (pixel: the kernel's own, else the camera
    paths'), compacted by core.kernels.clear_rows; `dropped` counts the non-finite ones."""
    out_i, value, weight, ray_o, ray_d, ray_t = out
    if m == 0:
        return None
    # the first m rows of each output (views: Embree reads strided batches)
    clear = scene.accel.occlusion(ray_o[:m], ray_d[:m], ray_t[:m])
    sample, px, val, wt = np.empty(m, np.intp), np.empty(m, np.int64), vectors(m), np.empty(m, np.float32)
    none = np.empty(0, np.int64)
    n, dropped = kernels.clear_rows(clear, out_i, value, weight, idx, cam.pixel if pixel is None else none,
                                    none if pixel is None else pixel[:m], sample, px, val, wt)
    if n == 0 and dropped == 0:
        return None
    return Contribution(sample[:n], px[:n], val[:n], wt[:n], dropped)


def _fused_lambert_splat(scene, light, s, idx, heuristic, weighted):
    """join for s >= 2, t = 1 (a Lambertian light vertex to the pinhole), by one kernel
    (core.kernels.lambert_splat); False when the kernel cannot read the light vertices."""
    if weighted and light.g_rev is None:
        return False
    y_rows = _kernel_rows(light, s - 1, idx)
    if y_rows is None:
        return False
    c = scene.camera
    zeros = _zeros(light)
    slots = _mis_slots(light, s - 1, zeros) if weighted else (zeros,) * 6 + (False,)
    n = len(idx)
    out = _fused_outputs(n)
    px = np.empty(n, np.int64)
    m = kernels.lambert_splat(*y_rows, idx, _pinhole_table(c), np.array(c.crop, np.int64), c.crop_width, float(c.area),
                              kernels.HEURISTIC_CODE[heuristic], weighted, light.tri[s - 1], scene.tri_bound, *slots,
                              out[0], px, *out[1:])
    return _fused_visible(scene, light, idx, m, out, px)


def _pinhole_table(c):
    """A pinhole as the splat kernels read it: position, forward, right and up (rows 0-3)
    and the film's left and top edges and a pixel's width and height on the plane at
    distance 1 (row 4)."""
    cam = np.zeros((5, 4), np.float32)
    cam[:4, :3] = c.position, c.forward, c.right, c.up
    cam[4] = c.center_x - c.half_w, c.center_y + c.half_h, c.pixel_w, c.pixel_h
    return cam


def _fused_emitter_splat(scene, light, heuristic, weighted):
    """connect for s = t = 1 (light vertex 0 to the pinhole) when every light vertex 0 is
    on an emissive triangle, by one kernel (core.kernels.emitter_splat: join's formulas
    for them)."""
    rec, c = light.light, scene.camera
    seen = rec.camera_visible
    if seen.strides[0] == 0:          # one flag for all (a broadcast)
        if len(seen) and not seen[0]:
            return None
        seen = np.empty(0, bool)
    n = light.N
    out = _fused_outputs(n)
    px = np.empty(n, np.int64)
    m = kernels.emitter_splat(rec.p, rec.n, rec.L, rec.two_sided, rec.pdf_origin, seen, _pinhole_table(c),
                              np.array(c.crop, np.int64), c.crop_width, float(c.area),
                              kernels.HEURISTIC_CODE[heuristic], weighted, rec.tri, scene.tri_bound, out[0], px,
                              *out[1:])
    return _fused_visible(scene, light, np.arange(n), m, out, px)


def _nee_kernel(scene) -> bool:
    """Next-event estimation can run as one kernel: every emitter is a triangle."""
    em = scene.emitters
    return kernels.ENABLED and not em.n_lights and em.tris is not None


def _fused_lambert_nee(scene, cam, t, idx, u, heuristic, scope):
    """Next-event estimation (s = 1, t >= 2) towards emissive triangles in a scene of
    Lambertian materials, the emitter point included (u: its uniforms), by one kernel
    (core.kernels.lambert_nee: Emitters.sample_direct and join's formulas); False when
    the kernel cannot read the camera vertices."""
    z_rows = _kernel_rows(cam, t - 1, idx)
    if z_rows is None:
        return False
    bpt = scope == "bpt"
    if bpt and cam.g_rev is None:
        return False
    zeros = _zeros(cam)
    # path tracing reads only pdf_fwd (the rest: stand-ins of the same types, one compilation)
    flags = cam.delta[t - 2]
    slots = _mis_slots(cam, t - 1, zeros) if bpt else (cam.pdf_fwd[t - 1], zeros, zeros, flags, flags, zeros, False)
    out = _fused_outputs(len(idx))
    em, tr = scene.emitters, scene.emitters.tris
    # the emitter by the light tree from each z (rows zpos of the z arrays), or (empty) by power
    chosen, chosen_pmf = np.empty(0, np.int64), np.empty(0)
    if em.tree is not None:
        chosen, chosen_pmf = light_tree.choose_many(em.tree, z_rows[0], z_rows[2], u[:, 0], z_rows[-1])
    m = kernels.lambert_nee(*z_rows, u, em.cdf, em.select, chosen, chosen_pmf, tr.p0, tr.e1, tr.e2, tr.ng, tr.L,
                            tr.two_sided, tr.area, idx, cam.pixel, kernels.HEURISTIC_CODE[heuristic], bpt,
                            cam.tri[t - 1], tr.tri_ids, scene.tri_bound, *slots, *out)
    return _fused_visible(scene, cam, idx, m, out)


def _slot_rows(sub, j):
    """_kernel_fields of vertex j and the map path -> row (-1: none); None when the kernel
    cannot read them."""
    fields = _kernel_fields(sub, j)
    return None if fields is None else (fields, live_inverse(sub, j))


def _fused_lambert_join(scene, cam, light, s, t, heuristic):
    """connect for s, t >= 2 in a scene of Lambertian materials: the paths whose two
    vertices can be joined, and the technique evaluated by one kernel
    (core.kernels.lambert_join: the same formulas as join's Lambert branches); False
    when the kernel cannot read the vertices (the general code then runs)."""
    if cam.g_rev is None or light.g_rev is None:
        return False
    z, y = _slot_rows(cam, t - 1), _slot_rows(light, s - 1)
    if z is None or y is None:
        return False
    (zmask, zidx), (ymask, yidx) = _joinable(scene, cam, t - 1), _joinable(scene, light, s - 1)
    first, other = (zidx, ymask) if len(zidx) <= len(yidx) else (yidx, zmask)    # the shorter list
    n = len(first)
    idx, zpos, ypos = np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n, np.intp)
    n = kernels.pair_rows(first, other, z[1], y[1], idx, zpos, ypos)
    if n <= 0:
        return None if n == 0 else False
    idx, zpos, ypos = idx[:n], zpos[:n], ypos[:n]
    z_rows, y_rows = z[0] + (zpos,), y[0] + (ypos,)
    zeros = _zeros(cam)
    out = _fused_outputs(len(idx))
    m = kernels.lambert_join(*z_rows, *y_rows, idx, cam.pixel, kernels.HEURISTIC_CODE[heuristic], cam.tri[t - 1],
                             light.tri[s - 1], scene.tri_bound,
                             *_mis_slots(cam, t - 1, zeros), *_mis_slots(light, s - 1, zeros), *out)
    return _fused_visible(scene, cam, idx, m, out)


def _g_rev(sub, j, idx):
    """|cos| at vertex j-1 towards vertex j over their squared distance: turns a solid-angle
    density at j into an area density at j-1 (cached by finish, else computed)."""
    if sub.g_rev is not None:
        return at(sub.g_rev, j, idx)
    return vertex_cos(sub, j - 1, idx, vertex_rows(sub, "wprev", j, idx)) / at(sub.d2prev, j, idx)


INV_PI = np.float32(1 / np.pi)


def _beta_color(sub, j, idx):
    """beta x shading colour at vertex j (the walk keeps the product)."""
    live = sub.live.get(j)
    if live is not None and "bc" in live[1]:
        return vertex_rows(sub, "bc", j, idx)
    return vertex_rows(sub, "beta", j, idx) * vertex_rows(sub, "color", j, idx)


def _cosines(sub, j, idx, flat):
    """(wprev.ng, wprev.ns) at vertex j >= 1 of paths idx (the walk keeps them)."""
    cg = vertex_rows(sub, "cg", j, idx)
    return cg, cg if flat else vertex_rows(sub, "cs", j, idx)


def _lambert(cos_given, cg_s, cs_s):
    """The two-sided Lambert BSDF's terms (bsdfs.diffuse.eval_pdf) from the cosines of the
    given direction with ng and ns (cos_given) and of the sampled one (cg_s, cs_s):
    side, cos_given and cos_sampled on that side, and where f is non-zero."""
    cg_g, cs_g = cos_given
    side = (cg_g >= 0) * np.float32(2) - np.float32(1)
    cos_g, cos_s = cs_g * side, cs_s * side
    return side, cos_g, cos_s, (cg_s * side > 0) & (cos_g > 0) & (cos_s > 0)


def _cos_pdf(c):
    return np.maximum(c, 0).astype(np.float64) * (1 / np.pi)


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
    vertices 0..j-1 and the lens point z make technique (j + 1, 0), path length j).
    Returns [(s, Contribution)]."""
    camera = scene.camera
    out = []
    for j, idx, z, beta, pdf_d, d in light.lens_hits:
        if j > j_max:
            continue
        w_out = (-d).astype(np.float32)                 # from the lens back into the scene
        we, pixel, cos = camera.importance_at(z, w_out)
        ok = (pixel >= 0) & (we > 0)
        if j == 1:
            rec0 = take(light.light, idx)
            ok &= ~_delta_light(rec0) & rec0.camera_visible
        if not ok.any():
            continue
        sel = np.nonzero(ok)[0]
        idx, pdf_d, we, pixel, cos = idx[sel], pdf_d[sel], we[sel], pixel[sel], cos[sel]
        z, beta, w_out = rows(z, sel), rows(beta, sel), rows(w_out, sel)
        value = (beta * we.astype(np.float32)[:, None]).astype(np.float32)
        # light-side density of z, and the camera's of the light vertex before it
        seg = (z - vertex_rows(light, "p", j - 1, idx)).astype(np.float64)
        d2 = dot(seg, seg)
        if j == 1:
            d2 = np.where(light.inf0[idx], 1.0, d2)
        l_z = pdf_d * np.abs(cos) / d2
        m_z = mis_power(np.divide(1 / camera.lens_area, l_z, out=np.zeros(len(idx)), where=l_z > 0), heuristic)
        c_y = camera.pdf_dir_at(z, w_out) * vertex_cos(light, j - 1, idx, w_out) / d2
        fwd_y = light.light.pdf_origin[idx] if j == 1 else at(light.pdf_fwd, j - 1, idx)
        m_zp = mis_power(c_y / fwd_y, heuristic)
        v_last = ~at(light.delta, j - 1, idx)
        inner = at(light.v, j - 1, idx).astype(np.float64)
        if j >= 2:
            w_back, d2p = vertex_rows(light, "wprev", j - 1, idx), at(light.d2prev, j - 1, idx)
            pdf_r = bsdf_pdf_at_light(scene, light, j - 1, idx, rows(d, sel), w_back)
            rev = pdf_r * vertex_cos(light, j - 2, idx, w_back) / d2p
            prev = at(light.S, j - 3, idx) if j >= 3 else 0.0
            inner = inner + mis_power(rev / at(light.pdf_fwd, j - 2, idx), heuristic) * (at(light.v, j - 2, idx) + prev)
        w = 1.0 / (1.0 + m_z * (v_last + m_zp * inner))
        out.append((j + 1, Contribution(idx, pixel, value, w)))
    return out


def bsdf_pdf_at_light(scene, sub, j, idx, w_given, w_sampled):
    m = vertex_bsdf(scene, sub, j, idx)
    # with the lobe kind the walk sampled at j (mixtures have delta and non-delta lobes)
    return bsdfs.pdf(m, w_given, w_sampled, vertex_rows(sub, "ns", j, idx), vertex_rows(sub, "ng", j, idx),
                     at(sub.delta, j, idx))
