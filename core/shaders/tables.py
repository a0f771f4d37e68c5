"""The shader programs of a scene's materials as the arrays the compiled core reads, and
the per-object data their input operations read.

A material has up to five programs. Its shading colour is the colour program's result when
it has one: the scene's own (Material.color_program), or the one its base-colour texture
and vertex colours make (colour x texture x vertex colour, each factor when given). Its
inputs program (Material.input_program) gives the BSDF's roughness, metallic and
transmission per point, its normal program (Material.normal_program) the shading normal,
its emission program (Material.emission_program) the factor of its emitted radiance, its
alpha program (Material.alpha_program) its coverage. A colour, inputs, emission or alpha
program that reads nothing of the shading point is folded into the material's table values
and runs no more."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .program import IMAGE, LINEAR, REPEAT, UV, VERTEX_COLOR, VECTOR_MATH, WIDTH, Program
from .mathops import VECTOR_OPS

_MULTIPLY = VECTOR_OPS.index("MULTIPLY")


def srgb_to_linear(c):
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def texels(tex) -> tuple:
    """(RGBA float32 (H, W, 4), decode): a byte sRGB image keeps its encoded values, which
    the core decodes after filtering (`decode`), as Cycles does; a float sRGB image is
    decoded here (Blender decodes float buffers when it loads them). Straight alpha is
    associated (premultiplied) as Cycles stores it, bytes in byte arithmetic."""
    px = np.asarray(tex.pixels)
    byte = px.dtype == np.uint8
    if px.shape[2] == 4 and getattr(tex, "alpha", "STRAIGHT") == "STRAIGHT":
        if byte:
            a = px[..., 3:].astype(np.int64)
            px = np.concatenate([(px[..., :3].astype(np.int64) * a // 255).astype(np.uint8), px[..., 3:]], axis=2)
        else:
            px = np.concatenate([px[..., :3] * px[..., 3:], px[..., 3:]], axis=2)
    px = px.astype(np.float32) / 255.0 if byte else px.astype(np.float32)
    rgba = np.ones(px.shape[:2] + (4,), np.float32)
    rgba[..., :px.shape[2]] = px
    if tex.srgb and not byte:
        rgba[..., :3] = srgb_to_linear(np.clip(rgba[..., :3], 0, None))
    return np.ascontiguousarray(rgba), bool(tex.srgb and byte)


def default_program(material, color) -> "Program | None":
    """The program of a material's base-colour texture and vertex colours (None: neither)."""
    tex, vcol = material.base_color_texture, bool(getattr(material, "use_vertex_color", False))
    if tex is None and not vcol:
        return None
    p = Program(name=f"{material.name} (base colour)")
    out = p.const(color)
    if tex is not None:
        img = p.emit(IMAGE, p.emit(UV), sub=LINEAR | REPEAT << 2, k=p.image(tex))
        out = p.emit(VECTOR_MATH, out, img, sub=_MULTIPLY)
    if vcol:
        out = p.emit(VECTOR_MATH, out, p.emit(VERTEX_COLOR), sub=_MULTIPLY)
    return p


COLOR, INPUTS, NORMAL, EMISSION, ALPHA = 0, 1, 2, 3, 4     # what a material's program computes (mat_prog's columns)
SLOTS = 5
HIT_SLOTS = 3       # the programs the pass after the hits runs (emission runs where emitters are evaluated,
                    # alpha where rays meet surfaces: core.transparency)


def programs(materials, colors) -> list:
    """Each material's programs, (colour, inputs, normal, emission, alpha) (None: its table values
    or the mesh's normal stand): the colour's is the scene's own or the one its base-colour
    texture and vertex colours make."""
    out = []
    for m, c in zip(materials, colors):
        prog = getattr(m, "color_program", None)
        out.append((prog if prog is not None else default_program(m, c), getattr(m, "input_program", None),
                    getattr(m, "normal_program", None), getattr(m, "emission_program", None),
                    getattr(m, "alpha_program", None)))
    return out


@dataclass
class ShaderTables:
    """Every program of a scene, one row each (its instructions from prog_start, its data
    from prog_dstart, its images from prog_istart in prog_images), and which row computes
    what for each material (mat_prog[material, COLOR, INPUTS, NORMAL, EMISSION or ALPHA], -1: none)."""
    code: np.ndarray            # (I, WIDTH) int32: every program's instructions
    data: np.ndarray            # float32: every program's data
    mat_prog: np.ndarray        # (M, SLOTS) int64: the program row of each material's colour, inputs, normal,
                                # emission, alpha
    prog_start: np.ndarray      # (P,) first instruction of each program
    prog_len: np.ndarray
    prog_dstart: np.ndarray     # offset of each program's data
    prog_istart: np.ndarray     # where each program's images start in prog_images
    prog_images: np.ndarray     # the texture (index into textures) of each program image
    textures: list              # RGBA texel arrays, one per Texture
    tex_decode: np.ndarray      # (T,) bool: decode sRGB after filtering
    texture_arrays: dict        # id(Texture) -> (Texture, its index, its texels, decode)
    constant: np.ndarray        # (P,) bool: the program reads nothing of the point (fold it)

    @property
    def active(self) -> bool:
        """Whether a program runs at the hits (after folding)."""
        return bool((self.mat_prog[:, :HIT_SLOTS] >= 0).any())

    def constant_rows(self, slot: int):
        """(materials, program rows) of the constant programs computing `slot`."""
        rows = self.mat_prog[:, slot]
        mats = np.flatnonzero(rows >= 0)
        mats = mats[self.constant[rows[mats]]]
        return mats, rows[mats]


def build(progs, reuse=None) -> ShaderTables:
    """The tables of `progs` (per material a (colour, inputs, normal, emission, alpha) Program or None each;
    `reuse`: the ShaderTables of a scene before, whose converted images are kept)."""
    kept = reuse.texture_arrays if reuse is not None else {}
    arrays, code, data = {}, [np.zeros((0, WIDTH), np.int32)], [np.zeros(0, np.float32)]
    mat_prog = np.full((len(progs), SLOTS), -1, np.int64)
    rows = []       # per program row: (start, length, data start, image start, constant)
    at, dat, refs = 0, 0, []
    for i, pair in enumerate(progs):
        for slot, p in enumerate(pair):
            if p is None:
                continue
            c, d = p.arrays()
            mat_prog[i, slot] = len(rows)
            rows.append((at, len(c), dat, len(refs), not p.varying()))
            for tex in p.images:
                if id(tex) not in arrays:
                    held = kept.get(id(tex))
                    held = (tex, len(arrays)) + (held[2:] if held is not None and held[0] is tex else texels(tex))
                    arrays[id(tex)] = held
                refs.append(arrays[id(tex)][1])
            code.append(c)
            data.append(d)
            at, dat = at + len(c), dat + len(d)
    held = sorted(arrays.values(), key=lambda h: h[1])
    col = lambda j, dt: np.array([r[j] for r in rows], dt)
    return ShaderTables(np.ascontiguousarray(np.concatenate(code), np.int32), np.concatenate(data), mat_prog,
                        col(0, np.int64), col(1, np.int64), col(2, np.int64), col(3, np.int64),
                        np.array(refs, np.int64), [h[2] for h in held], np.array([h[3] for h in held], bool),
                        arrays, col(4, bool))


def part_data(parts, counts):
    """Per-triangle part index and the per-part arrays the input operations read: the
    world-to-object transform (P, 3, 4), the normal transform to object space (P, 3, 3),
    the texture space (P, 2, 3: its origin corner and 1 / its size) and Object Info
    (P, 7: location, colour, random)."""
    P = len(parts)
    tri_part = np.repeat(np.arange(P, dtype=np.int32), counts)
    inv, nrm = np.zeros((P, 3, 4), np.float32), np.zeros((P, 3, 3), np.float32)
    space, info = np.zeros((P, 2, 3), np.float32), np.zeros((P, 7), np.float32)
    for k, part in enumerate(parts):
        m = np.eye(4) if part.transform is None else np.asarray(part.transform, np.float64)
        mi = np.linalg.inv(m)
        inv[k], nrm[k] = mi[:3, :4], m[:3, :3].T
        loc, size = _texture_space(part)
        size = _usable_size(size)
        space[k, 0] = loc - size
        space[k, 1] = 0.5 / size
        info[k, :3] = m[:3, 3]
        info[k, 3:6] = (1.0, 1.0, 1.0) if part.object_color is None else part.object_color
        info[k, 6] = part.object_random
    return tri_part, inv, nrm, space, info


def _texture_space(part):
    """(centre, half size) of a part's texture space: the given one, else its box."""
    ts = part.texture_space
    if ts is not None:
        return np.asarray(ts[0], np.float64), np.asarray(ts[1], np.float64)
    pts = np.asarray(part.positions, np.float64).reshape(-1, 3)
    if not len(pts):
        return np.zeros(3), np.ones(3)
    lo, hi = pts.min(0), pts.max(0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _usable_size(size):
    """A texture space size as Blender uses it: 0 becomes 1, a tiny one 1e-5."""
    size = np.where(size == 0, 1.0, size)
    return np.where(np.abs(size) < 1e-5, np.copysign(1e-5, size), size)
