"""Blender materials (Cycles node trees) to core Materials.

A surface is read walking back from the material output into a core BSDF tree plus an
emitted radiance: Principled BSDF -> core Principled, Diffuse -> Diffuse, Glossy -> Glossy
(Sharp or roughness 0: Mirror), Glass -> Glass / RoughGlass, Refraction -> RoughGlass
(refraction only), Mix Shader -> core Mix with its factor (two plain Diffuse sides merge
exactly into one Diffuse), Add Shader: emission adds, a BSDF plus nothing stays itself.
Emission adds linearly (Mix scales it by (1 - fac, fac)); a graph on an emission's Color or
Strength (an emission texture) becomes the material's emission program, exact while no
other emission is mixed beside it (then each graph stands in by its sockets' values or its
image's mean colour, with a warning).

A colour socket fed by a node graph (image and procedural textures, colour attributes,
Object Info and the converter nodes between them) becomes the material's shader program
(shader_graph.py: the core runs it per hit), and so do graphs on its top BSDF's
roughness, metallic and transmission, a Normal Map on its Normal, and the factor of a
Mix Shader that is the material's top shader. The core runs them only for the material's
top BSDF, and the colour graph of one BSDF of its top Mix Shader where the other has none;
any other graph inside a Mix Shader is replaced by its image's mean colour or the socket's
value, with a warning. Other sockets are read when unlinked or fed by RGB /
Value nodes; any other input node gives one warning and the socket's own value. Nothing
here raises.

As in Cycles, a material with only a Volume shader, or a white Transparent BSDF, has no
surface: rays pass through, so its faces are left out of the export (the medium itself is
not rendered, with a warning); an Image Texture without pixels renders magenta.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from .._core import core_import, core_module

# Rec. 709 luminance: Blender's colour-to-float socket conversion in the default colour space
LUMA = np.array([0.2126, 0.7152, 0.0722])
DEFAULT_GREY = (0.8, 0.8, 0.8)         # Cycles' surface colour for a missing material
MISSING_IMAGE = (1.0, 0.0, 1.0)        # what Cycles and EEVEE render for an image without pixels
NO_SURFACE = "no surface"              # Shade.passthrough when there is nothing more to say
NORMAL_INPUTS = ("Normal", "Coat Normal", "Clearcoat Normal", "Tangent")
MULTISCATTER_ROUGHNESS = 0.3           # above it single-scattering GGX is visibly darker
GLOSSY_NODES = {"BSDF_GLOSSY", "BSDF_ANISOTROPIC"}
FALLBACK_NODES = {
    "BSDF_TRANSLUCENT", "SUBSURFACE_SCATTERING", "BSDF_VELVET", "BSDF_SHEEN", "BSDF_TOON",
    "BSDF_HAIR", "BSDF_HAIR_PRINCIPLED", "EEVEE_SPECULAR", "BSDF_RAY_PORTAL", "BSDF_METALLIC",
}


def uses_nodes(idblock) -> bool:
    """Whether a material / world / light is shaded by its node tree. Blender 5 always uses
    the tree: there `use_nodes` is deprecated (reading it warns), so the warning is the test."""
    if getattr(idblock, "node_tree", None) is None:
        return False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value = bool(getattr(idblock, "use_nodes", True))
    if any(issubclass(w.category, DeprecationWarning) for w in caught):
        return True
    return value


def _live_links(socket):
    return [l for l in socket.links if not getattr(l, "is_muted", False)] if socket.is_linked else []


def _by_identifier(sockets, identifier):
    return next((x for x in sockets if x.identifier == identifier), None)


class SocketReader:
    """Reads socket values through links; `where` names the owner in warnings.

    Links are followed through reroutes, muted nodes and node groups. `stack` is the tuple
    of group nodes the walk is inside, so a Group Input leads back to the right group node."""

    def __init__(self, where: str, warn):
        self.where, self.warn = where, warn

    def source(self, socket, stack=()):
        """(node, output socket, stack) of the node feeding `socket`. When the chain ends at an
        unlinked input (of a reroute, a muted node, a group's output or interface) the node is
        None and the socket is that input, whose value applies; (None, None, stack) if none."""
        links = _live_links(socket)
        if not links:
            return None, socket, stack
        for _ in range(256):
            link = links[0]
            node, out = link.from_node, link.from_socket
            nxt = None
            if node.type == "REROUTE":
                nxt = node.inputs[0]
            elif node.mute:
                # a muted node passes through its internal link to this output (none: nothing)
                nxt = next((il.from_socket for il in node.internal_links if il.to_socket == out), None)
                if nxt is None:
                    return None, None, stack
            elif node.type == "GROUP" and getattr(node, "node_tree", None) is not None:
                gout = [n for n in node.node_tree.nodes if n.type == "GROUP_OUTPUT"]
                gout = next((n for n in gout if getattr(n, "is_active_output", False)), gout[0] if gout else None)
                nxt = _by_identifier(gout.inputs, out.identifier) if gout is not None else None
                if nxt is None:
                    return None, None, stack
                stack = stack + (node,)
            elif node.type == "GROUP_INPUT" and stack:
                nxt = _by_identifier(stack[-1].inputs, out.identifier)
                stack = stack[:-1]
                if nxt is None:
                    return None, None, stack
            else:
                return node, out, stack
            links = _live_links(nxt)
            if not links:
                return None, nxt, stack
        return None, None, stack

    def _value(self, socket, owner, stack):
        node, sock, _ = self.source(socket, stack)
        if node is None:
            return (sock if sock is not None else socket).default_value
        if node.type in ("RGB", "VALUE"):
            return sock.default_value
        self.warn(f"{self.where}: node '{node.name}' ({node.bl_idname}) feeding '{socket.name}' of "
                  f"'{owner.name}' is not supported yet; using the socket's value")
        return socket.default_value

    def color(self, socket, owner, stack=()) -> np.ndarray:
        v = self._value(socket, owner, stack)
        try:
            arr = np.array(v[:3], np.float64)
            if arr.size == 1:
                arr = np.repeat(arr, 3)
        except TypeError:                      # a float fed into a colour socket
            arr = np.full(3, float(v))
        return arr

    def value(self, socket, owner, stack=()) -> float:
        v = self._value(socket, owner, stack)
        try:
            return float(v)
        except TypeError:                      # a colour fed into a float socket
            return float(np.array(v[:3], np.float64) @ LUMA)


def _key(socket):
    """A socket's identity across reads (bpy makes a new Python object at each access)."""
    return socket.as_pointer() if hasattr(socket, "as_pointer") else id(socket)


def _input(node, *names):
    """The first input present under one of `names` (socket names differ across versions)."""
    for n in names:
        s = node.inputs.get(n)
        if s is not None:
            return s
    return None


@dataclass
class ImageRef:
    """An Image Texture node's image: the core Texture."""
    texture: object              # core.scene.Texture
    node: str

    def mean(self) -> np.ndarray:
        from .world import srgb_to_linear
        px = np.asarray(self.texture.pixels, np.float32)[..., :3]
        if self.texture.srgb:
            px = srgb_to_linear(np.clip(px, 0, None))
        return px.reshape(-1, 3).mean(0).astype(np.float64)


@dataclass
class Colour:
    """A colour socket fed by a node graph: its shader program, what stands for it where
    the core cannot run it (`fallback`: the mean of the image the socket reads directly,
    else the socket's value; `what` names it in warnings) and the UV map and colour
    attribute it reads (None: none; '' = the mesh's default one)."""
    program: object
    fallback: np.ndarray
    what: str
    uv_map: Optional[str] = None
    attribute: Optional[str] = None
    tangents: bool = False       # it reads the UV map's tangents (a tangent-space normal map)


@dataclass
class Shade:
    """What a shader socket produces: a core BSDF (None: nothing reflects), the emitted
    radiance, and the node graphs computing the BSDF's colour and scalar inputs per hit
    (None: its own)."""
    bsdf: object = None
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    colour: Optional[Colour] = None
    # the node graph computing the BSDF's roughness, metallic and transmission per hit
    # (its fallback: the three values the BSDF holds)
    inputs: Optional[Colour] = None
    # the node graph computing the BSDF's shading normal (a Normal Map; its fallback: none)
    normal: Optional[Colour] = None
    # the node graph computing the emitted radiance per point: then `emission` is what its
    # result is multiplied by (its fallback: the radiance where the core cannot run it)
    emit: Optional[Colour] = None
    # coverage: rays pass through the surface with probability 1 - alpha; `coverage`: the
    # node graph computing it per point (its result replaces alpha)
    alpha: float = 1.0
    coverage: Optional[Colour] = None
    # Blender's Holdout: camera rays see a hole in the film (no coverage); a black surface
    holdout: bool = False
    # a Mix's `colour` tints its first (0) or second (1) component only; None: the whole
    color_side: Optional[int] = None
    # not empty: there is no surface (rays pass straight through, as Cycles' volume-only and
    # fully transparent materials), and this says why; the faces are left out of the export
    passthrough: str = ""


def _plain_diffuse(shade: Shade) -> bool:
    Diffuse = core_import("scene", "Diffuse")
    return isinstance(shade.bsdf, Diffuse) and shade.colour is None and shade.inputs is None and shade.normal is None


def image_source(image) -> str:
    """Where an image's pixels should come from, for warnings."""
    if getattr(image, "packed_file", None) is not None:
        return "packed"
    path = str(getattr(image, "filepath", "") or "")
    return f"file '{path}'" if path else f"source {str(getattr(image, 'source', '?')).lower()}"


class MaterialReader:
    """Reads one material's node tree into a Shade, collecting warnings."""

    def __init__(self, material, warn, images=None):
        from .images import Images
        self.mat = material
        self.where = f"material '{material.name}'"
        self.warn = warn
        self.sockets = SocketReader(self.where, warn)
        self.images = images if images is not None else Images()
        self.program_fed = set()      # sockets a program computes (as_pointer): read without a warning

    def note(self, node, text):
        self.warn(f"{self.where}, node '{node.name}': {text}")

    def surface(self) -> Shade:
        Diffuse = core_import("scene", "Diffuse")
        mat = self.mat
        tree = mat.node_tree if uses_nodes(mat) else None
        if tree is None:
            # no node tree: Cycles shades with a diffuse BSDF of the viewport colour
            return Shade(Diffuse(np.array(mat.diffuse_color[:3], np.float64)))
        out = tree.get_output_node("CYCLES") if hasattr(tree, "get_output_node") else None
        if out is None:
            out = next((n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"), None)
        if out is None:
            self.warn(f"{self.where}: no Material Output node; rendered black (as in Cycles)")
            return Shade()
        disp = out.inputs.get("Displacement")
        if disp is not None and self.sockets.source(disp)[0] is not None:
            self.note(out, "displacement is not supported by the core yet; ignored")
        vol = out.inputs.get("Volume")
        if vol is not None and self.sockets.source(vol)[0] is not None:
            if self.sockets.source(out.inputs["Surface"])[0] is None:
                # Cycles: no surface at all, only the boundary of a medium
                return Shade(passthrough=f"{self.where} has only a Volume shader (nothing in Surface): as in "
                                         f"Cycles its faces have no surface (rays pass through them), but the "
                                         f"volume medium itself is not rendered (the core has no volumes)")
            self.note(out, "the volume shader (the medium inside the surface) is not rendered by the core; "
                           "only the surface is")
        return self.closure(out.inputs["Surface"], depth=0)

    # ------------------------------------------------------------------ colour sources
    def color_source(self, socket, node, stack):
        """(rgb, Colour or None) of a colour socket: a node graph gives its program (rgb 1),
        anything else is read as a value."""
        from .shader_graph import GraphCompiler
        compiler = GraphCompiler(self)
        program = compiler.color(socket, stack)
        if program is None:
            return self.sockets.color(socket, node, stack), None
        src, out, sstack = self.sockets.source(socket, stack)
        fallback, what = None, f"the node graph from '{src.name}'"
        if src.type == "TEX_IMAGE" and out.name == "Color":
            fallback, what = np.array(MISSING_IMAGE), f"texture '{src.name}'"
            if len(program.images) == 1:
                fallback = ImageRef(program.images[0], src.name).mean()
        if fallback is None:
            fallback = np.clip(np.array(socket.default_value[:3], np.float64), 0, None)
        self._one_uv_map(node, compiler)
        return np.ones(3), Colour(program, fallback, what, compiler.uv_maps[0] if compiler.uv_maps else None,
                                  compiler.attributes[0] if compiler.attributes else None)

    def bsdf_inputs(self, node, stack, *names) -> Optional[Colour]:
        """The program of a BSDF's (roughness, metallic, transmission) sockets (`names`:
        the socket names of each, tried in order; None: the BSDF has none), when a node
        graph feeds one of them."""
        from .shader_graph import GraphCompiler
        sockets = [None if n is None else _input(node, *((n,) if isinstance(n, str) else n)) for n in names]
        compiler = GraphCompiler(self)
        program = compiler.bsdf_inputs(sockets, stack)
        if program is None:
            return None
        fed = [s for s in sockets if s is not None and compiler.fed(s, stack)]
        self.program_fed.update(_key(s) for s in fed)
        what = "the node graph on " + ", ".join(f"'{s.name}'" for s in fed)
        fallback = np.array([float(s.default_value) if s is not None else 0.0 for s in sockets])
        self._one_uv_map(node, compiler)
        return Colour(program, fallback, what, compiler.uv_maps[0] if compiler.uv_maps else None,
                      compiler.attributes[0] if compiler.attributes else None)

    def emission_source(self, node, stack, color_names, strength_names) -> Optional[Colour]:
        """The program of an emission's radiance (Color x Strength, each socket tried by
        its names), when a node graph feeds either; its fallback: the radiance the sockets'
        values (an image's mean colour) give."""
        from .shader_graph import GraphCompiler
        color, strength = _input(node, *color_names), _input(node, *strength_names)
        if color is None:
            return None
        compiler = GraphCompiler(self)
        program = compiler.emission(color, strength, stack)
        if program is None:
            return None
        fed = [s for s in (color, strength) if s is not None and compiler.fed(s, stack)]
        self.program_fed.update(_key(s) for s in fed)
        src, out, _ = self.sockets.source(color, stack)
        rgb = np.array(color.default_value[:3], np.float64)
        if src is not None and src.type == "TEX_IMAGE" and out.name == "Color" and len(program.images) == 1:
            rgb = ImageRef(program.images[0], src.name).mean()
        elif src is None or src.type in ("RGB", "VALUE"):
            rgb = self.sockets.color(color, node, stack)
        value = 1.0
        if strength is not None:
            value = float(strength.default_value) if strength in fed else self.sockets.value(strength, node, stack)
        self._one_uv_map(node, compiler)
        return Colour(program, np.clip(rgb, 0, None) * value, "the node graph on emission " +
                      ", ".join(f"'{s.name}'" for s in fed), compiler.uv_maps[0] if compiler.uv_maps else None,
                      compiler.attributes[0] if compiler.attributes else None)

    def coverage_source(self, node, socket, stack, invert=False, scale=1.0) -> Optional[Colour]:
        """The program of the alpha a node graph feeding scalar `socket` gives (`invert`:
        one minus it; `scale`: times that constant), or None when no graph feeds it."""
        from .shader_graph import GraphCompiler
        compiler = GraphCompiler(self)
        program = compiler.coverage(socket, stack, invert)
        if program is None:
            return None
        self.program_fed.add(_key(socket))
        value = float(socket.default_value)
        self._one_uv_map(node, compiler)
        coverage = Colour(program, np.array([1 - value if invert else value, 0.0, 0.0]),
                          f"the node graph on '{socket.name}'", compiler.uv_maps[0] if compiler.uv_maps else None,
                          compiler.attributes[0] if compiler.attributes else None)
        return self._scaled(coverage, scale)

    def normal_source(self, node, stack) -> Optional[Colour]:
        """The program of the shading normal flowing into a BSDF's Normal input, when a node
        graph computes one (a Normal Map); None: the mesh's normal."""
        from .shader_graph import GraphCompiler
        sock = node.inputs.get("Normal")
        if sock is None:
            return None
        src = self.sockets.source(sock, stack)[0]
        if src is None or src.type not in ("NORMAL_MAP", "BUMP") or _no_effect(src):     # others: unsupported_inputs
            return None
        compiler = GraphCompiler(self)
        program = compiler.normal(sock, stack)
        if program is None:
            return None
        self._one_uv_map(node, compiler)
        return Colour(program, np.zeros(3), f"the normal from '{src.name}'",
                      compiler.uv_maps[0] if compiler.uv_maps else None,
                      compiler.attributes[0] if compiler.attributes else None, compiler.tangents)

    def _one_uv_map(self, node, compiler):
        for names, what_ in ((compiler.uv_maps, "UV maps"), (compiler.attributes, "colour attributes")):
            if len(set(names)) > 1:
                self.note(node, f"the graph reads several {what_} ({', '.join(map(repr, names))}); the core gives "
                                f"a mesh one, so all read '{names[0]}'")

    def image_ref(self, tex, stack):
        """ImageRef of an Image Texture node; MISSING_IMAGE (with a warning) when it has no
        image or its image has no pixels."""
        Texture = core_import("scene", "Texture")
        from .world import has_pixels, image_is_srgb, image_pixels
        image = getattr(tex, "image", None)
        if image is None:
            self.note(tex, f"image texture without an image: rendered magenta {MISSING_IMAGE}, as Cycles does")
            return MISSING_IMAGE
        self.udim_tiles(tex, image)
        if not has_pixels(image):
            self.note(tex, f"image '{image.name}' ({image_source(image)}) has no pixels (file not found or "
                           f"packed data missing): rendered magenta {MISSING_IMAGE}, as Cycles does")
            return MISSING_IMAGE
        srgb = image_is_srgb(image, f"{self.where}, node '{tex.name}'", self.warn)

        def read():
            px = image_pixels(image)
            if px.shape[2] < 3:     # grey (and alpha): Blender's channels as RGB(A)
                px = np.concatenate([np.repeat(px[..., :1], 3, axis=2), px[..., 1:2]], axis=2)
            px = np.nan_to_num(px[..., :4], nan=0.0, posinf=0.0, neginf=0.0)
            if not getattr(image, "is_float", False):   # byte images stay bytes: Cycles decodes after filtering
                px = np.round(np.clip(px, 0, 1) * 255).astype(np.uint8)
            data = image.colorspace_settings.name in ("Non-Color", "Raw", "Non-Colour Data")
            mode = str(getattr(image, "alpha_mode", "STRAIGHT"))
            alpha = "NONE" if data or mode in ("CHANNEL_PACKED", "NONE") else mode
            return Texture(pixels=np.ascontiguousarray(px), srgb=srgb, name=image.name,
                           alpha=alpha if alpha in ("STRAIGHT", "PREMUL") else "NONE")
        return ImageRef(self.images.get(("texture", srgb), image, read), tex.name)

    def udim_tiles(self, tex, image):
        if getattr(image, "source", "FILE") != "TILED":
            return
        tiles = sorted(int(t.number) for t in getattr(image, "tiles", ()))
        others = [n for n in tiles if n != 1001]
        if others:
            shown = ", ".join(map(str, others[:5])) + (" ..." if len(others) > 5 else "")
            self.note(tex, f"UDIM image '{image.name}': tiles {shown} are not supported by the core; only the "
                           f"first tile is read, repeated over every tile")

    def unsupported_inputs(self, node, stack, normal_done=False):
        """Normal / tangent inputs (Bump, a coat's normal, ...): the core shades with the
        mesh's normal (`normal_done`: the Normal input has a program). A coat's normal from
        the Normal input's own source is the mapped normal the coat shades with."""
        for name in NORMAL_INPUTS[1:] if normal_done else NORMAL_INPUTS:
            sock = node.inputs.get(name)
            src = self.sockets.source(sock, stack)[0] if sock is not None else None
            if src is None or _no_effect(src) or normal_done and name == "Coat Normal" and \
                    self._same_source(sock, node.inputs.get("Normal"), stack):
                continue
            self.note(node, f"'{name}' input from '{src.name}' ({src.bl_label}) is not supported by the core; "
                            f"shaded with the mesh's own normal")

    def _same_source(self, a, b, stack) -> bool:
        """Whether sockets a and b are fed by the same output of the same node."""
        if a is None or b is None:
            return False
        (na, oa, _), (nb, ob, _) = self.sockets.source(a, stack), self.sockets.source(b, stack)
        return na is not None and nb is not None and na.as_pointer() == nb.as_pointer() and \
            oa.identifier == ob.identifier

    def principled_unsupported(self, node, v):
        """Principled inputs the core mapping does not read, and clamped values."""
        tint = _input(node, "Specular Tint")
        if tint is not None:
            val = np.atleast_1d(np.array(tint.default_value[:3] if tint.type == "RGBA" else [v(tint)], np.float64))
            if tint.is_linked or not np.allclose(val, 1.0 if tint.type == "RGBA" else 0.0, atol=1e-6):
                self.note(node, "Principled Specular Tint is not supported by the core yet; ignored (untinted specular)")
        rough = _input(node, "Diffuse Roughness")
        if rough is not None and (rough.is_linked or abs(v(rough)) > 1e-6):
            self.note(node, "Principled Diffuse Roughness is not supported by the core yet; rendered Lambertian")
        metallic = v("Metallic")
        if not 0.0 <= metallic <= 1.0:
            self.note(node, f"Metallic {metallic:g} is outside 0..1; clamped to {min(max(metallic, 0.0), 1.0):g}")

    def transparent(self, node, c) -> Shade:
        """Transparent BSDF alone: white means no surface at all in Cycles (rays pass through);
        the core cannot tint what passes, so a coloured one is passed through or black."""
        col = np.clip(c("Color"), 0, None)
        if np.allclose(col, 1.0, atol=1e-4):
            return Shade(passthrough=NO_SURFACE)
        if float(col @ LUMA) >= 0.5:
            self.note(node, f"Transparent BSDF colour {tuple(np.round(col, 3))} is not supported by the core: "
                            f"rendered as no surface (rays pass through untinted)")
            return Shade(passthrough=NO_SURFACE)
        self.note(node, f"Transparent BSDF colour {tuple(np.round(col, 3))} is not supported by the core: "
                        f"rendered black and opaque")
        return Shade()

    def opaque(self, node, *shades):
        """A transparent part inside a Mix / Add Shader: the core has no partial transparency."""
        if any(sh.passthrough for sh in shades):
            self.note(node, "a Transparent BSDF inside a shader mix is not supported by the "
                            "core: the surface renders opaque, the transparent share black")
        if any(sh.holdout for sh in shades):
            self.note(node, "a Holdout inside a shader mix is not supported by the core yet: its share renders "
                            "black and opaque (alpha 1), where Cycles cuts part of a hole in the film")

    # ------------------------------------------------------------------ shaders
    def closure(self, socket, depth, stack=()) -> Shade:
        node, _, stack = self.sockets.source(socket, stack)
        if node is None:
            return Shade()
        if depth > 32:
            self.note(node, "shader tree is too deep; ignored below this node")
            return Shade()
        normal = None if node.type in ("MIX_SHADER", "ADD_SHADER") else self.normal_source(node, stack)
        shade = self.shader(node, depth, stack, normal is not None)
        return replace(shade, normal=normal) if normal is not None and shade.bsdf is not None else shade

    def shader(self, node, depth, stack, normal_done) -> Shade:
        """The Shade of shader node `node` (its Normal input aside)."""
        Diffuse = core_import("scene", "Diffuse")
        t = node.type

        def cs(name_or_socket):
            sock = node.inputs[name_or_socket] if isinstance(name_or_socket, (str, int)) else name_or_socket
            return self.color_source(sock, node, stack)

        def c(name_or_socket):
            sock = node.inputs[name_or_socket] if isinstance(name_or_socket, (str, int)) else name_or_socket
            return self.sockets.color(sock, node, stack)

        def v(name_or_socket):
            sock = node.inputs[name_or_socket] if isinstance(name_or_socket, (str, int)) else name_or_socket
            if _key(sock) in self.program_fed:      # computed per hit: the value stands in where it cannot
                return float(sock.default_value)
            return self.sockets.value(sock, node, stack)

        def colored(bsdf_of_color):
            rgb, colour = cs("Color")
            return Shade(bsdf_of_color(np.clip(rgb, 0, None)), np.zeros(3), colour)

        self.unsupported_inputs(node, stack, normal_done)
        if t == "MIX_SHADER":       # the material's own Mix may take its factor from a graph
            inputs = self.bsdf_inputs(node, stack, ("Fac", "Factor"), None, None) if depth == 0 else None
            f = min(max(v(0), 0.0), 1.0)
            a = self.closure(node.inputs[1], depth + 1, stack)
            b = self.closure(node.inputs[2], depth + 1, stack)
            cut = self.cutout(node, stack, a, b, f)
            if cut is not None:
                return cut
            if inputs is None:
                return self.mix(node, a, b, f, top=depth == 0)
            return self.varying_mix(node, a, b, f, inputs)
        if t == "ADD_SHADER":
            a = self.closure(node.inputs[0], depth + 1, stack)
            b = self.closure(node.inputs[1], depth + 1, stack)
            return self.add(node, a, b)
        if t == "EMISSION":
            return self.emission(node, stack, c, v)
        if t == "BSDF_DIFFUSE":
            rough = _input(node, "Roughness")
            if rough is not None and v(rough) > 0:
                self.note(node, "Oren-Nayar roughness is not supported by the core yet; rendered Lambertian")
            return colored(lambda col: Diffuse(np.minimum(col, 1)))
        if t in GLOSSY_NODES or t in ("BSDF_GLASS", "BSDF_REFRACTION"):
            sharp = getattr(node, "distribution", "GGX") == "SHARP"
            inputs = None if sharp else self.bsdf_inputs(node, stack, "Roughness", None, None)
            shade = (self.glossy if t in GLOSSY_NODES else self.glass)(node, v, colored, inputs is not None)
            return replace(shade, inputs=inputs)
        if t == "BSDF_PRINCIPLED":
            inputs = self.bsdf_inputs(node, stack, "Roughness", "Metallic", ("Transmission Weight", "Transmission"))
            self.principled_unsupported(node, v)
            return replace(self.principled(node, stack, cs, c, v, inputs is not None), inputs=inputs)
        if t == "BSDF_TRANSPARENT":
            return self.transparent(node, c)
        if t == "HOLDOUT":      # a hole in the film for camera rays, black for all others
            return Shade(core_import("scene", "Black")(), holdout=True)
        color = _input(node, "Color", "Base Color")
        col = c(color) if color is not None else np.array(DEFAULT_GREY)
        if t in FALLBACK_NODES:
            self.note(node, f"{node.bl_label} is not supported by the core yet; rendered as diffuse")
        else:
            self.note(node, f"node type {node.bl_idname} is not supported as a shader; rendered as diffuse")
        return Shade(Diffuse(np.clip(col, 0, 1)))

    def emission(self, node, stack, c, v) -> Shade:
        emit = self.emission_source(node, stack, ("Color",), ("Strength",))
        if emit is not None:
            return Shade(None, np.ones(3), emit=emit)
        return Shade(None, c("Color") * v("Strength"))

    def glossy(self, node, v, colored, varying=False) -> Shade:
        """`varying`: a graph computes the roughness (the BSDF is a rough one whatever its value)."""
        Glossy, Mirror = core_import("scene", "Glossy", "Mirror")
        rough_s = _input(node, "Roughness")
        rough = min(max(v(rough_s), 0.0), 1.0) if rough_s is not None else 0.0
        dist = getattr(node, "distribution", "GGX")
        aniso = _input(node, "Anisotropy")
        if aniso is not None and abs(v(aniso)) > 1e-6:
            self.note(node, "anisotropy is not supported by the core; rendered isotropic")
        if dist == "SHARP" or rough <= 0 and not varying:
            return colored(lambda col: Mirror(np.minimum(col, 1)))
        if dist not in ("GGX", "MULTI_GGX"):
            self.note(node, f"{dist.lower()} distribution is not supported by the core; rendered GGX")
        self.multiscatter(node, dist, None if varying else rough)
        return colored(lambda col: Glossy(np.minimum(col, 1), rough))

    def glass(self, node, v, colored, varying=False) -> Shade:
        """Glass and Refraction BSDFs (`varying`: as glossy's)."""
        Glass, RoughGlass = core_import("scene", "Glass", "RoughGlass")
        rough_s = _input(node, "Roughness")
        rough = min(max(v(rough_s), 0.0), 1.0) if rough_s is not None else 0.0
        dist = getattr(node, "distribution", "GGX")
        ior = v("IOR")
        if not ior > 0:
            self.note(node, f"IOR {ior} is not positive; using 1.5")
            ior = 1.5
        if dist == "SHARP":
            rough = 0.0
        elif dist not in ("GGX", "MULTI_GGX") and rough > 0:
            self.note(node, f"{dist.lower()} distribution is not supported by the core; rendered GGX")
        self.multiscatter(node, dist, None if varying else rough)
        if node.type == "BSDF_REFRACTION":
            return colored(lambda col: RoughGlass(ior, np.minimum(col, 1), rough, refraction_only=True))
        if rough > 0 or varying:
            return colored(lambda col: RoughGlass(ior, np.minimum(col, 1), rough))
        return colored(lambda col: Glass(ior, np.minimum(col, 1)))

    def principled(self, node, stack, cs, c, v, varying=False) -> Shade:
        """`varying`: a graph computes roughness, metallic or transmission."""
        Principled = core_import("scene", "Principled")
        base, colour = cs("Base Color")
        metallic = min(max(v("Metallic"), 0.0), 1.0)
        rough = min(max(v("Roughness"), 0.0), 1.0)
        trans_s = _input(node, "Transmission Weight", "Transmission")
        trans = min(max(v(trans_s), 0.0), 1.0) if trans_s is not None else 0.0
        ior = v("IOR")
        if not ior > 0:
            self.note(node, f"IOR {ior} is not positive; using 1.5")
            ior = 1.5
        # Blender >= 4: Specular IOR Level (0.5 = the IOR's own Fresnel); < 4: Specular (0.5 = F0 0.04)
        spec_s = _input(node, "Specular IOR Level", "Specular")
        specular = 2.0 * max(v(spec_s), 0.0) if spec_s is not None else 1.0
        emit = self.emission_source(node, stack, ("Emission Color", "Emission"), ("Emission Strength",))
        em_c = _input(node, "Emission Color", "Emission")
        em_s = _input(node, "Emission Strength")
        if emit is not None:
            emission = np.ones(3)
        else:
            emission = c(em_c) * (v(em_s) if em_s is not None else 1.0) if em_c is not None else np.zeros(3)
        alpha_s = _input(node, "Alpha")
        coverage = self.coverage_source(node, alpha_s, stack) if alpha_s is not None else None
        alpha = min(max(v(alpha_s), 0.0), 1.0) if alpha_s is not None and coverage is None else 1.0
        import bpy
        v1 = bpy.app.version < (4, 0, 0)      # Cycles' older (Disney-based) Principled
        ignored = []
        for label, names in (("subsurface", ("Subsurface Weight", "Subsurface")),
                             ("clearcoat", ("Clearcoat",) if v1 else ()), ("sheen", ("Sheen Weight", "Sheen")),
                             ("anisotropy", ("Anisotropic",)), ("thin film", ("Thin Film Thickness",))):
            s = _input(node, *names) if names else None
            if s is not None and abs(v(s)) > 1e-6:
                ignored.append(label)
        if ignored:
            self.note(node, f"Principled {', '.join(ignored)} not supported by the core yet; ignored")
        coat = {} if v1 else self.principled_coat(node, stack, v, c, emission)
        dist = getattr(node, "distribution", "GGX")
        if trans > 0 or v1:   # the core compensates Blender 4's specular layer and metal, not the glass
            self.multiscatter(node, dist, rough)
        tr_rough = _input(node, "Transmission Roughness")
        if v1 and trans > 0 and tr_rough is not None and (tr_rough.is_linked or abs(v(tr_rough)) > 1e-6):
            self.note(node, "Principled Transmission Roughness is not supported by the core; the glass "
                            "part uses Roughness")
        bsdf = Principled(base_color=np.clip(base, 0, 1), metallic=metallic, roughness=rough, ior=ior,
                          transmission=trans, specular=specular, multiscatter=dist == "MULTI_GGX", v1=v1, **coat)
        return Shade(bsdf, emission, colour, emit=emit, alpha=alpha, coverage=coverage)

    def principled_coat(self, node, stack, v, c, emission) -> dict:
        """Blender 4's coat layer as core.scene.Principled's coat fields ({}: no coat)."""
        weight_s = _input(node, "Coat Weight")
        weight = min(max(v(weight_s), 0.0), 1.0) if weight_s is not None else 0.0
        if weight <= 0:
            return {}
        ior = max(v("Coat IOR"), 1.0)
        mapped = self.normal_source(node, stack) is not None
        if mapped and self.sockets.source(node.inputs["Coat Normal"], stack)[0] is None:
            self.note(node, "the Principled coat follows the mapped Normal in the core; Cycles keeps an unlinked "
                            "Coat Normal on the mesh's normal (link Coat Normal to the same map to match)")
        if np.any(np.asarray(emission) > 0):
            self.note(node, "emission under a Principled coat is not dimmed by it in the core (Cycles dims it by "
                            "the coat's reflection and tint)")
        return dict(coat=weight, coat_roughness=min(max(v("Coat Roughness"), 0.0), 1.0), coat_ior=ior,
                    coat_tint=np.clip(c("Coat Tint"), 0, None))

    def multiscatter(self, node, dist, rough):
        """Cycles' Multiscatter GGX keeps the energy single-scattering GGX (the core's) loses
        between microfacets: noticeable from roughness ~0.3 (measured on a Glossy floor at
        roughness 0.5: 10 % darker than Cycles). `rough` None: a graph computes it."""
        if dist != "MULTI_GGX" or rough is not None and round(float(rough), 4) <= MULTISCATTER_ROUGHNESS:
            return
        where = "where its roughness graph exceeds 0.3" if rough is None else f"at roughness {rough:.2f}"
        self.note(node, f"Multiscatter GGX is rendered as single-scattering GGX (the core's): darker than "
                        f"Cycles {where} (about 10 % at 0.5); choose GGX to match exactly")

    # ------------------------------------------------------------------ combining
    def _flatten(self, node, shade: Shade, keep_colour=False):
        """A component of a Mix: the core runs no program for components, so a graph
        becomes its image's mean colour or its socket's value (`keep_colour`: not its
        colour's, which the Mix material computes for that side)."""
        if shade.bsdf is not None and (shade.alpha < 1 or shade.coverage is not None):
            self.note(node, "alpha (a cut-out) inside a mix is not supported by the core yet; that part renders "
                            "opaque")
        if shade.bsdf is not None and shade.normal is not None:
            self.note(node, f"{shade.normal.what} inside a mix is not supported by the core yet; using the mesh's "
                            f"normal")
        if shade.bsdf is not None and shade.inputs is not None:
            names = ("factor",) if hasattr(shade.bsdf, "factor") else ("roughness", "metallic", "transmission")
            vals = ", ".join(f"{n} {x:g}" for n, x in zip(names, shade.inputs.fallback) if n in _scalars(shade.bsdf))
            self.note(node, f"{shade.inputs.what} inside a mix is not supported by the core yet; using {vals}")
        if shade.bsdf is None or shade.colour is None or keep_colour:
            return shade.bsdf
        fb = shade.colour.fallback
        self.note(node, f"{shade.colour.what} inside a mix is not supported by the core yet; using "
                        f"{tuple(np.round(fb, 3))}")
        return _with_color(shade.bsdf, np.asarray(shade.bsdf.color, np.float64) * fb)

    def cutout(self, node, stack, a: Shade, b: Shade, f: float) -> Optional[Shade]:
        """A Mix Shader of a (white) Transparent BSDF and a surface: that surface, covering
        the fraction f of the point (the transparent side first) or 1 - f, a graph on the
        factor computing it per point; None for any other mix."""
        clear = [x.passthrough == NO_SURFACE for x in (a, b)]
        if clear[0] == clear[1]:
            return None
        surface = b if clear[0] else a
        if surface.bsdf is None or surface.passthrough or np.any(surface.emission > 0) or surface.emit is not None:
            return None       # mix() says what it does with these
        weight = f if clear[0] else 1.0 - f
        fac = node.inputs[0]
        if surface.coverage is None:
            coverage = self.coverage_source(node, fac, stack, invert=clear[1], scale=surface.alpha)
            if coverage is not None:
                return replace(surface, alpha=1.0, coverage=coverage)
        elif self.sockets.source(fac, stack)[0] is not None:
            self.note(node, f"a node graph on the factor of a cut-out that has its own alpha graph is not supported "
                            f"by the core yet; using factor {f:g}")
            self.program_fed.add(_key(fac))
        if surface.coverage is not None:
            return replace(surface, coverage=self._scaled(surface.coverage, weight))
        return replace(surface, alpha=surface.alpha * weight)

    @staticmethod
    def _scaled(coverage: Colour, weight: float) -> Colour:
        """An alpha graph's Colour times a constant (its program extended by a multiply)."""
        if weight == 1.0:
            return coverage
        P, math_ops = core_module("shaders.program"), core_module("shaders.mathops")
        p = coverage.program
        p.emit(P.MATH, p.result, p.const(weight), sub=math_ops.MATH_OPS.index("MULTIPLY"))
        return replace(coverage, fallback=coverage.fallback * weight)

    def mix(self, node, a: Shade, b: Shade, f: float, top: bool = False) -> Shade:
        """`top`: the material's own top shader (whose colour graph of one side it computes)."""
        Black, Diffuse, Mix = core_import("scene", "Black", "Diffuse", "Mix")
        picked = a if f <= 0 else b if f >= 1 else None
        if picked is not None and picked.passthrough or a.passthrough and b.passthrough:
            return picked if picked is not None else a
        if picked is None:
            self.opaque(node, a, b)
        emission, emit = self.emitted(node, (a, 1 - f), (b, f))
        if f <= 0 or b.bsdf is None and a.bsdf is None:
            return replace(a, emission=emission, emit=emit, passthrough="") if f <= 0 else Shade(None, emission,
                                                                                                  emit=emit)
        if f >= 1:
            return replace(b, emission=emission, emit=emit, passthrough="")
        if _plain_diffuse(a) and _plain_diffuse(b):      # Lambertian lobes add exactly
            col = (1 - f) * np.asarray(a.bsdf.color, np.float64) + f * np.asarray(b.bsdf.color, np.float64)
            return Shade(Diffuse(col), emission, emit=emit)
        side = self._coloured_side(a, b) if top else None
        ba = self._flatten(node, a, side == 0) if a.bsdf is not None else Black()
        bb = self._flatten(node, b, side == 1) if b.bsdf is not None else Black()
        colour = None if side is None else (a, b)[side].colour
        return Shade(Mix(ba, bb, f), emission, colour, emit=emit, color_side=side)

    @staticmethod
    def _coloured_side(a: Shade, b: Shade) -> Optional[int]:
        """The component (0, 1) of a material's top Mix whose colour graph the material can
        compute for that side alone: one BSDF (not a Mix) with a graph, the other without."""
        Mix = core_import("scene", "Mix")
        graphs = [x.bsdf is not None and x.colour is not None and not isinstance(x.bsdf, Mix) for x in (a, b)]
        plain = [x.colour is None for x in (a, b)]
        if graphs[0] and plain[1]:
            return 0
        if graphs[1] and plain[0]:
            return 1
        return None

    def varying_mix(self, node, a: Shade, b: Shade, f: float, inputs: Colour) -> Shade:
        """A Mix Shader whose factor a node graph computes per hit (`inputs`; f: the
        socket's value, where a constant must stand)."""
        Black, Mix = core_import("scene", "Black", "Mix")
        self.opaque(node, a, b)
        emission, emit = self.emitted(node, (a, 1 - f), (b, f))
        if np.any(a.emission > 0) or np.any(b.emission > 0):
            self.note(node, f"emission mixed by {inputs.what} is not supported by the core yet; using factor {f:g}")
        if a.bsdf is None and b.bsdf is None:
            return Shade(None, emission, emit=emit)
        side = self._coloured_side(a, b)
        ba = self._flatten(node, a, side == 0) if a.bsdf is not None else Black()
        bb = self._flatten(node, b, side == 1) if b.bsdf is not None else Black()
        colour = None if side is None else (a, b)[side].colour
        return Shade(Mix(ba, bb, f), emission, colour, inputs=inputs, emit=emit, color_side=side)

    def add(self, node, a: Shade, b: Shade) -> Shade:
        Diffuse, Mix = core_import("scene", "Diffuse", "Mix")
        if a.passthrough and b.passthrough:
            return a
        self.opaque(node, a, b)
        emission, emit = self.emitted(node, (a, 1.0), (b, 1.0))
        if b.bsdf is None:
            return replace(a, emission=emission, emit=emit, passthrough="")
        if a.bsdf is None:
            return replace(b, emission=emission, emit=emit, passthrough="")
        if _plain_diffuse(a) and _plain_diffuse(b):
            col = np.asarray(a.bsdf.color, np.float64) + np.asarray(b.bsdf.color, np.float64)
            if np.any(col > 1):
                self.note(node, f"added diffuse albedo {tuple(np.round(col, 3))} above 1 is clamped")
            return Shade(Diffuse(np.minimum(col, 1)), emission, emit=emit)
        self.note(node, "adding two BSDFs is not supported by the core (it would not conserve energy); "
                        "rendered as their average (Mix Shader 0.5)")
        return Shade(Mix(self._flatten(node, a), self._flatten(node, b), 0.5), emission, emit=emit)

    def emitted(self, node, *parts):
        """(emission, emit) of shades combined with weights (`parts`: (Shade, weight)
        pairs): emission adds linearly; one emission graph carries on as long as nothing
        else emits beside it, else each graph's radiance becomes its fallback (the sockets'
        values, an image's mean colour)."""
        graphs = [sh for sh, w in parts if sh.emit is not None and w > 0]
        others = [sh for sh, w in parts if sh.emit is None and w > 0 and np.any(sh.emission > 0)]
        if len(graphs) == 1 and not others:
            sh, w = next((sh, w) for sh, w in parts if sh.emit is not None and w > 0)
            return sh.emission * w, sh.emit
        total = np.zeros(3)
        for sh, w in parts:
            total = total + sh.emission * (sh.emit.fallback if sh.emit is not None else 1.0) * w
        if graphs:
            self.note(node, f"{' and '.join(sh.emit.what for sh in graphs)} mixed with other emission "
                            f"{'is' if len(graphs) == 1 else 'are'} not supported by the core yet; using the "
                            f"sockets' own values (an image: its mean colour)")
        return total, None


def _scalars(bsdf):
    """The inputs a core BSDF reads of (roughness, metallic, transmission) (a Mix: its factor)."""
    if hasattr(bsdf, "factor"):
        return ("factor",)
    return ("roughness", "metallic", "transmission") if hasattr(bsdf, "metallic") else ("roughness",)


def _with_color(bsdf, color):
    import copy
    Mix = core_import("scene", "Mix")
    if isinstance(bsdf, Mix) or not hasattr(bsdf, "color"):
        return bsdf
    out = copy.copy(bsdf)
    out.color = np.clip(color, 0, 1)
    return out


def core_material(name, shade: Shade, warn, where):
    """Core Material from a Shade."""
    Black, Material = core_import("scene", "Black", "Material")
    if np.any(shade.emission < 0):
        warn(f"{where}: negative emission {tuple(np.round(shade.emission, 4))} is not supported by the core; "
             f"clamped to 0")
    emission = np.maximum(shade.emission, 0)
    bsdf = shade.bsdf if shade.bsdf is not None else Black()
    program = shade.colour.program if shade.colour is not None and shade.bsdf is not None else None
    if program is not None:      # where the program does not run (a Mix's component), its stand-in
        bsdf = _with_color(bsdf, shade.colour.fallback)
    inputs = shade.inputs.program if shade.inputs is not None and shade.bsdf is not None else None
    normal = shade.normal.program if shade.normal is not None and shade.bsdf is not None else None
    emit = shade.emit.program if shade.emit is not None and np.any(emission > 0) else None
    alpha, coverage = (shade.alpha, shade.coverage) if shade.bsdf is not None else (1.0, None)
    if (alpha < 1 or coverage is not None) and np.any(emission > 0):
        warn(f"{where}: alpha on an emitting material is not supported by the core; rendered opaque")
        alpha, coverage = 1.0, None
    return Material(name=name, bsdf=bsdf, emission=emission, color_program=program, input_program=inputs,
                    normal_program=normal, emission_program=emit, alpha=float(alpha),
                    alpha_program=coverage.program if coverage is not None else None, holdout=shade.holdout,
                    color_side=shade.color_side if program is not None else None)



def _needs(sources, warn, where):
    """(UV map, colour attribute, tangents) a material's programs (`sources`: their
    Colour records or None) read (None, False: none); the core gives a mesh one UV map and
    one colour attribute, so where programs differ the first one's wins, with a warning."""
    progs = [p for p in sources if p is not None]
    out = []
    for attr, what in (("uv_map", "UV map"), ("attribute", "colour attribute")):
        names = [getattr(p, attr) for p in progs if getattr(p, attr) is not None]
        if len(set(names)) > 1:
            warn(f"{where}: its node graphs read different {what}s ({', '.join(map(repr, names))}); the core "
                 f"gives a mesh one, so all read '{names[0]}'")
        out.append(names[0] if names else None)
    return tuple(out) + (any(p.tangents for p in progs),)


def _no_effect(node) -> bool:
    """A Normal Map or Bump node of strength 0 (not linked): it gives the mesh's own normal."""
    strength = node.inputs.get("Strength") if node.type in ("NORMAL_MAP", "BUMP") else None
    return strength is not None and not strength.is_linked and abs(strength.default_value) < 1e-9


def default_surface():
    """What Cycles renders an object without a material with (measured pixel for pixel in
    3.4, 4.2, 4.5 and 5.0): from Blender 5.0 on the default Principled BSDF (base 0.8,
    roughness 0.5, IOR 1.5, Multiscatter GGX: core.scene.Principled's defaults), before it a
    Diffuse BSDF of 0.8."""
    import bpy
    if bpy.app.version >= (5, 0, 0):
        return core_import("scene", "Principled")(base_color=DEFAULT_GREY)
    return core_import("scene", "Diffuse")(DEFAULT_GREY)


class MaterialTable:
    """Core materials in the order meshes index them; one entry per Blender material
    (`images`: images.Images, what the export reads of each image).
    `needs[i]` = (uv map, colour attribute, tangents) the mesh must export for material i (None: not
    needed; '' = the mesh's default one). `no_surface[i]`: why material i has no surface
    (its faces are not exported), for the materials that have none."""

    def __init__(self, warn, images=None):
        from .images import Images
        self.warn = warn
        self.materials = []
        self.needs = []
        self._index = {}
        self._images = images if images is not None else Images()
        self.no_surface = {}

    def index(self, material) -> int:
        key = None if material is None else material.original.name_full if hasattr(material, "original") else material.name_full
        if key in self._index:
            return self._index[key]
        need = (None, None, False)
        if material is None:
            Material = core_import("scene", "Material")
            mat = Material(name="(no material)", bsdf=default_surface())
        else:
            where = f"material '{material.name}'"
            try:
                shade = MaterialReader(material, self.warn, self._images).surface()
                mat = core_material(material.name, shade, self.warn, where)
                cycles = getattr(material, "cycles", None)
                mat.valid_normals = bool(getattr(cycles, "use_bump_map_correction", True))
                need = _needs([shade.colour if mat.color_program is not None else None,
                               shade.inputs if mat.input_program is not None else None,
                               shade.normal if mat.normal_program is not None else None,
                               shade.emit if mat.emission_program is not None else None,
                               shade.coverage if mat.alpha_program is not None else None], self.warn, where)
                if shade.passthrough:
                    self.no_surface[len(self.materials)] = shade.passthrough
            except Exception as exc:      # a node layout nobody foresaw must not stop the render
                self.warn(f"{where}: could not be read ({type(exc).__name__}: {exc}); rendered as grey diffuse")
                Diffuse, Material = core_import("scene", "Diffuse", "Material")
                mat = Material(name=material.name, bsdf=Diffuse(DEFAULT_GREY))
        mat.pass_index = int(getattr(material, "pass_index", 0)) if material is not None else 0
        self._index[key] = len(self.materials)
        self.materials.append(mat)
        self.needs.append(need)
        return self._index[key]
