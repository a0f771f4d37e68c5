"""The rough materials inside the renderer: all three integrators, MIS and the
per-technique films; textures, vertex colours and one-/two-sided emission.

  * PT = LT = BPT (power heuristic) on a small diffuse box holding a smooth-shaded ball of
    each new material (rough conductor, rough Glass, Refraction, Principled with rough and
    with delta lobes, Principled plastic and metal with Multiscatter GGX, Principled with a
    tinted coat, Mix with a delta component, nested Mix, Principled whose roughness, metallic and transmission a shader
    program computes per point, Mix whose factor one computes, Mix whose first component a
    colour program tints); image and 4x4-block means
    within the bounds of stat_utils.assert_agree (standard errors measured over 64 seeds;
    the image mean within MEAN_Z, the Student-t bound at a family-wise 1e-2 over the file's
    46 mean comparisons; blocks within the Bonferroni-corrected Student-t bound,
    family-wise 1e-3). 3 se over 32 comparisons at 10 seeds would false-alarm ~25% of the
    time: seen once when a scene change re-rolled the samples. Light tracing through rough
    refraction and the unweighted joins (1/d² near corners) have long tails, whose
    standard error 16 seeds underestimate: blocks 5-7 se off in one seed set, within 1.2
    at 256 seeds.
    LT is compared where it can sample (see MATERIALS).
  * With a rough Principled ball (every vertex connectable), every unweighted (s, t) film
    of length 2 and 3 agrees with path tracing restricted to that length (the densities of
    each technique, both directions, are right on their own, not only in sum).
  * The material table maps roughness 0 onto the ideal (delta) BSDFs and pure Principled
    settings onto the pure kinds.
  * Base colour from an image texture (bilinear, REPEAT, sRGB decoded, row 0 at v = 0) and
    per-vertex colours: the per-hit colour, and a render under a delta sun through an
    orthographic camera whose pixels each cover one texel, against the analytic pixel
    values E cos(theta) albedo / pi with albedo the pixel's average of the bilinear texture
    ([1/8, 3/4, 1/8] per axis around the texel) or of the (linear) vertex colour; LT and BPT
    agree with PT there.
  * Emission as Blender does it: a mesh with an Emission shader emits from both faces, an
    area light from its front only (seen from behind it is black and lights nothing).

Breakages seen to fail (patched into core for one run, then restored): textures without
the sRGB decode, or with row 0 at v = 1 (per-hit colour, the sun renders); vertex colours
interpolated with permuted barycentrics; two-sided emitters starting light paths from the
front face only (LT 13% darker than PT, 9 se). Not caught here (by design): the rough
dielectric's eta^2 in the wrong mode cancels on a closed ball (in and out; the both-mode
furnace in test_materials and test_adjoint's half-space catch it), and a Principled reverse
density equal to the forward one moves the MIS weights too little to bias BPT at these
sample counts (test_materials::test_weights_and_densities catches it)."""
import copy

import numpy as np
import pytest

from core import bsdfs
from core.canonical import box_walls, quads, uv_sphere
from core.prepared import PreparedScene
from core.render import RenderSettings, render
from core.scene import (Diffuse, Glass, Glossy, Material, Mesh, Mirror, Mix, OrthographicCamera, PinholeCamera,
                        Principled, RectLight, RoughGlass, Scene, SunLight, Texture)
from stat_utils import assert_agree, mean_bound, runs


def bilinear(img, uv):
    """The texture lookup the core implements (core.surfaces), written out: bilinear with
    REPEAT wrapping, texel centres at ((i + 0.5)/W, (j + 0.5)/H), row 0 at v = 0."""
    h, w = img.shape[:2]
    x = uv[:, 0].astype(np.float64) * w - 0.5
    y = uv[:, 1].astype(np.float64) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    out = np.zeros((len(uv), 3), np.float32)
    for k in range(3):
        ch = img[..., k]
        out[:, k] = (ch[y0, x0] * (1 - fx) + ch[y0, x1] * fx) * (1 - fy) + (ch[y1, x0] * (1 - fx) + ch[y1, x1] * fx) * fy
    return out

SEEDS = range(64)
# image-mean comparisons in this file: 12 materials x 2, 7 unweighted films, 2 x 2 textured
# planes and 2 for the Mix one, 5 for the emitter sides; Bonferroni at a family-wise 1e-2 (Student t, 15 dof)
MEAN_Z = mean_bound(46, len(SEEDS))
W = H = 12
MAXLEN = 4
COL = (0.9, 0.6, 0.3)

# name: (BSDF, whether LT is compared where the camera sees the ball). Light tracing cannot
# sample a delta lobe next to the camera, and through a sharp rough lobe seen directly its
# pixel estimates are so heavy-tailed (rare large connections; measured: a roughness-0.3
# glass ball's centre pixels at 16 seeds x 4096 spp still scatter by factors of 3 around
# PT) that 10 seeds cannot measure its standard error: there LT is compared off the ball only.
MATERIALS = {
    "glossy.3": (Glossy(COL, 0.3), True),
    "glass.3": (RoughGlass(1.5, (1, 1, 1), 0.3), False),
    "glass.6": (RoughGlass(1.5, (1, 1, 1), 0.6), True),
    "refraction.5": (RoughGlass(1.33, COL, 0.5, refraction_only=True), True),
    "principled": (Principled(COL, metallic=0.3, roughness=0.4, ior=1.45, transmission=0.3), True),
    "principled0": (Principled(COL, metallic=0.3, roughness=0.0, ior=1.5, transmission=0.3), False),
    # Cycles' layering and Multiscatter GGX: f depends on the view direction (wg on camera
    # paths, ws on light paths), so LT and BPT check the adjoint
    "plastic.5": (Principled(COL, roughness=0.5), True),
    "metal.7": (Principled(COL, metallic=1.0, roughness=0.7), True),
    # Blender 4's coat over a rough base (tinted: the layers under it dim by the view)
    "coat": (Principled(COL, roughness=0.5, metallic=0.4, coat=0.8, coat_roughness=0.2, coat_ior=1.6,
                        coat_tint=(0.9, 0.6, 0.4)), True),
    "mix_delta": (Mix(Diffuse(COL), Glass(1.5), 0.5), False),
    "mix_nested": (Mix(Glossy((0.8, 0.8, 0.8), 0.2), Mix(Diffuse(COL), RoughGlass(1.5, (1, 1, 1), 0.3), 0.5), 0.4), False),
    # roughness, metallic and transmission from a shader program (INPUT_PROGRAMS): each
    # vertex's own, on camera and light vertices, in every density of the MIS weights
    "principled_graph": (Principled(COL, ior=1.45), True),
    # a Mix whose factor a program computes: each side's lobes weighed anew at every vertex
    "mix_graph": (Mix(Diffuse((0.8, 0.8, 0.8)), Glossy(COL, 0.3), 0.5), True),
    # a colour program that tints the Mix's first component only (COLOR_PROGRAMS)
    "mix_side_graph": (Mix(Diffuse((1.0, 1.0, 1.0)), Glossy(COL, 0.3), 0.5), True),
}


def _ball_inputs():
    """Roughness 0.15 .. 0.75 along a sine of x, metallic a checker, transmission 0.25."""
    from core.shaders import mathops, program as P
    M = mathops.MATH_OPS.index
    p = P.Program(name="ball inputs")
    pos = p.emit(P.POSITION)
    wave = p.emit(P.MATH, p.emit(P.MATH, p.emit(P.SEPARATE, pos, sub=0), p.const(4.0), sub=M("MULTIPLY")), sub=M("SINE"))
    rough = p.emit(P.MATH, wave, p.const(0.3), p.const(0.45), sub=M("MULTIPLY_ADD"))
    metal = p.emit(P.CHECKER, pos, p.const(1.0), p.const(0.0), p.const(2.0), sub=1)
    p.emit(P.COMBINE, rough, metal, p.const(0.25))
    return p


def _mix_factor():
    """The factor 0 .. 1 along a sine of y (the ball's top and bottom each nearly one side)."""
    from core.shaders import mathops, program as P
    M = mathops.MATH_OPS.index
    p = P.Program(name="mix factor")
    y = p.emit(P.SEPARATE, p.emit(P.POSITION), sub=1)
    wave = p.emit(P.MATH, p.emit(P.MATH, y, p.const(3.0), sub=M("MULTIPLY")), sub=M("SINE"))
    p.emit(P.COMBINE, p.emit(P.MATH, wave, p.const(0.55), p.const(0.5), sub=M("MULTIPLY_ADD")), p.const(0.0),
           p.const(0.0))
    return p


INPUT_PROGRAMS = {"principled_graph": _ball_inputs, "mix_graph": _mix_factor}


def _side_colour():
    """A checker of two colours in world space (the Mix's first component's colour)."""
    from core.shaders import program as P
    p = P.Program(name="side colour")
    p.emit(P.CHECKER, p.emit(P.POSITION), p.const((0.9, 0.2, 0.1)), p.const((0.1, 0.5, 0.9)), p.const(2.0))
    return p


COLOR_PROGRAMS = {"mix_side_graph": (_side_colour, 0)}


def ball_box(bsdf, width=W, height=H, input_program=None, color_program=None, color_side=None):
    """A closed diffuse box (walls 0.6), a rectangle light facing down from the ceiling, a
    smooth-shaded ball of `bsdf` (and `input_program`) on the floor, a pinhole camera inside."""
    s = 2.0
    walls = box_walls(s)
    bp, bi, bn = uv_sphere((0.2, -1.1, 0.6), 0.9, 16, 8, smooth=True)
    light = RectLight((-0.7, 1.95, -0.3), (1.4, 0, 0), (0, 0, 1.4), (6, 6, 6), "light")
    mats = [Material("wall", Diffuse((0.6, 0.6, 0.6))), Material("ball", bsdf, input_program=input_program,
                                                                color_program=color_program, color_side=color_side)]
    cam = PinholeCamera((0, 0.3, -1.9), (0, -0.5, 0.6), (0, 1, 0), width, height, np.radians(75))
    return Scene([Mesh(*walls, 0, name="walls"), Mesh(bp, bi, 1, normals=bn, name="ball")], mats, [light], cam)


def off_ball_mask(scene):
    """Pixels none of whose 5 x 5 sub-pixel rays hits the ball (walls are triangles 0-11)."""
    cam = PreparedScene(copy.deepcopy(scene))
    n = cam.camera.n_pixels
    hit = np.zeros(n, bool)
    for a in (np.arange(5) + 0.5) / 5:
        for b in (np.arange(5) + 0.5) / 5:
            o, d, _ = cam.camera.sample_rays(np.arange(n), np.tile(np.float32([a, b]), (n, 1)))
            tri, *_ = cam.accel.intersect(o, d)
            hit |= tri >= 12
    return ~hit.reshape(cam.camera.height, cam.camera.width)


@pytest.mark.parametrize("name", list(MATERIALS))
def test_pt_lt_bpt_agree(name):
    bsdf, lt_everywhere = MATERIALS[name]
    program = INPUT_PROGRAMS.get(name)
    colour, side = COLOR_PROGRAMS.get(name, (None, None))
    scene = ball_box(copy.deepcopy(bsdf), input_program=program() if program else None,
                     color_program=colour() if colour else None, color_side=side)
    imgs = {}
    for integ, spp in (("pt", 8), ("lt", 16), ("bpt", 8)):
        imgs[integ], res = runs(scene, SEEDS, integrator=integ, spp=spp, max_length=MAXLEN, mis="power")
        assert res.stats["dropped_nonfinite"] == 0, (name, integ)
    assert imgs["pt"].mean() > 1e-2
    mask = None if lt_everywhere else off_ball_mask(scene)
    assert mask is None or 40 < mask.sum() < 130
    assert_agree(imgs["lt"], imgs["pt"], f"{name}: lt vs pt", grid=4, mask=mask, mean_z=MEAN_Z)
    assert_agree(imgs["bpt"], imgs["pt"], f"{name}: bpt vs pt", grid=4, mean_z=MEAN_Z)


def test_unweighted_techniques_with_a_rough_principled_ball():
    scene = ball_box(copy.deepcopy(MATERIALS["principled"][0]), 10, 10)
    k_max = 3
    pt_k, unw = {}, {}
    for seed in SEEDS:
        kw = dict(spp=8, max_length=k_max, mis="power", seed=seed, technique_films=True, technique_max_length=k_max)
        p = render(copy.deepcopy(scene), RenderSettings(integrator="pt", **kw))
        b = render(copy.deepcopy(scene), RenderSettings(integrator="bpt", **kw))
        total = sum(img.astype(np.float64) for img in b.techniques.values())
        np.testing.assert_allclose(total, b.image, rtol=1e-4, atol=1e-6 * max(b.image.max(), 1e-12))
        for k in range(2, k_max + 1):
            pt_k.setdefault(k, []).append(sum(img for (s, t), img in p.techniques.items() if s + t - 1 == k))
        for st, img in b.unweighted.items():
            unw.setdefault(st, []).append(img.astype(np.float64))
    checked = 0
    for k in range(2, k_max + 1):
        ref = np.stack(pt_k[k]).astype(np.float64)
        for s in range(0, k + 1):
            t = k + 1 - s
            if t == 0:
                continue        # a pinhole: t = 0 cannot sample anything
            assert_agree(np.stack(unw[(s, t)]), ref, f"unweighted ({s},{t}) vs pt length {k}", grid=2,
                         mean_z=MEAN_Z)
            checked += 1
    assert checked == 7


def test_roughness_zero_is_the_ideal_bsdf():
    """Glossy / Glass / Refraction at roughness 0 are the mirror and the smooth dielectric
    (delta: not connectable); any roughness above ~0.032 (alpha 1e-3) is the rough lobe.
    Principled with metallic 1 is the conductor, white with transmission 1 the rough glass
    (tinted, it stays a Principled: its reflection is untinted, its refraction tinted by
    the root of its colour; smooth, it is delta); a Mix of two delta materials is delta, a
    Mix with a rough part is not."""
    mats = [Glossy(COL, 0.0), Glossy(COL, 0.05), RoughGlass(1.5, COL, 0.0), RoughGlass(1.5, COL, 0.05),
            RoughGlass(1.5, COL, 0.0, refraction_only=True), Principled(COL, metallic=1.0, roughness=0.0),
            Principled(COL, metallic=1.0, roughness=0.4), Principled((1, 1, 1), transmission=1.0, roughness=0.4),
            Principled(COL, roughness=0.0), Mix(Mirror(), Glass(1.5), 0.3), Mix(Mirror(), Glossy(COL, 0.3), 0.3),
            Principled(COL, transmission=1.0, roughness=0.0), Principled(COL, transmission=1.0, roughness=0.4)]
    scene = Scene([Mesh(*quads([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]]), 0)],
                  [Material(f"m{i}", b) for i, b in enumerate(mats)], [SunLight((0, 0, 1), (1, 1, 1))],
                  PinholeCamera((0.5, 0.5, 3), (0.5, 0.5, 0), (0, 1, 0), 4, 4, np.radians(30)))
    prep = PreparedScene(scene)
    kinds = list(prep.mat_kind[:len(mats)])
    B = bsdfs
    assert kinds == [B.MIRROR, B.CONDUCTOR, B.GLASS, B.DIELECTRIC, B.GLASS, B.MIRROR, B.CONDUCTOR, B.DIELECTRIC,
                     B.PRINCIPLED, B.MIX, B.MIX, B.PRINCIPLED, B.PRINCIPLED]
    delta = list(prep.mat_delta[:len(mats)])
    assert delta == [True, False, True, False, True, True, False, False, False, True, False, True, False]
    np.testing.assert_allclose(prep.mat_color[0], COL, rtol=1e-6)        # the mirror reflects the colour


# ------------------------------------------------------------------ textures and vertex colours

def srgb_decode(c):
    """IEC 61966-2-1, written out here (not core's)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def test_bilinear_lookup():
    """Texel centres at ((i + 0.5) / W, (j + 0.5) / H) return the texel, row 0 at v = 0;
    halfway between two texels the mean; REPEAT wraps across u = 0 and v = 1."""
    img = np.arange(2 * 4 * 3, dtype=np.float32).reshape(2, 4, 3)
    uv = np.array([[0.125, 0.25], [0.625, 0.75], [0.25, 0.25], [0.0, 0.25], [0.125, 1.0], [1.125, -0.75]], np.float32)
    c = bilinear(img, uv)
    np.testing.assert_allclose(c[0], img[0, 0])
    np.testing.assert_allclose(c[1], img[1, 2])
    np.testing.assert_allclose(c[2], 0.5 * (img[0, 0] + img[0, 1]), rtol=1e-6)
    np.testing.assert_allclose(c[3], 0.5 * (img[0, 0] + img[0, 3]), rtol=1e-6)      # wraps in u
    np.testing.assert_allclose(c[4], 0.5 * (img[0, 0] + img[1, 0]), rtol=1e-6)      # wraps in v
    np.testing.assert_allclose(c[5], img[0, 0], rtol=1e-6)


TEX = 8          # texels per side = pixels per side of the orthographic view
SUN_E, SUN_THETA = 2.0, np.radians(40)


def sun_plane(material, uvs=None, colors=None):
    """A square [-1.5, 1.5]^2 in z = 0 facing +z, lit by a delta sun 40 degrees from the
    normal, seen straight down by an orthographic camera of scale 3 (one pixel per
    3/8-wide cell, pixel row 0 at the top: +y)."""
    pos = np.array([[-1.5, -1.5, 0], [1.5, -1.5, 0], [1.5, 1.5, 0], [-1.5, 1.5, 0]], np.float64)
    mesh = Mesh(pos, np.array([[0, 1, 2], [0, 2, 3]]), 0, name="plane", uvs=uvs, colors=colors)
    sun = SunLight((np.sin(SUN_THETA), 0, np.cos(SUN_THETA)), (SUN_E,) * 3, 0.0)
    cam = OrthographicCamera((0, 0, 2), (0, 0, 0), (0, 1, 0), TEX, TEX, ortho_scale=3.0)
    return Scene([mesh], [material], [sun], cam)


def texture_pixels():
    rng = np.random.default_rng(5)
    return (rng.random((TEX, TEX, 3)) * 255).astype(np.uint8)


def expected_textured(px, base):
    """Pixel (row r from the top, column c) covers texel (TEX-1-r, c): its mean of the
    bilinear interpolant is the [1/8, 3/4, 1/8] x [1/8, 3/4, 1/8] blur (REPEAT) of the
    decoded texels; radiance E cos(theta) albedo / pi."""
    lin = srgb_decode(px / 255.0)
    k = {-1: 1 / 8, 0: 3 / 4, 1: 1 / 8}
    blur = sum(k[dy] * k[dx] * np.roll(lin, (-dy, -dx), (0, 1)) for dy in k for dx in k)
    return SUN_E * np.cos(SUN_THETA) / np.pi * np.asarray(base) * blur[::-1]


def vertex_colors():
    # linear in x and y (c = c0 + cx x + cy y): the barycentric interpolant on both triangles
    # is that linear function, whose pixel mean is its value at the pixel centre
    c0, cx, cy = np.array([0.5, 0.4, 0.3]), np.array([0.1, -0.05, 0.08]), np.array([-0.06, 0.1, 0.07])
    xy = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5]])
    cols = c0 + xy[:, :1] * cx + xy[:, 1:] * cy
    centre = (np.arange(TEX) + 0.5) / TEX * 3 - 1.5
    X, Y = np.meshgrid(centre, centre[::-1])
    return cols, c0 + X[..., None] * cx + Y[..., None] * cy


def test_per_hit_colour_is_material_texture_vertex_colour():
    """The shading colour at a hit: material colour x bilinear texture at the interpolated
    UV x interpolated vertex colour; a byte sRGB texture is decoded after the filter, as
    Cycles decodes it."""
    px = texture_pixels()
    cols, _ = vertex_colors()
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64) * 2 + 0.1      # repeats twice
    mat = Material("tex", Diffuse((0.5, 0.8, 1.0)), base_color_texture=Texture(px, srgb=True), use_vertex_color=True)
    prep = PreparedScene(sun_plane(mat, uvs, cols))
    rng = np.random.default_rng(6)
    u, v = rng.random(200), rng.random(200)
    u, v = np.where(u + v > 1, 1 - u, u), np.where(u + v > 1, 1 - v, v)
    tri = rng.integers(0, 2, 200)
    surf = prep.surface(tri, u.astype(np.float32), v.astype(np.float32))
    corners = np.array([[0, 1, 2], [0, 2, 3]])[tri]
    w = np.stack([1 - u - v, u, v], 1)
    uv = np.einsum("ij,ijk->ik", w, uvs[corners])
    vc = np.einsum("ij,ijk->ik", w, cols[corners])
    enc = px / 255.0
    # the bilinear interpolant written out: texel centres at (i + 0.5) / TEX
    x, y = uv[:, 0] * TEX - 0.5, uv[:, 1] * TEX - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    L = lambda j, i: enc[j % TEX, i % TEX]
    tex = srgb_decode((1 - fy) * ((1 - fx) * L(y0, x0) + fx * L(y0, x0 + 1))
                      + fy * ((1 - fx) * L(y0 + 1, x0) + fx * L(y0 + 1, x0 + 1)))
    np.testing.assert_allclose(surf.color, np.array([0.5, 0.8, 1.0]) * tex * vc, rtol=2e-4, atol=1e-6)
    # linear data are not decoded
    prep2 = PreparedScene(sun_plane(Material("lin", Diffuse((1, 1, 1)), base_color_texture=Texture(px, srgb=False)), uvs))
    c2 = prep2.surface(tri, u.astype(np.float32), v.astype(np.float32)).color
    tex2 = (1 - fy) * ((1 - fx) * (px / 255.0)[y0 % TEX, x0 % TEX] + fx * (px / 255.0)[y0 % TEX, (x0 + 1) % TEX]) + fy * (
        (1 - fx) * (px / 255.0)[(y0 + 1) % TEX, x0 % TEX] + fx * (px / 255.0)[(y0 + 1) % TEX, (x0 + 1) % TEX])
    np.testing.assert_allclose(c2, tex2, rtol=2e-4, atol=1e-6)


def test_a_texture_is_converted_once_and_kept_by_a_reused_scene():
    """Materials sharing a Texture share its texel array; a scene reusing one made of the
    same Texture objects keeps its texels (a moved object in the viewport converts no
    image again) and shades as a scene prepared anew; a new Texture is converted."""
    from dataclasses import replace
    px = texture_pixels()
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
    tex = Texture(px, srgb=True)
    scene = sun_plane(Material("a", Diffuse((1, 1, 1)), base_color_texture=tex), uvs)
    scene = replace(scene, materials=list(scene.materials) + [Material("b", Diffuse((0.5, 0.5, 0.5)),
                                                                       base_color_texture=tex)])
    first = PreparedScene(scene, reusable=True)
    sh = first.shaders
    assert len(sh.textures) == 1 and list(sh.prog_images[sh.prog_istart[sh.mat_prog[:2, 0]]]) == [0, 0]
    shift = np.eye(4)
    shift[:3, 3] = (0.1, 0.0, 0.0)
    moved = replace(scene, meshes=[replace(scene.meshes[0], transform=shift)])
    kept = PreparedScene(moved, reuse=first, reusable=True)
    assert kept.shaders.textures[0] is sh.textures[0] and kept.geometry.tex_texels is first.geometry.tex_texels
    tri, u, v = np.array([0, 1]), np.float32([0.2, 0.3]), np.float32([0.3, 0.1])
    np.testing.assert_array_equal(kept.surface(tri, u, v).color, PreparedScene(moved).surface(tri, u, v).color)
    other = replace(moved, materials=[replace(moved.materials[0], base_color_texture=Texture(px[::-1].copy()))]
                    + list(moved.materials[1:]))
    new = PreparedScene(other, reuse=kept, reusable=True)
    assert len(new.shaders.textures) == 2 and new.shaders.textures[1] is kept.shaders.textures[0]
    np.testing.assert_array_equal(new.surface(tri, u, v).color, PreparedScene(other).surface(tri, u, v).color)


def _pixel_check(imgs, expected, what):
    """Per-pixel means over the R seeds within crit se, se measured from the seeds, crit
    the Student-t quantile (R - 1 dof) at a family-wise 1e-3 over the 192 pixel channels
    (Bonferroni, two-sided: 5.0 for R = 64; at 1e-2 (4.3) one channel of one seed set was 4.4
    se off, and 256 spp brought it to 1e-4 of its value: chance), plus float32 rounding."""
    from scipy import stats
    m = imgs.mean(0)
    se = imgs.std(0, ddof=1) / np.sqrt(len(imgs))
    crit = stats.t.ppf(1 - 1e-3 / (2 * m.size), len(imgs) - 1)
    bad = np.abs(m - expected) > crit * se + 2e-6 * np.abs(expected) + 1e-7
    assert not bad.any(), (f"{what}: {bad.sum()} pixel channels off, worst {np.abs(m - expected)[bad].max():.4g} "
                           f"(se {se[bad].max():.2g})")


@pytest.mark.parametrize("what", ["texture", "vertex_colour", "mix_texture"])
def test_textured_plane_under_the_sun(what):
    """mix_texture: a Mix material's texture tints both components (a Mix of two diffuse
    components 0.9 and 1.0 renders as a textured diffuse of their mean). The texels are
    float sRGB, decoded when loaded: the pixel mean is the blur of the decoded texels."""
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
    base = np.array([0.9, 1.0, 0.7])
    if what == "texture":
        px = texture_pixels()
        scene = sun_plane(Material("tex", Diffuse(base), base_color_texture=Texture(px / 255.0)), uvs)
        expected = expected_textured(px, base)
    elif what == "mix_texture":
        px = texture_pixels()
        mix = Mix(Diffuse(base * 0.9), Mix(Diffuse(base), Diffuse(base), 0.5), 0.5)
        scene = sun_plane(Material("mix", mix, base_color_texture=Texture(px / 255.0)), uvs)
        expected = expected_textured(px, base * 0.95)
    else:
        cols, at_centre = vertex_colors()
        scene = sun_plane(Material("vcol", Diffuse(base), use_vertex_color=True), colors=cols)
        expected = SUN_E * np.cos(SUN_THETA) / np.pi * base * at_centre
    imgs = {}
    for integ, spp in (("pt", 16), ("lt", 64), ("bpt", 16)):
        imgs[integ], _ = runs(scene, SEEDS, integrator=integ, spp=spp, max_length=2)
    _pixel_check(imgs["pt"], expected, f"{what}: pt")
    assert_agree(imgs["lt"], imgs["pt"], f"{what}: lt vs pt", grid=4, mean_z=MEAN_Z)
    assert_agree(imgs["bpt"], imgs["pt"], f"{what}: bpt vs pt", grid=4, mean_z=MEAN_Z)


# ------------------------------------------------------------------ one- and two-sided emission

def emitter_scene(two_sided, facing_up, rect=False):
    """A 1 x 1 emitter at height 1 over a diffuse floor (albedo 0.5): mesh emission
    (radiance 3, `two_sided` or not) or a one-sided RectLight; its front faces up or down.
    The camera below it sees its lower face (pixel row 2, columns 3-4 fully) and the floor
    (rows 6-7)."""
    floor = quads([[[-3, 0, -3], [-3, 0, 3], [3, 0, 3], [3, 0, -3]]])
    c = [[-0.5, 1, -0.5], [-0.5, 1, 0.5], [0.5, 1, 0.5], [0.5, 1, -0.5]]      # this winding faces +y
    if not facing_up:
        c = c[::-1]
    mats = [Material("floor", Diffuse((0.5, 0.5, 0.5)))]
    meshes = [Mesh(*floor, 0, name="floor")]
    lights = []
    if rect:
        e_u, e_v = np.subtract(c[1], c[0]), np.subtract(c[3], c[0])
        lights.append(RectLight(tuple(c[0]), tuple(e_u), tuple(e_v), (3, 3, 3), "rect"))
    else:
        mats.append(Material("glow", Diffuse((0, 0, 0)), emission=(3, 3, 3), emission_two_sided=two_sided))
        meshes.append(Mesh(*quads([c]), 1, name="glow"))
    cam = PinholeCamera((0, 0.3, -0.9), (0, 0.7, 0), (0, 1, 0), 8, 8, np.radians(100))
    return Scene(meshes, mats, lights, cam)


def test_emission_sides_as_blender():
    """Mesh emission (Blender's Emission shader) is two-sided: an emitter whose front faces
    up still lights the floor below and shows radiance 3 from below; marked one-sided it
    (like an area light facing up) lights nothing below and is black from below. PT = LT =
    BPT for the two-sided emitter facing up and for a one-sided area light facing down, and
    the two images agree (the same radiance towards the floor and the camera)."""
    kw = dict(spp=16, max_length=3)
    img = lambda sc, integ="pt", seed=0: render(copy.deepcopy(sc), RenderSettings(integrator=integ, seed=seed, **kw)).image
    up2 = emitter_scene(True, True)
    up1 = emitter_scene(False, True)
    rect_up = emitter_scene(False, True, rect=True)
    a = img(up2)
    np.testing.assert_allclose(a[2, 3:5], 3.0, rtol=1e-5)        # the lower face glows
    assert a[6:].mean() > 0.05                                    # and lights the floor
    for sc in (up1, rect_up):
        for integ in ("pt", "lt", "bpt"):
            assert img(sc, integ).max() == 0, "a one-sided emitter facing away lit the view"
    down_rect = emitter_scene(False, False, rect=True)
    res = {}
    for name, sc in (("two-sided up", up2), ("rect down", down_rect)):
        for integ, spp in (("pt", 8), ("lt", 16), ("bpt", 8)):
            res[name, integ], _ = runs(sc, SEEDS, integrator=integ, spp=spp, max_length=3)
        assert_agree(res[name, "lt"], res[name, "pt"], f"{name}: lt vs pt", grid=4, mean_z=MEAN_Z)
        assert_agree(res[name, "bpt"], res[name, "pt"], f"{name}: bpt vs pt", grid=4, mean_z=MEAN_Z)
    assert_agree(res["two-sided up", "pt"], res["rect down", "pt"], "two-sided up vs one-sided down", grid=4,
                 mean_z=MEAN_Z)
