"""Technique s = 0, compiled: camera vertex t-1 lies on an emitter (an emissive triangle,
a light's shape, a light at infinity the ray left the scene towards, or a light the ray
crossed on its way there: lights block nothing), and the path's estimate is beta Le
towards vertex t-2, weighted by MIS against the techniques that sample the same path
with light vertices (core.integrators.techniques.hit_emitter chooses the rows). The
emitter's math is core.emitters.dispatch's, the rival next-event estimation's choice of
the emitter is the one core.connections.nee makes (the light tree's pmf at vertex t-2
when the emitters' record holds a tree, else by power).

The kernel reads named records, one row per listed path i (the vector fields (n, 3)
float32, column-major):
  Hit   the emitter points: the scene triangle `tri` or the analytic light `light` each
        lies on (the other -1), its position p and normal n (at infinity n is the
        direction towards the light), the unit direction w from it towards vertex t-2
        and their squared distance d2 (1 from infinity), the throughput beta arriving
        there and the camera walk's density fwd of the point (area; solid angle at
        infinity)
  Prev  vertex t-2: rows p, ng, ns, and `area`: whether a density converts to area
        there by its cosine (not at the pinhole's or the orthographic camera's vertex 0)
  Mis   core.connections.Mis of slot t-1, for the vertices before the point: pdf_fwd,
        delta and v at t-2, S at t-3 (per path of the batch)
  HitOutputs  the rows kept: index into the listed paths, value, weight (float32)
and returns how many rows it kept and how many it dropped as non-finite (the film never
sees them). MIS follows the ratio form of core.integrators.techniques (balance, power or uniform:
h = 0, 1, 2)."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .bsdfs.vec import borrowed
from .emitters.dispatch import emitter_at, emitter_index, emitter_nee_pdf, emitter_terms
from .emitters.light_tree import tree_pmf
from .emitters.table import ENV, SUN, TRI
from .geometry import columns, zero_vectors
from .kernels import _jit, finite, keep, mis, rivals

Hit = namedtuple("Hit", "tri light p n w d2 beta fwd")
Prev = namedtuple("Prev", "p ng ns area")
HitOutputs = namedtuple("HitOutputs", "i value weight")


def batch(a) -> np.ndarray:
    """An (n, 3) field as the kernel reads it: float32, column-major, at least two rows
    (numba types a one-row array as C-contiguous, which would compile the kernel again)."""
    a = columns(a)
    if len(a) >= 2:
        return a
    out = zero_vectors(2)
    out[:len(a)] = a
    return out


def outputs(n: int) -> HitOutputs:
    return HitOutputs(np.empty(n, np.intp), zero_vectors(max(n, 2)), np.empty(n, np.float32))


def _nee_pick(et, by_tree, tree, select, k, kind, li, hit, prev, i, pdf_pos):
    """The area density with which next-event estimation from vertex t-2 picks the point
    of row i (as core.connections.nee picks one: the selection, times the kind's density
    of the point)."""
    xx, xy, xz = np.float64(prev.p[i, 0]), np.float64(prev.p[i, 1]), np.float64(prev.p[i, 2])
    sel = select[k]
    if by_tree:
        sel = tree_pmf(tree, xx, xy, xz, np.float64(prev.ns[i, 0]), np.float64(prev.ns[i, 1]),
                       np.float64(prev.ns[i, 2]), k)
    return sel * emitter_nee_pdf(et, kind, li, xx, xy, xz, hit.p[i, 0], hit.p[i, 1], hit.p[i, 2], hit.n[i, 0],
                                 hit.n[i, 1], hit.n[i, 2], pdf_pos)


nee_pick = _jit(_nee_pick, inline="always")


def _hit_weight(hit, prev, i, k, pick, origin, pdf_dir, h, bpt, hidden, mz):
    """1 / (1 + SC) for row i (path k): the rival s = 1 picks the point with density
    `pick`, the light path's start would be `origin` (hidden: that start cannot be
    joined to the camera); with `bpt` also the techniques with fewer camera vertices,
    through the light path's density of vertex t-2."""
    m_z = 0.0 if hidden else mis(pick / hit.fwd[i], h)
    m_zp = 0.0
    if bpt:
        c = 1.0
        if prev.area:
            c = abs(np.float64(hit.w[i, 0]) * prev.ng[i, 0] + np.float64(hit.w[i, 1]) * prev.ng[i, 1] +
                    np.float64(hit.w[i, 2]) * prev.ng[i, 2])
        # the light path starts by power and area, not as next-event estimation picks
        corr = origin / pick if pick > 0 else 0.0
        m_zp = mis(pdf_dir * c / hit.d2[i] * corr / mz.fwd_prev[k], h)
    return 1.0 / (1.0 + rivals(m_z, m_zp, mz.delta_prev[k], mz.v_prev[k], mz.s_prev[k], mz.has_s))


hit_weight = _jit(_hit_weight, inline="always")


def _emitter_hits(hit, prev, idx, et, h, weighted, bpt, by_nee, no_inf, mz, out):
    """Technique (0, t) for the listed paths idx: the value beta Le(y -> w) and, when
    `weighted` (path tracing's t = 2 and light tracing have no rival), the MIS weight,
    whose rival s = 1 picks y by next-event estimation from vertex t-2 (`by_nee`: t >= 3)
    or as a light path's start joined to the camera (t = 2; `no_inf`: the orthographic
    camera, which no direction at infinity joins)."""
    m, dropped = 0, 0
    hit, prev, et, mz, out = borrowed(hit), borrowed(prev), borrowed(et), borrowed(mz), borrowed(out)
    # the emitters' record read once (not in the loop's branches)
    nl, kinds, select, tree = et.n_lights, et.lights.kind, et.select, et.tree
    by_tree = len(tree.share) > 0
    for i in range(len(idx)):
        k = hit.light[i] if hit.light[i] >= 0 else emitter_index(et, TRI, np.int64(-1), hit.tri[i])
        if k < 0:                               # a triangle that does not emit
            continue
        kind = np.int64(kinds[k]) if k < nl else np.int64(TRI)
        li = k if k < nl else np.int64(-1)
        r, g, b, two_sided, pdf_pos = emitter_at(et, k, hit.p[i, 0], hit.p[i, 1], hit.p[i, 2], hit.n[i, 0],
                                                 hit.n[i, 1], hit.n[i, 2])
        wx, wy, wz = hit.w[i, 0], hit.w[i, 1], hit.w[i, 2]
        c = hit.n[i, 0] * wx + hit.n[i, 1] * wy + hit.n[i, 2] * wz
        f, _, pdf_dir, _ = emitter_terms(et, kind, li, two_sided, c, wx, wy, wz)
        vr = np.float32(hit.beta[i, 0] * r * f)
        vg = np.float32(hit.beta[i, 1] * g * f)
        vb = np.float32(hit.beta[i, 2] * b * f)
        if not max(vr, vg, vb) > 0:
            continue
        wt = 1.0
        if weighted:
            origin = select[k] * pdf_pos
            pick = nee_pick(et, by_tree, tree, select, k, kind, li, hit, prev, i, pdf_pos) if by_nee else origin
            hidden = no_inf and (kind == SUN or kind == ENV)
            wt = hit_weight(hit, prev, i, idx[i], pick, origin, pdf_dir, h, bpt, hidden, mz)
        if not finite(vr, vg, vb, wt):
            dropped += 1
            continue
        keep(m, i, vr, vg, vb, wt, out.i, out.value, out.weight)
        m += 1
    return m, dropped


emitter_hits = _jit(_emitter_hits)
