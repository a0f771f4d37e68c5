"""Embree through embreex: one scene per render, batched closest-hit and occlusion queries.

embreex's quirks (see the light-transport doc, section 7): float32 inputs (it reads them
through strided buffers, so column-major batches go in without a copy),
tnear fixed at 0 (callers offset origins), stale u/v/Ng on misses, and OCCLUDED must never
be asked for output. One run() releases the GIL, so two threads keep both cores busy."""
from __future__ import annotations

import threading
import time

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

from . import kernels


def _rays(a: np.ndarray) -> np.ndarray:
    """An (N, 3) float32 batch embreex can read as it is: C order, or each component
    contiguous (column-major, also the first rows of a longer column-major batch); a copy
    only for other strides or dtypes."""
    a = np.asarray(a, np.float32)
    if not (a.flags.c_contiguous or a.flags.f_contiguous or a.strides[0] == a.itemsize):
        a = np.asfortranarray(a)
    return a


class Accel:
    def __init__(self, triangles: np.ndarray, n_blockers: int | None = None):
        """triangles: (M, 3, 3) world-space vertex positions. The first n_blockers (default:
        all) are geometry; the rest are light shapes, which block nothing and have a scene
        of their own (`intersect_lights`). Both report triangle indices into `triangles`."""
        n_blockers = len(triangles) if n_blockers is None else int(n_blockers)
        self._scene = rtcs.EmbreeScene()
        self.n_triangles = n_blockers
        if self.n_triangles:
            TriangleMesh(self._scene, np.ascontiguousarray(triangles[:n_blockers], dtype=np.float32))
        self.n_light_triangles = len(triangles) - n_blockers
        self._lights = None
        if self.n_light_triangles:
            self._lights = rtcs.EmbreeScene()
            TriangleMesh(self._lights, np.ascontiguousarray(triangles[n_blockers:], dtype=np.float32))
        self._light_base = n_blockers
        self._lock = threading.Lock()
        self.seconds = 0.0          # thread-seconds spent inside embree
        self.counts = {"camera": 0, "light": 0, "shadow": 0}

    def _account(self, dt: float, n: int, kind: str) -> None:
        with self._lock:
            self.seconds += dt
            self.counts[kind] += n

    def intersect(self, origins: np.ndarray, dirs: np.ndarray, kind: str = "camera"):
        """Closest hits. Returns (tri, t, u, v); tri = -1 on a miss (integer: intp with the
        kernels, else int32). `kind` ('camera' or 'light') only labels the ray count."""
        n = len(origins)
        if n == 0 or self.n_triangles == 0:
            z = np.zeros(n, np.float32)
            return np.full(n, -1, np.int32), z, z, z
        o, d = _rays(origins), _rays(dirs)
        t0 = time.perf_counter()
        res = self._scene.run(o, d, query="INTERSECT", output=1)
        self._account(time.perf_counter() - t0, n, kind)
        if kernels.ENABLED:        # the lines below in one pass, as the walk indexes (intp)
            tri = np.empty(n, np.intp)
            kernels.hit_triangles(res["primID"], res["geomID"], tri)
        else:
            tri = np.where(res["geomID"] >= 0, res["primID"], -1).astype(np.int32)
        return tri, res["tfar"], res["u"], res["v"]

    def intersect_lights(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """Nearest light-shape triangle before tmax: (tri or -1, t, u, v). Counted with the
        camera rays (only camera paths look for lights they cross)."""
        n = len(origins)
        if n == 0 or self._lights is None:
            z = np.zeros(n, np.float32)
            return np.full(n, -1, np.int32), np.full(n, np.inf, np.float32), z, z
        o, d = _rays(origins), _rays(dirs)
        far = np.ascontiguousarray(np.minimum(tmax, np.float32(3e38)), dtype=np.float32)
        t0 = time.perf_counter()
        res = self._lights.run(o, d, dists=far, query="INTERSECT", output=1)
        self._account(time.perf_counter() - t0, n, "camera")
        hit = res["geomID"] >= 0
        tri = np.where(hit, res["primID"] + self._light_base, -1).astype(np.int32)
        return tri, np.where(hit, res["tfar"], np.inf).astype(np.float32), res["u"], res["v"]

    def visible(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """True where nothing blocks the segment origin + [0, tmax) * dir."""
        return self.occlusion(origins, dirs, tmax) != 0

    def occlusion(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """visible() as Embree answers it: an integer per segment, non-zero where it is clear
        (a kernel reads it without a boolean copy)."""
        n = len(origins)
        if n == 0 or self.n_triangles == 0:
            return np.ones(n, np.int32)
        o, d = _rays(origins), _rays(dirs)
        dist = np.ascontiguousarray(np.maximum(tmax, 0), dtype=np.float32)
        t0 = time.perf_counter()
        res = self._scene.run(o, d, dists=dist, query="OCCLUDED")
        self._account(time.perf_counter() - t0, n, "shadow")
        return res
