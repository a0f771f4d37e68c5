"""Shader programs: the compiled node functions against values Cycles' own code computes
(its kernel headers compiled on this machine, x86 SSE build, float32: the hash, Perlin
noise, the Noise, Voronoi and White Noise textures, Math, HSV and every Mix blend mode),
and the program machinery (building, dead code, folding, inputs) on a plane built in code.

Cycles computes in float32 and the core in float64 from float32 inputs, so values agree to
about 1e-5 (relative), the hash exactly."""
from __future__ import annotations

import math

import numpy as np
import pytest

from core.prepared import PreparedScene
from core import bsdfs
from core.scene import (Diffuse, Glossy, Material, Mesh, OrthographicCamera, Principled, Scene, SceneError, SunLight,
                        Texture)
from core.shaders import color, mathops, noise, run
from core.shaders import program as P

M = mathops.MATH_OPS.index
V = mathops.VECTOR_OPS.index


def test_the_hash_is_cycles_lookup3():
    assert noise.hash1(0) == 2501500005
    assert noise.hash2(1, 2) == 272092061
    assert noise.hash3(0, 0, 0) == 2624515579 and noise.hash3(1, 2, 3) == 3100736010
    assert noise.hash4(1, 2, 3, 4) == 92593857
    np.testing.assert_allclose(noise.float3_to_float3((0.5, 1.25, -2.0)), (0.0510085747, 0.355438918, 0.793529987),
                               rtol=1e-6)
    assert noise.bits(-0.0) != noise.bits(0.0)      # floats hash by their bits, as Cycles'
    np.testing.assert_allclose(np.array(noise.pcg3d(3, -4, 5)) * 2.0 ** -31, (0.000874262303, 0.602365434, 0.52857393),
                               rtol=1e-6)


@pytest.mark.parametrize("p, perlin, fbm2, fbm25", [
    ((0.3, 0.7, 1.1), -0.146102145, 0.470918685, 0.465900481),
    ((-2.5, 3.25, 0.125), -0.285152197, 0.491336018, 0.491624832),
    ((10.1, -7.3, 4.4), 0.114985913, 0.545137644, 0.544561565)])
def test_perlin_noise_and_fbm_are_cycles(p, perlin, fbm2, fbm25):
    assert noise.perlin(*p) == pytest.approx(perlin, rel=1e-5)
    assert noise.snoise(p) == pytest.approx(0.9820 * perlin, rel=1e-5)
    assert noise.fbm(p, 2.0, 0.5, 2.0, True) == pytest.approx(fbm2, rel=1e-5)
    assert noise.fbm(p, 2.5, 0.5, 2.0, True) == pytest.approx(fbm25, rel=1e-5)


def test_noise_far_out_repeats_as_cycles():
    assert noise.snoise((1234567.0, 0.5, 0.5)) == pytest.approx(0.245499998, rel=1e-5)


@pytest.mark.parametrize("p, plain, distorted, rough", [
    ((0.3, 0.7, 1.1), (0.394785702, 0.569532275, 0.380281597), (0.469151586, 0.54611814, 0.447719693), -0.454448551),
    ((-2.5, 3.25, 0.125), (0.602472961, 0.461409718, 0.68781054), (0.470001191, 0.461498499, 0.445844293),
     0.673804402),
    ((10.1, -7.3, 4.4), (0.570142865, 0.478103489, 0.479189128), (0.518321276, 0.592498839, 0.536318123),
     0.227248535)])
def test_noise_texture_is_cycles(p, plain, distorted, rough):
    """Scale 5, detail 2, roughness 0.5, lacunarity 2, normalised; with distortion 1.5; and
    detail 3.7, roughness 0.6, lacunarity 2.3 not normalised (Fac)."""
    colour_normalised = 1 | 2
    np.testing.assert_allclose(noise.noise_texture(colour_normalised, p, 5.0, 2.0, 0.5, (2.0, 0.0, 0.0), 0.0), plain, rtol=2e-5)
    np.testing.assert_allclose(noise.noise_texture(colour_normalised, p, 5.0, 2.0, 0.5, (2.0, 0.0, 0.0), 1.5), distorted,
                               rtol=5e-5)
    assert noise.noise_texture(0, p, 5.0, 3.7, 0.6, (2.3, 0.0, 0.0), 0.0)[0] == pytest.approx(rough, rel=1e-5)


@pytest.mark.parametrize("p, dist, col, pos", [
    ((0.3, 0.7, 1.1), 0.464992911, (0.72501123, 0.256820291, 0.826269805), (0.345002264, 0.651364028, 1.165254)),
    ((-2.5, 3.25, 0.125), 0.26079306, (0.747459412, 0.287441373, 0.698314369), (-2.45050812, 3.25748825, 0.139662877)),
    ((10.1, -7.3, 4.4), 0.472751051, (0.508804023, 0.916589022, 0.223315075), (10.1017609, -7.21668243, 4.44466305))])
def test_voronoi_and_white_noise_are_cycles(p, dist, col, pos):
    assert noise.voronoi(0, p, 5.0, 1.0, 1.0, 0.0)[0] == pytest.approx(dist, rel=1e-5)
    np.testing.assert_allclose(noise.voronoi(1, p, 5.0, 1.0, 1.0, 0.0), col, rtol=1e-6)
    np.testing.assert_allclose(noise.voronoi(2, p, 5.0, 1.0, 1.0, 0.0), pos, rtol=1e-5)


def test_white_noise_is_cycles():
    for p, v in (((0.3, 0.7, 1.1), 0.88212502), ((-2.5, 3.25, 0.125), 0.122615077), ((10.1, -7.3, 4.4), 0.893457294)):
        assert noise.white_noise(0, p)[0] == pytest.approx(v, rel=1e-6)
    np.testing.assert_allclose(noise.white_noise(1, (0.3, 0.7, 1.1)), (0.88212502, 0.486248404, 0.854967594), rtol=1e-6)


@pytest.mark.parametrize("op, args, value", [
    ("POWER", (-2, 3), -8), ("POWER", (-2, 0.5), 0), ("POWER", (0, -1), 0), ("LOGARITHM", (8, 2), 3),
    ("WRAP", (5.3, 1, 0), 0.300000191), ("PINGPONG", (2.7, 1), 0.700000048), ("SMOOTH_MIN", (0.2, 0.3, 0.5), 0.157333344),
    ("COMPARE", (1, 1.0000001, 0), 1), ("ROUND", (-0.5,), 0), ("TRUNC", (-1.7,), -1), ("MODULO", (-5.5, 2), -1.5),
    ("FLOORED_MODULO", (-5.5, 2), 0.5), ("SNAP", (2.7, 0.5), 2.5), ("DIVIDE", (1, 0), 0), ("SQRT", (-4,), 0),
    ("ARCSINE", (2,), math.pi / 2)])
def test_math_is_cycles(op, args, value):
    a, b, c = (tuple(args) + (0.0, 0.0))[:3]
    assert mathops.math_op(M(op), a, b, c) == pytest.approx(value, rel=1e-6, abs=1e-7)


def test_hsv_and_every_blend_mode_are_cycles():
    np.testing.assert_allclose(color.rgb_to_hsv((0.8, 0.3, 0.1)), (0.0476190448, 0.875, 0.8), rtol=1e-6)
    np.testing.assert_allclose(color.rgb_to_hsl((0.8, 0.3, 0.1)), (0.047619056, 0.777777731, 0.45), rtol=1e-6)
    a, b = (0.8, 0.3, 0.1), (0.2, 0.6, 0.9)
    cycles = dict(MIX=(0.56, 0.42, 0.42), ADD=(0.88, 0.54, 0.46), MULTIPLY=(0.544, 0.252, 0.096),
                  SUBTRACT=(0.72, 0.06, -0.26), SCREEN=(0.816, 0.468, 0.424), DIVIDE=(2.08, 0.38, 0.1044445),
                  DIFFERENCE=(0.72, 0.3, 0.38), DARKEN=(0.56, 0.3, 0.1), LIGHTEN=(0.8, 0.42, 0.42),
                  OVERLAY=(0.752, 0.324, 0.132), DODGE=(0.8695652, 0.3947369, 0.15625),
                  BURN=(0.7058824, 0.1666667, 0.06250006), HUE=(0.52, 0.38, 0.38),
                  SATURATION=(0.8, 0.3222222, 0.1311111), VALUE=(0.84, 0.315, 0.105),
                  COLOR=(0.5511111, 0.3933334, 0.38), SOFT_LIGHT=(0.7616, 0.3168, 0.1288),
                  LINEAR_LIGHT=(0.56, 0.38, 0.42), EXCLUSION=(0.752, 0.396, 0.388))
    assert set(cycles) == set(color.BLEND_MODES)
    for mode, want in cycles.items():
        np.testing.assert_allclose(color.blend(color.BLEND_MODES.index(mode), 0.4, a, b), want, rtol=2e-6, atol=1e-7,
                                   err_msg=mode)


# ----------------------------------------------------------------------------- programs

def plane(program, transform=None, random=0.0, uvs=None, colors=None, inputs=None, bsdf=None, normal=None,
          tangents=None):
    """A prepared square [-1, 1]^2 in z = 0 whose material's colour is `program` (and its
    BSDF's inputs `inputs`)."""
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
    mesh = Mesh(pos, np.array([[0, 1, 2], [0, 2, 3]]), 0, name="plane", transform=transform, uvs=uvs, colors=colors,
                object_random=random, tangents=tangents)
    cam = OrthographicCamera((0, 0, 2), (0, 0, 0), (0, 1, 0), 8, 8, ortho_scale=2.0)
    mat = Material("m", bsdf or Diffuse((0.5, 0.5, 0.5)), color_program=program, input_program=inputs,
                   normal_program=normal)
    return PreparedScene(Scene([mesh], [mat], [SunLight((0, 0, 1), (1.0,) * 3, 0.0)], cam))


def shade(prep, n=64, seed=1):
    """(world points, colours) at n random points of the plane."""
    rng = np.random.default_rng(seed)
    u, v = rng.random(n), rng.random(n)
    u, v = np.where(u + v > 1, 1 - u, u), np.where(u + v > 1, 1 - v, v)
    tri = rng.integers(0, 2, n)
    s = prep.surface(tri, u.astype(np.float32), v.astype(np.float32))
    return s.p.astype(np.float64), s.color.astype(np.float64)


def test_a_program_reads_the_point_in_world_object_and_texture_space():
    """Position -> Noise in world space; Object and Generated coordinates follow the
    object's transform and box; Object Info's Random; each through Separate XYZ into a
    Combine XYZ, as the result."""
    prog = P.Program()
    pos, obj, gen = prog.emit(P.POSITION), prog.emit(P.OBJECT), prog.emit(P.GENERATED)
    nz = prog.emit(P.NOISE, pos, prog.const(3.0), prog.const(2.0), prog.const(0.5), prog.const(2.0), prog.const(0.0),
                   sub=2)
    ox = prog.emit(P.SEPARATE, obj, sub=0)
    gy = prog.emit(P.SEPARATE, gen, sub=1)
    rnd = prog.emit(P.OBJECT_INFO, sub=2)
    x = prog.emit(P.MATH, nz, rnd, sub=M("ADD"))
    prog.emit(P.COMBINE, x, ox, gy)
    move = np.eye(4)
    move[:3, 3] = (0.5, 0.25, 0.0)
    move[:3, :3] *= 2.0
    p, c = shade(plane(prog, transform=move, random=0.125))
    want_noise = np.array([noise.noise_texture(2, tuple(q), 3.0, 2.0, 0.5, (2.0, 0.0, 0.0), 0.0)[0] for q in p])
    np.testing.assert_allclose(c[:, 0], want_noise + 0.125, rtol=1e-5)
    np.testing.assert_allclose(c[:, 1], (p[:, 0] - 0.5) / 2.0, atol=1e-6)          # object x
    np.testing.assert_allclose(c[:, 2], ((p[:, 1] - 0.25) / 2.0 + 1.0) / 2.0, atol=1e-6)   # generated y over the box


def test_images_filter_extend_and_premultiply_as_cycles():
    """Closest reads the texel under the point (no half-texel shift); EXTEND repeats the
    edge; straight alpha is premultiplied unless unassociated; sRGB bytes decode after
    filtering."""
    px = np.zeros((2, 2, 4), np.uint8)
    px[..., 0] = [[10, 200], [90, 255]]
    px[..., 3] = [[255, 128], [255, 255]]
    tex = Texture(px, srgb=False)
    for unassoc in (False, True):
        prog = P.Program()
        uv = prog.emit(P.UV)
        big = prog.emit(P.VECTOR_MATH, uv, prog.const(3.0), prog.const(-1.0), sub=V("MULTIPLY_ADD"))
        prog.emit(P.IMAGE, big, sub=P.CLOSEST | P.EXTEND << 2 | int(unassoc) << 5, k=prog.image(tex))
        uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
        p, c = shade(plane(prog, uvs=uvs))
        s = np.clip(np.floor(((p[:, :2] + 1) / 2 * 3 - 1) * 2), 0, 1).astype(int)   # the texel under the point
        r = px[s[:, 1], s[:, 0], 0].astype(int)
        a = px[s[:, 1], s[:, 0], 3].astype(int)
        want = (r if unassoc else r * a // 255) / 255.0
        if unassoc:
            want = np.where(a < 255, (r * a // 255) / 255.0 / (a / 255.0), want)
        np.testing.assert_allclose(c[:, 0], want, rtol=1e-5, atol=1e-6)


def test_dead_code_is_dropped_and_constant_programs_fold():
    prog = P.Program()
    prog.emit(P.POSITION)                                    # read by nothing
    a, b = prog.const((0.2, 0.4, 0.6)), prog.const(0.5)
    prog.emit(P.MIX_COLOR, b, a, prog.const((1.0, 0.0, 0.0)), sub=color.BLEND_MODES.index("MULTIPLY"))
    code, _ = prog.arrays()
    assert not prog.varying() and len(code) == 4 and P.POSITION not in code[:, P.OP]
    prep = plane(prog)
    assert (prep.shaders.mat_prog[0] == -1).all()                   # folded: no program runs at the hits
    np.testing.assert_allclose(prep.mat_color[0], [0.2 * 0.5 + 0.2 * 0.5, 0.4 * 0.5, 0.6 * 0.5], rtol=1e-6)
    _, c = shade(prep, 4)
    np.testing.assert_allclose(c, np.tile(prep.mat_color[0], (4, 1)), rtol=1e-6)


def _inputs_program(varying):
    """(roughness, metallic, transmission): (x / 2 + 0.5 or 0.6, 1.3 (clamped to 1), 0.2)."""
    prog = P.Program(name="inputs")
    x = prog.emit(P.SEPARATE, prog.emit(P.POSITION), sub=0) if varying else prog.const(0.2)
    rough = prog.emit(P.MATH, x, prog.const(0.5), prog.const(0.5), sub=M("MULTIPLY_ADD"))
    prog.emit(P.COMBINE, rough, prog.const(1.3), prog.const(0.2))
    return prog


def test_bsdf_inputs_come_from_the_program_per_point_or_folded():
    """A varying inputs program gives each point its roughness, metallic and transmission
    (clamped as the nodes clamp); the material keeps the general Principled kind though
    metallic is 1. A constant one is folded into the material's row (alpha = roughness^2)."""
    prep = plane(None, inputs=_inputs_program(True), bsdf=Principled((0.8, 0.8, 0.8), metallic=1.0, roughness=0.0))
    assert prep.table.kind[0] == bsdfs.PRINCIPLED and prep.table.point_inputs[0]
    s = prep.surface(np.array([0, 1, 0, 1]), np.float32([0.2, 0.5, 0.1, 0.3]), np.float32([0.3, 0.2, 0.6, 0.1]))
    rough = s.p[:, 0].astype(np.float64) / 2 + 0.5
    np.testing.assert_allclose(s.inputs, np.stack([rough, np.ones(4), np.full(4, 0.2)], 1), rtol=1e-5)
    folded = plane(None, inputs=_inputs_program(False), bsdf=Glossy((0.8, 0.8, 0.8), 0.0))
    assert (folded.shaders.mat_prog[0] == -1).all() and not folded.table.point_inputs[0]
    assert folded.table.kind[0] == bsdfs.CONDUCTOR         # a graph-fed roughness keeps the rough lobe
    np.testing.assert_allclose(folded.table.alpha[0], 0.6 ** 2, rtol=1e-6)
    with pytest.raises(SceneError, match="input_program.*Diffuse"):
        plane(None, inputs=_inputs_program(True))


def _normal_program(color, strength, space="TANGENT", legacy=False):
    prog = P.Program(name="normal")
    sub = P.NORMAL_MAP_SPACES.index(space) | int(legacy) << 3
    prog.emit(P.NORMAL_MAP, prog.const(color), prog.const(strength), sub=sub)
    return prog


def _unit(x):
    x = np.asarray(x, np.float64)
    return x / np.linalg.norm(x)


def test_a_normal_map_turns_the_shading_normal_as_cycles_does():
    """Tangent space (Blender 4's strength on the tangent-space offset, Blender 3's blend in
    world space), with the object's rotation and its tangents' sign; object space through
    the normal transform; a mesh without tangents keeps its normal."""
    turn = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], np.float64)   # 90 degrees about z
    tangents = np.tile([1.0, 0.0, 0.0, -1.0], (4, 1))        # object x, bitangent -(n x t) = -y
    c = (0.75, 0.3, 0.9)
    x = 2 * (np.array(c) - 0.5)

    def normals(prog, transform=turn, tg=tangents):
        prep = plane(None, transform=transform, normal=prog, tangents=tg)
        return prep.surface(np.array([0, 1]), np.float32([0.2, 0.3]), np.float32([0.3, 0.2])).ns.astype(np.float64)

    # object space: N = x t + x sign (n x t) + z n = (x0, -x1, x2); the turn makes it (x1, x0, x2)
    want = _unit((x[1] * 0.5, x[0] * 0.5, 1 + (x[2] - 1) * 0.5))
    np.testing.assert_allclose(normals(_normal_program(c, 0.5)), [want, want], atol=1e-6)
    grown = turn @ np.diag([3.0, 3.0, 3.0, 1.0])          # a uniform scale changes no direction
    np.testing.assert_allclose(normals(_normal_program(c, 0.5), transform=grown)[0], want, atol=1e-6)
    full = _unit((x[1], x[0], x[2]))
    blend = _unit(np.array([0, 0, 1]) + (full - [0, 0, 1]) * 0.5)
    np.testing.assert_allclose(normals(_normal_program(c, 0.5, legacy=True))[0], blend, atol=1e-6)
    np.testing.assert_allclose(normals(_normal_program(c, 1.0, "OBJECT"))[0], _unit([-x[1], x[0], x[2]]), atol=1e-6)
    np.testing.assert_allclose(normals(_normal_program(c, 1.0, "WORLD"))[0], _unit(x), atol=1e-6)
    np.testing.assert_allclose(normals(_normal_program(c, 1.0), tg=None)[0], [0, 0, 1], atol=1e-7)


def test_a_bump_tilts_the_normal_by_the_height_gradient():
    """Height 0.3 x (world x) on a plane turned 90 degrees: the normal tilts against the
    gradient by distance (0.5), reversed by invert, blended by strength; a constant height
    leaves it."""
    turn = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], np.float64)

    def bumped(strength=1.0, invert=False, slope=0.3):
        prog = P.Program(name="bump")
        hs = []
        for k in (0, 1, 2):
            x = prog.emit(P.SEPARATE, prog.emit(P.POSITION, k=k), sub=0)
            hs.append(prog.emit(P.MATH, x, prog.const(slope), sub=M("MULTIPLY")))
        prog.emit(P.BUMP, *hs, prog.const(strength), prog.const(0.5), prog.emit(P.NORMAL), sub=int(invert))
        prep = plane(None, transform=turn, normal=prog)
        return prep.surface(np.array([0, 1]), np.float32([0.2, 0.3]), np.float32([0.3, 0.2])).ns.astype(np.float64)

    tilted = _unit((-0.15, 0.0, 1.0))
    np.testing.assert_allclose(bumped(), [tilted, tilted], atol=2e-5)
    np.testing.assert_allclose(bumped(invert=True)[0], _unit((0.15, 0.0, 1.0)), atol=2e-5)
    np.testing.assert_allclose(bumped(strength=0.4)[0], _unit(0.4 * tilted + [0, 0, 0.6]), atol=2e-5)
    np.testing.assert_allclose(bumped(slope=0.0)[0], [0, 0, 1], atol=1e-7)


def test_a_bump_seen_from_behind_tilts_as_cycles_does():
    """Cycles bumps the normal facing the ray: seen from below the plane, the height
    0.3 x tilts the winding's normal the other way (towards +x); a light path's hit from
    below does the same."""
    prog = P.Program(name="bump")
    hs = [prog.emit(P.MATH, prog.emit(P.SEPARATE, prog.emit(P.POSITION, k=k), sub=0), prog.const(0.3),
                    sub=M("MULTIPLY")) for k in (0, 1, 2)]
    prog.emit(P.BUMP, *hs, prog.const(1.0), prog.const(0.5), prog.emit(P.NORMAL))
    prep = plane(None, normal=prog)
    from core import surfaces
    h = surfaces.hits_out(2)
    h.tri[:], h.u[:], h.v[:] = [0, 1], [0.2, 0.3], [0.3, 0.2]
    surfaces.surface_rows(prep.geometry, h.tri, h.u, h.v, h.p, h.ng, h.ns, h.mat, h.color)
    h.wprev[:] = (0.0, 0.0, -1.0)                           # arriving from below
    run.shade_rows(prep.geometry, h, False)
    np.testing.assert_allclose(h.ns[0], _unit((0.15, 0.0, 1.0)), atol=2e-5)


def test_a_mapped_normal_stays_valid_for_the_camera():
    """Cycles' ensure_valid_specular_reflection: a normal whose mirror direction of wi
    falls below the surface is turned towards ng until it lies just above; others stay."""
    ng, wi = (0.0, 0.0, 1.0), tuple(_unit((0.0, 0.3, 1.0)))
    keep = tuple(_unit((0.1, 0.1, 1.0)))
    np.testing.assert_allclose(run.valid_reflection(ng, wi, keep), keep)
    steep = tuple(_unit((0.0, -2.0, 1.0)))
    n = np.array(run.valid_reflection(ng, wi, steep))
    r = 2 * np.dot(n, wi) * n - wi
    assert abs(np.linalg.norm(n) - 1) < 1e-9 and r[2] == pytest.approx(min(0.9 * wi[2], 0.01), abs=1e-9)
    assert np.cross(n, steep)[0] * np.cross((0, 0, 1), steep)[0] > 0        # turned within their plane, towards ng


def test_a_bad_program_is_refused_with_its_material():
    prog = P.Program(name="broken")
    prog.emit(P.IMAGE, prog.emit(P.UV), k=3)
    with pytest.raises(SceneError, match="material 'm'.*broken.*image 3"):
        plane(prog)
    with pytest.raises(ValueError, match="not written before"):
        P.Program().emit(P.MATH, 5)
