"""The sampling techniques (s, t) of the lecture and their MIS weights.

A technique joins the first s vertices of a light subpath with the first t vertices of a
camera subpath into a path of k = s + t - 1 edges:
    s = 0        the camera subpath hits an emitter                    (`hit_emitter`)
    s = 1, t > 1 next-event estimation: a fresh point on an emitter    (`connect`)
    t = 1        the light subpath is joined to the pinhole and splatted (`connect`)
    s, t > 1     a shadow ray between two subpath vertices             (`connect`)
Light path i belongs to camera sample i, so the t = 1 technique needs no extra factor.

The weight is 1 / (1 + SC + SL): SC sums m(p_other / p_this) over the techniques that move
the joint towards the camera, SL towards the light. Only the two vertices at each end of
the new edge change their reverse densities; the rest of each sum is the subpath's
running S (core.paths). `scope` restricts the competing techniques to the integrator's
own: 'bpt' all of them, 'pt' s in {0, 1}, 'lt' t = 1 alone."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import bsdfs
from ..emitters import cos_at, emitted_cos, pdf_dir, radiance, take
from ..geometry import dot
from ..paths import mis_power, vertex_bsdf, vertex_cos


@dataclass
class Contribution:
    sample: np.ndarray     # (M,) camera sample (= light path) within the batch
    pixel: np.ndarray      # (M,) crop pixel it lands in
    value: np.ndarray      # (M, 3) unweighted estimate f / p of the technique
    weight: np.ndarray     # (M,) MIS weight


def _unit(a, b):
    w = (b - a).astype(np.float32)
    d2 = dot(w, w).astype(np.float64)
    return w / np.sqrt(np.maximum(d2, 1e-30)).astype(np.float32)[:, None], d2


def _camera_sum(cam, idx, t, m_z, m_zp):
    """SC: techniques with fewer camera vertices (t-1, t-2, ...)."""
    if t == 1:
        return m_z * cam.hittable0[idx]
    v_last = ~cam.delta[t - 2, idx]
    if m_zp is None:                       # path tracing: only s + 1 competes
        return m_z * v_last
    inner = cam.v[t - 2, idx] + (cam.S[t - 3, idx] if t >= 3 else 0.0)
    return m_z * (v_last + m_zp * inner)


def _light_sum(light, idx, s, m_y, m_yp, hittable_y, scope):
    """SL: techniques with fewer light vertices (s-1, s-2, ...)."""
    if scope == "lt":
        return 0.0
    if s == 1:
        return m_y * hittable_y
    v_last = ~light.delta[s - 2, idx]
    inner = light.v[s - 2, idx] + (light.S[s - 3, idx] if s >= 3 else 0.0)
    return m_y * (v_last + m_yp * inner)


def hit_emitter(scene, cam, t: int, heuristic: str, scope: str):
    """s = 0: camera vertex t-1 lies on an emitter."""
    idx = np.nonzero(cam.length >= t)[0]
    tri = cam.tri[t - 1, idx]
    emissive = scene.emitters.tri_select[tri] > 0
    idx, tri = idx[emissive], tri[emissive]
    if not len(idx):
        return None
    z = cam.p[t - 1, idx]
    rec = scene.emitters.at_hit(tri, z, cam.ng[t - 1, idx])
    w_zc, d2c = cam.wprev[t - 1, idx], cam.d2prev[t - 1, idx]
    value = cam.beta[t - 1, idx] * radiance(rec, w_zc)
    keep = value.max(axis=1) > 0
    if not keep.all():
        idx, value, w_zc, d2c = idx[keep], value[keep], w_zc[keep], d2c[keep]
        rec = take(rec, keep)
    if scope == "lt" or (scope == "pt" and t == 2):   # PT has no t = 1 to compete with
        w = np.ones(len(idx))
    else:
        m_z = mis_power(rec.pdf_origin / cam.pdf_fwd[t - 1, idx], heuristic)
        rev_c = pdf_dir(rec, w_zc) * vertex_cos(cam, t - 2, idx, w_zc) / d2c
        m_zp = None if scope == "pt" else mis_power(rev_c / cam.pdf_fwd[t - 2, idx], heuristic)
        w = 1.0 / (1.0 + _camera_sum(cam, idx, t, m_z, m_zp))
    return Contribution(idx, cam.pixel[idx], value, w)


def connect(scene, cam, light, s: int, t: int, heuristic: str, scope: str, rng):
    """s >= 1, t >= 1: join light vertex s-1 (or a fresh emitter point when s = 1, t > 1)
    to camera vertex t-1 (the pinhole when t = 1) with a shadow ray."""
    N = cam.N
    sel = np.ones(N, bool)
    if t >= 2:
        sel &= (cam.length >= t)
        sel &= ~cam.delta[t - 1]
    if s >= 2:
        sel &= (light.length >= s)
        sel &= ~light.delta[s - 1]
    elif t == 1:
        sel &= ~light.light.is_point          # point lights are invisible to the camera
    idx = np.nonzero(sel)[0]
    if not len(idx):
        return None
    rec = None
    if s == 1:
        rec = take(light.light, idx) if t == 1 else scene.emitters.sample_position(rng.random((len(idx), 3), dtype=np.float32))
    return join(scene, cam, light, s, t, idx, rec, heuristic, scope)


def join(scene, cam, light, s: int, t: int, idx, rec, heuristic: str, scope: str):
    """Evaluate technique (s, t) for paths `idx` whose endpoints are connectable; for s = 1
    `rec` is the emitter point (a next-event sample, or light vertex 0 when t = 1)."""
    camera = scene.camera
    mis = scope != "lt"
    # light end y, camera end z, and the new edge between them
    if s == 1:
        y, ng_y = rec.p, rec.n
    else:
        y, ng_y, ns_y = light.p[s - 1, idx], light.ng[s - 1, idx], light.ns[s - 1, idx]
    if t == 1:
        z = np.broadcast_to(camera.position, y.shape)
    else:
        z, ng_z, ns_z = cam.p[t - 1, idx], cam.ng[t - 1, idx], cam.ns[t - 1, idx]
    w_zy, d2 = _unit(z, y)
    w_yz = -w_zy

    # camera end: importance at the pinhole, or the BSDF (radiance mode) at z
    if t == 1:
        we, pixel, cos_cam = camera.importance(w_zy)
        fac_z = (we * np.maximum(cos_cam, 0)).astype(np.float32)[:, None]
    else:
        pixel = cam.pixel[idx]
        w_zc = cam.wprev[t - 1, idx]
        mz = vertex_bsdf(scene, cam, t - 1, idx)
        f_z, pdf_z_to_y, pdf_z_to_c = bsdfs.eval_pdf(mz, w_zc, w_zy, ns_z, ng_z, bsdfs.RADIANCE)
        fac_z = cam.beta[t - 1, idx] * f_z * np.abs(dot(w_zy, ns_z))[:, None]
    # light end: emitted radiance, or the BSDF (importance mode) with Veach's adjoint factor
    if s == 1:
        fac_y = emitted_cos(rec, w_yz) / rec.pdf_origin.astype(np.float32)[:, None]
    else:
        w_yl = light.wprev[s - 1, idx]
        my = vertex_bsdf(scene, light, s - 1, idx)
        f_y, pdf_y_to_z, pdf_y_to_l = bsdfs.eval_pdf(my, w_yl, w_yz, ns_y, ng_y, bsdfs.IMPORTANCE)
        den = np.abs(dot(w_yl, ng_y))
        corr = np.abs(dot(w_yl, ns_y)) * np.abs(dot(w_yz, ng_y)) / np.where(den > 0, den, 1)
        fac_y = light.beta[s - 1, idx] * f_y * (corr * (den > 0))[:, None]
    value = (fac_z * fac_y / d2.astype(np.float32)[:, None]).astype(np.float32)

    keep = (value.max(axis=1) > 0) & (pixel >= 0)
    # shadow ray from z to y, both ends nudged off their surfaces
    if keep.any():
        k = np.nonzero(keep)[0]
        o = z[k] if t == 1 else scene.offset(z[k], ng_z[k], w_zy[k])
        target = scene.offset(y[k], ng_y[k], w_yz[k])
        seg = target - o
        dist = np.sqrt(dot(seg, seg))
        vis = scene.accel.visible(o, seg / np.maximum(dist, 1e-30)[:, None], dist)
        keep[k[~vis]] = False
    if not keep.any():
        return None
    kk = np.nonzero(keep)[0]
    idx, value, pixel = idx[kk], value[kk], pixel[kk]
    if not mis:
        return Contribution(idx, pixel, value, np.ones(len(idx)))

    # MIS: densities with which the other side would generate each endpoint (area measure)
    w_zy, w_yz, d2 = w_zy[kk], w_yz[kk], d2[kk]
    if s == 1:
        rec = take(rec, kk)
        pdf_y_to_z = pdf_dir(rec, w_yz)
        cos_y = cos_at(rec, w_zy)
        pdf_fwd_y = rec.pdf_origin
        hittable_y = ~rec.is_point
    else:
        pdf_y_to_z, pdf_y_to_l = pdf_y_to_z[kk], pdf_y_to_l[kk]
        cos_y = np.abs(dot(w_zy, ng_y[kk])).astype(np.float64)
        pdf_fwd_y = light.pdf_fwd[s - 1, idx]
        hittable_y = None
    if t == 1:
        pdf_z_to_y = camera.pdf_dir(w_zy)
        cos_z = np.ones(len(idx))
    else:
        pdf_z_to_y, pdf_z_to_c = pdf_z_to_y[kk], pdf_z_to_c[kk]
        cos_z = np.abs(dot(w_zy, ng_z[kk])).astype(np.float64)
    m_z = mis_power(pdf_y_to_z * cos_z / d2 / cam.pdf_fwd[t - 1, idx], heuristic)
    m_y = mis_power(pdf_z_to_y * cos_y / d2 / pdf_fwd_y, heuristic)

    sc = 0.0
    if scope == "bpt":                     # path tracing's s = 1 has no camera-side rival
        m_zp = None
        if t >= 2:
            rev_c = pdf_z_to_c * vertex_cos(cam, t - 2, idx, cam.wprev[t - 1, idx]) / cam.d2prev[t - 1, idx]
            m_zp = mis_power(rev_c / cam.pdf_fwd[t - 2, idx], heuristic)
        sc = _camera_sum(cam, idx, t, m_z, m_zp)
    m_yp = None
    if s >= 2:
        rev_l = pdf_y_to_l * vertex_cos(light, s - 2, idx, light.wprev[s - 1, idx]) / light.d2prev[s - 1, idx]
        m_yp = mis_power(rev_l / light.pdf_fwd[s - 2, idx], heuristic)
    sl = _light_sum(light, idx, s, m_y, m_yp, hittable_y, scope)
    w = 1.0 / (1.0 + sc + sl)
    return Contribution(idx, pixel, value, w)
