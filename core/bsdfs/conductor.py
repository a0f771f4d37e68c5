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
alpha < microfacet.ALPHA_DELTA become MIRROR in the material table.

Scalar compiled code over one point; E, Eavg are the albedo tables (core.bsdfs.albedo)."""

import math

from ..kernels import njit
from . import IMPORTANCE
from . import microfacet as mf
from .albedo import metal_scale
from .vec import dot, f32, runtime, scale, side_frame, to_local, to_world


@njit
def _valid(wg, ws, ng, side, n):
    return dot(ws, ng) * side > 0 and dot(wg, n) > 0 and dot(ws, n) > 0


@njit
def f_pdf(c, alpha, ms, E, Eavg, wo, wi, mode):
    """f (RGB) and the density of local wi given wo."""
    pdf, base, woh = mf.reflection(wo, wi, alpha * alpha, runtime(False))
    f = scale(mf.schlick(c, woh), base)
    if ms:
        k = metal_scale(E, Eavg, c, math.sqrt(alpha), wi[2] if mode == IMPORTANCE else wo[2])
        f = (f[0] * k[0], f[1] * k[1], f[2] * k[2])
    return f, pdf


@njit
def sample(c, alpha, ms, E, Eavg, wg, ns, ng, u0, u1, mode):
    """(ws, weight RGB, pdf)."""
    side, n, t, b = side_frame(wg, ns, ng)
    wo = to_local(wg, t, b, n)
    wo_ok = wo[2] > 0
    wo = (wo[0], wo[1], max(wo[2], 1e-9))
    wi = mf.reflect_h(wo, mf.vndf_sample(wo, alpha, u0, u1))
    ws = f32(to_world(wi, t, b, n))
    f, pdf = f_pdf(c, alpha, ms, E, Eavg, wo, wi, mode)
    ok = wo_ok and pdf > 0        # pdf 0: below the shading horizon, lost
    lit = ok and _valid(wg, ws, ng, side, n)     # the wrong geometric side: weight 0
    return ws, scale(f, abs(wi[2]) / pdf if lit else 0.0), (pdf if ok else 0.0)


@njit
def pdf(alpha, wg, ws, ns, ng):
    side, n, t, b = side_frame(wg, ns, ng)
    return mf.reflection(to_local(wg, t, b, n), to_local(ws, t, b, n), alpha * alpha, runtime(False))[0]


@njit
def eval_pdf(c, alpha, ms, E, Eavg, wg, ws, ns, ng, mode):
    """(f RGB, pdf(wg -> ws), pdf(ws -> wg))."""
    side, n, t, b = side_frame(wg, ns, ng)
    f, fwd = f_pdf(c, alpha, ms, E, Eavg, to_local(wg, t, b, n), to_local(ws, t, b, n), mode)
    rev = pdf(alpha, ws, wg, ns, ng)     # ws's own side picks the frame (f is 0 where they differ)
    return scale(f, 1.0 if _valid(wg, ws, ng, side, n) else 0.0), fwd, rev
