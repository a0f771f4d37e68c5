"""Emitters of radiance: point and spot lights, sphere lights, emissive triangles (meshes,
rectangles, disks), the sun and the environment.

All of them sit in one list. Light paths pick an emitter with probability proportional
to its power (lights at infinity: the power through the disk of the scene's bounding
sphere). Next-event estimation (s = 1, and the rival density in s = 0) picks it by the
light tree (light_tree.py: by its estimated contribution at the shading point) when
`sampling` is "tree" (the default) and there are two emitters or more, else by power too.

A light vertex (the first vertex of a light subpath, a next-event sample or an emitter hit
by a camera path) is an `EmitterSample`; the functions every technique needs are
    emitted_cos(rec, d)  Le(y -> d) |cos theta_y|   (a point light: its intensity; a light
                         at infinity: the radiance it sends along d)
    pdf_dir(rec, d)      density of emitting direction d (solid angle; lights at infinity:
                         the planar density 1 / (pi R²) of the light path's origin)
    cos_at(rec, d)       |cos theta_y| for converting a density to area at y (point and
                         infinity: 1)
pdf_origin is the density of the light-path start (selection x area, or x solid angle at
infinity); pdf_nee the area density with which next-event estimation from the connected
vertex picks y (they differ only for sphere lights, which next-event samples by cone).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..geometry import columns, cross, dot, luminance, put_rows, rows, scale, to_world, vectors, where3, zero_vectors
from ..sampling import cosine_hemisphere, sample_discrete, uniform_sphere
from . import infinite, light_tree, point, sphere, triangles

TRI, POINT, SPHERE, SUN, ENV = 0, 1, 2, 3, 4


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
    pdf_plane: np.ndarray = None # (N,) 1 / (pi R²) at infinity, else 0
    spot_axis: np.ndarray = None # (N, 3) spot cone axis
    spot_cos: np.ndarray = None  # (N,) cos of the cone's half angle; -2: no mask
    spot_k: np.ndarray = None    # (N,) 1 / smoothstep width in cos
    camera_visible: np.ndarray = None   # (N,) bool: camera rays see this light (Blender's ray visibility)

    def __post_init__(self):
        # fields not given hold their neutral value as read-only broadcasts (no memory, no
        # time: a next-event record of a triangle light reads few of them); records that
        # are filled in place (Emitters._blank) pass writable arrays
        n = len(self.p)
        if self.kind is None:
            self.kind = np.where(self.is_point, POINT, TRI).astype(np.int8)
        for name, val, dt in (("light", -1, np.int64), ("spot_cos", -2.0, np.float64), ("spot_k", 0.0, np.float64),
                              ("pdf_plane", 0.0, np.float64), ("inf", False, bool), ("delta_dir", False, bool),
                              ("camera_visible", True, bool)):
            if getattr(self, name) is None:
                setattr(self, name, np.broadcast_to(np.array(val, dt), (n,)))
        if self.pdf_nee is None:
            self.pdf_nee = np.asarray(self.pdf_origin, np.float64).copy()
        if self.spot_axis is None:
            self.spot_axis = np.broadcast_to(np.zeros(3, np.float32), (n, 3))


_FIELDS = tuple(f.name for f in dataclasses.fields(EmitterSample))


class _Taken(EmitterSample):
    """Rows of another record, each field gathered when first read (a connection's MIS
    reads a handful of the sixteen); assigning a field replaces it."""

    def __init__(self, src: EmitterSample, idx):
        d = self.__dict__
        d["_src"], d["_idx"] = src, idx

    def __getattribute__(self, name):
        d = object.__getattribute__(self, "__dict__")
        if name in d:
            return d[name]
        if name in _FIELD_SET:
            v = rows(getattr(d["_src"], name), d["_idx"])
            d[name] = v
            return v
        return object.__getattribute__(self, name)


_FIELD_SET = frozenset(_FIELDS)


def take(rec: EmitterSample, idx) -> EmitterSample:
    idx = np.asarray(idx)
    if idx.dtype == bool:
        idx = np.flatnonzero(idx)
    t = _Taken(rec, idx)
    t.__dict__["plain"] = is_plain(rec)
    return t


def concat(recs) -> EmitterSample:
    return EmitterSample(**{f.name: np.concatenate([getattr(r, f.name) for r in recs])
                            for f in dataclasses.fields(EmitterSample)})


def spot_mask(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    """Cycles' spot mask smoothstep((cos - cos_half) k), k = 1 / ((1 - cos_half) blend);
    1 where there is no spot."""
    has = rec.spot_cos > -1.5
    if not has.any():
        return np.ones(len(has))
    c = dot(d.astype(np.float64), rec.spot_axis.astype(np.float64))
    x = np.clip((c - rec.spot_cos) * np.where(np.isfinite(rec.spot_k), rec.spot_k, 1.0), 0, 1)
    x = np.where(np.isinf(rec.spot_k), (c > rec.spot_cos).astype(np.float64), x)
    m = np.where(c > rec.spot_cos, x * x * (3 - 2 * x), 0.0)
    return np.where(has, m, 1.0)


def is_plain(rec) -> bool:
    """Records of emissive triangles only (no point, spot or light at infinity): the
    functions below reduce to the cosine at y."""
    return rec.__dict__.get("plain", False)


def radiance(rec: EmitterSample, d: np.ndarray) -> np.ndarray:
    """Le(y -> d) of surface emitters and lights at infinity (zero behind a one-sided one)."""
    c = dot(rec.n, d)
    side = rec.two_sided | (c > 0)
    if is_plain(rec):
        return scale(rec.L, side)
    f = np.where(rec.inf, 1.0, side * spot_mask(rec, d))
    return scale(rec.L, f)


def emitted_cos(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    """c: rec.n . d, when the caller has it."""
    c = dot(rec.n, d) if c is None else c
    side_ok = rec.two_sided | (c > 0)
    if is_plain(rec):
        return scale(rec.L, np.abs(c) * side_ok)
    mask = spot_mask(rec, d)
    factor = np.where(rec.is_point, mask, np.abs(c) * side_ok * mask)
    factor = np.where(rec.inf, 1.0, factor)
    return scale(rec.L, factor)


def pdf_dir(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    c = (dot(rec.n, d) if c is None else c).astype(np.float64)
    area = np.where(rec.two_sided, 0.5 * np.abs(c), np.maximum(c, 0)) / np.pi
    if is_plain(rec) or not (rec.is_point.any() or rec.inf.any()):
        return area
    has_spot = rec.spot_cos > -1.5
    ca = dot(d.astype(np.float64), rec.spot_axis.astype(np.float64))
    cone = np.where(ca >= rec.spot_cos, 1.0 / (2 * np.pi * np.maximum(1 - rec.spot_cos, 1e-300)), 0.0)
    pt = np.where(has_spot, cone, 1 / (4 * np.pi))
    return np.where(rec.inf, rec.pdf_plane, np.where(rec.is_point, pt, area))


def cos_at(rec: EmitterSample, d: np.ndarray, c=None) -> np.ndarray:
    c = np.abs(dot(rec.n, d) if c is None else c).astype(np.float64)
    return c if is_plain(rec) else np.where(rec.is_point | rec.inf, 1.0, c)


def _spot_params(light):
    d = np.asarray(light.direction, np.float64)
    cos_o = float(np.cos(0.5 * float(light.spot_size)))
    width = (1 - cos_o) * float(light.spot_blend)
    k = 1.0 / width if width > 0 else np.inf
    return d / np.linalg.norm(d), cos_o, k


def _mask_fraction(cos_o, k):
    """(1 / 4 pi) x integral of the spot mask over the sphere: the power a mask keeps."""
    c = np.linspace(cos_o, 1.0, 4097)
    x = np.clip((c - cos_o) * (k if np.isfinite(k) else 1.0), 0, 1)
    x = x if np.isfinite(k) else (c > cos_o).astype(float)
    m = x * x * (3 - 2 * x)
    return 0.5 * float(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(c)))


class Emitters:
    def __init__(self, point_pos=(), point_I=(), tris: "triangles.EmissiveTriangles" = None,
                 lights=(), center=(0.0, 0.0, 0.0), radius=1.0):
        """`lights`: scene light objects other than triangles (PointLight, SphereLight,
        SpotLight, SunLight, Environment); point_pos / point_I: extra point lights.
        center / radius: the scene's bounding sphere (lights at infinity)."""
        from ..scene import Environment, PointLight, SphereLight, SpotLight, SunLight
        self.tris = tris
        self.center = np.asarray(center, np.float64)
        self.radius = float(radius)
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
                axis, cos_o, k = _spot_params(l)
                r = float(l.radius)
                rows.append(dict(kind=SPHERE if r > 0 else POINT, pos=np.asarray(l.position, np.float64), r=r,
                                 L=np.asarray(l.radiance if r > 0 else l.intensity, np.float64),
                                 axis=axis, cos_o=cos_o, k=k))
            elif isinstance(l, SunLight):
                rows.append(dict(kind=SUN, obj=infinite.Sun(l.direction, l.irradiance, l.angle)))
            elif isinstance(l, Environment):
                rows.append(dict(kind=ENV, obj=infinite.Environment(l.color, l.strength, l.image, l.rotation)))
        self.rows = rows
        n = len(rows)
        self.camera_visible = np.array(visible, bool).reshape(n)
        self.n_lights = n
        self.kind = np.array([r["kind"] for r in rows], np.int8)
        # per-light tables column-major, as the batches gathered from them (geometry.py)
        self.pos = columns(np.array([r.get("pos", np.zeros(3)) for r in rows], np.float64).reshape(n, 3), np.float64)
        self.rad = np.array([r.get("r", 0.0) for r in rows], np.float64)
        self.L = columns(np.array([r.get("L", np.zeros(3)) for r in rows], np.float32).reshape(n, 3))
        self.axis = columns(np.array([r.get("axis", np.zeros(3)) for r in rows], np.float32).reshape(n, 3))
        self.cos_o = np.array([r.get("cos_o", -2.0) for r in rows], np.float64)
        self.k = np.array([r.get("k", 0.0) for r in rows], np.float64)
        self.plane = 1.0 / (np.pi * self.radius ** 2)
        power = np.zeros(n)
        for i, r in enumerate(rows):
            if r["kind"] in (POINT, SPHERE):
                frac = _mask_fraction(r["cos_o"], r["k"]) if "axis" in r else 1.0
                lum = max(float(luminance(r["L"])), 0)
                power[i] = frac * (4 * np.pi * lum if r["kind"] == POINT else 4 * np.pi ** 2 * r["r"] ** 2 * lum)
            else:
                power[i] = np.pi * self.radius ** 2 * r["obj"].luminance_integral()
        tri_power = tris.power() if tris is not None else np.zeros(0)
        power = np.concatenate([power, tri_power])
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
        # per scene triangle: camera rays see it (set by the scene preparation)
        self.tri_camera_visible = np.ones(0, bool)
        self.sampling = "tree"      # next-event estimation: "tree" or "power" (RenderSettings.light_sampling)
        self._tree = self._build_tree(tri_power) if self.count >= 2 and self.total_power > 0 else None
        if self._tree is not None and len(self._tree.leaf_of) <= 1 and not len(self._tree.inf_light):
            self._tree = None       # one item (a rectangle light's triangles): the tree picks by power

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
                phi[i] /= max(_mask_fraction(r["cos_o"], r["k"]), 1e-300)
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

    @property
    def tree(self):
        """The light tree next-event estimation samples by, or None (by power)."""
        return self._tree if self.sampling == "tree" else None

    def emitter_index(self, rec: EmitterSample) -> np.ndarray:
        """Index of each record's emitter in the selection list (analytic lights, then the
        emissive triangles)."""
        light = np.asarray(rec.light, np.int64)
        if self.tris is None:
            return light
        tri = np.asarray(rec.tri, np.int64)
        slot = self.tris._slot[np.maximum(tri, 0)]
        return np.where(light >= 0, light, np.where((tri >= 0) & (slot >= 0), self.n_lights + slot, -1))

    @property
    def n_points(self):       # kept for callers counting the non-triangle emitters
        return self.n_lights

    @property
    def empty(self) -> bool:
        return self.total_power <= 0

    # ------------------------------------------------------------------ records
    def _blank(self, n):
        """A record to fill in place: every field writable."""
        return EmitterSample(zero_vectors(n), zero_vectors(n), zero_vectors(n),
                             np.zeros(n, bool), np.zeros(n, bool), np.zeros(n), np.full(n, -1, np.int64),
                             kind=np.zeros(n, np.int8), light=np.full(n, -1, np.int64), pdf_nee=np.zeros(n),
                             inf=np.zeros(n, bool), delta_dir=np.zeros(n, bool), pdf_plane=np.zeros(n),
                             spot_axis=zero_vectors(n), spot_cos=np.full(n, -2.0), spot_k=np.zeros(n),
                             camera_visible=np.ones(n, bool))

    def _fill_light(self, rec, i, li):
        """Common per-light fields of records i (light indices li)."""
        k = self.kind[li]
        rec.kind[i] = k
        rec.light[i] = li
        rec.is_point[i] = k == POINT
        put_rows(rec.L, i, rows(self.L, li))
        put_rows(rec.spot_axis, i, rows(self.axis, li))
        rec.spot_cos[i] = self.cos_o[li]
        rec.spot_k[i] = self.k[li]
        rec.inf[i] = (k == SUN) | (k == ENV)
        rec.camera_visible[i] = self.camera_visible[li]
        rec.pdf_plane[i] = np.where(rec.inf[i], self.plane, 0.0)

    def _infinite(self, rec, i, li, w, pdf_w):
        """Fill records i of light li at infinity with direction w (towards the light)."""
        obj = self.rows[li]["obj"]
        put_rows(rec.n, i, w)
        put_rows(rec.p, i, (self.center + 2 * self.radius * w.astype(np.float64)).astype(np.float32))
        if self.kind[li] == SUN:
            rec.L[i] = obj.L.astype(np.float32)
            rec.delta_dir[i] = obj.delta
        else:
            put_rows(rec.L, i, obj.eval(w))
        rec.pdf_origin[i] = self.select[li] * pdf_w
        rec.pdf_nee[i] = rec.pdf_origin[i]

    def _pick(self, u):
        idx = sample_discrete(self.cdf, u)
        return idx, idx < self.n_lights

    def sample_position(self, u: np.ndarray) -> EmitterSample:
        """A point on an emitter (or a direction at infinity), chosen by power (u: (N, 3));
        the start of light paths."""
        if not self.n_lights and kernels.ENABLED and self.tris is not None:
            return self._triangle_points(u)      # the lines below for triangles, in one pass
        rec, _ = self._at(self._pick(u[:, 0])[0], u)
        return rec

    def _at(self, idx, u):
        """Records of emitters idx, a point on each from u[:, 1:3], pdf_origin and pdf_nee
        their power selection x positional density; and that positional density."""
        n = len(u)
        analytic = idx < self.n_lights
        if not self.n_lights:          # emissive triangles only: build the record directly
            p, nrm, L, two, dens = self.tris.sample(idx, u[:, 1], u[:, 2])
            pdf = self.select[idx] * dens
            tri = self.tris.tri_ids[idx]
            seen = self.tri_camera_visible[tri] if len(self.tri_camera_visible) else None
            rec = EmitterSample(p, nrm, L, two, np.zeros(n, bool), pdf, tri, camera_visible=seen)
            rec.plain = True
            return rec, dens
        rec = self._blank(n)
        dens = np.ones(n)
        a = np.nonzero(analytic)[0]
        li = idx[a]
        self._fill_light(rec, a, li)
        pt = a[self.kind[li] == POINT]
        put_rows(rec.p, pt, rows(self.pos, idx[pt]))
        sp = a[self.kind[li] == SPHERE]
        if len(sp):
            nrm = uniform_sphere(u[sp, 1], u[sp, 2])
            put_rows(rec.n, sp, nrm)
            put_rows(rec.p, sp, (rows(self.pos, idx[sp]) + self.rad[idx[sp], None] * nrm).astype(np.float32))
            dens[sp] = 1 / (4 * np.pi * self.rad[idx[sp]] ** 2)
        for li_ in set(idx[a[np.isin(self.kind[li], (SUN, ENV))]].tolist()):
            i = np.nonzero(idx == li_)[0]
            w, pw = self.rows[li_]["obj"].sample(u[i, 1], u[i, 2])
            self._infinite(rec, i, li_, w, pw)
            dens[i] = pw
        i = np.nonzero(~analytic)[0]
        if len(i):
            k = idx[i] - self.n_lights
            p, nrm, L, rec.two_sided[i], dens[i] = self.tris.sample(k, u[i, 1], u[i, 2])
            put_rows(rec.p, i, p)
            put_rows(rec.n, i, nrm)
            put_rows(rec.L, i, L)
            rec.tri[i] = self.tris.tri_ids[k]
            if len(self.tri_camera_visible):
                rec.camera_visible[i] = self.tri_camera_visible[rec.tri[i]]
        rec.pdf_origin[:] = self.select[idx] * dens
        rec.pdf_nee[:] = rec.pdf_origin
        return rec, dens

    def _triangle_points(self, u):
        t = self.tris
        n = len(u)
        p, nrm, L = vectors(n), vectors(n), vectors(n)
        two, pdf, tri, seen = np.empty(n, bool), np.empty(n), np.empty(n, np.int64), np.empty(n, bool)
        kernels.triangle_points(self.cdf, self.select, t.p0, t.e1, t.e2, t.ng, t.L, t.two_sided, t.area, t.tri_ids,
                                self.tri_camera_visible, u, p, nrm, L, two, pdf, tri, seen)
        rec = EmitterSample(p, nrm, L, two, np.zeros(n, bool), pdf, tri,
                            camera_visible=seen if len(self.tri_camera_visible) else None)
        rec.plain = True
        return rec

    def sample_direct(self, x: np.ndarray, u: np.ndarray, n: np.ndarray = None) -> EmitterSample:
        """Next-event estimation from shading points x (N, 3) of shading normals n (None: no
        surface): like sample_position, but the emitter is chosen by the light tree (when
        there is one) and sphere lights are sampled by the cone they subtend from x."""
        tree = self.tree
        if tree is None:
            rec = self.sample_position(u)
            pick = None
        else:
            idx, pick = light_tree.choose_many(tree, x, n, u[:, 0])
            found = idx >= 0        # no light reaches x: a record of zero radiance and density
            rec, dens = self._at(np.where(found, idx, 0), u)
            rec.pdf_nee = pick * dens
            if not found.all():
                rec.L = scale(rec.L, found)
        sp = np.nonzero(rec.kind == SPHERE)[0]
        if len(sp):
            li = rec.light[sp]
            xs = rows(x, sp)
            y, nrm, pw = sphere.sample_cone(xs, rows(self.pos, li), self.rad[li], u[sp, 1], u[sp, 2])
            put_rows(rec.p, sp, y)
            put_rows(rec.n, sp, nrm)
            rec.pdf_nee[sp] = (self.select[li] if pick is None else pick[sp]) * self._area(pw, xs, y, nrm)
            rec.L[sp] *= (pw > 0).astype(np.float32)[:, None]
        return rec

    @staticmethod
    def _area(pdf_w, x, y, n):
        v = y.astype(np.float64) - x.astype(np.float64)
        d2 = np.maximum(dot(v, v), 1e-30)
        c = np.abs(dot(v, n.astype(np.float64))) / np.sqrt(d2)
        return pdf_w * c / d2

    def nee_density(self, rec: EmitterSample, x: np.ndarray, n: np.ndarray = None) -> np.ndarray:
        """Area density with which sample_direct from points x (shading normals n, None:
        no surface) picks the points of rec."""
        tree = self.tree
        out = np.asarray(rec.pdf_origin, np.float64).copy()
        if tree is not None:
            e = self.emitter_index(rec)
            sel = self.select[np.maximum(e, 0)]
            pick = light_tree.pmf_many(tree, x, n, e)
            out = pick * np.divide(out, sel, out=np.zeros(len(out)), where=(sel > 0) & (e >= 0))
        sp = np.nonzero(rec.kind == SPHERE)[0]
        if len(sp):
            li = rec.light[sp]
            xs = rows(x, sp)
            pw = sphere.cone_pdf(xs, rows(self.pos, li), self.rad[li])
            out[sp] = (self.select[li] if tree is None else pick[sp]) * self._area(pw, xs, rows(rec.p, sp), rows(rec.n, sp))
        return out

    def sample_emission(self, u: np.ndarray):
        """Start of a light path (u: (N, 5)): the light vertex, a direction, its density
        (solid angle; planar 1 / (pi R²) for lights at infinity, whose origin is on the
        disk of the bounding sphere facing the light)."""
        rec = self.sample_position(u[:, :3])
        if not self.n_lights and kernels.ENABLED and self.tris is not None:
            # emissive triangles alone: their branch below and pdf_dir, in one pass
            d, pdf = vectors(len(u)), np.empty(len(u))
            phi = np.float32(2 * np.pi) * u[:, 4]
            kernels.emission_directions(rec.n, rec.two_sided, u, np.cos(phi), np.sin(phi), d, pdf)
            return rec, d, pdf
        d = zero_vectors(len(u))
        pt = np.nonzero(rec.is_point)[0]
        if len(pt):
            spot = rec.spot_cos[pt] > -1.5
            put_rows(d, pt, point.sample_direction(u[pt, 3], u[pt, 4]))
            s = pt[spot]
            if len(s):   # spots emit only inside their cone: sample it uniformly
                put_rows(d, s, self._cone_many(rec, s, u))
        sp = np.nonzero(rec.kind == SPHERE)[0]
        if len(sp):
            put_rows(d, sp, to_world(cosine_hemisphere(np.minimum(u[sp, 3], np.float32(0.99999994)), u[sp, 4]),
                                     rows(rec.n, sp)))
        inf = np.nonzero(rec.inf)[0]
        if len(inf):
            n_inf = rows(rec.n, inf)
            w = n_inf.astype(np.float64)
            put_rows(d, inf, -n_inf)
            t, b = _frame(w)
            rr = self.radius * np.sqrt(u[inf, 3].astype(np.float64))
            phi = 2 * np.pi * u[inf, 4].astype(np.float64)
            o = self.center + self.radius * 1.01 * w + rr[:, None] * (np.cos(phi)[:, None] * t + np.sin(phi)[:, None] * b)
            put_rows(rec.p, inf, o.astype(np.float32))
        ar = np.nonzero(rec.kind == TRI)[0]
        if len(ar):
            put_rows(d, ar, triangles.sample_direction(rows(rec.n, ar), rec.two_sided[ar], u[ar, 3], u[ar, 4]))
        return rec, d, pdf_dir(rec, d)

    def _cone_many(self, rec, s, u):
        out = zero_vectors(len(s))
        for li in set(rec.light[s].tolist()):
            m = rec.light[s] == li
            j = s[m]
            out[m] = infinite.cone_sample(self.axis[li].astype(np.float64), self.cos_o[li], u[j, 3], u[j, 4])
        return out

    # ------------------------------------------------------------------ hits
    def at_hit(self, tri: np.ndarray, p: np.ndarray, ng: np.ndarray) -> EmitterSample:
        """The emitter record of camera-path hits on scene triangles (for s = 0)."""
        L, two, area = self.tris.lookup(tri)
        pdf = self.tri_select[tri] / area
        rec = EmitterSample(p, ng, L, two, np.zeros(len(tri), bool), pdf, tri)
        rec.plain = True
        return rec

    def at_light_hit(self, li: np.ndarray, p: np.ndarray, n: np.ndarray) -> EmitterSample:
        """Records of camera-path hits on sphere lights li at points p, outward normals n."""
        rec = self._blank(len(li))
        self._fill_light(rec, np.arange(len(li)), li)
        rec.p[:], rec.n[:] = p, n
        rec.pdf_origin[:] = self.select[li] / (4 * np.pi * self.rad[li] ** 2)
        rec.pdf_nee[:] = rec.pdf_origin
        return rec

    def at_escape(self, li: int, w: np.ndarray) -> EmitterSample:
        """Records of light li at infinity for escaped directions w (towards the light)."""
        rec = self._blank(len(w))
        self._fill_light(rec, np.arange(len(w)), np.full(len(w), li))
        obj = self.rows[li]["obj"]
        self._infinite(rec, np.arange(len(w)), li, w, obj.pdf(w))
        rec.L[:] = obj.eval(w)
        return rec

    def intersect(self, o, d, tmax, tmin):
        """Nearest sphere light along rays within (tmin, tmax): (light index or -1, t)."""
        if not len(self.spheres):
            return np.full(len(o), -1, np.int64), np.asarray(tmax, np.float64)
        best = np.asarray(tmax, np.float64).copy()
        li = np.full(len(o), -1, np.int64)
        for i in self.spheres:
            t = sphere.intersect(o, d, self.pos[i], self.rad[i], tmin)
            closer = t < best
            best = np.where(closer, t, best)
            li[closer] = i
        return li, best


def _frame(w):
    a = where3(np.abs(w[:, 0]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.float64)
    t = cross(w, a)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, cross(w, t)
