"""Emitters of radiance: point and spot lights, sphere lights, emissive triangles (meshes,
rectangles, disks), the sun and the environment, one file per kind (point.py, sphere.py,
triangles.py, infinite.py); their math is compiled code, one scalar function per point
and kind, dispatched on the kind in dispatch.py (whose docstring lists the functions
compiled callers use), over rows by the kernels of batch.py.

All of them sit in one list. Light paths pick an emitter with probability proportional
to its power (lights at infinity: the power through the disk of the scene's bounding
sphere). Next-event estimation (s = 1, and the rival density in s = 0) picks it by the
light tree (light_tree.py: by its estimated contribution at the shading point) when
`sampling` is "tree" (the default) and there are two emitters or more, else by power too
(select.py).

A light vertex (the first vertex of a light subpath, a next-event sample or an emitter hit
by a camera path) is an `EmitterSample`; the functions every technique needs are
    emitted_cos(rec, d)  Le(y -> d) |cos theta_y|   (a point light: its intensity; a light
                         at infinity: the radiance it sends along d)
    pdf_dir(rec, d)      density of emitting direction d (solid angle; lights at infinity:
                         the planar density 1 / (pi R²) of the light path's origin)
    cos_at(rec, d)       |cos theta_y| for converting a density to area at y (point and
                         infinity: 1)
    spot_mask(rec, d)    Cycles' spot mask (point.py), 1 for emitters without a spot
pdf_origin is the density of the light-path start (selection x area, or x solid angle at
infinity); pdf_nee the area density with which next-event estimation from the connected
vertex picks y (they differ only for sphere lights, which next-event samples by cone).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import geometry as geo      # a module: core.geometry may be mid-import (it imports core.kernels)
from . import batch, infinite, light_tree
from .point import mask_fraction, spot_params
from .table import (ENV, POINT, SPHERE, SUN, TRI, EmitterRows, EmitterTable, blank_rows, env_table, light_table,
                    rows_of, triangle_table)

__all__ = ["TRI", "POINT", "SPHERE", "SUN", "ENV", "EmitterSample", "Emitters", "take", "concat", "is_plain",
           "emitted_cos", "pdf_dir", "cos_at", "spot_mask"]


@dataclass
class EmitterSample:
    p: np.ndarray            # (N, 3) position (at infinity: the light path's origin, if any)
    n: np.ndarray            # (N, 3) geometric normal; at infinity the direction towards the light
    L: np.ndarray            # (N, 3) radiance (area, sphere, infinity) or intensity (point)
    two_sided: np.ndarray    # (N,) bool
    is_point: np.ndarray     # (N,) bool: delta position, never hit by a camera path
    pdf_origin: np.ndarray   # (N,) selection probability x positional density (float64)
    tri: np.ndarray          # (N,) scene triangle of area emitters, -1 otherwise
    kind: np.ndarray = None  # (N,) int8 TRI/POINT/SPHERE/SUN/ENV
    light: np.ndarray = None # (N,) index into Emitters' analytic lights, -1 for triangles
    pdf_nee: np.ndarray = None   # (N,) next-event area density of y (see module docstring)
    inf: np.ndarray = None       # (N,) bool: a direction at infinity (sun, environment)
    delta_dir: np.ndarray = None # (N,) bool: a delta direction (sun of angle 0)
    camera_visible: np.ndarray = None   # (N,) bool: camera rays see this light (Blender's ray visibility)

    def __post_init__(self):
        # fields not given hold their neutral value as read-only broadcasts (the kernels'
        # records give them all)
        n = len(self.p)
        if self.kind is None:
            self.kind = np.where(self.is_point, POINT, TRI).astype(np.int8)
        for name, val, dt in (("light", -1, np.int64), ("inf", False, bool), ("delta_dir", False, bool),
                              ("camera_visible", True, bool)):
            if getattr(self, name) is None:
                setattr(self, name, np.broadcast_to(np.array(val, dt), (n,)))
        if self.pdf_nee is None:
            self.pdf_nee = np.asarray(self.pdf_origin, np.float64).copy()


_FIELDS = tuple(f.name for f in dataclasses.fields(EmitterSample))
_FIELD_SET = frozenset(_FIELDS)


class _Taken(EmitterSample):
    """Rows of another record, each field gathered when first read (a connection's MIS
    reads a handful of the thirteen); assigning a field replaces it."""

    def __init__(self, src: EmitterSample, idx):
        d = self.__dict__
        d["_src"], d["_idx"] = src, idx

    def __getattribute__(self, name):
        d = object.__getattribute__(self, "__dict__")
        if name in d:
            return d[name]
        if name in _FIELD_SET:
            v = geo.rows(getattr(d["_src"], name), d["_idx"])
            d[name] = v
            return v
        return object.__getattribute__(self, name)


def take(rec: EmitterSample, idx) -> EmitterSample:
    idx = np.asarray(idx)
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    t = _Taken(rec, idx)
    t.__dict__["plain"] = is_plain(rec)
    t.__dict__["table"] = _table(rec)
    return t


def concat(recs) -> EmitterSample:
    out = EmitterSample(**{f: np.concatenate([getattr(r, f) for r in recs]) for f in _FIELDS})
    out.table = _table(recs[0]) if len(recs) else None
    return out


def is_plain(rec) -> bool:
    """Records of emissive triangles only (no point, spot or light at infinity): the
    functions below read no direction when given the cosines."""
    return rec.__dict__.get("plain", False)


def _table(rec):
    """The EmitterTable a record's light indices refer to (records of triangles alone
    need none: an empty one)."""
    t = rec.__dict__.get("table")
    if t is None:
        if not _NO_LIGHTS:
            _NO_LIGHTS.append(Emitters().table)
        t = _NO_LIGHTS[0]
    return t


def _terms(rec, d, mode, c=None):
    """One of the record functions (batch.term_rows' modes) for directions d leaving rec."""
    need = {batch.SPOT_MASK: ("kind", "light")}.get(mode, ("kind", "light", "two_sided", "n"))
    if mode == batch.EMITTED_COS:
        need = need + ("L",)
    f = rows_of(rec, need)
    n = len(f["kind"])
    empty = _EMPTY
    c = np.zeros(0, np.float32) if c is None else np.ascontiguousarray(c, np.float32)
    if len(c) and is_plain(rec):
        d = empty["n"]          # triangles read only the cosines
    else:
        d = np.asfortranarray(d, np.float32)
        if len(d) != n:
            raise ValueError(f"emitter record of {n} rows, directions of {len(d)}")
    out1 = np.empty(n) if mode >= batch.PDF_DIR else np.empty(0)
    out3 = geo.vectors(n) if mode < batch.PDF_DIR else geo.vectors(0)
    batch.term_rows(_table(rec), f["kind"], f["light"], f.get("two_sided", empty["two_sided"]), f.get("n", empty["n"]),
                    f.get("L", empty["L"]), d, c, mode, out1, out3)
    return out3 if mode < batch.PDF_DIR else out1


def spot_mask(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    """Cycles' spot mask smoothstep((cos - cos_half) k), k = 1 / ((1 - cos_half) blend);
    1 where there is no spot."""
    return _terms(rec, d, batch.SPOT_MASK)


def emitted_cos(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    """c: rec.n . d, when the caller has it."""
    return _terms(rec, d, batch.EMITTED_COS, c)


def pdf_dir(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    return _terms(rec, d, batch.PDF_DIR, c)


def cos_at(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    return _terms(rec, d, batch.COS_AT, c)


def _record(rows: EmitterRows, table, plain=False) -> EmitterSample:
    rec = EmitterSample(**rows._asdict())
    rec.table = table
    rec.plain = plain
    return rec


_EMPTY = rows_of(blank_rows(0))      # stand-ins for the fields a mode does not read


class Emitters:
    def __init__(self, point_pos=(), point_I=(), tris: "triangles.EmissiveTriangles" = None,
                 lights=(), center=(0.0, 0.0, 0.0), radius=1.0, like: "Emitters" = None):
        """`lights`: scene light objects other than triangles (PointLight, SphereLight,
        SpotLight, SunLight, Environment); point_pos / point_I: extra point lights.
        center / radius: the scene's bounding sphere (lights at infinity). `like`: emitters
        of the same lights in another box, whose light tables (an environment image's) are
        taken as they are."""
        self.tris = tris
        self.center = np.asarray(center, np.float64)
        self.radius = float(radius)
        if like is not None:
            self.rows, visible = like.rows, list(like.camera_visible)
        else:
            self.rows, visible = _light_rows(point_pos, point_I, lights)
        rows, n = self.rows, len(self.rows)
        self.camera_visible = np.array(visible, bool).reshape(n)
        self.n_lights = n
        self.kind = np.array([r["kind"] for r in rows], np.int8)
        # per-light tables column-major, as the batches gathered from them (geometry.py)
        self.pos = geo.columns(np.array([r.get("pos", np.zeros(3)) for r in rows], np.float64).reshape(n, 3), np.float64)
        self.rad = np.array([r.get("r", 0.0) for r in rows], np.float64)
        self.plane = 1.0 / (np.pi * self.radius ** 2)
        power = np.concatenate([[self._power(r) for r in rows], tris.power() if tris is not None else np.zeros(0)])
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
        self.tri_select = tris.scatter_select(self.select[n:]) if tris is not None else np.zeros(0)
        self.spheres = np.nonzero(self.kind == SPHERE)[0]
        # lights a ray leaving the scene can reach (the delta sun cannot be hit)
        self.escape_lights = [i for i in range(n) if self.kind[i] == ENV or
                              (self.kind[i] == SUN and not rows[i]["obj"].delta)]
        self.has_infinite = bool(np.any((self.kind == SUN) | (self.kind == ENV)))
        envs = [r["obj"] for r in rows if r["kind"] == ENV]
        env_index = np.cumsum(self.kind == ENV) - 1
        table = EmitterTable(
            lights=light_table(rows, self.camera_visible, np.where(self.kind == ENV, env_index, -1)),
            tris=triangle_table(tris, self.tri_select, np.ones(0, bool)), env=env_table(envs),
            select=np.ascontiguousarray(self.select, np.float64), cdf=np.ascontiguousarray(self.cdf, np.float64),
            n_lights=np.int64(n), center=np.ascontiguousarray(self.center), radius=np.float64(self.radius),
            plane=np.float64(self.plane), tree=light_tree.empty())
        self.sampling = "tree"      # next-event estimation: "tree" or "power" (RenderSettings.light_sampling)
        self._tree = self._build_tree(power[n:]) if self.count >= 2 and self.total_power > 0 else None
        if self._tree is not None and len(self._tree.leaf_of) <= 1 and not len(self._tree.inf_light):
            self._tree = None       # one item (a rectangle light's triangles): the tree picks by power
        # the record by power, and the one with the tree (compiled code reads it beside the rest)
        self._tables = dict(power=table, tree=table if self._tree is None else table._replace(
            tree=light_tree.LightTree(*(np.ascontiguousarray(a) for a in self._tree))))

    @property
    def table(self) -> EmitterTable:
        """The record compiled code reads (its tree: the light_sampling in force)."""
        return self._tables["tree" if self.sampling == "tree" else "power"]

    @property
    def tree(self):
        """The light tree next-event estimation samples by, or None (by power)."""
        return self._tree if self.sampling == "tree" else None

    def _build_tree(self, tri_power) -> light_tree.LightTree:
        """The light tree over every emitter (light_tree.py): a box, a cone of emission
        normals and a power per light; lights at infinity beside it."""
        n, rows_ = self.n_lights, self.rows
        nt = len(tri_power)
        lo, hi, axis = np.zeros((n + nt, 3)), np.zeros((n + nt, 3)), np.tile([0.0, 0.0, 1.0], (n + nt, 1))
        cos_o, cos_e, phi = np.full(n + nt, -1.0), np.zeros(n + nt), np.concatenate([self.select[:n], tri_power])
        phi[:n] = self.select[:n] * self.total_power
        two = np.zeros(n + nt, bool)
        inf = dict(inf_light=[], inf_sun=[], inf_w=[], inf_cos=[], inf_scale=[])
        for i, r in enumerate(rows_):
            if r["kind"] in (SUN, ENV):
                obj = r["obj"]
                sun = r["kind"] == SUN
                for key, v in (("inf_light", i), ("inf_sun", sun), ("inf_w", obj.w if sun else np.zeros(3)),
                               ("inf_cos", obj.cos_max if sun else -1.0), ("inf_scale", obj.luminance_integral())):
                    inf[key].append(v)
                continue
            rad = r.get("r", 0.0)
            lo[i], hi[i] = r["pos"] - rad, r["pos"] + rad
            if "axis" in r:       # a spot: full intensity inside the inner cone, none past the outer
                outer = np.arccos(np.clip(r["cos_o"], -1, 1))
                inner = np.arccos(np.clip(r["cos_o"] + (1 / r["k"] if np.isfinite(r["k"]) else 0.0), -1, 1))
                axis[i], cos_o[i] = r["axis"], np.cos(inner)
                cos_e[i] = np.cos(min(outer - inner + light_tree.SLACK, np.pi))
                # as a point light's importance, the mask's cone doing the rest
                phi[i] /= max(mask_fraction(r["cos_o"], r["k"]), 1e-300)
        if nt:
            t = self.tris
            p0 = t.p0.astype(np.float64)
            p1, p2 = p0 + t.e1.astype(np.float64), p0 + t.e2.astype(np.float64)
            lo[n:], hi[n:] = np.minimum(np.minimum(p0, p1), p2), np.maximum(np.maximum(p0, p1), p2)
            ng = t.ng.astype(np.float64)
            axis[n:] = ng / np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-300)
            cos_o[n:] = 1.0
            two[n:] = t.two_sided
        # items (tree leaves): each light, each emissive mesh triangle, each light shape's triangles
        item = np.arange(n + nt)
        if nt and self.tris.group is not None:
            g = self.tris.group
            item[n:] = np.where(g >= 0, n + nt + g, item[n:])
        item[inf["inf_light"]] = -1
        return light_tree.build(n + nt, item, lo, hi, axis, cos_o, cos_e, phi, two, **inf)

    def _power(self, r):
        if r["kind"] in (POINT, SPHERE):
            frac = mask_fraction(r["cos_o"], r["k"]) if "axis" in r else 1.0
            lum = max(float(geo.luminance(r["L"])), 0)
            return frac * (4 * np.pi * lum if r["kind"] == POINT else 4 * np.pi ** 2 * r["r"] ** 2 * lum)
        return np.pi * self.radius ** 2 * r["obj"].luminance_integral()

    @property
    def tri_camera_visible(self):
        """Per scene triangle: camera rays see it (set by the scene preparation; empty: all do)."""
        return self.table.tris.visible

    @tri_camera_visible.setter
    def tri_camera_visible(self, visible):
        tt = self.table.tris._replace(visible=np.ascontiguousarray(visible, bool))
        self._tables = {k: t._replace(tris=tt) for k, t in self._tables.items()}

    @property
    def n_points(self):       # kept for callers counting the non-triangle emitters
        return self.n_lights

    @property
    def empty(self) -> bool:
        return self.total_power <= 0

    # ------------------------------------------------------------------ sampling
    def _sample(self, u, x=None, emit=False, ns=None):
        n = len(u)
        out = blank_rows(n)
        d, pdf = (geo.vectors(n), np.zeros(n)) if emit else (geo.vectors(0), np.zeros(0))
        xs = geo.vectors(0) if x is None else np.asfortranarray(x, np.float32)
        batch.sample_rows(self.table, np.asfortranarray(u, np.float32), xs, _normals(ns, len(xs)), x is not None,
                          emit, out, d, pdf)
        return _record(out, self.table, plain=not self.n_lights), d, pdf

    def sample_position(self, u: np.ndarray) -> EmitterSample:
        """A point on an emitter (or a direction at infinity), chosen by power (u: (N, 3));
        the start of light paths."""
        return self._sample(u)[0]

    def sample_direct(self, x: np.ndarray, u: np.ndarray, n: np.ndarray = None) -> EmitterSample:
        """Next-event estimation from shading points x (N, 3) of shading normals n (None: no
        surface): like sample_position, but the emitter is chosen by the light tree (when
        there is one) and sphere lights are sampled by the cone they subtend from x. Where
        no light reaches x the record has radiance and pdf_nee 0."""
        return self._sample(u, x, ns=n)[0]

    def nee_density(self, rec: EmitterSample, x: np.ndarray, n: np.ndarray = None) -> np.ndarray:
        """Area density with which sample_direct from points x (shading normals n, None:
        no surface) picks the points of rec."""
        f = rows_of(rec, ("kind", "light", "tri", "p", "n"))
        out = np.empty(len(f["kind"]))
        batch.nee_rows(self.table, f["kind"], f["light"], f["tri"], f["p"], f["n"], np.asfortranarray(x, np.float32),
                       _normals(n, len(out)), out)
        return out

    def sample_emission(self, u: np.ndarray):
        """Start of a light path (u: (N, 5)): the light vertex, a direction, its density
        (solid angle; planar 1 / (pi R²) for lights at infinity, whose origin is on the
        disk of the bounding sphere facing the light)."""
        return self._sample(u, emit=True)

    # ------------------------------------------------------------------ hits
    def at_hit(self, tri: np.ndarray, p: np.ndarray, ng: np.ndarray) -> EmitterSample:
        """The emitter record of camera-path hits on scene triangles (s = 0 itself reads the
        emitters in compiled code: core.emitter_hits; tests rebuild its paths with these)."""
        out = blank_rows(len(tri))._replace(p=geo.columns(p), n=geo.columns(ng))
        batch.hit_rows(self.table, np.ascontiguousarray(tri, np.int64), out)
        return _record(out, self.table, plain=True)

    def at_light_hit(self, li: np.ndarray, p: np.ndarray, n: np.ndarray) -> EmitterSample:
        """Records of camera-path hits on sphere lights li at points p, outward normals n."""
        out = blank_rows(len(li))._replace(p=geo.columns(p), n=geo.columns(n))
        batch.light_hit_rows(self.table, np.ascontiguousarray(li, np.int64), out)
        return _record(out, self.table)

    def at_escape(self, li: int, w: np.ndarray) -> EmitterSample:
        """Records of light li at infinity for escaped directions w (towards the light)."""
        out = blank_rows(len(w))
        batch.escape_rows(self.table, np.int64(li), np.asfortranarray(w, np.float32), out)
        return _record(out, self.table)

    def intersect(self, o, d, tmax, tmin):
        """Nearest sphere light along rays within (tmin, tmax): (light index or -1, t)."""
        n = len(o)
        li, t = np.full(n, -1, np.int64), np.array(np.broadcast_to(tmax, (n,)), np.float64)
        if len(self.spheres):
            batch.intersect_rows(self.table, np.asfortranarray(o, np.float32), np.asfortranarray(d, np.float32),
                                 t.copy(), np.ascontiguousarray(np.broadcast_to(tmin, (n,)), np.float64), li, t)
        return li, t


def _light_rows(point_pos, point_I, lights):
    """Per analytic light a dict of what the tables hold, and whether camera rays see it."""
    from ..scene import Environment, PointLight, SphereLight, SpotLight, SunLight
    rows = []
    for p, I in zip(np.asarray(point_pos, np.float64).reshape(-1, 3), np.asarray(point_I, np.float64).reshape(-1, 3)):
        rows.append(dict(kind=POINT, pos=p, L=I))
    visible = [True] * len(rows)
    for l in lights:
        visible.append(bool(getattr(l, "camera_visible", True)))
        if isinstance(l, PointLight):
            rows.append(dict(kind=POINT, pos=np.asarray(l.position, np.float64), L=np.asarray(l.intensity, np.float64)))
        elif isinstance(l, SphereLight):
            rows.append(dict(kind=SPHERE, pos=np.asarray(l.position, np.float64), r=float(l.radius),
                             L=np.asarray(l.radiance, np.float64)))
        elif isinstance(l, SpotLight):
            axis, cos_o, k = spot_params(l)
            r = float(l.radius)
            rows.append(dict(kind=SPHERE if r > 0 else POINT, pos=np.asarray(l.position, np.float64), r=r,
                             L=np.asarray(l.radiance if r > 0 else l.intensity, np.float64),
                             axis=axis, cos_o=cos_o, k=k))
        elif isinstance(l, SunLight):
            rows.append(dict(kind=SUN, obj=infinite.Sun(l.direction, l.irradiance, l.angle)))
        elif isinstance(l, Environment):
            rows.append(dict(kind=ENV, obj=infinite.Environment(l.color, l.strength, l.image, l.rotation)))
        else:
            raise TypeError(f"Emitters: light {getattr(l, 'name', l)!r} of type {type(l).__name__} is not a light "
                            "the emitters know (PointLight, SphereLight, SpotLight, SunLight, Environment)")
    return rows, visible


_NO_LIGHTS = []       # the table of no emitters, made when first needed


def _normals(n, count):
    """Shading normals as the kernels read them (None: zeros, no surface)."""
    return np.zeros((3, count), np.float32).T if n is None else np.asfortranarray(n, np.float32)
