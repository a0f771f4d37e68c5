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
own: 'bpt' all of them, 'pt' s in {0, 1}, 'lt' t = 1 alone. The per-path math of every
technique is compiled (core.connections, core.emitter_hits, core.lens_hits); this module
picks the paths each one joins and hands the kernels their records."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import connections, emitter_hits, kernels, lens_hits
from ..geometry import kernel_batch, vectors
from .. import sampling
from ..sampling import uniform
from ..paths import ESCAPED, at, live_inverse, slot_vertex, vertex_rows
from ..sensors import filter as pixel_filter


@dataclass
class Contribution:
    sample: np.ndarray     # (M,) camera sample (= light path) within the batch
    pixel: np.ndarray      # (M,) crop pixel it lands in
    value: np.ndarray      # (M, 3) unweighted estimate f / p of the technique
    weight: np.ndarray     # (M,) MIS weight
    dropped: int = -1      # non-finite rows already taken out (by a kernel), or -1: not checked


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
    to camera vertex t-1 (a fresh sensor point when t = 1) with a shadow ray. Escaped
    vertices (directions) and emitter vertices of hand-built subpaths are not joined;
    elsewhere a connection uses the non-delta part of the endpoint's material, whatever
    lobe the walk sampled there to continue (mixtures have both)."""
    if s == 1 and t >= 2:
        idx = _joinable(scene, cam, t - 1)[1]
        if not len(idx):
            return None
        u = uniform(rng, len(idx), 3, sampling.camera_nee(t - 1), sampling.PICK_POINT, idx)
        return _nee(scene, cam, t, idx, heuristic, scope, u=u)
    if t == 1:
        idx = _joinable(scene, light, s - 1)[1] if s >= 2 else np.flatnonzero(_splattable(scene, light))
        return join(scene, cam, light, s, 1, _not_held_out(scene, light, s - 1, idx), None, heuristic, scope, rng)
    return _join_pairs(scene, cam, light, s, t, heuristic)


def _not_held_out(scene, light, j, idx):
    """The paths of idx whose light vertex j may be joined to the sensor (_unseen)."""
    out = _unseen(scene, light, j, idx)
    return idx if out is None else idx[~out]


def _unseen(scene, light, j, idx):
    """Per path of idx, whether its light vertex j lies on a holdout mesh (the camera sees
    a hole there: such a path carries nothing, in any technique) or on one hidden from the
    camera (which its rays pass: no camera-side technique makes such a path either); None
    where the scene has neither."""
    masks = [m for m in (getattr(scene, "tri_holdout", None), getattr(scene, "tri_camera_hidden", None))
             if m is not None]
    if not masks or not len(idx):
        return None
    tri = np.asarray(light.light.tri)[idx] if j == 0 else at(light.tri, j, idx)
    on = tri >= 0
    out = np.zeros(len(idx), bool)
    for m in masks:
        out |= on & np.take(m, np.maximum(tri, 0))
    return out


def _splattable(scene, light):
    """Light paths whose vertex 0 may be joined straight to the sensor (s = t = 1): no
    delta light, none hidden from the camera, and no direction towards an orthographic
    camera (whose rays are parallel: they never meet)."""
    sel = ~_delta_light(light.light) & light.light.camera_visible
    if scene.camera.inf:
        sel &= ~light.light.inf
    return sel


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


def join(scene, cam, light, s: int, t: int, idx, rec, heuristic: str, scope: str, rng=None, lens_z=None):
    """Technique (s, t) for the paths idx whose two endpoints can be joined, by the
    compiled connection of its kind (core.connections). For s = 1, t >= 2 `rec` holds the
    emitter point of each path of idx (an EmitterSample with pdf_nee, the density
    next-event estimation picks it with); for t = 1 the sensor point is sampled (a thin
    lens's) unless lens_z gives it, and s = 1 joins the light subpath's own vertex 0."""
    idx = np.ascontiguousarray(idx, np.intp)
    if not len(idx):
        return None
    if t == 1:
        u = _sensor_uniforms(scene, idx, rng, s) if lens_z is None else scene.camera.lens_uniforms(lens_z)
        if s == 1:
            return _emitter_splat(scene, light, idx, u, heuristic, scope != "lt")
        return _splat(scene, light, s, idx, u, heuristic, scope != "lt")
    if s == 1:
        return _nee(scene, cam, t, idx, heuristic, scope, rec=rec)
    _finished(cam, light)
    z, y = slot_vertex(cam, t - 1, idx), slot_vertex(light, s - 1, idx)
    return _join_rows(scene, cam, light, s, t, idx, z, y, heuristic)


def _finished(*subs):
    """MIS weights read each subpath's running sums (core.paths.finish)."""
    if any(sub.g_rev is None for sub in subs):
        raise ValueError("the MIS weights read the subpaths' running sums: run paths.finish on them first")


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


def _visible_rows(scene, cam, idx, m, out, own_pixels=False):
    """The Contribution of the m rows a connection kernel kept whose shadow ray is clear
    and whose value and weight are finite (own_pixels: the kernel's pixels, else the camera
    paths'), compacted by core.kernels.clear_rows; `dropped` counts the non-finite ones."""
    if m == 0:
        return None
    # the first m rows of each output (views: Embree reads strided batches); a splat's
    # shadow ray is the camera's own edge, which passes the meshes hidden from the camera
    if own_pixels and getattr(scene, "tri_camera_hidden", None) is not None:
        clear = scene.accel.occlusion(out.ray_o[:m], out.ray_d[:m], out.ray_t[:m], camera_edge=True)
    else:
        clear = scene.accel.occlusion(out.ray_o[:m], out.ray_d[:m], out.ray_t[:m])
    sample, px, val, wt = np.empty(m, np.intp), np.empty(m, np.int64), vectors(m), np.empty(m, np.float32)
    none = np.empty(0, np.int64)
    n, dropped = kernels.clear_rows(clear, out.i, out.value, out.weight, idx, none if own_pixels else cam.pixel,
                                    out.px[:m] if own_pixels else none, sample, px, val, wt)
    if n == 0 and dropped == 0:
        return None
    c = Contribution(sample[:n], px[:n], val[:n], wt[:n], dropped)
    return _filtered(scene, c) if own_pixels else c


def _filtered(scene, c):
    """Contribution c of film points (techniques t = 0 and t = 1) spread over the pixels
    whose pixel filter covers each point (core.sensors.filter); as it is with the 1-pixel
    box, whose film points are their pixels."""
    camera = scene.camera
    if camera.filter.unit_box or not len(c.sample):
        return c
    rows, pixel, w = pixel_filter.splat_weights(camera.filter, c.pixel, camera.crop)
    value = np.asfortranarray((np.take(c.value, rows, axis=0) * w[:, None]).astype(np.float32))
    return Contribution(c.sample[rows], pixel, value, c.weight[rows], c.dropped)


def _sensor_uniforms(scene, idx, rng, s):
    """The uniforms of the sensor points of connections t = 1 from light vertex s - 1 of
    paths idx, drawn as the sensor's connect draws them (a thin lens: two per point;
    others: none, an empty array)."""
    camera = scene.camera
    u = camera.connect_uniforms(rng if rng is not None else np.random.default_rng(0), len(idx), idx,
                                sampling.light_lens(s - 1))
    return np.zeros((0, 2), np.float32) if u is None else u


def _splat(scene, light, s, idx, u, heuristic, weighted):
    """Technique (s, 1), s >= 2: light vertex s-1 of paths idx joined to the sensor (u:
    the lens uniforms), by one kernel (core.connections.splat)."""
    if weighted:
        _finished(light)
    y = slot_vertex(light, s - 1, idx)
    slots = _mis_slots(light, s - 1) if weighted else _pt_slots(light, s - 1)
    out = connections.outputs(len(idx))
    m = connections.splat(y, idx, scene.camera.table, u, scene.table.compiled(), kernels.HEURISTIC_CODE[heuristic],
                          weighted, scene.tri_bound, slots, out)
    return _visible_rows(scene, light, idx, m, out, own_pixels=True)


def _light_zero(rec, rows=None):
    """A light subpath's vertex 0 records as core.connections.Light0 (broadcast fields
    made whole: one compiled signature); `rows`: the vectors as the walk's batches."""
    a = np.ascontiguousarray
    p, n, L = (rec.p, rec.n, rec.L) if rows is None else (rows(rec.p), rows(rec.n), rows(rec.L))
    return connections.Light0(p, n, L, a(rec.two_sided), a(rec.pdf_origin, np.float64), a(rec.kind),
                              a(rec.light, np.int64), a(rec.inf), a(rec.tri, np.int64))


def _emitter_splat(scene, light, idx, u, heuristic, weighted):
    """Technique (1, 1): light vertex 0 of paths idx (no delta light, none hidden from
    the camera) joined to the sensor (u: the lens uniforms), by one kernel
    (core.connections.emitter_splat)."""
    out = connections.outputs(len(idx))
    m = connections.emitter_splat(_light_zero(light.light), idx, u, scene.camera.table, scene.emitters.table,
                                  kernels.HEURISTIC_CODE[heuristic], weighted, scene.tri_bound, out)
    return _visible_rows(scene, light, idx, m, out, own_pixels=True)


def _nee(scene, cam, t, idx, heuristic, scope, u=None, rec=None):
    """Next-event estimation (s = 1, t >= 2) by one kernel, the emitter point chosen and
    placed by its uniforms u (core.connections.nee) or given per path of idx by rec, an
    EmitterSample with pdf_nee (core.connections.nee_at)."""
    bpt = scope == "bpt"
    if bpt:
        _finished(cam)
    z = slot_vertex(cam, t - 1, idx)
    slots = _mis_slots(cam, t - 1) if bpt else _pt_slots(cam, t - 1)
    out = connections.outputs(len(idx))
    et, mt, h = scene.emitters.table, scene.table.compiled(), kernels.HEURISTIC_CODE[heuristic]
    if rec is None:
        m = connections.nee(z, idx, u, et, cam.pixel, mt, h, bpt, scene.tri_bound, slots, out)
    else:
        m = connections.nee_at(z, idx, _light_zero(rec, kernel_batch), np.ascontiguousarray(rec.pdf_nee, np.float64),
                               et, cam.pixel, mt, h, bpt, scene.tri_bound, slots, out)
    return _visible_rows(scene, cam, idx, m, out)


def _join_pairs(scene, cam, light, s, t, heuristic):
    """Technique (s, t), s, t >= 2, for every path whose two vertices can be joined; the
    rows found in one pass over the walk's own rows where it has them."""
    _finished(cam, light)
    (zmask, zidx), (ymask, yidx) = _joinable(scene, cam, t - 1), _joinable(scene, light, s - 1)
    if (t - 1) not in cam.live or (s - 1) not in light.live:
        idx = np.flatnonzero(zmask & ymask)
        return join(scene, cam, light, s, t, idx, None, heuristic, "bpt")
    first, other = (zidx, ymask) if len(zidx) <= len(yidx) else (yidx, zmask)    # the shorter list
    n = len(first)
    idx, zpos, ypos = np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n, np.intp)
    n = kernels.pair_rows(first, other, live_inverse(cam, t - 1), live_inverse(light, s - 1), idx, zpos, ypos)
    if n <= 0:
        return None
    idx = idx[:n]
    z, y = slot_vertex(cam, t - 1, idx, zpos[:n]), slot_vertex(light, s - 1, idx, ypos[:n])
    return _join_rows(scene, cam, light, s, t, idx, z, y, heuristic)


def _join_rows(scene, cam, light, s, t, idx, z, y, heuristic):
    """Technique (s, t), s, t >= 2, for paths idx: camera vertex z and light vertex y
    (core.connections.Vertex) joined by one kernel (core.connections.join)."""
    out = connections.outputs(len(idx))
    m = connections.join(z, y, idx, cam.pixel, scene.table.compiled(), kernels.HEURISTIC_CODE[heuristic],
                         scene.tri_bound, _mis_slots(cam, t - 1), _mis_slots(light, s - 1), out)
    return _visible_rows(scene, cam, idx, m, out)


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
        unseen = _unseen(scene, light, j - 1, idx)
        if unseen is not None:
            idx, z, beta, pdf_d, d = (np.asarray(a)[~unseen] for a in (idx, z, beta, pdf_d, d))
            if not len(idx):
                continue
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
            c = Contribution(res.sample[:m], res.px[:m], value, res.weight[:m], dropped)
            out.append((j + 1, _filtered(scene, c)))
    return out


def _lens_vertex(sub, j, idx):
    """Vertex slot j of the crossing paths idx as core.lens_hits reads it: their rows
    gathered (crossings are few) in C order, so that the kernel has one compiled signature
    whatever their count (numba types a one-row batch as C-ordered)."""
    f = [_c_rows(vertex_rows(sub, name, j, idx)) for name in ("p", "ng", "ns", "wprev", "beta", "color", "inputs")]
    return connections.Vertex(*f, np.arange(len(idx)), sub.mat[j], sub.tri[j])


def _c_rows(a):
    """(n, 3) float32 rows in C order (see _lens_vertex)."""
    return np.ascontiguousarray(a, np.float32)


def _no_vertex(sub):
    """A Vertex of _lens_vertex's types that the kernel does not read (t = 0 from light
    vertex 0)."""
    z = np.zeros((0, 3), np.float32)
    return connections.Vertex(z, z, z, z, z, z, z, np.zeros(0, np.intp), sub.mat[0], sub.tri[0])
