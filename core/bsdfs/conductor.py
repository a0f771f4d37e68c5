"""Rough conductor (Cycles' Glossy BSDF, distribution GGX): single-scattering GGX
reflection with visible-normal sampling, alpha = roughness^2 (the table stores alpha).

Fresnel: Schlick-style RGB tint F = c + (1 - c)(1 - wo.h)^5 with c = the colour (F0 =
colour, white at grazing). Cycles' Glossy BSDF instead multiplies a Fresnel-free GGX lobe by
the colour: the two agree at normal incidence and for colour 1; towards grazing the tint is
brighter (colour 0.8: 0.88 at 80 degrees). The ideal mirror a roughness-0 Glossy becomes
reflects the colour itself, as Cycles does.

Two-sided like Diffuse: the side of wg's geometric normal picks the hemisphere. Symmetric in
its arguments, so both transport modes evaluate the same f.

What single scattering loses: light that bounces more than once between microfacets is
dropped, so the albedo of a white conductor falls below 1 as roughness grows. The loss
1 - E (tests/test_materials.py, an independent integral of this model, and 1 - ln 2 at
roughness 1, normal incidence):
    roughness      0.2    0.3    0.5    0.8    1.0
    0 degrees      0.2%   0.9%   8.4%   44%    69%
    45 degrees     0.3%   1.5%   11%    42%    62%
    85 degrees     8%     11%    10%    15%    22%
Blender's default 'Multiscatter GGX' adds that energy back (a white Multiscatter GGX
surface reflects ~all of it); this BSDF is darker there and equal to Cycles' plain
'GGX', except in rows with `multiscatter` (the Principled BSDF's metal, metallic 1): those
get the Principled metal's energy factor K_m at the view direction (core.bsdfs.albedo;
wg on camera paths, ws on light paths, so their f is not symmetric). Rows with
alpha < microfacet.ALPHA_DELTA become MIRROR in the material table."""
import numpy as np

from ..geometry import dot
from . import IMPORTANCE
from . import albedo
from . import microfacet as mf


def _valid(wg, ws, ng, side, nsf):
    return (dot(ws, ng) * side > 0) & (dot(wg, nsf) > 0) & (dot(ws, nsf) > 0)


def lobe_sample(wo, alpha, u):
    h = mf.sample_vndf(wo, alpha, u[:, 0], u[:, 1])
    return mf.reflect_local(wo, h)


def sample(wg, ns, ng, m, u, mode):
    side, nsf, t, b = mf.setup(wg, ns, ng)
    wo = mf.to_local(wg, t, b, nsf)
    alpha = m.alpha.astype(np.float64)
    wo_ok = wo[:, 2] > 0
    wo[:, 2] = np.maximum(wo[:, 2], 1e-9)
    wi = lobe_sample(wo, alpha, u)
    ws = mf.to_world(wi, t, b, nsf)
    f, pdf = _f_pdf(wo, wi, m, alpha * alpha, mode)
    ok = wo_ok & (pdf > 0)        # pdf 0: below the shading horizon, lost
    lit = ok & _valid(wg, ws, ng, side, nsf)     # the wrong geometric side: weight 0
    weight = np.where(lit[:, None], f * np.abs(wi[:, 2:3]) / np.where(ok, pdf, 1)[:, None], 0.0)
    return ws, weight.astype(np.float32), np.where(ok, pdf, 0.0), np.zeros(len(wg), bool)


def _f_pdf(wo, wi, m, a2, mode):
    pdf, h, woh, ok = mf.reflection_pdf(wo, wi, a2)
    base, _ = mf.reflection_f(wo, wi, a2)
    color = m.color.astype(np.float64)
    f = mf.schlick(color, woh) * base[:, None]
    ms = m.multiscatter
    if ms.any():
        view = wi[:, 2] if mode == IMPORTANCE else wo[:, 2]
        f = f * albedo.metal_scale(color, np.sqrt(np.sqrt(a2)), view, ms)
    return f, pdf


def evaluate(wg, ws, ns, ng, m, mode):
    return eval_pdf(wg, ws, ns, ng, m, mode)[0]


def pdf(wg, ws, ns, ng, m):
    side, nsf, t, b = mf.setup(wg, ns, ng)
    a2 = m.alpha.astype(np.float64) ** 2
    return mf.reflection_pdf(mf.to_local(wg, t, b, nsf), mf.to_local(ws, t, b, nsf), a2)[0]


def eval_pdf(wg, ws, ns, ng, m, mode):
    side, nsf, t, b = mf.setup(wg, ns, ng)
    a2 = m.alpha.astype(np.float64) ** 2
    wo, wi = mf.to_local(wg, t, b, nsf), mf.to_local(ws, t, b, nsf)
    f, fwd = _f_pdf(wo, wi, m, a2, mode)
    ok = _valid(wg, ws, ng, side, nsf)
    rev = pdf(ws, wg, ns, ng, m)     # ws's own side picks the frame (f is 0 where they differ)
    return (f * ok[:, None]).astype(np.float32), fwd, rev
