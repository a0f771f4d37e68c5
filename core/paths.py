"""Subpaths as structure-of-arrays and the one random walk both camera and light use.

A Subpath holds V vertex slots for N paths; vertex 0 is the endpoint on the sensor or the
emitter. Per vertex it stores the position, normals, material, throughput `beta`, the
`delta` flag (the lobe sampled there was specular), and, once `finish` has run:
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

from . import bsdfs
from .emitters import cos_at, emitted_cos, take
from .geometry import dot

BALANCE, POWER, UNIFORM = "balance", "power", "uniform"


def mis_power(r: np.ndarray, heuristic: str) -> np.ndarray:
    if heuristic == BALANCE:
        return r
    if heuristic == POWER:
        return r * r
    if heuristic == UNIFORM:
        return (r > 0).astype(np.float64)
    raise ValueError(f"unknown MIS heuristic {heuristic!r}")


class Subpath:
    def __init__(self, V: int, N: int):
        self.V, self.N = V, N
        self.p = np.zeros((V, N, 3), np.float32)
        self.ng = np.zeros((V, N, 3), np.float32)
        self.ns = np.zeros((V, N, 3), np.float32)
        self.mat = np.full((V, N), -1, np.int32)
        self.tri = np.full((V, N), -1, np.int32)
        self.color = np.zeros((V, N, 3), np.float32)    # shading colour at each vertex
        self.wprev = np.zeros((V, N, 3), np.float32)   # unit direction from vertex j to j-1
        self.d2prev = np.ones((V, N), np.float64)      # squared distance from vertex j to j-1
        self.beta = np.zeros((V, N, 3), np.float32)
        self.delta = np.zeros((V, N), bool)
        self.length = np.zeros(N, np.int32)
        self.pdf_fwd = np.zeros((V, N), np.float64)
        self.pdf_rev = np.zeros((V, N), np.float64)
        self.v = np.zeros((V, N), bool)
        self.S = np.zeros((V, N), np.float64)
        self.pdf_dir0 = np.zeros(N, np.float64)    # solid-angle density of the first direction
        self.hittable0 = np.zeros(N, bool)         # endpoint can be hit by the other side
        self.light = None                          # EmitterSample of vertex 0 (light paths)
        self.pixel = None                          # crop pixel of each camera path


def _adjoint_correction(wg, ws, ns, ng):
    """Veach's shading-normal factor for light paths: |wg.ns| |ws.ng| / (|wg.ng| |ws.ns|)."""
    num = np.abs(dot(wg, ns)) * np.abs(dot(ws, ng))
    den = np.abs(dot(wg, ng)) * np.abs(dot(ws, ns))
    return np.where(den > 0, num / np.where(den > 0, den, 1), 0).astype(np.float32)


def random_walk(scene, sub: Subpath, o, d, beta, mode, rng, rr_start: int, max_vertices: int) -> None:
    """Extend every path from vertex 0 along rays (o, d) carrying throughput `beta` (the
    value vertex 1 receives); sub.pdf_dir0 is the density of d. Fills vertices 1.. with
    their forward area densities until a miss, absorption, Russian roulette or max_vertices."""
    idx = np.arange(sub.N)
    pdf_dir = sub.pdf_dir0
    depth = 1
    while len(idx) and depth < max_vertices:
        tri, dist, u, v = scene.accel.intersect(o, d, "light" if mode == bsdfs.IMPORTANCE else "camera")
        hit = tri >= 0
        if not hit.all():
            idx, d, beta, pdf_dir = idx[hit], d[hit], beta[hit], pdf_dir[hit]
            tri, dist, u, v = tri[hit], dist[hit], u[hit], v[hit]
        if not len(idx):
            break
        s = scene.surface(tri, u, v)
        # distance between the stored vertices, not from the offset ray origin, so forward
        # and reverse densities see the same geometry
        seg = sub.p[depth - 1, idx] - s.p
        d2 = np.maximum(dot(seg, seg).astype(np.float64), 1e-30)
        dist = np.sqrt(d2)
        wprev = (seg / dist.astype(np.float32)[:, None]).astype(np.float32)
        sub.wprev[depth, idx], sub.d2prev[depth, idx] = wprev, d2
        sub.pdf_fwd[depth, idx] = pdf_dir * np.abs(dot(wprev, s.ng)) / d2
        sub.p[depth, idx], sub.ng[depth, idx], sub.ns[depth, idx] = s.p, s.ng, s.ns
        sub.mat[depth, idx] = s.mat
        sub.tri[depth, idx] = s.tri
        sub.beta[depth, idx] = beta
        sub.length[idx] = depth + 1
        m = scene.bsdf_params(s.mat)
        sub.color[depth, idx] = m.color
        sub.delta[depth, idx] = bsdfs.is_delta(m.kind)
        if depth + 1 >= max_vertices:
            break
        wg = wprev
        rnd = rng.random((len(idx), 4), dtype=np.float32)
        ws, weight, pdf, delta = bsdfs.sample(m, wg, s.ns, s.ng, rnd[:, :3], mode)
        sub.delta[depth, idx] = delta
        if mode == bsdfs.IMPORTANCE:
            weight = weight * _adjoint_correction(wg, ws, s.ns, s.ng)[:, None]
        alive = (weight.max(axis=1) > 0) & (pdf > 0)
        if depth >= rr_start:
            q = np.minimum(weight.max(axis=1), 1.0)
            alive &= rnd[:, 3] < q
            weight = weight / np.where(q > 0, q, 1)[:, None]
        keep = np.nonzero(alive)[0]
        idx = idx[keep]
        pdf_dir = pdf[keep]
        beta = (beta[keep] * weight[keep]).astype(np.float32)
        d = np.ascontiguousarray(ws[keep])
        o = scene.offset(s.p[keep], s.ng[keep], d)
        depth += 1


def _dir(a, b):
    w = b - a
    d2 = dot(w, w).astype(np.float64)
    return w / np.sqrt(np.maximum(d2, 1e-30))[:, None].astype(np.float32), d2


def vertex_cos(sub: Subpath, j: int, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """|cos| at vertex j for converting a density to area there (endpoints: see emitters)."""
    if j == 0 and sub.light is not None:
        return cos_at(take(sub.light, idx), w)
    if j == 0:
        return np.ones(len(idx))      # the pinhole: a delta position, never converted
    return np.abs(dot(w, sub.ng[j, idx])).astype(np.float64)


def bsdf_pdf_at(scene, sub: Subpath, j: int, idx, w_given, w_sampled):
    m = vertex_bsdf(scene, sub, j, idx)
    return bsdfs.pdf(m, w_given, w_sampled, sub.ns[j, idx], sub.ng[j, idx])


def vertex_bsdf(scene, sub: Subpath, j: int, idx) -> bsdfs.BsdfParams:
    return scene.bsdf_params(sub.mat[j, idx], sub.color[j, idx])


def link(sub: Subpath) -> None:
    """wprev and d2prev from the vertex positions (the walk stores them as it goes; this
    serves subpaths built by hand)."""
    for j in range(1, sub.V):
        w, d2 = _dir(sub.p[j], sub.p[j - 1])
        sub.wprev[j], sub.d2prev[j] = w, d2


def finish(scene, sub: Subpath, heuristic: str, forward: bool = False) -> None:
    """Fill pdf_rev, v and S from the stored vertices (see the module docstring); with
    `forward`, recompute the links and pdf_fwd from the vertices as well (for subpaths built
    by hand: the walk stores the densities it sampled with)."""
    L = sub.length
    if forward:
        link(sub)
    for j in range(1, sub.V):
        idx = np.nonzero(L > j)[0]
        if not len(idx):
            break
        if j < 2 and not forward:
            continue
        w = -sub.wprev[j, idx]                      # from vertex j-1 towards j
        if j >= 2:
            w_back, d2p = sub.wprev[j - 1, idx], sub.d2prev[j - 1, idx]
        if forward:
            cos_j = np.abs(dot(w, sub.ng[j, idx])).astype(np.float64)
            pdf = sub.pdf_dir0[idx] if j == 1 else bsdf_pdf_at(scene, sub, j - 1, idx, w_back, w)
            sub.pdf_fwd[j, idx] = pdf * cos_j / sub.d2prev[j, idx]
        # reverse density of vertex j-2 through vertex j-1 (needs vertex j as given direction)
        if j >= 2:
            pdf_r = bsdf_pdf_at(scene, sub, j - 1, idx, w, w_back)
            sub.pdf_rev[j - 2, idx] = pdf_r * vertex_cos(sub, j - 2, idx, w_back) / d2p
    # connectability flags and running MIS sums
    sub.v[0] = sub.hittable0
    sub.v[1:] = ~sub.delta[1:] & ~sub.delta[:-1]
    r = np.divide(sub.pdf_rev, sub.pdf_fwd, out=np.zeros_like(sub.pdf_rev), where=sub.pdf_fwd > 0)
    m = mis_power(r, heuristic)
    prev = np.zeros(sub.N)
    for j in range(sub.V):
        valid = L - 3 >= j          # pdf_rev[j] is intrinsic only up to length-3
        sub.S[j] = np.where(valid, m[j] * (sub.v[j] + prev), 0.0)
        prev = sub.S[j]


def camera_subpath(scene, pixel: np.ndarray, rng, max_vertices: int, rr_start: int, heuristic: str | None) -> Subpath:
    """Trace camera subpaths through crop pixels `pixel`; vertex 0 is the pinhole.
    W_e cos / pdf = 1 for the primary ray, so vertex 1 receives beta = 1. `heuristic`
    None skips the MIS bookkeeping (path and light tracing need only forward densities)."""
    cam = scene.camera
    sub = Subpath(max_vertices, len(pixel))
    sub.pixel = pixel
    o, d, _ = cam.sample_rays(pixel, rng.random((len(pixel), 2), dtype=np.float32))
    sub.p[0] = cam.position
    sub.ng[0] = sub.ns[0] = cam.forward
    sub.beta[0] = 1.0
    sub.length[:] = 1
    sub.pdf_fwd[0] = 1.0                       # the pinhole: a delta position
    sub.pdf_dir0 = cam.pdf_dir(d)
    sub.hittable0[:] = not cam.delta_position
    random_walk(scene, sub, o, d, np.ones((len(pixel), 3), np.float32), bsdfs.RADIANCE, rng, rr_start, max_vertices)
    if heuristic is not None:
        finish(scene, sub, heuristic)
    return sub


def light_subpath(scene, n: int, rng, max_vertices: int, rr_start: int, heuristic: str | None) -> Subpath:
    """Trace light subpaths from emitters chosen by power; vertex 0 is on the emitter and
    carries beta = 1 / (selection x position density)."""
    sub = Subpath(max_vertices, n)
    rec, d, pdf_d = scene.emitters.sample_emission(rng.random((n, 5), dtype=np.float32))
    sub.light = rec
    sub.p[0], sub.ng[0], sub.ns[0] = rec.p, rec.n, rec.n
    sub.tri[0] = rec.tri
    beta0 = (1.0 / rec.pdf_origin).astype(np.float32)
    sub.beta[0] = beta0[:, None]
    sub.length[:] = 1
    sub.pdf_fwd[0] = rec.pdf_origin
    sub.pdf_dir0 = pdf_d
    sub.hittable0 = ~rec.is_point
    ok = pdf_d > 0
    beta1 = emitted_cos(rec, d) * (beta0 / np.where(ok, pdf_d, 1)).astype(np.float32)[:, None]
    o = scene.offset(rec.p, rec.n, d)
    random_walk(scene, sub, o, d, beta1.astype(np.float32), bsdfs.IMPORTANCE, rng, rr_start, max_vertices)
    if heuristic is not None:
        finish(scene, sub, heuristic)
    return sub
