"""The scene's triangles part by part, and the per-triangle tables made of them.

A part is a mesh instance or a light shape: its own positions, triangles, normals,
materials, UVs and colours, and the transform that places it. TriangleTables holds every
triangle's world-space geometry and shading data, written part by part into arrays of the
scene's size (each part's rows one slice), so that a scene of the same parts (the rendered
viewport after an edit) takes the tables of the one before and writes the rows of the
parts that changed only."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .geometry import offset_bound
from .scene import SceneError

# Embree works in float32 (24 bits, about 7 digits): at 1e7 a coordinate is known to 1, so
# farther geometry is refused rather than rendered with offsets as coarse as that
MAX_COORDINATE = 1e7


def check_coordinates(pts: np.ndarray, where: str, what: str = "a vertex lies") -> None:
    """Refuse world-space points beyond MAX_COORDINATE (and NaN or Inf, which a transform
    can make of finite vertices), naming `where`."""
    bad = ~(np.abs(pts) <= MAX_COORDINATE).all(axis=1) if len(pts) else np.zeros(0, bool)
    if bad.any():
        p = tuple(float(f"{x:.4g}") for x in pts[np.flatnonzero(bad)[0]])
        raise SceneError(f"{where}: {what} at {p} in world space, beyond the {MAX_COORDINATE:.0e} "
                         f"from the origin Duality supports: rays are traced in float32 (about 7 significant "
                         f"digits), too coarse to place surfaces that far out; move the object closer to the "
                         f"origin or scale the scene down")


def same_value(a, b) -> bool:
    """Equal values, arrays compared element by element (the same array object is equal
    without a look: parts are not changed in place)."""
    if isinstance(a, (np.ndarray, list, tuple)) or isinstance(b, (np.ndarray, list, tuple)):
        return a is b or (a is not None and b is not None and np.array_equal(np.asarray(a), np.asarray(b)))
    return a == b


def same_fields(a, b, names) -> bool:
    """Whether a and b hold the same values (same_value) in the fields `names`."""
    return all(same_value(getattr(a, n), getattr(b, n)) for n in names)


@dataclass(eq=False)
class Part:
    """What one part's triangles are made of (object space, as the scene gives them)."""
    positions: np.ndarray
    indices: np.ndarray
    material: object                     # one index or one per triangle
    where: str                           # for errors: "mesh 'Cube'"
    normals: Optional[np.ndarray] = None
    transform: Optional[np.ndarray] = None
    uvs: Optional[np.ndarray] = None
    colors: Optional[np.ndarray] = None
    texture_space: Optional[tuple] = None     # (centre, half size) in object space; None: the box
    object_color: Optional[tuple] = None      # Object Info > Color
    object_random: float = 0.0                # Object Info > Random
    tangents: Optional[np.ndarray] = None     # (N, 4) object-space tangent and bitangent sign

    @property
    def count(self) -> int:
        return len(self.indices)

    def same(self, other: "Part") -> bool:
        return same_fields(self, other, ("positions", "indices", "material", "normals", "transform", "uvs", "colors",
                                         "texture_space", "object_color", "object_random", "tangents"))

    def world(self):
        """(triangles (M, 3, 3) float64, unit corner normals (M, 3, 3) or None, corner
        indices (M, 3)) in world space; a mirroring transform re-winds the triangles so
        that their normal keeps pointing outside."""
        pts = np.asarray(self.positions, np.float64)
        idx = np.asarray(self.indices, np.int64)
        normals = self.normals
        if self.transform is not None:
            xform = np.asarray(self.transform, np.float64)
            with np.errstate(over="ignore", invalid="ignore"):    # refused just below
                pts = pts @ xform[:3, :3].T + xform[:3, 3]
            if normals is not None:   # normals transform with the inverse transpose
                normals = np.asarray(normals, np.float64) @ np.linalg.inv(xform[:3, :3])
            if np.linalg.det(xform[:3, :3]) < 0:
                idx = idx[:, [0, 2, 1]]
        check_coordinates(pts, self.where)
        corner_normals = None
        if normals is not None:
            nn = np.asarray(normals, np.float64)
            nn = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-30)
            corner_normals = nn[idx]
        return pts[idx], corner_normals, idx


# the per-triangle arrays, shared with a later scene of the same parts
TABLES = ("tri_mat", "p0", "e1", "e2", "ng", "area", "tri_bound", "vn", "has_normals", "tri_uv", "tri_col",
          "tri_has_col", "tri_tan", "part_lo", "part_hi")


class TriangleTables:
    """Every triangle's tables, column-major where batches gather from them (geometry.py):
    p0, e1, e2, ng (unit, triangle winding), area (0: degenerate), tri_bound (the offset
    bound at the vertices' largest coordinates, the ray offsets' floor; one more entry, 0,
    for points on no triangle), vn and has_normals (corner shading normals), tri_mat,
    tri_uv, tri_col and tri_has_col, tri_tan (corner tangents and signs in object space; sign
    0: none); part_lo / part_hi: each part's box. `tri`: the world
    triangles of the parts written (rows of the others are not; Embree reads them).

    `like`, `changed`: tables of the same parts whose arrays are taken over, with only the
    rows of the `changed` parts written (`like` shows the new rows then: it renders no
    more)."""

    def __init__(self, parts: list, like: "TriangleTables" = None, changed=None):
        self.parts = parts
        self.start = np.cumsum([0] + [p.count for p in parts])
        n = int(self.start[-1])
        if like is None:
            self._allocate(n, len(parts))
            changed = range(len(parts))
        else:
            for name in TABLES:
                setattr(self, name, getattr(like, name))
        self.tri = np.empty((n, 3, 3))          # untouched pages cost no memory
        for k in changed:
            self._write_part(k)
        for a, b in self.ranges(changed):
            self._geometry_rows(a, b)

    def _allocate(self, n: int, n_parts: int) -> None:
        f32 = np.float32
        self.p0, self.e1, self.e2, self.ng = (np.empty((n, 3), f32, order="F") for _ in range(4))
        self.area = np.empty(n)
        self.tri_bound = np.zeros(n + 1, f32)
        self.vn = np.empty((n, 3, 3), f32)
        self.has_normals = np.empty(n, bool)
        self.tri_mat = np.empty(n, np.int32)
        self.tri_uv = np.empty((n, 3, 2), f32)
        self.tri_col = np.empty((n, 3, 3), f32)
        self.tri_has_col = np.empty(n, bool)
        self.tri_tan = np.empty((n, 3, 4), f32)
        self.part_lo, self.part_hi = np.full((n_parts, 3), np.inf), np.full((n_parts, 3), -np.inf)

    def ranges(self, parts) -> list:
        """(first, end) triangles of `parts` (ascending), neighbours joined."""
        out = []
        for k in parts:
            a, b = int(self.start[k]), int(self.start[k + 1])
            if out and out[-1][1] == a:
                out[-1] = (out[-1][0], b)
            elif b > a:
                out.append((a, b))
        return out

    def _write_part(self, k: int) -> None:
        """Part k's world triangles and its shading data, into its rows."""
        part = self.parts[k]
        a, b = int(self.start[k]), int(self.start[k + 1])
        tri, vn, idx = part.world()
        self.tri[a:b] = tri
        if b > a:
            flat = tri.reshape(-1, 3)
            self.part_lo[k], self.part_hi[k] = flat.min(0), flat.max(0)
        self.vn[a:b] = 0.0 if vn is None else vn
        self.has_normals[a:b] = vn is not None
        self.tri_mat[a:b] = np.asarray(part.material)
        self.tri_uv[a:b] = 0.0 if part.uvs is None else np.asarray(part.uvs, np.float32)[idx]
        self.tri_col[a:b] = 1.0 if part.colors is None else np.asarray(part.colors, np.float32)[:, :3][idx]
        self.tri_has_col[a:b] = part.colors is not None
        self.tri_tan[a:b] = 0.0 if part.tangents is None else np.asarray(part.tangents, np.float32)[idx]

    def _geometry_rows(self, a: int, b: int) -> None:
        """Rows a .. b of the geometry tables, from the world triangles."""
        t = self.tri[a:b]
        e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
        c = np.cross(e1, e2)
        area2 = np.linalg.norm(c, axis=1)
        bad = ~(area2 > 0)
        if bad.any():   # degenerate triangles are harmless for Embree but have no normal
            c[bad] = [0, 0, 1]
            area2[bad] = 1
        ng = (c / area2[:, None]).astype(np.float32)
        self.p0[a:b], self.e1[a:b], self.e2[a:b], self.ng[a:b] = t[:, 0], e1, e2, ng
        self.area[a:b] = np.where(bad, 0.0, 0.5 * area2)
        self.tri_bound[a:b] = offset_bound(np.abs(t.astype(np.float32)).max(axis=1), ng)

    def box(self):
        """(lo, hi) around all triangles, or None without any."""
        if not self.start[-1]:
            return None
        return self.part_lo.min(0), self.part_hi.max(0)
