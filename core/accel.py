"""Embree through embreex: one scene per render, batched closest-hit and occlusion queries.

embreex's quirks (see the light-transport doc, section 7): float32 inputs (it reads them
through strided buffers, so column-major batches go in without a copy),
tnear fixed at 0 (callers offset origins), stale u/v/Ng on misses, and OCCLUDED must never
be asked for output. One run() releases the GIL, so two threads keep both cores busy.

Building holds the GIL in embreex (copying a mesh in, ~2.5 us a triangle; the BVH build,
~1.2 us, at the first run()), which would keep the thread that polls cancel waiting for
seconds on a mesh of millions of triangles: meshes go in as geometries of at most CHUNK
triangles (the GIL is free between them), and the BVH is built here, through Embree's own
rtcCommitScene without the GIL where embreex's object layout can be checked.

A scene that changes object by object (the rendered viewport) is built `movable`: each part
(a mesh instance) has geometries of its own in a two-level scene (Embree's low build quality
with the dynamic flag: a BVH per geometry under a small top level), and `move` writes a
part's new vertices into Embree's buffers, so that Embree rebuilds that part's BVH alone
and nothing is copied in again."""
from __future__ import annotations

import ctypes
import glob
import os
import threading
import time

import numpy as np
import embreex
from embreex import rtcore as rtc
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

from . import kernels

# triangles per Embree geometry: ~0.25 s of copying with the GIL held
CHUNK = 100_000


def _rays(a: np.ndarray) -> np.ndarray:
    """An (N, 3) float32 batch embreex can read as it is: C order, or each component
    contiguous (column-major, also the first rows of a longer column-major batch); a copy
    only for other strides or dtypes."""
    a = np.asarray(a, np.float32)
    if not (a.flags.c_contiguous or a.flags.f_contiguous or a.strides[0] == a.itemsize):
        a = np.asfortranarray(a)
    return a


def geometry_starts(n: int, parts=None) -> np.ndarray:
    """The first triangle of each Embree geometry of n triangles: at most CHUNK each, and
    none across the start of a part (`parts`: ascending first triangles)."""
    bounds = np.unique(np.concatenate([[0], np.asarray(parts if parts is not None else [], np.intp), [n]]))
    bounds = bounds[(bounds >= 0) & (bounds <= n)]
    starts = [np.arange(a, b, CHUNK, dtype=np.intp) for a, b in zip(bounds[:-1], bounds[1:])]
    return np.concatenate(starts) if starts else np.zeros(0, np.intp)


def add_triangles(scene, triangles: np.ndarray, parts=None) -> np.ndarray:
    """Copy (M, 3, 3) triangles into an empty Embree scene as geometries (geometry_starts);
    returns each geometry's first triangle, indexed by geomID (Embree numbers a scene's
    geometries 0, 1, ... in the order they are attached)."""
    starts = geometry_starts(len(triangles), parts)
    ends = np.append(starts[1:], len(triangles))
    for a, b in zip(starts, ends):
        TriangleMesh(scene, np.ascontiguousarray(triangles[a:b], dtype=np.float32))
    return starts


def _embree_library():
    """Embree's shared library as the embreex wheel ships it (the one its modules use), or
    None."""
    here = os.path.dirname(os.path.abspath(embreex.__file__))
    for folder in (os.path.join(here, os.pardir, "embreex.libs"), os.path.join(here, ".dylibs"), here):
        for name in ("libembree4*.so*", "libembree4*.dylib", "embree4*.dll"):
            for path in sorted(glob.glob(os.path.join(folder, name))):
                try:
                    return _declare(ctypes.CDLL(path))
                except (OSError, AttributeError):
                    continue
    return None


def _declare(lib):
    """The Embree calls used here, with their C signatures (rtcore_scene.h, rtcore_geometry.h);
    `lib.movable`: the calls a movable scene needs are there too."""
    vp, u, i = ctypes.c_void_p, ctypes.c_uint, ctypes.c_int
    lib.rtcCommitScene.argtypes, lib.rtcCommitScene.restype = [vp], None
    lib.movable = True
    for name, args, res in (("rtcGetSceneFlags", [vp], i), ("rtcSetSceneFlags", [vp, i], None),
                            ("rtcSetSceneBuildQuality", [vp, i], None), ("rtcGetGeometry", [vp, u], vp),
                            ("rtcGetGeometryBufferData", [vp, i, u], vp), ("rtcUpdateGeometryBuffer", [vp, i, u], None),
                            ("rtcCommitGeometry", [vp], None)):
        fn = getattr(lib, name, None)
        if fn is None:
            lib.movable = False
            continue
        fn.argtypes, fn.restype = args, res
    return lib


_EMBREE = _embree_library()
RTC_SCENE_FLAG_DYNAMIC = 1
RTC_BUILD_QUALITY_LOW = 0       # with the dynamic flag: the two-level build
RTC_BUFFER_TYPE_VERTEX = 1
# embreex's TriangleMesh stores each triangle's three corners as vertices of 16 bytes
# (x, y, z, padding), in the order of its input (mesh_construction.pyx)
VERTEX_FLOATS = 4
# the fields of embreex's EmbreeScene after the object header: RTCScene scene_i,
# int is_committed, EmbreeDevice device (rtcore_scene.pxd)
_SCENE_FIELDS = object.__basicsize__
_SCENE_SIZE = _SCENE_FIELDS + 3 * ctypes.sizeof(ctypes.c_void_p)


def _scene_handle(scene, device):
    """The RTCScene inside an embreex EmbreeScene built on `device`, or None unless the
    object's layout is the one expected: its is_committed and device fields are found
    where the handle's neighbours should be."""
    if _EMBREE is None or type(scene).__basicsize__ != _SCENE_SIZE:
        return None
    ptr = ctypes.sizeof(ctypes.c_void_p)
    base = id(scene) + _SCENE_FIELDS
    flag = ctypes.c_int.from_address(base + ptr)
    was = scene.is_committed
    ok = True
    for probe in (0x5A17, 0):
        scene.is_committed = probe
        ok = ok and flag.value == probe
    scene.is_committed = was
    if not ok or ctypes.c_void_p.from_address(base + 2 * ptr).value != id(device):
        return None
    return ctypes.c_void_p.from_address(base).value


def commit(scene, device) -> None:
    """Build the scene's BVH now, with the GIL released when the layout check allows it
    (ctypes drops the GIL around a foreign call), else by a one-ray query (embreex commits
    on the first run(), holding the GIL)."""
    if scene.is_committed:
        return
    handle = _scene_handle(scene, device)
    if handle:
        _EMBREE.rtcCommitScene(handle)
        scene.is_committed = 1
    else:
        scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), query="OCCLUDED")


def _movable_scene(scene, device):
    """The RTCScene handle of an empty embreex scene made two-level (its other flags, the
    robust one embreex sets, kept), or None (the calls or the layout check failed: the
    scene stays as embreex makes it)."""
    handle = _scene_handle(scene, device) if _EMBREE is not None and _EMBREE.movable else None
    if handle:
        _EMBREE.rtcSetSceneFlags(handle, _EMBREE.rtcGetSceneFlags(handle) | RTC_SCENE_FLAG_DYNAMIC)
        _EMBREE.rtcSetSceneBuildQuality(handle, RTC_BUILD_QUALITY_LOW)
    return handle


class Accel:
    def __init__(self, triangles: np.ndarray, n_blockers: int | None = None, parts=None):
        """triangles: (M, 3, 3) world-space vertex positions. The first n_blockers (default:
        all) are geometry; the rest are light shapes, which block nothing and have a scene
        of their own (`intersect_lights`). Both report triangle indices into `triangles`.
        parts: the first triangle of each part of the geometry that may move on its own;
        given, the scene is built `movable` when Embree's handle can be reached."""
        n_blockers = len(triangles) if n_blockers is None else int(n_blockers)
        self._device = rtc.EmbreeDevice()
        self._scene = rtcs.EmbreeScene(self._device)
        self._handle = _movable_scene(self._scene, self._device) if parts is not None else None
        self.movable = bool(self._handle)
        self.n_triangles = n_blockers
        # scene triangle of (geomID, primID): primID + self._first[geomID]
        self._first = add_triangles(self._scene, triangles[:n_blockers], parts if self.movable else None)
        if self.n_triangles:
            commit(self._scene, self._device)
        self._set_lights(triangles, n_blockers)
        self._lock = threading.Lock()
        # queries running, and a move waiting for them to end (batches of a cancelled pass
        # may still be tracing when the next scene moves parts)
        self._queries, self._moving = 0, False
        self._traffic = threading.Condition()
        self.seconds = 0.0          # thread-seconds spent inside embree
        self.counts = {"camera": 0, "light": 0, "shadow": 0}

    def _set_lights(self, triangles, n_blockers) -> None:
        n, lights, first = len(triangles) - n_blockers, None, None
        if n:
            lights = rtcs.EmbreeScene(self._device)
            first = add_triangles(lights, triangles[n_blockers:]) + n_blockers
            commit(lights, self._device)
        # made whole first: a query reads the one before or this one
        self.n_light_triangles, self._lights, self._light_first = n, lights, first

    def move(self, triangles: np.ndarray, ranges, lights: bool = False) -> None:
        """New positions for the geometry triangles in `ranges` ((first, end) pairs, each
        one part or parts whole, as `parts` gave them), taken from `triangles` (all of the
        scene's, same count and layout as built), and with `lights` for the light shapes.
        Only a movable Accel moves geometry; queries wait for the move, the move for the
        queries running."""
        if ranges and not self.movable:
            raise ValueError("this Embree scene was not built movable")
        with self._traffic:
            self._moving = True
            while self._queries:
                self._traffic.wait()
        try:
            ends = np.append(self._first[1:], self.n_triangles)
            for a, b in ranges:
                for gid in np.nonzero((self._first >= a) & (self._first < b))[0]:
                    self._write_vertices(int(gid), triangles[self._first[gid]:ends[gid]])
            if ranges:
                self._scene.is_committed = 0
                commit(self._scene, self._device)
            if lights:
                self._set_lights(triangles, self.n_triangles)
        finally:
            with self._traffic:
                self._moving = False
                self._traffic.notify_all()

    def _run(self, scene, *args, **kw):
        """scene.run(...), never while a move rewrites the scene."""
        with self._traffic:
            while self._moving:
                self._traffic.wait()
            self._queries += 1
        try:
            return scene.run(*args, **kw)
        finally:
            with self._traffic:
                self._queries -= 1
                if not self._queries:
                    self._traffic.notify_all()

    def _write_vertices(self, gid: int, tri: np.ndarray) -> None:
        geom = _EMBREE.rtcGetGeometry(self._handle, gid)
        data = _EMBREE.rtcGetGeometryBufferData(geom, RTC_BUFFER_TYPE_VERTEX, 0)
        n = 3 * len(tri)
        buf = np.ctypeslib.as_array((ctypes.c_float * (n * VERTEX_FLOATS)).from_address(data))
        buf.reshape(n, VERTEX_FLOATS)[:, :3] = tri.reshape(n, 3)
        _EMBREE.rtcUpdateGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0)
        _EMBREE.rtcCommitGeometry(geom)

    def _account(self, dt: float, n: int, kind: str) -> None:
        with self._lock:
            self.seconds += dt
            self.counts[kind] += n

    def intersect(self, origins: np.ndarray, dirs: np.ndarray, kind: str = "camera", tmax=None):
        """Closest hits (before tmax, per ray, where given). Returns (tri, t, u, v); tri = -1
        on a miss (integer: intp with the kernels, else int32). `kind` ('camera', 'light'
        or 'shadow') only labels the ray count."""
        n = len(origins)
        if n == 0 or self.n_triangles == 0:
            z = np.zeros(n, np.float32)
            return np.full(n, -1, np.int32), z, z, z
        o, d = _rays(origins), _rays(dirs)
        far = {} if tmax is None else {"dists": np.ascontiguousarray(np.minimum(tmax, np.float32(3e38)), np.float32)}
        t0 = time.perf_counter()
        res = self._run(self._scene, o, d, query="INTERSECT", output=1, **far)
        self._account(time.perf_counter() - t0, n, kind)
        tri = np.empty(n, np.intp)         # intp: as the walk indexes
        kernels.hit_triangles(res["primID"], res["geomID"], self._first, tri)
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
        res = self._run(self._lights, o, d, dists=far, query="INTERSECT", output=1)
        self._account(time.perf_counter() - t0, n, "camera")
        hit = res["geomID"] >= 0
        tri = np.empty(n, np.intp)
        kernels.hit_triangles(res["primID"], res["geomID"], self._light_first, tri)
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
        res = self._run(self._scene, o, d, dists=dist, query="OCCLUDED")
        self._account(time.perf_counter() - t0, n, "shadow")
        return res
