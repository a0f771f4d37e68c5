"""Alpha: surfaces rays pass straight through with probability 1 - alpha (Material.alpha, or
its alpha program per point), on every ray the renderer traces: the walks' rays of camera
and light paths and the shadow rays of every connection.

A surface of alpha a is stochastic geometry: a ray that meets it at a point keeps the hit
with probability a and passes on unchanged otherwise, so a vertex is never formed where a
path passes, and the throughput stays as it is either way (the pass has probability and
weight 1 - a; a kept hit's BSDF is the surface's own, the expectation a f). The densities
of the techniques stay those of the surface itself; every technique sees the geometry each
of its rays draws, and the MIS weights, which depend on densities alone, sum to one over
each drawing, so the combination is unbiased (pbrt-v4 treats alpha so). The draw of a
ray at a surface is a hash of the ray and the triangle: the same ray always draws the
same, whichever thread traces it.

A ray passes at most `max_layers` surfaces (Cycles' Transparent bounces); the next one
holds it, as an opaque surface would.

TransparentAccel wraps an Accel (core.accel): its closest hits and its occlusion queries
follow rays through the surfaces they pass; everything else is the Accel's own."""
from __future__ import annotations

import numpy as np

from .bsdfs.vec import borrowed
from .geometry import columns
from .kernels import _jit, spawn_step
from .shaders.run import shade_at
from .shaders.tables import ALPHA

_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB))


def _alpha_at(g, t, u, v):
    """The alpha of triangle t's material at barycentrics (u, v): its program's first
    component clamped to [0, 1] (NaN: 0), else its table value."""
    mat = g.tri_mat[t]
    prog = g.mat_prog[mat, ALPHA]
    if prog < 0:
        return np.float64(g.mat_alpha[mat])
    a = np.float64(shade_at(g, prog, t, u, v)[0])
    return min(a, 1.0) if a > 0.0 else 0.0


alpha_at = _jit(_alpha_at)


def _passes(g, tri_bound, tri, u, v, o, d, xi, hidden, origin, advance):
    """For the rays i that hit triangle tri[i] (barycentrics u, v) from origins o along d:
    whether they pass the surface there (hidden[k]: the triangle is not there for these
    rays, an empty `hidden` none is; else xi[i], their draw, >= its alpha); where they do,
    the origin beyond it to go on from and how far along d that origin lies from o."""
    g = borrowed(g)
    out = np.zeros(len(tri), np.bool_)
    for i in range(len(tri)):
        k = tri[i]
        if k < 0:
            continue
        if not (len(hidden) > 0 and hidden[k]):
            if g.mat_alpha[g.tri_mat[k]] >= 1.0 and g.mat_prog[g.tri_mat[k], ALPHA] < 0:
                continue
            if xi[i] < alpha_at(g, k, u[i], v[i]):
                continue
        out[i] = True
        px = g.p0[k, 0] + g.e1[k, 0] * u[i] + g.e2[k, 0] * v[i]
        py = g.p0[k, 1] + g.e1[k, 1] * u[i] + g.e2[k, 1] * v[i]
        pz = g.p0[k, 2] + g.e1[k, 2] * u[i] + g.e2[k, 2] * v[i]
        nx, ny, nz = g.ng[k, 0], g.ng[k, 1], g.ng[k, 2]
        # beyond the surface: off it on the far side from the ray's origin
        e = spawn_step(px, py, pz, nx, ny, nz, d[i, 0] * nx + d[i, 1] * ny + d[i, 2] * nz, tri_bound[k])
        origin[i, 0], origin[i, 1], origin[i, 2] = px + nx * e, py + ny * e, pz + nz * e
        advance[i] = ((np.float64(origin[i, 0]) - o[i, 0]) * d[i, 0] + (np.float64(origin[i, 1]) - o[i, 1]) * d[i, 1]
                      + (np.float64(origin[i, 2]) - o[i, 2]) * d[i, 2])
    return out


passes = _jit(_passes)


def draws(o: np.ndarray, d: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Uniform draws in [0, 1), one per ray: a hash of its origin's and direction's float32
    bits and the triangle it met."""
    bits = np.concatenate([np.ascontiguousarray(o, np.float32).view(np.uint32),
                           np.ascontiguousarray(d, np.float32).view(np.uint32)], axis=1).astype(np.uint64)
    h = np.asarray(tri, np.uint64) * _MIX[0]
    with np.errstate(over="ignore"):
        for j in range(bits.shape[1]):
            h = (h ^ bits[:, j]) * _MIX[1]
            h ^= h >> np.uint64(31)
        h = (h ^ (h >> np.uint64(29))) * _MIX[2]
        h ^= h >> np.uint64(32)
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


NONE_HIDDEN = np.zeros(0, np.bool_)


class TransparentAccel:
    """An Accel whose queries pass through surfaces by their alpha (geometry: the scene's
    core.surfaces.Geometry, tri_bound: PreparedScene.tri_bound; `alpha`: some surface has
    alpha) and, for rays of the camera's own edge (camera_edge: a camera ray, or the
    shadow ray of a light vertex joined to the sensor), through the triangles hidden from
    the camera (`hidden`, per triangle; None: none)."""

    def __init__(self, accel, geometry, tri_bound, max_layers: int = 64, alpha: bool = True, hidden=None):
        self.accel, self.geometry, self.tri_bound = accel, geometry, np.ascontiguousarray(tri_bound, np.float32)
        self.max_layers = int(max_layers)
        self.alpha = bool(alpha)
        self.hidden = NONE_HIDDEN if hidden is None else np.ascontiguousarray(hidden, np.bool_)

    def _hidden(self, camera_edge):
        """The hidden flags a query passes (None: the query passes nothing, Embree's own)."""
        if camera_edge and len(self.hidden):
            return self.hidden
        return NONE_HIDDEN if self.alpha else None

    def __getattr__(self, name):
        return getattr(self.accel, name)

    def _through(self, o, d, tri, t, u, v, todo, query, hidden):
        """Rays `todo` (rows of o, d whose first hits are tri, t, u, v) followed through
        the surfaces they pass: `query(origins, dirs, rows)` gives the next hits of rows
        from new origins. Updates tri, t (from the first origin), u, v in place."""
        for _ in range(self.max_layers):
            if not len(todo):
                return
            oo, dd = o[todo], d[todo]
            origin, advance = np.empty((len(todo), 3), np.float32), np.empty(len(todo))
            go = passes(self.geometry, self.tri_bound, tri[todo], u[todo], v[todo], oo, dd, draws(oo, dd, tri[todo]),
                        hidden, origin, advance)
            todo, origin, advance = todo[go], origin[go], advance[go]
            if not len(todo):
                return
            nt, nd, nu, nv = query(origin, d[todo], todo, advance)
            tri[todo], u[todo], v[todo] = nt, nu, nv
            t[todo] = np.where(nt >= 0, advance + nd, np.inf).astype(t.dtype)

    def intersect(self, origins, dirs, kind: str = "camera", camera_edge: bool = False):
        hidden = self._hidden(camera_edge)
        if hidden is None:
            return self.accel.intersect(origins, dirs, kind)
        tri, t, u, v = self.accel.intersect(origins, dirs, kind)
        tri, t, u, v = tri.copy(), np.array(t, np.float32), np.array(u, np.float32), np.array(v, np.float32)
        o, d = np.asarray(origins, np.float32), np.asarray(dirs, np.float32)

        def query(origin, dd, rows, advance):
            return self.accel.intersect(columns(origin), columns(dd), kind)

        self._through(o, d, tri, t, u, v, np.flatnonzero(tri >= 0), query, hidden)
        return tri, t, u, v

    def occlusion(self, origins, dirs, tmax, camera_edge: bool = False):
        hidden = self._hidden(camera_edge)
        if hidden is None:
            return self.accel.occlusion(origins, dirs, tmax)
        clear = np.array(self.accel.occlusion(origins, dirs, tmax))
        blocked = np.flatnonzero(clear == 0)
        if not len(blocked):
            return clear
        o, d = np.asarray(origins, np.float32)[blocked], np.asarray(dirs, np.float32)[blocked]
        far = np.maximum(np.asarray(tmax, np.float32)[blocked], 0)
        tri, t, u, v = self.accel.intersect(columns(o), columns(d), "shadow", tmax=far)
        tri, t, u, v = tri.copy(), np.array(t, np.float32), np.array(u, np.float32), np.array(v, np.float32)

        def query(origin, dd, rows, advance):
            rest = np.maximum(far[rows] - advance, 0).astype(np.float32)
            return self.accel.intersect(columns(origin), columns(dd), "shadow", tmax=rest)

        self._through(o, d, tri, t, u, v, np.flatnonzero(tri >= 0), query, hidden)
        clear[blocked[tri < 0]] = 1
        return clear

    def visible(self, origins, dirs, tmax, camera_edge: bool = False):
        return self.occlusion(origins, dirs, tmax, camera_edge) != 0
