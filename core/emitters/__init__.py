"""Emitters of radiance: point lights and emissive triangles (meshes, rectangles, disks).

All of them sit in one list from which both light paths and next-event estimation pick an
emitter with probability proportional to its power, so the selection probability is the
same factor in the light-path start pdf, in s = 1 and in s = 0.

A light vertex (the first vertex of a light subpath or a next-event sample) is an
`EmitterSample`; the three functions every technique needs are
    emitted_cos(rec, d)  Le(y -> d) |cos theta_y|   (a point light: its intensity)
    pdf_dir(rec, d)      density of emitting direction d (solid angle)
    cos_at(rec, d)       |cos theta_y| for converting a density to area at y (point: 1)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import luminance
from ..sampling import sample_discrete
from . import point, triangles


@dataclass
class EmitterSample:
    p: np.ndarray            # (N, 3) position
    n: np.ndarray            # (N, 3) geometric normal (zero for point lights)
    L: np.ndarray            # (N, 3) radiance (area) or intensity (point)
    two_sided: np.ndarray    # (N,) bool
    is_point: np.ndarray     # (N,) bool: delta position, never hit by a camera path
    pdf_origin: np.ndarray   # (N,) selection probability x positional density (float64)
    tri: np.ndarray          # (N,) scene triangle of area emitters, -1 for point lights


def take(rec: EmitterSample, idx) -> EmitterSample:
    return EmitterSample(rec.p[idx], rec.n[idx], rec.L[idx], rec.two_sided[idx], rec.is_point[idx],
                         rec.pdf_origin[idx], rec.tri[idx])


def radiance(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    """Le(y -> d) of area emitters (zero behind a one-sided one)."""
    c = np.einsum("ij,ij->i", rec.n, d)
    return rec.L * (rec.two_sided | (c > 0)).astype(np.float32)[:, None]


def emitted_cos(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    c = np.einsum("ij,ij->i", rec.n, d)
    side_ok = rec.two_sided | (c > 0)
    factor = np.where(rec.is_point, 1.0, np.abs(c) * side_ok).astype(np.float32)
    return rec.L * factor[:, None]


def pdf_dir(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    c = np.einsum("ij,ij->i", rec.n, d).astype(np.float64)
    area = np.where(rec.two_sided, 0.5 * np.abs(c), np.maximum(c, 0)) / np.pi
    return np.where(rec.is_point, 1 / (4 * np.pi), area)


def cos_at(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    c = np.abs(np.einsum("ij,ij->i", rec.n, d)).astype(np.float64)
    return np.where(rec.is_point, 1.0, c)


class Emitters:
    def __init__(self, point_pos, point_I, tris: "triangles.EmissiveTriangles"):
        self.point_pos = np.asarray(point_pos, np.float32).reshape(-1, 3)
        self.point_I = np.asarray(point_I, np.float32).reshape(-1, 3)
        self.tris = tris
        self.n_points = len(self.point_pos)
        power = np.concatenate([point.power(self.point_I), tris.power()])
        self.total_power = float(power.sum())
        self.count = len(power)
        if self.total_power > 0:
            self.select = power / self.total_power
            self.cdf = np.cumsum(self.select)
            self.cdf[-1] = 1.0
        else:
            self.select = np.zeros(len(power))
            self.cdf = np.ones(len(power))
        # selection probability of each scene triangle (0 where it does not emit), for s = 0
        self.tri_select = tris.scatter_select(self.select[self.n_points:])

    @property
    def empty(self) -> bool:
        return self.total_power <= 0

    def _pick(self, u):
        idx = sample_discrete(self.cdf, u)
        return idx, idx < self.n_points

    def sample_position(self, u: np.ndarray) -> EmitterSample:
        """A point on an emitter, chosen by power (u: (N, 3)); used by s = 1 and light paths."""
        n = len(u)
        idx, is_pt = self._pick(u[:, 0])
        p = np.zeros((n, 3), np.float32)
        nrm = np.zeros((n, 3), np.float32)
        L = np.zeros((n, 3), np.float32)
        two = np.zeros(n, bool)
        pdf = self.select[idx].astype(np.float64)
        tri = np.full(n, -1, np.int64)
        if self.n_points:
            i = np.nonzero(is_pt)[0]
            p[i], L[i] = self.point_pos[idx[i]], self.point_I[idx[i]]
        i = np.nonzero(~is_pt)[0]
        if len(i):
            k = idx[i] - self.n_points
            p[i], nrm[i], L[i], two[i], dens = self.tris.sample(k, u[i, 1], u[i, 2])
            pdf[i] *= dens
            tri[i] = self.tris.tri_ids[k]
        return EmitterSample(p, nrm, L, two, is_pt, pdf, tri)

    def sample_emission(self, u: np.ndarray):
        """Start of a light path (u: (N, 5)): the light vertex, a direction, its density."""
        rec = self.sample_position(u[:, :3])
        d = np.zeros((len(u), 3), np.float32)
        pt = np.nonzero(rec.is_point)[0]
        if len(pt):
            d[pt] = point.sample_direction(u[pt, 3], u[pt, 4])
        ar = np.nonzero(~rec.is_point)[0]
        if len(ar):
            d[ar] = triangles.sample_direction(rec.n[ar], rec.two_sided[ar], u[ar, 3], u[ar, 4])
        return rec, d, pdf_dir(rec, d)

    def at_hit(self, tri: np.ndarray, p: np.ndarray, ng: np.ndarray) -> EmitterSample:
        """The emitter record of camera-path hits on scene triangles (for s = 0)."""
        L, two, area = self.tris.lookup(tri)
        pdf = self.tri_select[tri] / area
        return EmitterSample(p, ng, L, two, np.zeros(len(tri), bool), pdf, tri)
