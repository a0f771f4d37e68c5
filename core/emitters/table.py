"""The emitters as compiled code reads them: named records of arrays (numba takes
namedtuples of arrays as one argument), built once by `Emitters`.

    EmitterTable(lights, tris, env, select, cdf, n_lights, center, radius, plane, tree)
      lights  LightTable: the analytic lights (point, spot, sphere, sun, environment), by
              light index 0..n_lights-1
      tris    TriangleTable: the emissive triangles, by slot 0..m-1 (emitter index
              n_lights + slot); per scene triangle: its slot, selection, camera visibility
      env     EnvTable: every environment's image, its sampling distribution (flat,
              offsets per environment)
      select, cdf   selection probability (by power) of every emitter index and its CDF
      center, radius, plane   the scene's bounding sphere; 1 / (pi radius²)
      tree    the light tree next-event estimation picks by (light_tree.LightTree; empty
              arrays: by power)

    EmitterRows: the arrays of an EmitterSample (emitters/__init__.py), as the kernels
    that fill and read records take them.

Every array has one dtype and layout whatever the scene (empty tables included), so each
kernel compiles once: C order, float32 points, normals and radiances, float64 densities
and the lights' own float64 geometry."""
from __future__ import annotations

from collections import namedtuple

import numpy as np

TRI, POINT, SPHERE, SUN, ENV = 0, 1, 2, 3, 4

LightTable = namedtuple("LightTable", "kind pos rad L axis cos_o spot_k visible sun_w sun_cos sun_om delta env")
TriangleTable = namedtuple("TriangleTable", "p0 e1 e2 ng L two_sided area tri_ids slot tri_select visible prog scale "
                                            "shading")
EnvTable = namedtuple("EnvTable", "has_image H W off roff R scale rad pdf_uv col_cdf row_cdf row_p")
EmitterTable = namedtuple("EmitterTable", "lights tris env select cdf n_lights center radius plane tree")
EmitterRows = namedtuple("EmitterRows", "p n L two_sided is_point pdf_origin tri kind light pdf_nee inf delta_dir "
                                        "camera_visible")


def _a(x, dtype, shape=None):
    a = np.ascontiguousarray(np.asarray(x, dtype))
    return a.reshape(shape) if shape is not None else a


def light_table(rows, camera_visible, env_index) -> LightTable:
    """rows: Emitters' per-light dicts (kind, pos, r, L, axis, cos_o, k, obj)."""
    n = len(rows)
    get = lambda key, default: [r.get(key, default) for r in rows]
    suns = [r["obj"] if r["kind"] == SUN else None for r in rows]
    return LightTable(
        kind=_a([r["kind"] for r in rows], np.int8, (n,)),
        pos=_a(get("pos", np.zeros(3)), np.float64, (n, 3)),
        rad=_a(get("r", 0.0), np.float64, (n,)),
        L=_a([r["obj"].L if r["kind"] == SUN else r.get("L", np.zeros(3)) for r in rows], np.float32, (n, 3)),
        axis=_a(get("axis", np.zeros(3)), np.float32, (n, 3)),
        cos_o=_a(get("cos_o", -2.0), np.float64, (n,)),
        spot_k=_a(get("k", 0.0), np.float64, (n,)),
        visible=_a(camera_visible, bool, (n,)),
        sun_w=_a([s.w if s else np.zeros(3) for s in suns], np.float64, (n, 3)),
        sun_cos=_a([s.cos_max if s else 1.0 for s in suns], np.float64, (n,)),
        sun_om=_a([s.one_minus if s else 0.0 for s in suns], np.float64, (n,)),
        delta=_a([s.delta if s else False for s in suns], bool, (n,)),
        env=_a(env_index, np.int64, (n,)))


def triangle_table(tris, tri_select, visible) -> TriangleTable:
    """tris: EmissiveTriangles or None; tri_select: per scene triangle, its selection
    probability; visible: per scene triangle, camera rays see it (empty: all do)."""
    from ..surfaces import placeholder
    if tris is None:
        z3, z1, zi = np.zeros((0, 3), np.float32), np.zeros(0), np.zeros(0, np.int64)
        return TriangleTable(z3, z3, z3, z3, z3, np.zeros(0, bool), z1, zi, zi, _a(tri_select, np.float64),
                             _a(visible, bool), zi, z3, placeholder())
    v3 = lambda a: _a(a, np.float32, (-1, 3))
    return TriangleTable(v3(tris.p0), v3(tris.e1), v3(tris.e2), v3(tris.ng), v3(tris.L), _a(tris.two_sided, bool),
                         _a(tris.area, np.float64), _a(tris.tri_ids, np.int64), _a(tris.slot, np.int64),
                         _a(tri_select, np.float64), _a(visible, bool), _a(tris.prog, np.int64), v3(tris.scale),
                         tris.shading if tris.shading is not None else placeholder())


def env_table(envs) -> EnvTable:
    """envs: infinite.Environment objects; each one's arrays at its offsets."""
    H = [e.H if e.image is not None else 0 for e in envs]
    W = [e.W if e.image is not None else 0 for e in envs]
    off = np.concatenate([[0], np.cumsum(np.multiply(H, W))])[:-1]
    roff = np.concatenate([[0], np.cumsum(H)])[:-1]
    img = [e for e in envs if e.image is not None]
    cat = lambda f, shape, dtype: _a(np.concatenate([f(e) for e in img]) if img else np.zeros(shape), dtype)
    m = len(envs)
    return EnvTable(
        has_image=_a([e.image is not None for e in envs], bool, (m,)), H=_a(H, np.int64, (m,)),
        W=_a(W, np.int64, (m,)), off=_a(off, np.int64, (m,)), roff=_a(roff, np.int64, (m,)),
        R=_a([np.eye(3) if e.R is None else e.R for e in envs], np.float64, (m, 3, 3)),
        scale=_a([e.scale for e in envs], np.float32, (m, 3)),
        rad=cat(lambda e: e.rad.reshape(-1, 3), (0, 3), np.float32),
        pdf_uv=cat(lambda e: e.pdf_uv.ravel(), 0, np.float64),
        col_cdf=cat(lambda e: e.col_cdf.ravel(), 0, np.float64),
        row_cdf=cat(lambda e: e.row_cdf, 0, np.float64), row_p=cat(lambda e: e.row_p, 0, np.float64))


ROW_DTYPES = dict(p=np.float32, n=np.float32, L=np.float32, two_sided=bool, is_point=bool, pdf_origin=np.float64,
                  tri=np.int64, kind=np.int8, light=np.int64, pdf_nee=np.float64, inf=bool, delta_dir=bool,
                  camera_visible=bool)


def rows_of(rec, fields=EmitterRows._fields) -> dict:
    """Fields of an EmitterSample as the kernels take them (column-major float32 (N, 3)
    batches, contiguous columns; copies only of fields that are not so already)."""
    out = {}
    for f in fields:
        a = np.asarray(getattr(rec, f))
        if a.ndim == 2:
            out[f] = a if a.dtype == np.float32 and a.flags.f_contiguous else np.asfortranarray(a, np.float32)
        else:
            a = np.ascontiguousarray(a, ROW_DTYPES[f])
            out[f] = a if a.flags.writeable else a.copy()     # broadcasts: one array type for numba
    return out


def blank_rows(n) -> EmitterRows:
    """Arrays for a kernel to fill with n records."""
    v = lambda: np.zeros((3, n), np.float32).T
    return EmitterRows(p=v(), n=v(), L=v(), two_sided=np.zeros(n, bool), is_point=np.zeros(n, bool),
                       pdf_origin=np.zeros(n), tri=np.full(n, -1, np.int64), kind=np.zeros(n, np.int8),
                       light=np.full(n, -1, np.int64), pdf_nee=np.zeros(n), inf=np.zeros(n, bool),
                       delta_dir=np.zeros(n, bool), camera_visible=np.ones(n, bool))
