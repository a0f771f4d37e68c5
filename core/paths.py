"""Subpaths as structure-of-arrays and the one random walk both camera and light use.

A Subpath holds V vertex slots for N paths; vertex 0 is the endpoint on the sensor or the
emitter. Per vertex it stores the position, normals, material, throughput `beta`, the
`delta` flag (the lobe sampled there was specular; at the last vertex, which is not
sampled: its material has no non-delta lobe), and, once `finish` has run:
    pdf_fwd[j]  area density with which this walk generated vertex j
    pdf_rev[j]  area density with which a walk from the other end generates vertex j
                (known for j <= length-3; the last two are set by each connection)
    v[j]        technique "connect across edge (j-1, j)" is possible (no delta at either
                end; v[0]: the endpoint itself can be hit, i.e. t = 0 or s = 0 exists)
    S[j]        running MIS sum  S[j] = m(r_j) (v[j] + S[j-1]),  r_j = pdf_rev/pdf_fwd,
                m(r) = r (balance), r^2 (power), [r > 0] (uniform)
so a connection's weight needs only its endpoints (Georgiev's recursive form of Veach's
ratio walk, written with pbrt's explicit per-vertex densities)."""
from __future__ import annotations

import numpy as np

from . import bsdfs, connections, kernels, surfaces
from .shaders import run as shader_run
from .emitters import SPHERE, cos_at, emitted_cos, take
from .geometry import columns, dot, dotc, full_vectors, kernel_batch, offset_bound, put_rows, rows, scale, stack3, vectors, where3
from . import sampling
from .sampling import uniform

BALANCE, POWER, UNIFORM = "balance", "power", "uniform"
ESCAPED = -2
ONE = np.ones(3, np.float32)     # the throughput a camera path starts with


def at(a: np.ndarray, j: int, idx: np.ndarray) -> np.ndarray:
    """a[j, idx] for a (V, N) per-vertex array: np.take of row j is ~2x faster than the
    two-index form (writes likewise use a[j][idx] = ...)."""
    return np.take(a[j], idx)


VECTOR_FIELDS = ("p", "ng", "ns", "color", "wprev", "beta", "inputs")


def _vector_field(name: str, doc: str):
    def get(self):
        a = self._full.get(name)
        if a is None:
            a = self._materialize(name)
        return a

    def put(self, value):
        self._full[name] = value
        if name in ("ng", "ns"):
            self.flat_normals = False      # set by hand: ns may differ from ng
        for _, f, _ in self.live.values():
            for k in (name,) + _DERIVED[name]:
                f.pop(k, None)
        for _, f in self.esc.values():
            f.pop(name, None)
        self._union.clear()
    return property(get, put, doc=doc)


# live fields computed from a vector field (dropped with it)
_DERIVED = {"p": (), "ng": ("cg",), "ns": ("cs",), "wprev": ("cg", "cs"), "beta": ("bc",), "color": ("bc",), "inputs": ()}


class Subpath:
    """The (V, N, 3) fields p, ng, ns, color, wprev, beta and inputs exist as arrays only once read
    (or assigned): the walk keeps, per vertex slot j, the rows of the paths that reached
    it (`live[j]`), and connections read those through `vertex_rows` without gathering
    them back; reading sub.p (say) scatters them into a full array, which then holds them."""
    p = _vector_field("p", "vertex positions (at infinity: the direction)")
    ng = _vector_field("ng", "geometric normals")
    ns = _vector_field("ns", "shading normals")
    color = _vector_field("color", "shading colour at each vertex")
    wprev = _vector_field("wprev", "unit direction from vertex j to j-1")
    beta = _vector_field("beta", "throughput arriving at vertex j")
    inputs = _vector_field("inputs", "BSDF inputs at each vertex whose material computes them (BsdfParams.inputs)")

    def __init__(self, V: int, N: int):
        self.V, self.N = V, N
        self._full = {}
        self._pos_memo = None
        self.esc = {}             # esc[j] = (paths, {field: rows}) of escaped vertices in slot j
        self._union = {}          # (j, field) -> rows of live[j] then esc[j]; j -> inverse map
        # live[j] = (paths, {field: rows}, inverse map or None): vertex j of the paths that
        # reached it, as the walk computed them
        self.live = {}
        self.mat = np.full((V, N), -1, np.int32)
        self.tri = np.full((V, N), -1, np.int32)
        self.d2prev = np.ones((V, N), np.float64)      # squared distance from vertex j to j-1
        self.delta = np.zeros((V, N), bool)
        self.length = np.zeros(N, np.int32)
        self.pdf_fwd = np.zeros((V, N), np.float64)
        # pdf_rev, v and S are made when first used (path tracing never reads them)
        # g_rev[j]: |cos| at vertex j-1 towards j over their squared distance (set by finish)
        self.g_rev = None
        self.pdf_dir0 = np.zeros(N, np.float64)    # solid-angle density of the first direction
        self.hittable0 = np.zeros(N, bool)         # endpoint can be hit by the other side
        self.light = None                          # EmitterSample of vertex 0 (light paths)
        self.pixel = None                          # crop pixel of each camera path
        # analytic emitter hit at a vertex: a sphere light's index, ESCAPED (the vertex is a
        # direction at infinity, stored in p), or -1
        self.light_id = np.full((V, N), -1, np.int32)
        # vertex 0 is a direction at infinity (sun, environment, orthographic camera): ng[0]
        # holds the unit direction from vertex 1 towards it, vertex 1 a planar density
        self.inf0 = np.zeros(N, bool)
        self.area0 = False        # vertex 0 has an area density about ng[0] (thin lens)
        self.lens_hits = []       # light paths crossing the lens: (slot, idx, z, beta, pdf_dir, d)
        self.flat_normals = False  # ns = ng at every vertex (walks in scenes without smooth normals)
        self.crossings = []       # camera rays crossing lights: Crossing records

    _LAZY = {"pdf_rev": np.float64, "v": bool, "S": np.float64}

    def __getattr__(self, name):       # only for attributes not yet set
        dt = Subpath._LAZY.get(name)
        if dt is None:
            raise AttributeError(name)
        a = np.zeros((self.V, self.N), dt)
        setattr(self, name, a)
        return a

    def _materialize(self, name: str) -> np.ndarray:
        # each slot a column-major (N, 3) batch, as the walk's rows
        a = np.zeros((self.V, 3, self.N), np.float32).transpose(0, 2, 1)
        for j, (idx, f) in self.esc.items():
            rows_j = f.pop(name, None)
            if rows_j is not None:
                put_rows(a[j], idx, rows_j)
        self._union.clear()
        for j, (idx, f, _) in self.live.items():
            for derived in _DERIVED[name]:     # the full array may be edited: drop products
                f.pop(derived, None)
            rows_j = f.pop(name, None)
            if rows_j is not None:
                if len(idx) == self.N:
                    a[j] = rows_j
                else:
                    put_rows(a[j], idx, rows_j)
        self._full[name] = a
        return a

    def store_escaped(self, j: int, idx: np.ndarray, **fields) -> None:
        """Vertex slot j of paths idx that left the scene (stored apart from live[j]; read
        through vertex_rows like them)."""
        keep = {}
        for name, rows_j in fields.items():
            a = self._full.get(name)
            if a is None:
                keep[name] = rows_j
            else:
                put_rows(a[j], idx, rows_j)
        self.esc[j] = (idx, keep)

    def store(self, j: int, idx: np.ndarray, **fields) -> None:
        """Vertex slot j of paths idx (sorted): fields as (len(idx), 3) rows (and, kept
        only here, cg = wprev.ng, cs = wprev.ns and bc = beta * color)."""
        keep = {}
        for name, rows_j in fields.items():
            a = self._full.get(name)
            if a is None:
                keep[name] = rows_j
            elif len(idx) == self.N:
                a[j] = rows_j
            else:
                put_rows(a[j], idx, rows_j)
        self.live[j] = (idx, keep, None)


MAX_CROSSINGS = 8      # lights one ray segment can pass through (per kind: shapes, spheres)


class Crossing:
    """Camera rays that crossed a light before reaching vertex `slot` (lights are not
    vertices: they block nothing). For s = 0 the light point stands in for vertex `slot`:
    technique (0, slot + 1) with the prefix 0..slot-1 of the stored subpath."""
    __slots__ = ("slot", "idx", "tri", "light", "p", "n", "wprev", "d2prev", "beta", "pdf_fwd")

    def __init__(self, slot, idx, tri, light, p, n, wprev, d2prev, beta, pdf_fwd):
        self.slot, self.idx, self.tri, self.light = slot, idx, tri, light
        self.p, self.n, self.wprev, self.d2prev, self.beta, self.pdf_fwd = p, n, wprev, d2prev, beta, pdf_fwd


def _record_crossings(scene, sub, depth, idx, o, d, tmax, beta, pdf_dir, prev):
    """Find the lights (shapes, spheres) camera rays o + (0, tmax) d pass through, tmax
    the distance to their hit (inf on a miss; a clipping camera's reach on its first
    rays), and keep a Crossing for those whose emitting side faces the ray (prev: the
    rays' last vertex). Paths of one edge skip lights hidden from the camera."""
    em = scene.emitters
    inf = sub.inf0[idx] if depth == 1 else np.zeros(len(idx), bool)
    rays = surfaces.Rays(idx, kernel_batch(d), kernel_batch(prev), np.ascontiguousarray(pdf_dir, np.float64),
                         kernel_batch(beta), inf)

    def keep(sel, kind_ids, p, n, on_tri):
        if depth == 1:
            seen = em.tri_camera_visible[kind_ids] if on_tri else em.camera_visible[kind_ids]
        else:
            seen = np.ones(len(sel), bool)
        m = len(sel)
        f, w, d2, fwd = np.empty(m, np.intp), vectors(max(m, 2)), np.empty(m), np.empty(m)
        m = surfaces.crossing_links(rays, np.ascontiguousarray(sel, np.intp), kernel_batch(p), kernel_batch(n), seen,
                                    f, w, d2, fwd)
        if not m:
            return
        f = f[:m]
        sub.crossings.append(Crossing(depth, idx[sel[f]], kind_ids[f] if on_tri else None,
                                      None if on_tri else kind_ids[f], rows(p, f), rows(n, f), w[:m], d2[:m],
                                      rows(beta, sel[f]), fwd[:m]))

    if scene.accel.n_light_triangles:
        normals, offsets = _light_plane_rows(scene)
        if normals is not None:       # few planes: the rays that may face one, by kernel
            n = len(o)
            sel, oo, ds, far = np.empty(n, np.intp), vectors(n), vectors(n), np.empty(n, np.float32)
            m = kernels.facing_rays(o, d, tmax, normals, offsets, sel, oo, ds, far)
            sel, oo, ds, far = sel[:m], oo[:m], ds[:m], far[:m]
        else:
            sel = _may_face_light_shape(scene, o, d)
            oo, far, ds = rows(o, sel), tmax[sel], rows(d, sel)
        for _ in range(MAX_CROSSINGS):
            ltri, lt, lu, lv = scene.accel.intersect_lights(oo, ds, far)
            h = np.flatnonzero(ltri >= 0)
            if not len(h):
                break
            sel, oo, far, ltri, lt, ds = sel[h], rows(oo, h), far[h], ltri[h], lt[h], rows(ds, h)
            # the point from its barycentrics, as the walk's hits (its error is the shape's)
            p = scene.surface_points(ltri, lu[h], lv[h])
            n = rows(scene.ng, ltri)
            keep(sel, ltri, p, n, True)
            oo = scene.offset(p, n, ds, ltri)               # through the shape, on along the ray
            far = (far - lt).astype(np.float32)
    if len(em.spheres):
        sel = np.arange(len(idx))
        tmin = offset_bound(o, d)     # origins nudged off a surface: not on a sphere there
        for _ in range(MAX_CROSSINGS):
            lid, ts = em.intersect(rows(o, sel), rows(d, sel), tmax[sel], tmin)
            h = np.nonzero(lid >= 0)[0]
            if not len(h):
                break
            sel, lid, ts = sel[h], lid[h], ts[h]
            c = rows(em.pos, lid)
            q = rows(o, sel).astype(np.float64) + ts[:, None] * rows(d, sel).astype(np.float64) - c
            n = q / np.linalg.norm(q, axis=1, keepdims=True)
            p = (c + em.rad[lid, None] * n).astype(np.float32)
            n = n.astype(np.float32)
            keep(sel, lid, p, n, False)
            tmin = ts + offset_bound(p, n)


MAX_LIGHT_PLANES = 16


def _light_planes(scene):
    """The distinct planes (unit normal, offset) of the light-shape triangles, or None when
    there are more than MAX_LIGHT_PLANES (a rectangle or a disk is one plane)."""
    planes = scene.__dict__.get("_light_planes_cache", False)
    if planes is False:
        base = scene.accel.n_triangles
        n = scene.ng[base:].astype(np.float64)
        off = np.einsum("ij,ij->i", n, scene.p0[base:].astype(np.float64))
        key = np.round(np.column_stack([n, off / max(scene.extent, 1e-30)]), 6)
        _, first = np.unique(key, axis=0, return_index=True)
        planes = (n[first], off[first]) if len(first) <= MAX_LIGHT_PLANES else None
        scene.__dict__["_light_planes_cache"] = planes
    return planes


def _light_plane_rows(scene):
    """The light planes in float32, as the ray tests read them: unit normals and offsets
    less a tolerance (a ray starting on a plane counts as in front of it) of 4 offset
    bounds of the plane's farthest shape vertex, far above the float32 rounding of o . n
    for origins near the shape; (None, None) when there are too many planes."""
    rows_ = scene.__dict__.get("_light_plane_rows")
    if rows_ is None:
        planes = _light_planes(scene)
        if planes is None:
            rows_ = (None, None)
        else:
            rows_ = (np.ascontiguousarray(planes[0], np.float32),
                     np.array([np.float32(off - 4.0 * _plane_bound(scene, n)) for n, off in zip(*planes)], np.float32))
        scene.__dict__["_light_plane_rows"] = rows_
    return rows_


def _plane_bound(scene, n):
    """The largest offset bound along normal n among the light shapes' vertices (all of
    them: a larger tolerance only lets more rays through to the exact test)."""
    base = scene.accel.n_triangles
    p0 = scene.p0[base:]
    pts = columns(np.concatenate([p0, p0 + scene.e1[base:], p0 + scene.e2[base:]]))
    return float(offset_bound(pts, full_vectors(len(pts), n)).max())


def _may_face_light_shape(scene, o, d):
    """Rays (indices) that can meet the emitting front of a light shape: moving against
    its normal from in front of its plane (the rest only pass backs, which record nothing
    and stay behind every front they could meet). All rays when there are many planes."""
    normals, offsets = _light_plane_rows(scene)
    if normals is None:
        return np.arange(len(o))
    may = np.zeros(len(o), bool)
    for n32, off32 in zip(normals, offsets):
        # in float32 (no promotion of o): its rounding is far below the tolerance
        may |= (dotc(d, n32) < 0) & (dotc(o, n32) > off32)
    return np.flatnonzero(may)


class _Rays:
    """The rays of the walk's live paths: path indices, origins, directions, the
    throughput they carry, the solid-angle density of each direction and the vertex each
    leaves (its position; the origin is offset from it)."""
    __slots__ = ("idx", "o", "d", "beta", "pdf_dir", "prev_p")

    def __init__(self, idx, o, d, beta, pdf_dir, prev_p):
        self.idx, self.o, self.d, self.beta, self.pdf_dir, self.prev_p = idx, o, d, beta, pdf_dir, prev_p

    def take(self, h):
        return _Rays(self.idx[h], rows(self.o, h), rows(self.d, h), rows(self.beta, h), self.pdf_dir[h],
                     rows(self.prev_p, h))


class _Walk:
    """What a random walk needs of the scene and the subpath, decided once per walk."""

    def __init__(self, scene, sub, mode, rng, rr_start, reach=None):
        self.scene, self.sub, self.mode, self.rng, self.rr_start = scene, sub, mode, rng, rr_start
        self.reach = reach
        em = scene.emitters
        self.camera_walk = mode != bsdfs.IMPORTANCE
        self.crossings = self.camera_walk and scene.has_light_shapes
        self.record_escapes = self.camera_walk and (len(em.escape_lights) > 0 or self.crossings)
        lens = getattr(scene.camera, "hittable", False) and not self.camera_walk
        self.lens = scene.camera if lens else None
        # camera walks note the vertices on emissive triangles (for s = 0)
        note = self.camera_walk and scene.n_triangles > 0 and len(em.tri_select) == scene.n_triangles
        self.tri_emits = em.tri_select > 0 if note else None
        if note:
            sub.emissive = {}
        self.no_inf = np.zeros(sub.N, bool)

    def put(self, a, depth, idx, vals):
        """a[depth, idx] = vals, without numpy's slow row scatter."""
        if len(idx) == self.sub.N:
            a[depth] = vals
        elif a.ndim == 3:
            put_rows(a[depth], idx, vals)
        else:
            a[depth][idx] = vals


def random_walk(scene, sub: Subpath, o, d, beta, mode, rng, rr_start: int, max_vertices: int, reach=None,
                specular_only: bool = False) -> None:
    """Extend every path from vertex 0 along rays (o, d) carrying throughput `beta` (the
    value vertex 1 receives); sub.pdf_dir0 is the density of d. Fills vertices 1.. with
    their forward area densities until a miss, absorption, Russian roulette or max_vertices.
    Lights block nothing: camera rays record the lights they cross (Crossing, for s = 0)
    and go on; camera rays that leave the scene become a vertex at infinity (a light there
    can be hit, or a light was crossed on the way: s = 0 needs the stored direction); light
    rays crossing a thin lens are recorded for t = 0 (the lens blocks nothing either).
    `reach`: how far the first rays see (a clipping camera's; None: unbounded).
    `specular_only`: paths go on only from vertices without a non-delta lobe (mirrors,
    smooth glass), so each ends at the first surface a glossy or diffuse lobe scatters
    from (what the denoising guides describe: core.data_passes)."""
    sub.flat_normals = not getattr(scene, "any_normals", True)
    walk = _Walk(scene, sub, mode, rng, rr_start, reach)
    idx = np.arange(sub.N)
    rays = _Rays(idx, o, d, beta, sub.pdf_dir0, vertex_rows(sub, "p", 0, idx))
    depth = 1
    while len(rays.idx) and depth < max_vertices:
        tri, dist, u, v = _trace(walk, rays, depth)
        hit = tri >= 0
        if walk.record_escapes and not hit.all():
            _store_escapes(walk, rays, depth, np.flatnonzero(~hit))
        found = _surface_vertices(walk, rays, depth, tri, u, v, hit)
        if found is None:
            break
        s, m, rays = found
        if depth == 1 and walk.camera_walk and getattr(scene, "tri_holdout", None) is not None:
            s, m, rays = _past_holdouts(scene, sub, s, m, rays)
            if not len(rays.idx):
                break
        if specular_only:
            s, m, rays = _specular_rows(s, m, rays)
            if not len(rays.idx):
                break
        if depth + 1 >= max_vertices:
            # the last vertex is not sampled: delta there means "no non-delta lobe"
            walk.put(sub.delta, depth, rays.idx, bsdfs.is_delta(m))
            break
        rays = _scatter(walk, rays, depth, s, m)
        depth += 1


def _past_holdouts(scene, sub, h, m, rays):
    """Camera paths whose first vertex lies on a holdout mesh carry nothing (the film has a
    hole there: beta 0 at that vertex) and end there; the others go on."""
    hold = np.take(scene.tri_holdout, h.tri)
    if not hold.any():
        return h, m, rays
    sub.beta[1][h.idx[hold]] = 0.0
    return _rows_of(h, m, np.flatnonzero(~hold))


def _rows_of(h, m, keep):
    """Rows `keep` of the hits h, their BSDF parameters m and the rays of their paths."""
    h = surfaces.Hits(*(np.take(a, keep, axis=0) for a in h))
    return h, m.take(keep), _Rays(h.idx, None, None, h.beta, None, None)


def _specular_rows(h, m, rays):
    """The hits h (core.surfaces.Hits), their BSDF parameters m and rays of the paths whose
    vertex has only delta lobes."""
    keep = bsdfs.is_delta(m)
    if keep.all():
        return h, m, rays
    return _rows_of(h, m, np.flatnonzero(keep))


def _trace(walk, rays, depth):
    """Embree's hits of the rays (triangle, distance, barycentrics), noting the lights
    camera rays cross and the lens light rays cross on the way."""
    scene, sub = walk.scene, walk.sub
    if depth == 1 and walk.camera_walk and getattr(scene, "tri_camera_hidden", None) is not None:
        # the camera's own rays pass the meshes hidden from it
        tri, dist, u, v = scene.accel.intersect(rays.o, rays.d, "camera", camera_edge=True)
    else:
        tri, dist, u, v = scene.accel.intersect(rays.o, rays.d, "camera" if walk.camera_walk else "light")
    tri = tri.astype(np.intp, copy=False)      # numpy indexes with int32 arrays ~3x slower
    reach = None
    if depth == 1 and walk.reach is not None:  # the camera sees nothing beyond clip end
        reach = walk.reach
        tri = np.where(dist > reach, -1, tri)
    if walk.crossings:
        _record_crossings(scene, sub, depth, rays.idx, rays.o, rays.d, _ray_reach(tri, dist, reach), rays.beta,
                          rays.pdf_dir, rays.prev_p)
    if walk.lens is not None:
        tmax = _ray_reach(tri, dist, None)
        crossed, z = walk.lens.intersect_lens(rays.o, rays.d, tmax)
        if crossed.any():
            c = np.nonzero(crossed)[0]
            sub.lens_hits.append((depth, rays.idx[c], rows(z, c), rows(rays.beta, c), rays.pdf_dir[c], rows(rays.d, c)))
    return tri, dist, u, v


def _ray_reach(tri, dist, reach):
    """How far rays went: to their hit (tri, dist), else to infinity or `reach`."""
    far = np.where(tri >= 0, dist, np.float32(np.inf))
    return far if reach is None else np.minimum(far, reach)


def _store_escapes(walk, rays, depth, e):
    """Rays e left the scene: vertex `depth` of their paths is the direction at infinity."""
    sub = walk.sub
    ie = rays.idx[e]
    de = rows(rays.d, e)
    nde = -de
    sub.store_escaped(depth, ie, p=de, ng=nde, ns=nde, wprev=nde, beta=rows(rays.beta, e))
    sub.d2prev[depth][ie] = 1.0
    sub.pdf_fwd[depth][ie] = rays.pdf_dir[e]          # solid angle: a vertex at infinity
    sub.light_id[depth][ie] = ESCAPED
    sub.delta[depth][ie] = True                       # no connection to a direction
    sub.tri[depth][ie] = -1
    sub.mat[depth][ie] = walk.scene.black_material    # black: nothing to connect
    sub.length[ie] = depth + 1


def _surface_vertices(walk, rays, depth, tri, u, v, hit):
    """Store vertex `depth` of the paths whose rays hit a surface: the point from its
    barycentrics (o + t d would carry the rounding of a far origin, a distant camera;
    the triangle's own point only the triangle's), its normals, material and shading
    colour, the link back to the previous vertex and the forward area density, by one
    kernel (core.surfaces.surface_hits). Returns the hits (core.surfaces.Hits), their
    BSDF parameters and the rays of those paths; None when no ray hit."""
    scene, sub = walk.scene, walk.sub
    n = len(tri) if hit.all() else int(np.count_nonzero(hit))
    if not n:
        return None
    inf_prev = sub.inf0[rays.idx] if depth == 1 else walk.no_inf[:len(rays.idx)]
    r = surfaces.Rays(rays.idx, rays.d, rays.prev_p, rays.pdf_dir, rays.beta, inf_prev)
    slot = surfaces.Slot(depth, sub.d2prev[depth], sub.pdf_fwd[depth], sub.mat[depth], sub.tri[depth], sub.length)
    h = surfaces.hits_out(n)
    surfaces.surface_hits(scene.geometry, tri, u, v, r, slot, h)
    if scene.shaders.active:
        shader_run.shade_rows(scene.geometry, h, walk.camera_walk)
        np.multiply(h.beta, h.color, out=h.bc)
    if walk.tri_emits is not None:
        sub.emissive[depth] = h.idx[np.take(walk.tri_emits, h.tri)]
    m = scene.bsdf_params(h.mat, h.color, h.inputs)
    sub.store(depth, h.idx, p=h.p, ng=h.ng, ns=h.ng if sub.flat_normals else h.ns, wprev=h.wprev, beta=h.beta,
              color=h.color, inputs=h.inputs, cg=h.cg, cs=h.cg if sub.flat_normals else h.cs, bc=h.bc)
    # the rays' other fields are not read again: the next rays are made from the vertices
    return h, m, _Rays(h.idx, None, None, h.beta, None, None)


def _scatter(walk, rays, depth, s, m):
    """Sample the BSDF at vertex `depth` (with Veach's adjoint factor on light walks),
    apply Russian roulette and make the rays of the surviving paths."""
    sub, idx = walk.sub, rays.idx
    group = sampling.camera_bsdf(depth) if walk.camera_walk else sampling.light_bsdf(depth)
    rnd = uniform(walk.rng, len(idx), 4, group, sampling.BSDF, idx)
    flat = sub.flat_normals
    wg, ns = s.wprev, s.ng if flat else s.ns
    ws, weight, pdf, delta = bsdfs.sample(m, wg, ns, s.ng, rnd[:, :3], walk.mode, walk.mode == bsdfs.IMPORTANCE)
    walk.put(sub.delta, depth, idx, delta)       # a sampled vertex: the flag of the lobe it sampled
    rr = depth >= walk.rr_start
    alive = np.empty(len(idx), bool)
    n = kernels.survivors(weight, pdf, rnd[:, 3], rr, alive)
    nxt = (np.empty(n, np.intp), np.empty(n)) + tuple(vectors(n) for _ in range(4))
    if n:
        kernels.extend(alive, idx, ws, weight, pdf, rays.beta, s.p, s.ng, s.tri, walk.scene.tri_bound, rr, *nxt)
    idx, pdf_dir, beta, d, prev_p, o = nxt
    return _Rays(idx, o, d, beta, pdf_dir, prev_p)


def _dir(a, b):
    w = b - a
    d2 = dot(w, w).astype(np.float64)
    length = np.sqrt(np.maximum(d2, 1e-30)).astype(np.float32)
    out = vectors(len(w), w.dtype)     # column-major whatever the layout of hand-built p
    for c in range(3):
        np.divide(w[:, c], length, out=out[:, c])
    return out, d2


def vertex_cos(sub: Subpath, j: int, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """|cos| at vertex j for converting a density to area there (endpoints: see emitters;
    a vertex at infinity: 1)."""
    if j == 0 and sub.light is not None:
        return cos_at(take(sub.light, idx), w)
    if j == 0:
        if sub.area0:                 # the thin lens: a disk facing ng[0]
            return np.abs(dot(w, vertex_rows(sub, "ng", 0, idx))).astype(np.float64)
        return np.ones(len(idx))      # the pinhole / ortho direction: never converted
    c = np.abs(dot(w, vertex_rows(sub, "ng", j, idx))).astype(np.float64)
    return np.where(at(sub.light_id, j, idx) == ESCAPED, 1.0, c)


def bsdf_pdf_at(scene, sub: Subpath, j: int, idx, w_given, w_sampled):
    """Density through vertex j with the lobe kind the walk used there (delta or not)."""
    m = vertex_bsdf(scene, sub, j, idx)
    return bsdfs.pdf(m, w_given, w_sampled, vertex_rows(sub, "ns", j, idx), vertex_rows(sub, "ng", j, idx),
                     at(sub.delta, j, idx))


def live_inverse(sub: Subpath, j: int) -> np.ndarray:
    """The map path -> row of live[j] (-1: not there), made once per slot (intp: numpy
    indexes with int32 arrays ~3x slower)."""
    lidx, f, inv = sub.live[j]
    if inv is None:
        inv = np.full(sub.N, -1, np.intp)
        inv[lidx] = np.arange(len(lidx), dtype=np.intp)
        sub.live[j] = (lidx, f, inv)
    return inv


def _live_pos(sub: Subpath, j: int, idx):
    """Rows of paths idx within live[j] ("all": every one of them, None: not all there);
    remembered for the last idx asked about, which a connection asks about a dozen times."""
    memo = sub._pos_memo
    if memo is not None and memo[0] == j and memo[1] is idx:
        return memo[2]
    lidx = sub.live[j][0]
    if idx is lidx or len(idx) == 0:
        pos = "all" if idx is lidx else np.zeros(0, np.intp)
    else:
        pos = live_inverse(sub, j)[idx]
        # idx (sorted) within lidx (sorted): the same rows when the counts agree
        pos = None if pos.min() < 0 else ("all" if len(pos) == len(lidx) else pos)
    sub._pos_memo = (j, idx, pos)
    return pos


def vertex_rows(sub: Subpath, name: str, j: int, idx) -> np.ndarray:
    """sub.<name>[j, idx] for an (N, 3) field, from the walk's own rows where it has them
    (no scatter into a full array and no gather back when idx are the paths it kept)."""
    live = sub.live.get(j)
    if live is not None and name in live[1]:
        pos = _live_pos(sub, j, idx)
        if pos is not None:
            return live[1][name] if isinstance(pos, str) else rows(live[1][name], pos)
        esc = sub.esc.get(j)
        if esc is not None and name in esc[1]:      # some of idx left the scene at slot j
            pos = _union_pos(sub, j, idx)
            if pos is not None:
                key = (j, name)
                u = sub._union.get(key)
                if u is None:
                    u = sub._union[key] = np.concatenate([live[1][name], esc[1][name]])
                return rows(u, pos)
    if name not in VECTOR_FIELDS:       # products kept by the walk: from the full arrays
        w = vertex_rows(sub, "wprev", j, idx)
        if name == "cg":
            return dot(w, vertex_rows(sub, "ng", j, idx))
        if name == "cs":
            return dot(w, vertex_rows(sub, "ns", j, idx))
        return vertex_rows(sub, "beta", j, idx) * vertex_rows(sub, "color", j, idx)
    return rows(getattr(sub, name)[j], idx)


def _union_pos(sub: Subpath, j: int, idx):
    """Rows of paths idx within live[j] followed by esc[j] (None: not all there)."""
    inv = sub._union.get(j)
    if inv is None:
        lidx, eidx = sub.live[j][0], sub.esc[j][0]
        inv = np.full(sub.N, -1, np.intp)
        inv[lidx] = np.arange(len(lidx), dtype=np.intp)
        inv[eidx] = len(lidx) + np.arange(len(eidx), dtype=np.intp)
        sub._union[j] = inv
    pos = inv[idx]
    return None if len(pos) and pos.min() < 0 else pos


def vertex_bsdf(scene, sub: Subpath, j: int, idx) -> bsdfs.BsdfParams:
    return scene.bsdf_params(at(sub.mat, j, idx), vertex_rows(sub, "color", j, idx), vertex_rows(sub, "inputs", j, idx))


def link(sub: Subpath) -> None:
    """wprev and d2prev from the vertex positions (the walk stores them as it goes; this
    serves subpaths built by hand). Vertices at infinity hold their direction in p (escaped
    vertices) or ng[0] (inf0 endpoints): their links are that direction at distance 1."""
    for j in range(1, sub.V):
        w, d2 = _dir(sub.p[j], sub.p[j - 1])
        if j == 1 and sub.inf0.any():
            w = where3(sub.inf0, sub.ng[0], w, np.result_type(sub.ng.dtype, w.dtype))
            d2 = np.where(sub.inf0, 1.0, d2)
        esc = sub.light_id[j] == ESCAPED
        if esc.any():
            w = where3(esc, -sub.p[j], w, np.result_type(sub.p.dtype, w.dtype))
            d2 = np.where(esc, 1.0, d2)
        sub.wprev[j], sub.d2prev[j] = w, d2


def _nee_rescale(scene, sub: Subpath) -> None:
    """Technique s = 1 picks vertex 0 of a light subpath by next-event estimation from
    vertex 1 (the light tree's pmf there; a sphere light's point by the cone), not as the
    light path did (by power, and by area). The MIS ratios see this when vertex 0 carries
    the next-event density and vertex 1 the factor that keeps their product the light
    path's density."""
    if sub.light is None:
        return
    em = scene.emitters
    reach = sub.length >= 2
    i = np.nonzero(reach if em.tree is not None else (sub.light.kind == SPHERE) & reach)[0]
    if not len(i):
        return
    rec = take(sub.light, i)
    nee = em.nee_density(rec, vertex_rows(sub, "p", 1, i), vertex_rows(sub, "ns", 1, i))
    ok = nee > 0
    sub.pdf_fwd[1, i] *= np.where(ok, rec.pdf_origin / np.where(ok, nee, 1), 1.0)
    sub.pdf_fwd[0, i] = np.where(ok, nee, sub.pdf_fwd[0, i])


def _reached(sub: Subpath, j: int) -> np.ndarray:
    """Paths that have a vertex j (length > j): the walk's own index array of slot j when
    none of them left the scene there (vertex_rows then reads its rows as they are)."""
    reached = sub.length > j
    live = sub.live.get(j)
    if live is not None and j not in sub.esc and len(live[0]) == np.count_nonzero(reached):
        return live[0]
    return np.flatnonzero(reached)


def finish(scene, sub: Subpath, heuristic: str, forward: bool = False) -> None:
    """Fill pdf_rev, v and S from the stored vertices (see the module docstring); with
    `forward`, recompute the links and pdf_fwd from the vertices as well (for subpaths built
    by hand: the walk stores the densities it sampled with)."""
    L = sub.length
    if forward:
        link(sub)
    # the geometry factor of every edge at its earlier end (connections use it too)
    g_rev = np.zeros((sub.V, sub.N), np.float64)
    sub.g_rev = g_rev
    for j in range(1, sub.V):
        idx = _reached(sub, j)
        if not len(idx):
            break
        if forward:
            w = vertex_rows(sub, "wprev", j, idx)     # from vertex j towards j-1
            cos_j = vertex_cos(sub, j, idx, -w)
            pdf = sub.pdf_dir0[idx] if j == 1 else bsdf_pdf_at(scene, sub, j - 1, idx, vertex_rows(sub, "wprev", j - 1, idx), -w)
            sub.pdf_fwd[j][idx] = pdf * cos_j / at(sub.d2prev, j, idx)
        if j == 1:            # vertex 0 is an endpoint: its cosine is the emitter's or the lens's
            g_rev[1][idx] = vertex_cos(sub, 0, idx, vertex_rows(sub, "wprev", 1, idx)) / at(sub.d2prev, 1, idx)
        else:
            _reverse(scene, sub, j, idx, g_rev)
    _nee_rescale(scene, sub)
    # connectability flags and running MIS sums
    sub.v[0] = sub.hittable0
    sub.v[1:] = ~sub.delta[1:] & ~sub.delta[:-1]
    # r = pdf_rev / pdf_fwd, 0 where pdf_fwd = 0 (densities are never negative), for the
    # slots some path can use: S[j] needs j <= length-3 (pdf_rev[j] is intrinsic only up
    # to there); arithmetic, as np.divide(where=) is slow
    J = max(int(L.max()) - 2, 0) if sub.N else 0
    kernels.mis_sums(sub.pdf_fwd, sub.pdf_rev, sub.v, sub.S, J, kernels.HEURISTIC_CODE[heuristic])


def _reverse(scene, sub: Subpath, j: int, idx, g_rev) -> None:
    """finish's step for slot j >= 2 by one kernel (core.connections.reverse): g_rev at j
    and the reverse area density of vertex j-2 through vertex j-1, for the paths idx that
    reached slot j (a surface there, or a direction: they left the scene)."""
    mt = scene.table.compiled()
    for part, w in _wprev_parts(sub, j, idx):
        prev = slot_vertex(sub, j - 1, part)
        connections.reverse(kernel_batch(w), np.arange(len(part)), prev, part, sub.delta[j - 1], mt,
                            sub.d2prev[j], g_rev[j - 1], g_rev[j], sub.pdf_rev[j - 2])


def _wprev_parts(sub: Subpath, j: int, idx):
    """[(paths, their wprev rows at slot j)] covering idx: the walk's own rows (the paths
    that hit a surface at j, then those that left the scene there) where it kept them all,
    else the rows of idx gathered."""
    live = sub.live.get(j)
    if live is not None and live[1].get("wprev") is not None:
        parts = [(live[0], live[1]["wprev"])]
        esc = sub.esc.get(j)
        if esc is not None:
            parts.append((esc[0], esc[1].get("wprev")))
        if all(w is not None for _, w in parts) and sum(len(p) for p, _ in parts) == len(idx):
            return parts
    return [(idx, vertex_rows(sub, "wprev", j, idx))]


_VERTEX_ROWS = ("p", "ng", "ns", "wprev", "beta", "color", "inputs")


def slot_vertex(sub: Subpath, j: int, idx, pos=None) -> connections.Vertex:
    """Vertex slot j of paths idx as the compiled kernels read it (core.connections.Vertex,
    the i-th of idx at row pos[i]): the walk's own rows where it kept them all (pos: the
    rows of idx there, when the caller has them), else the rows gathered (subpaths built
    by hand, fields read since)."""
    live = sub.live.get(j)
    if live is not None and all(k in live[1] for k in _VERTEX_ROWS):
        if pos is None:
            pos = _live_pos(sub, j, idx)
        if pos is not None:
            pos = np.arange(len(idx)) if isinstance(pos, str) else pos
            f = [kernel_batch(live[1][k]) for k in _VERTEX_ROWS]
            return connections.Vertex(*f, pos, sub.mat[j], sub.tri[j])
    f = [kernel_batch(vertex_rows(sub, k, j, idx)) for k in _VERTEX_ROWS]
    return connections.Vertex(*f, np.arange(len(idx)), sub.mat[j], sub.tri[j])


def camera_subpath(scene, pixel: np.ndarray, rng, max_vertices: int, rr_start: int, heuristic: str | None,
                   specular_only: bool = False) -> Subpath:
    """Trace camera subpaths through crop pixels `pixel`; vertex 0 is on the sensor (the
    pinhole, a lens point, or the orthographic camera's direction).
    W_e cos / pdf = 1 for the primary ray, so vertex 1 receives beta = 1. `heuristic`
    None skips the MIS bookkeeping (path and light tracing need only forward densities);
    `specular_only`: see random_walk."""
    cam = scene.camera
    sub = Subpath(max_vertices, len(pixel))
    sub.pixel = pixel
    o, d, p0, pdf_pos, pdf_d = cam.generate(pixel, rng)
    o, reach = cam.clip_rays(o, d)            # the camera sees its clipping range only
    n0 = full_vectors(len(pixel), -cam.forward if cam.inf else cam.forward)
    sub.store(0, np.arange(len(pixel)), p=p0, ng=n0, ns=n0, beta=full_vectors(len(pixel), ONE))
    sub.length[:] = 1
    sub.pdf_fwd[0] = pdf_pos                   # 1 for the pinhole's delta position
    sub.pdf_dir0 = pdf_d
    sub.hittable0[:] = cam.hittable
    sub.inf0[:] = cam.inf
    sub.area0 = cam.area0
    random_walk(scene, sub, o, d, full_vectors(len(pixel), ONE), bsdfs.RADIANCE, rng, rr_start, max_vertices, reach,
                specular_only)
    if heuristic is not None:
        finish(scene, sub, heuristic)
    return sub


def light_subpath(scene, n: int, rng, max_vertices: int, rr_start: int, heuristic: str | None) -> Subpath:
    """Trace light subpaths from emitters chosen by power; vertex 0 is on the emitter (or a
    direction at infinity) and carries beta = 1 / (selection x position density)."""
    sub = Subpath(max_vertices, n)
    rec, d, pdf_d = scene.emitters.sample_emission(uniform(rng, n, 5, sampling.EMIT, sampling.EMISSION))
    sub.light = rec
    sub.tri[0] = rec.tri
    # a zero density (a direction rounded onto a black pixel or the pole): a dead path
    beta0 = np.divide(1.0, rec.pdf_origin, out=np.zeros(n), where=rec.pdf_origin > 0).astype(np.float32)
    sub.store(0, np.arange(n), p=rec.p, ng=rec.n, ns=rec.n, beta=stack3(beta0, beta0, beta0))
    sub.length[:] = 1
    sub.pdf_fwd[0] = rec.pdf_origin
    sub.pdf_dir0 = pdf_d
    sub.hittable0 = ~rec.is_point & ~rec.delta_dir
    sub.inf0 = rec.inf.copy()
    ok = pdf_d > 0
    beta1 = scale(emitted_cos(rec, d), beta0 / np.where(ok, pdf_d, 1))
    o = scene.offset(rec.p, rec.n, d, rec.tri)
    random_walk(scene, sub, o, d, beta1.astype(np.float32), bsdfs.IMPORTANCE, rng, rr_start, max_vertices)
    if heuristic is not None:
        finish(scene, sub, heuristic)
    return sub
