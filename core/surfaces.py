"""Surface points, compiled: where a ray's hit lies, its normals, material and shading
colour, and the walk's step that turns Embree's hits into stored vertices.

The geometry is one record (Geometry, built once per PreparedScene): per triangle its
corner p0 and edges e1, e2 (float32: the point from its barycentrics carries the
triangle's rounding, not the ray origin's), unit normal, vertex normals where the mesh is
smooth, UVs, vertex colours, tangents and the part (object) it belongs to; per material its colour,
its alpha (core.transparency) and its shader programs (core.shaders; -1: none); the programs' code and data, the
per-part data their inputs read and the textures packed into one array of texels (RGBA,
rows from v = 0, each at tex_start with its width and height).

    surface_point(g, t, u, v) -> (p, ng, ns, mat, color)
        p, ng, ns: 3-tuples of float32 (ns the interpolated vertex normal, normalised and
        turned into ng's hemisphere; ng where the triangle is flat), color: float32 RGB,
        the material's colour. Where a material has shader programs, a second pass over
        the batch (core.shaders.run.shade_rows) writes its colour, its BSDF inputs
        (Hits.inputs, not written here: only those materials read them) and its mapped
        shading normal: a scene without programs never compiles them."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .bsdfs.vec import borrowed
from .kernels import _jit

Geometry = namedtuple("Geometry", "p0 e1 e2 ng smooth vn tri_mat mat_color mat_valid_normal mat_alpha tri_uv tri_col "
                                  "tri_has_col "
                                  "tri_tan tri_part "
                                  "mat_prog prog_start prog_len prog_dstart prog_istart prog_code prog_data "
                                  "prog_images part_inv part_normal part_texspace part_info "
                                  "tex_texels tex_start tex_w tex_h tex_decode")


def placeholder() -> Geometry:
    """A Geometry record of no scene, of the types a scene's has (emitters built without a
    scene hold it: their kernels compile once whatever they are given)."""
    f3 = lambda: np.zeros((2, 3), np.float32, order="F")
    z = lambda dt, *shape: np.zeros(shape or (0,), dt)
    return Geometry(f3(), f3(), f3(), f3(), z(bool), z(np.float32, 0, 3, 3), z(np.int32), f3(), z(bool),
                    z(np.float32), z(np.float32, 0, 3, 2), z(np.float32, 0, 3, 3), z(bool), z(np.float32, 0, 3, 4), z(np.int32),
                    z(np.int64, 0, 5), z(np.int64), z(np.int64), z(np.int64), z(np.int64), z(np.int32, 0, 10),
                    z(np.float32), z(np.int64), z(np.float32, 0, 3, 4), z(np.float32, 0, 3, 3),
                    z(np.float32, 0, 2, 3), z(np.float32, 0, 7), z(np.float32), z(np.int64), z(np.int64),
                    z(np.int64), z(bool))


def geometry(prep, like=None) -> Geometry:
    """The Geometry record of a PreparedScene (`like`: another one, whose texels are kept
    when its texture arrays are the same objects)."""
    sh = prep.shaders
    start, w, h = [], [], []
    at = 0
    for img in sh.textures:
        start.append(at)
        h.append(img.shape[0])
        w.append(img.shape[1])
        at += img.size
    i64 = lambda a: np.array(a, np.int64)
    old = like.shaders.textures if like is not None else ()
    if like is not None and len(old) == len(sh.textures) and all(a is b for a, b in zip(old, sh.textures)):
        all_texels = like.geometry.tex_texels
    else:
        all_texels = np.concatenate([np.zeros(0, np.float32)] + [t.reshape(-1) for t in sh.textures])
    c = np.ascontiguousarray
    return Geometry(prep.p0, prep.e1, prep.e2, prep.ng, c(prep.has_normals, bool), c(prep.vn, np.float32),
                    c(prep.tri_mat, np.int32), prep.mat_color, c(prep.mat_valid_normal, bool),
                    c(prep.mat_alpha, np.float32), c(prep.tri_uv, np.float32), c(prep.tri_col, np.float32), c(prep.tri_has_col, bool),
                    c(prep.tri_tan, np.float32), prep.tri_part, sh.mat_prog, sh.prog_start, sh.prog_len,
                    sh.prog_dstart, sh.prog_istart, sh.code, sh.data, sh.prog_images, *prep.part_arrays,
                    all_texels, i64(start), i64(w), i64(h), sh.tex_decode)


def _shading_normal(g, t, u, v, ng):
    """The interpolated vertex normal of smooth triangle t, unit, in ng's hemisphere (the
    winding defines outside); ng where it vanishes."""
    w0 = np.float32(1.0) - u - v
    vn = g.vn
    n = (w0 * vn[t, 0, 0] + u * vn[t, 1, 0] + v * vn[t, 2, 0], w0 * vn[t, 0, 1] + u * vn[t, 1, 1] + v * vn[t, 2, 1],
         w0 * vn[t, 0, 2] + u * vn[t, 1, 2] + v * vn[t, 2, 2])
    ln = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if not ln > 0:
        return ng
    s = np.float32(1.0) / ln
    if (n[0] * ng[0] + n[1] * ng[1] + n[2] * ng[2]) < 0:
        s = -s
    return (n[0] * s, n[1] * s, n[2] * s)


shading_normal = _jit(_shading_normal, inline="always")


def _surface_point(g, t, u, v):
    px = g.p0[t, 0] + g.e1[t, 0] * u + g.e2[t, 0] * v
    py = g.p0[t, 1] + g.e1[t, 1] * u + g.e2[t, 1] * v
    pz = g.p0[t, 2] + g.e1[t, 2] * u + g.e2[t, 2] * v
    ng = (g.ng[t, 0], g.ng[t, 1], g.ng[t, 2])
    ns = shading_normal(g, t, u, v, ng) if g.smooth[t] else ng
    mat = g.tri_mat[t]
    return (px, py, pz), ng, ns, mat, (g.mat_color[mat, 0], g.mat_color[mat, 1], g.mat_color[mat, 2])


surface_point = _jit(_surface_point, inline="always")


def _point_rows(g, tri, u, v, p):
    """surface_point's positions for a batch (the lights' crossing points)."""
    g = borrowed(g)
    for i in range(len(tri)):
        t = tri[i]
        for c in range(3):
            p[i, c] = g.p0[t, c] + g.e1[t, c] * u[i] + g.e2[t, c] * v[i]


point_rows = _jit(_point_rows)


def _surface_rows(g, tri, u, v, p, ng, ns, mat, color):
    """surface_point for a batch."""
    g = borrowed(g)
    for i in range(len(tri)):
        q, n_g, n_s, mat[i], col = surface_point(g, tri[i], u[i], v[i])
        for c in range(3):
            p[i, c], ng[i, c], ns[i, c], color[i, c] = q[c], n_g[c], n_s[c], col[c]


surface_rows = _jit(_surface_rows)

# What the walk's step reads of its rays and writes: the rays (path, direction, the
# vertex they left, its density, the throughput and whether that vertex is at infinity),
# the subpath's slot `depth` (per-path rows of its (V, N) arrays and the lengths), and the
# hits, compacted to the front.
Rays = namedtuple("Rays", "idx d prev_p pdf_dir beta inf_prev")
Slot = namedtuple("Slot", "depth d2prev pdf_fwd mat tri length")
Hits = namedtuple("Hits", "idx tri mat p ng ns wprev cg cs color beta bc u v inputs")


def hits_out(n: int) -> Hits:
    vec = lambda: np.empty((n, 3), np.float32, order="F")
    return Hits(np.empty(n, np.intp), np.empty(n, np.intp), np.empty(n, np.int32), vec(), vec(), vec(), vec(),
                np.empty(n, np.float32), np.empty(n, np.float32), vec(), vec(), vec(), np.empty(n, np.float32),
                np.empty(n, np.float32), vec())


def _link_back(rays, i, p):
    """The unit direction from hit point p back to ray i's vertex and their squared
    distance (float32 arithmetic, the distance in float64); a vertex at infinity: -d, 1."""
    if rays.inf_prev[i]:
        return -rays.d[i, 0], -rays.d[i, 1], -rays.d[i, 2], 1.0
    sx, sy, sz = rays.prev_p[i, 0] - p[0], rays.prev_p[i, 1] - p[1], rays.prev_p[i, 2] - p[2]
    d2 = max(np.float64(sx * sx + sy * sy + sz * sz), 1e-30)
    inv = np.float32(1.0) / np.sqrt(np.float32(d2))
    return sx * inv, sy * inv, sz * inv, d2


link_back = _jit(_link_back, inline="always")


def _surface_hits(g, tri, u, v, rays, slot, out):
    """The walk's step from Embree's hits to stored vertices: for every ray i that hit
    triangle tri[i], the surface point, the link back to the previous vertex, the cosines
    of that direction with ng and ns and the forward area density; slot `depth` of the
    subpath is written for path rays.idx[i]. Returns the hit count."""
    g, rays, slot, out = borrowed(g), borrowed(rays), borrowed(slot), borrowed(out)
    m = 0
    for i in range(len(tri)):
        t = tri[i]
        if t < 0:
            continue
        k = rays.idx[i]
        p, ng, ns, mat, color = surface_point(g, t, u[i], v[i])
        wx, wy, wz, d2 = link_back(rays, i, p)
        cg = wx * ng[0] + wy * ng[1] + wz * ng[2]
        slot.d2prev[k] = d2
        slot.pdf_fwd[k] = rays.pdf_dir[i] * np.float64(abs(cg)) / d2
        slot.mat[k] = mat
        slot.tri[k] = t
        slot.length[k] = slot.depth + 1
        out.idx[m], out.tri[m], out.mat[m] = k, t, mat
        out.u[m], out.v[m] = u[i], v[i]
        out.cg[m] = cg
        out.cs[m] = wx * ns[0] + wy * ns[1] + wz * ns[2]
        w = (wx, wy, wz)
        for c in range(3):
            out.p[m, c], out.ng[m, c], out.ns[m, c], out.wprev[m, c] = p[c], ng[c], ns[c], w[c]
            out.color[m, c] = color[c]
            out.beta[m, c] = rays.beta[i, c]
            out.bc[m, c] = rays.beta[i, c] * color[c]
        m += 1
    return m


surface_hits = _jit(_surface_hits)


def _crossing_links(rays, sel, p, n, seen, keep, w, d2, fwd):
    """Rays sel[i] crossing a light at point p[i] (its normal n[i]): those whose emitting
    side faces the ray (and that the camera may see: seen[i]) are kept, linked back to the
    ray's vertex and given the forward area density there, as surface_hits links a hit.
    Writes the kept rows (i, w, d2, fwd) to the front; returns their count."""
    m = 0
    for i in range(len(sel)):
        r = sel[i]
        if not (n[i, 0] * rays.d[r, 0] + n[i, 1] * rays.d[r, 1] + n[i, 2] * rays.d[r, 2] < 0 and seen[i]):
            continue
        wx, wy, wz, dd = link_back(rays, r, (p[i, 0], p[i, 1], p[i, 2]))
        keep[m], d2[m] = i, dd
        w[m, 0], w[m, 1], w[m, 2] = wx, wy, wz
        fwd[m] = rays.pdf_dir[r] * np.float64(abs(wx * n[i, 0] + wy * n[i, 1] + wz * n[i, 2])) / dd
        m += 1
    return m


crossing_links = _jit(_crossing_links)
