"""Node graphs feeding a material's colour and scalar sockets, compiled to core shader programs
(core.shaders.program): each node becomes a few instructions over registers, in Cycles'
order and with Cycles' meaning, so textures, procedural patterns and the utility nodes
between them render as they do in Cycles.

`GraphCompiler(reader).color(socket, stack)` returns the program computing what flows into
`socket`, or None when that is a constant (an unlinked socket, RGB / Value nodes: the
caller reads its value as before); `bsdf_inputs(sockets, stack)` the one program computing
a BSDF's roughness, metallic and transmission; `normal(socket, stack)` the one computing
the shading normal fed to a BSDF's Normal input (a Normal Map); `emission(color, strength,
stack)` the one computing an emission's radiance, `coverage(socket, stack)` a surface's
alpha. A node the core cannot compute is named in one warning
and replaced by the value of the socket it feeds. Links convert as Cycles converts them: a
scalar into a colour or vector is repeated, a colour into a scalar is its luminance, a
vector its average."""
from __future__ import annotations

import numpy as np

from .._core import core_module

SCALAR, TRIPLE = "VALUE", "TRIPLE"
# the nodes that only pass values on: a colour behind them is no program
CONSTANT_NODES = {"RGB", "VALUE"}
INTERPOLATION = {"Linear": "LINEAR", "Closest": "CLOSEST", "Cubic": "CUBIC", "Smart": "CUBIC"}
EXTENSION = {"REPEAT": "REPEAT", "EXTEND": "EXTEND", "CLIP": "CLIP", "MIRROR": "MIRROR"}
MISSING_IMAGE = (1.0, 0.0, 1.0)


class Unsupported(Exception):
    """A node (or a setting of one) the core cannot compute: the message says which."""


class GraphCompiler:
    """Compiles the graphs behind colour sockets of one material (`reader`: its
    materials.MaterialReader, for links, images and warnings) into one program each."""

    def __init__(self, reader):
        self.reader = reader
        self.P = core_module("shaders.program")
        self.math = core_module("shaders.mathops")
        self.colors = core_module("shaders.color")
        self.tex = core_module("shaders.textures")
        self.uv_maps, self.attributes = [], []
        self.tangents = False       # a tangent-space Normal Map reads the UV map's tangents
        self.offset = 0             # where input nodes read the point: 0 itself, 1, 2 a Bump's steps

    # ------------------------------------------------------------------ entry
    def color(self, socket, stack=()):
        """The program of the colour flowing into `socket`, clamped to [0, 1] as the core's
        colours are; None when it is a constant."""
        node, out, _ = self.reader.sockets.source(socket, stack)
        if node is None or node.type in CONSTANT_NODES:
            return None
        self.prog = self.P.Program(name=f"{self.reader.mat.name}: {socket.name}")
        self._memo = {}
        reg = self.input(socket, TRIPLE, stack)
        vm = self.math.VECTOR_OPS.index
        reg = self.prog.emit(self.P.VECTOR_MATH, reg, self.prog.const(0.0), sub=vm("MAXIMUM"))
        self.prog.emit(self.P.VECTOR_MATH, reg, self.prog.const(1.0), sub=vm("MINIMUM"))
        return self.prog

    def emission(self, color_socket, strength_socket, stack=()):
        """The program of the radiance an emission's Color x Strength sockets give
        (strength_socket None: 1), unclamped as Cycles' emission is; None when no graph
        feeds either."""
        if not any(s is not None and self.fed(s, stack) for s in (color_socket, strength_socket)):
            return None
        self.prog = self.P.Program(name=f"{self.reader.mat.name}: emission")
        self._memo = {}
        reg = self.input(color_socket, TRIPLE, stack)
        if strength_socket is not None:
            strength = self.prog.emit(self.P.TO_VECTOR, self.input(strength_socket, SCALAR, stack))
            reg = self.prog.emit(self.P.VECTOR_MATH, reg, strength, sub=self.math.VECTOR_OPS.index("MULTIPLY"))
        return self.prog

    def coverage(self, socket, stack=(), invert=False):
        """The program of the coverage (alpha) flowing into scalar `socket` (`invert`: one
        minus it), as core.scene.Material.alpha_program reads it; None when no graph feeds it."""
        if not self.fed(socket, stack):
            return None
        self.prog = self.P.Program(name=f"{self.reader.mat.name}: alpha")
        self._memo = {}
        reg = self.input(socket, SCALAR, stack)
        if invert:
            self.prog.emit(self.P.MATH, self.prog.const(1.0), reg, sub=self.math.MATH_OPS.index("SUBTRACT"))
        return self.prog

    def fed(self, socket, stack=()) -> bool:
        """Whether a node graph (not a constant) flows into `socket`."""
        node, _, _ = self.reader.sockets.source(socket, stack)
        return node is not None and node.type not in CONSTANT_NODES

    def bsdf_inputs(self, sockets, stack=()):
        """The program of the (roughness, metallic, transmission) flowing into `sockets`
        (None for a socket the BSDF lacks: 0), as core.scene.Material.input_program reads
        them; None when no graph feeds any of them."""
        if not any(s is not None and self.fed(s, stack) for s in sockets):
            return None
        self.prog = self.P.Program(name=f"{self.reader.mat.name}: BSDF inputs")
        self._memo = {}
        regs = [self.input(s, SCALAR, stack) if s is not None else self.prog.const(0.0) for s in sockets]
        self.prog.emit(self.P.COMBINE, *regs)
        return self.prog

    def normal(self, socket, stack=()):
        """The program of the shading normal flowing into a BSDF's Normal input `socket`;
        None when no graph that reads the point computes one (the mesh's normal stands)."""
        if not self.fed(socket, stack):
            return None
        self.prog = self.P.Program(name=f"{self.reader.mat.name}: {socket.name}")
        self._memo = {}
        self.input(socket, TRIPLE, stack)
        return self.prog if self.prog.varying() else None

    # ------------------------------------------------------------------ sockets
    def input(self, socket, want, stack, default=None):
        """The register of what flows into input `socket`, as `want` (SCALAR / TRIPLE);
        `default`: the register an unlinked socket gives instead of its value (a texture's
        implicit coordinates)."""
        node, out, sstack = self.reader.sockets.source(socket, stack)
        if node is None:
            if default is not None and (out is None or out is socket):
                return default
            value = (out if out is not None else socket).default_value
            return self._constant(value, want, out if out is not None else socket)
        compiled = self.output(node, out, sstack)
        if compiled is None:            # not computable (said once): the fed socket's own value
            return self._constant(socket.default_value, want, socket)
        return self.convert(*compiled, want, out)

    def _constant(self, value, want, socket):
        try:
            v = np.array(value[:3], np.float64)
        except TypeError:
            v = np.array([float(value)])
        if want == SCALAR:
            if v.size == 1:
                return self.prog.const(float(v[0]))
            f = float(v @ np.array(self.colors.LUMA)) if socket.type == "RGBA" else float(v.mean())
            return self.prog.const(f)
        return self.prog.const(v if v.size == 3 else float(v[0]))

    def convert(self, reg, kind, want, out_socket):
        if kind == want:
            return reg
        if want == TRIPLE:
            return self.prog.emit(self.P.TO_VECTOR, reg)
        return self.prog.emit(self.P.TO_FLOAT, reg, sub=0 if out_socket.type == "RGBA" else 1)

    def output(self, node, out, stack):
        """(register, kind) of output `out` of `node`, compiled once per graph; None for a
        node the core cannot compute (named in one warning)."""
        key = (node.as_pointer(), out.identifier, tuple(n.as_pointer() for n in stack), self.offset)
        if key not in self._memo:
            try:
                self._memo[key] = self.node(node, out, stack)
            except Unsupported as e:
                self.reader.note(node, f"{e}; using the value of the socket it feeds")
                self._memo[key] = None
        return self._memo[key]

    # ------------------------------------------------------------------ nodes
    def node(self, node, out, stack):
        t = node.type
        handler = getattr(self, "node_" + t.lower(), None)
        if handler is None:
            raise Unsupported(f"{node.bl_label} ({node.bl_idname}) is not supported by the core yet")
        return handler(node, out, stack)

    def ins(self, node, stack, *specs):
        """Registers of inputs named / identified by `specs` ((name, kind) pairs)."""
        regs = []
        for name, kind in specs:
            sock = next((s for s in node.inputs if s.identifier == name and s.enabled), None) or \
                next((s for s in node.inputs if s.name == name and s.enabled), None)
            regs.append(self.input(sock, kind, stack) if sock is not None else self.prog.const(0.0))
        return regs

    def node_rgb(self, node, out, stack):
        return self.prog.const(np.array(out.default_value[:3])), TRIPLE

    def node_value(self, node, out, stack):
        return self.prog.const(float(out.default_value)), SCALAR

    def node_tex_coord(self, node, out, stack):
        P = self.P
        if getattr(node, "object", None) is not None and out.identifier in ("Object",):
            raise Unsupported(f"Texture Coordinate's Object output from another object ('{node.object.name}')")
        ops = {"UV": P.UV, "Generated": P.GENERATED, "Object": P.OBJECT, "Normal": P.OBJECT_NORMAL}
        if out.identifier not in ops:
            raise Unsupported(f"Texture Coordinate's {out.name} output")
        if out.identifier == "UV":
            self._need(self.uv_maps, "")
        return self.point(ops[out.identifier]), TRIPLE

    def node_uvmap(self, node, out, stack):
        if getattr(node, "from_instancer", False):
            raise Unsupported("UV Map from the instancer")
        self._need(self.uv_maps, str(node.uv_map))
        return self.point(self.P.UV), TRIPLE

    def node_new_geometry(self, node, out, stack):
        P = self.P
        if out.identifier == "Backfacing":
            return self.prog.emit(P.BACKFACING), SCALAR
        ops = {"Position": P.POSITION, "Normal": P.NORMAL, "True Normal": P.TRUE_NORMAL}
        if out.identifier not in ops:
            raise Unsupported(f"Geometry's {out.name} output")
        return self.point(ops[out.identifier]), TRIPLE

    def node_object_info(self, node, out, stack):
        subs = {"Location": (0, TRIPLE), "Color": (1, TRIPLE), "Random": (2, SCALAR)}
        if out.identifier not in subs:
            raise Unsupported(f"Object Info's {out.name} output")
        sub, kind = subs[out.identifier]
        return self.prog.emit(self.P.OBJECT_INFO, sub=sub), kind

    def _need(self, names, name):
        if name not in names:
            names.append(name)

    def node_vertex_color(self, node, out, stack):
        if out.identifier != "Color":
            raise Unsupported(f"Color Attribute's {out.name} output")
        self._need(self.attributes, str(getattr(node, "layer_name", "")))
        return self.point(self.P.VERTEX_COLOR), TRIPLE

    def node_attribute(self, node, out, stack):
        if getattr(node, "attribute_type", "GEOMETRY") != "GEOMETRY" or not node.attribute_name:
            raise Unsupported(f"{str(node.attribute_type).lower()} attributes")
        if out.identifier == "Alpha":
            raise Unsupported("Attribute's Alpha output")
        self._need(self.attributes, str(node.attribute_name))
        reg = self.point(self.P.VERTEX_COLOR)
        if out.identifier == "Fac":
            return self.prog.emit(self.P.TO_FLOAT, reg, sub=1), SCALAR
        return reg, TRIPLE

    # converters
    def node_math(self, node, out, stack):
        op = self.math.MATH_OPS.index(node.operation)
        a, b, c = (self.input(s, SCALAR, stack) for s in list(node.inputs)[:3])
        return self.prog.emit(self.P.MATH, a, b, c, sub=op, k=int(bool(node.use_clamp))), SCALAR

    def node_vect_math(self, node, out, stack):
        name = node.operation
        op = self.math.VECTOR_OPS.index(name)
        socks = list(node.inputs)
        a, b, c = (self.input(s, TRIPLE, stack) for s in socks[:3])
        scale = self.input(socks[3], SCALAR, stack) if len(socks) > 3 else self.prog.const(1.0)
        scalar = name in self.math.VECTOR_SCALAR_OPS
        reg = self.prog.emit(self.P.VECTOR_MATH, a, b, c, scale, sub=op, k=int(scalar))
        if out.identifier == "Value" and not scalar:
            return self.prog.emit(self.P.TO_FLOAT, reg, sub=1), SCALAR
        if out.identifier == "Vector" and scalar:
            return self.prog.emit(self.P.TO_VECTOR, reg), TRIPLE
        return reg, (SCALAR if scalar else TRIPLE)

    def node_mix(self, node, out, stack):
        P, dt = self.P, node.data_type
        if dt == "FLOAT":
            f, a, b = self.ins(node, stack, ("Factor_Float", SCALAR), ("A_Float", SCALAR), ("B_Float", SCALAR))
            return self.prog.emit(P.MIX_FLOAT, f, a, b, k=int(node.clamp_factor)), SCALAR
        if dt == "VECTOR":
            uniform = node.factor_mode == "UNIFORM"
            f = self.ins(node, stack, ("Factor_Float", SCALAR) if uniform else ("Factor_Vector", TRIPLE))[0]
            a, b = self.ins(node, stack, ("A_Vector", TRIPLE), ("B_Vector", TRIPLE))
            return self.prog.emit(P.MIX_VECTOR, f, a, b, sub=int(not uniform), k=int(node.clamp_factor)), TRIPLE
        if dt != "RGBA":
            raise Unsupported(f"Mix of {dt.lower()} data")
        f, a, b = self.ins(node, stack, ("Factor_Float", SCALAR), ("A_Color", TRIPLE), ("B_Color", TRIPLE))
        flags = int(node.clamp_factor) | (int(node.clamp_result) << 1)
        return self.prog.emit(P.MIX_COLOR, f, a, b, sub=self.colors.BLEND_MODES.index(node.blend_type), k=flags), TRIPLE

    def node_mix_rgb(self, node, out, stack):
        f, a, b = (self.input(s, k, stack) for s, k in zip(node.inputs, (SCALAR, TRIPLE, TRIPLE)))
        flags = 1 | (int(node.use_clamp) << 1)      # the legacy node clamps its factor
        return self.prog.emit(self.P.MIX_COLOR, f, a, b, sub=self.colors.BLEND_MODES.index(node.blend_type),
                              k=flags), TRIPLE

    def node_valtorgb(self, node, out, stack):
        """Blender bakes a ramp for Cycles into a table (257 entries at i / 256 from 4.0 on,
        256 at i / 255 before), with Blender's own evaluation of every mode."""
        import bpy
        ramp = node.color_ramp
        n = 257 if bpy.app.version >= (4, 0, 0) else 256
        table = [float(n)] + [x for i in range(n) for x in ramp.evaluate(i / (n - 1))]
        fac = self.input(node.inputs[0], SCALAR, stack)
        sub = (1 if out.identifier == "Alpha" else 0) | (2 if ramp.interpolation == "CONSTANT" else 0)
        return self.prog.emit(self.P.COLOR_RAMP, fac, sub=sub, k=self.prog.put(table)), \
            (SCALAR if out.identifier == "Alpha" else TRIPLE)

    def node_curve_rgb(self, node, out, stack):
        """Blender bakes the curves for Cycles into a table over the x range of their
        points: each channel's curve applied after the combined one."""
        m = node.mapping
        m.initialize()
        curves = list(m.curves)
        xs = [p.location[0] for c in curves for p in c.points]
        lo, hi = min(xs), max(xs)
        if not hi > lo:
            lo, hi = 0.0, 1.0
        n = 256
        table = [float(n), lo, hi]
        for i in range(n):
            t = lo + i / (n - 1) * (hi - lo)
            base = m.evaluate(curves[3], t)
            table += [m.evaluate(curves[c], base) for c in range(3)]
        fac, col = self.ins(node, stack, ("Fac", SCALAR), ("Color", TRIPLE))
        return self.prog.emit(self.P.RGB_CURVES, fac, col, sub=int(m.extend == "EXTRAPOLATED"),
                              k=self.prog.put(table)), TRIPLE

    def node_curve_float(self, node, out, stack):
        """Float Curve: its one curve baked as RGB Curves' table on three equal channels."""
        m = node.mapping
        m.initialize()
        curve = m.curves[0]
        xs = [p.location[0] for p in curve.points]
        lo, hi = (min(xs), max(xs)) if max(xs) > min(xs) else (0.0, 1.0)
        n = 256
        table = [float(n), lo, hi]
        for i in range(n):
            table += [m.evaluate(curve, lo + i / (n - 1) * (hi - lo))] * 3
        fac, value = self.ins(node, stack, ("Factor", SCALAR), ("Value", SCALAR))
        reg = self.prog.emit(self.P.RGB_CURVES, fac, self.prog.emit(self.P.TO_VECTOR, value),
                             sub=int(m.extend == "EXTRAPOLATED"), k=self.prog.put(table))
        return self.prog.emit(self.P.SEPARATE, reg, sub=0), SCALAR

    def node_map_range(self, node, out, stack):
        kinds = ("LINEAR", "STEPPED", "SMOOTHSTEP", "SMOOTHERSTEP")
        data = getattr(node, "data_type", "FLOAT")
        if data == "FLOAT_VECTOR":
            regs = self.ins(node, stack, ("Vector", TRIPLE), ("From_Min_FLOAT3", TRIPLE), ("From_Max_FLOAT3", TRIPLE),
                            ("To_Min_FLOAT3", TRIPLE), ("To_Max_FLOAT3", TRIPLE), ("Steps_FLOAT3", TRIPLE))
            return self.prog.emit(self.P.VECTOR_MAP_RANGE, *regs, sub=kinds.index(node.interpolation_type),
                                  k=int(node.clamp)), TRIPLE
        if data != "FLOAT":
            raise Unsupported(f"Map Range of {data.lower()}")
        regs = self.ins(node, stack, ("Value", SCALAR), ("From Min", SCALAR), ("From Max", SCALAR),
                        ("To Min", SCALAR), ("To Max", SCALAR), ("Steps", SCALAR))
        return self.prog.emit(self.P.MAP_RANGE, *regs, sub=kinds.index(node.interpolation_type),
                              k=int(node.clamp)), SCALAR

    def node_clamp(self, node, out, stack):
        regs = self.ins(node, stack, ("Value", SCALAR), ("Min", SCALAR), ("Max", SCALAR))
        return self.prog.emit(self.P.CLAMP, *regs, sub=int(node.clamp_type == "RANGE")), SCALAR

    def node_invert(self, node, out, stack):
        return self.prog.emit(self.P.INVERT, *self.ins(node, stack, ("Fac", SCALAR), ("Color", TRIPLE))), TRIPLE

    def node_gamma(self, node, out, stack):
        return self.prog.emit(self.P.GAMMA, *self.ins(node, stack, ("Color", TRIPLE), ("Gamma", SCALAR))), TRIPLE

    def node_brightcontrast(self, node, out, stack):
        regs = self.ins(node, stack, ("Color", TRIPLE), ("Bright", SCALAR), ("Contrast", SCALAR))
        return self.prog.emit(self.P.BRIGHT_CONTRAST, *regs), TRIPLE

    def node_hue_sat(self, node, out, stack):
        regs = self.ins(node, stack, ("Hue", SCALAR), ("Saturation", SCALAR), ("Value", SCALAR), ("Fac", SCALAR),
                        ("Color", TRIPLE))
        return self.prog.emit(self.P.HSV, *regs), TRIPLE

    def node_rgbtobw(self, node, out, stack):
        return self.prog.emit(self.P.RGB_TO_BW, self.input(node.inputs[0], TRIPLE, stack)), SCALAR

    def _separate(self, node, out, stack, names, mode):
        base = {"RGB": 0, "HSV": 3, "HSL": 6}[mode]
        return self.prog.emit(self.P.SEPARATE, self.input(node.inputs[0], TRIPLE, stack),
                              sub=base + names.index(out.identifier)), SCALAR

    def node_sepxyz(self, node, out, stack):
        return self._separate(node, out, stack, ("X", "Y", "Z"), "RGB")

    def node_seprgb(self, node, out, stack):
        return self._separate(node, out, stack, ("R", "G", "B"), "RGB")

    def node_separate_color(self, node, out, stack):
        names = {"RGB": ("Red", "Green", "Blue"), "HSV": ("Hue", "Saturation", "Value"),
                 "HSL": ("Hue", "Saturation", "Lightness")}[node.mode]
        return self._separate(node, out, stack, names, node.mode)

    def _combine(self, node, stack, mode):
        regs = [self.input(s, SCALAR, stack) for s in list(node.inputs)[:3]]
        return self.prog.emit(self.P.COMBINE, *regs, sub={"RGB": 0, "HSV": 1, "HSL": 2}[mode]), TRIPLE

    def node_combxyz(self, node, out, stack):
        return self._combine(node, stack, "RGB")

    def node_combrgb(self, node, out, stack):
        return self._combine(node, stack, "RGB")

    def node_sephsv(self, node, out, stack):
        return self._separate(node, out, stack, ("H", "S", "V"), "HSV")

    def node_combhsv(self, node, out, stack):
        return self._combine(node, stack, "HSV")

    def node_blackbody(self, node, out, stack):
        return self.prog.emit(self.P.BLACKBODY, self.input(node.inputs[0], SCALAR, stack)), TRIPLE

    def node_vector_rotate(self, node, out, stack):
        vec, centre, axis, angle, rot = self.ins(node, stack, ("Vector", TRIPLE), ("Center", TRIPLE), ("Axis", TRIPLE),
                                                 ("Angle", SCALAR), ("Rotation", TRIPLE))
        kind = self.P.VECTOR_ROTATE_TYPES.index(node.rotation_type)
        return self.prog.emit(self.P.VECTOR_ROTATE, vec, centre, axis, angle, rot,
                              sub=kind | int(bool(node.invert)) << 3), TRIPLE

    def node_wavelength(self, node, out, stack):
        return self.prog.emit(self.P.WAVELENGTH, self.input(node.inputs[0], SCALAR, stack)), TRIPLE

    def node_combine_color(self, node, out, stack):
        return self._combine(node, stack, node.mode)

    def point(self, op):
        """Emit input operation `op` (it reads the shading point, or a Bump's step from it)."""
        return self.prog.emit(op, k=self.offset)

    def node_bump(self, node, out, stack):
        """Cycles' Bump: the Height graph at the point and a step along each of the
        triangle's edges (compiled three times), the normal tilted by its gradient."""
        height = node.inputs.get("Height")
        heights = []
        for k in (0, 1, 2):
            self.offset = k
            try:
                heights.append(self.input(height, SCALAR, stack))
            finally:
                self.offset = 0
        strength, distance = self.ins(node, stack, ("Strength", SCALAR), ("Distance", SCALAR))
        normal_in = node.inputs.get("Normal")
        linked = normal_in is not None and self.reader.sockets.source(normal_in, stack)[0] is not None
        n = self.input(normal_in, TRIPLE, stack) if linked else self.prog.emit(self.P.NORMAL)
        return self.prog.emit(self.P.BUMP, *heights, strength, distance, n, sub=int(bool(node.invert))), TRIPLE

    def node_normal_map(self, node, out, stack):
        import bpy
        space = str(node.space)
        if space not in self.P.NORMAL_MAP_SPACES:
            raise Unsupported(f"Normal Map in {space.lower()} space")
        if space == "TANGENT":
            self._need(self.uv_maps, str(getattr(node, "uv_map", "")))
            self.tangents = True
        color, strength = self.ins(node, stack, ("Color", TRIPLE), ("Strength", SCALAR))
        legacy = bpy.app.version < (4, 0, 0)      # Blender 3 blends every space's result by strength
        sub = self.P.NORMAL_MAP_SPACES.index(space) | int(legacy) << 3
        return self.prog.emit(self.P.NORMAL_MAP, color, strength, sub=sub), TRIPLE

    def node_mapping(self, node, out, stack):
        kinds = ("POINT", "TEXTURE", "VECTOR", "NORMAL")
        regs = self.ins(node, stack, ("Vector", TRIPLE), ("Location", TRIPLE), ("Rotation", TRIPLE), ("Scale", TRIPLE))
        return self.prog.emit(self.P.MAPPING, *regs, sub=kinds.index(node.vector_type)), TRIPLE

    # textures
    def coordinates(self, node, stack, implicit):
        """The register of a texture's Vector input; unlinked, the `implicit` coordinates
        (UV for images, Generated for procedural textures, as in Cycles)."""
        sock = node.inputs.get("Vector")
        linked = sock is not None and self.reader.sockets.source(sock, stack)[0] is not None
        if linked:
            return self.input(sock, TRIPLE, stack)
        if implicit == "UV":
            self._need(self.uv_maps, "")
            return self.point(self.P.UV)
        return self.point(self.P.GENERATED)

    def _dimensions(self, node):
        dims = getattr(node, "noise_dimensions", getattr(node, "voronoi_dimensions", "3D"))
        if dims != "3D":
            raise Unsupported(f"{node.bl_label} in {dims}")

    def node_tex_image(self, node, out, stack):
        P = self.P
        projection = getattr(node, "projection", "FLAT")
        if projection not in ("FLAT", "BOX"):
            raise Unsupported(f"{str(node.projection).lower()} projection")
        ref = self.reader.image_ref(node, stack)
        if not hasattr(ref, "texture"):          # no pixels: magenta, as Cycles
            return (self.prog.const(0.0 if out.identifier == "Alpha" else np.array(MISSING_IMAGE)),
                    SCALAR if out.identifier == "Alpha" else TRIPLE)
        vec = self.coordinates(node, stack, "UV")
        interp = getattr(P, INTERPOLATION.get(node.interpolation, "LINEAR"))
        ext = getattr(P, EXTENSION.get(node.extension, "REPEAT"))
        alpha = out.identifier == "Alpha"
        # Cycles keeps an image's colour premultiplied unless the node's Alpha output is used
        unassociate = node.outputs["Alpha"].is_linked and ref.texture.alpha != "NONE"
        sub = interp | (ext << 2) | (int(alpha) << 4) | (int(unassociate) << 5)
        kind = SCALAR if alpha else TRIPLE
        if projection == "BOX":
            normal, blend = self.point(P.OBJECT_NORMAL), self.prog.const(float(node.projection_blend))
            return self.prog.emit(P.IMAGE_BOX, vec, normal, blend, sub=sub, k=self.prog.image(ref.texture)), kind
        return self.prog.emit(P.IMAGE, vec, sub=sub, k=self.prog.image(ref.texture)), kind

    def node_tex_wave(self, node, out, stack):
        P = self.P
        rings = node.wave_type == "RINGS"
        direction = (("X", "Y", "Z", "SPHERICAL").index(node.rings_direction) if rings else
                     ("X", "Y", "Z", "DIAGONAL").index(node.bands_direction))
        profile = ("SIN", "SAW", "TRI").index(node.wave_profile)
        vec = self.coordinates(node, stack, "GENERATED")
        s = self.ins(node, stack, ("Scale", SCALAR), ("Distortion", SCALAR), ("Detail", SCALAR),
                     ("Detail Scale", SCALAR), ("Detail Roughness", SCALAR), ("Phase Offset", SCALAR))
        b, c = self.prog.emit(P.COMBINE, *s[:3]), self.prog.emit(P.COMBINE, *s[3:])
        reg = self.prog.emit(P.WAVE, vec, b, c, sub=int(rings) | direction << 1 | profile << 3)
        return reg, SCALAR if out.identifier == "Fac" else TRIPLE

    def node_tex_magic(self, node, out, stack):
        vec = self.coordinates(node, stack, "GENERATED")
        scale, distortion = self.ins(node, stack, ("Scale", SCALAR), ("Distortion", SCALAR))
        fac = out.identifier == "Fac"
        return self.prog.emit(self.P.MAGIC, vec, scale, distortion, sub=int(fac), k=int(node.turbulence_depth)), \
            SCALAR if fac else TRIPLE

    def node_tex_checker(self, node, out, stack):
        vec = self.coordinates(node, stack, "GENERATED")
        c1, c2, scale = self.ins(node, stack, ("Color1", TRIPLE), ("Color2", TRIPLE), ("Scale", SCALAR))
        fac = out.identifier == "Fac"
        return self.prog.emit(self.P.CHECKER, vec, c1, c2, scale, sub=int(fac)), SCALAR if fac else TRIPLE

    def node_tex_brick(self, node, out, stack):
        P, mul = self.P, self.math.VECTOR_OPS.index("MULTIPLY")
        vec = self.coordinates(node, stack, "GENERATED")
        c1, c2, mortar, scale, size, smooth, bias, width, height = self.ins(
            node, stack, ("Color1", TRIPLE), ("Color2", TRIPLE), ("Mortar", TRIPLE), ("Scale", SCALAR),
            ("Mortar Size", SCALAR), ("Mortar Smooth", SCALAR), ("Bias", SCALAR), ("Brick Width", SCALAR),
            ("Row Height", SCALAR))
        co = self.prog.emit(P.VECTOR_MATH, vec, self.prog.emit(P.TO_VECTOR, scale), sub=mul)
        zero = self.prog.const(0.0)
        reg = self.prog.emit(P.BRICK, co, self.prog.emit(P.COMBINE, size, smooth, bias),
                             self.prog.emit(P.COMBINE, width, height, zero),
                             self.prog.const((float(node.offset), float(node.offset_frequency), 0.0)),
                             self.prog.const((float(node.squash), float(node.squash_frequency), 0.0)))
        fac = self.prog.emit(P.SEPARATE, reg, sub=1)
        if out.identifier == "Fac":
            return fac, SCALAR
        brick = self.prog.emit(P.MIX_VECTOR, self.prog.emit(P.SEPARATE, reg, sub=0), c1, c2)
        return self.prog.emit(P.MIX_VECTOR, fac, brick, mortar), TRIPLE

    def node_tex_gradient(self, node, out, stack):
        vec = self.coordinates(node, stack, "GENERATED")
        reg = self.prog.emit(self.P.GRADIENT, vec, sub=self.tex.GRADIENT_TYPES.index(node.gradient_type))
        return reg, SCALAR if out.identifier == "Fac" else TRIPLE

    def node_tex_noise(self, node, out, stack):
        self._dimensions(node)
        kind = core_module("shaders.noise").NOISE_TYPES.index(getattr(node, "noise_type", "FBM"))
        vec = self.coordinates(node, stack, "GENERATED")
        regs = self.ins(node, stack, ("Scale", SCALAR), ("Detail", SCALAR), ("Roughness", SCALAR))
        lac = self.ins(node, stack, ("Lacunarity", SCALAR))[0] if node.inputs.get("Lacunarity") else \
            self.prog.const(2.0)
        offset, gain = self.ins(node, stack, ("Offset", SCALAR), ("Gain", SCALAR))
        dist = self.ins(node, stack, ("Distortion", SCALAR))[0]
        normalize = bool(getattr(node, "normalize", True))
        color = out.identifier == "Color"
        shape = self.prog.emit(self.P.COMBINE, lac, offset, gain)
        reg = self.prog.emit(self.P.NOISE, vec, *regs, shape, dist, sub=int(color) | (int(normalize) << 1) | kind << 2)
        return reg, TRIPLE if color else SCALAR

    def node_tex_white_noise(self, node, out, stack):
        self._dimensions(node)
        color = out.identifier == "Color"
        return self.prog.emit(self.P.WHITE_NOISE, self.coordinates(node, stack, "GENERATED"),
                              sub=int(color)), TRIPLE if color else SCALAR

    def node_tex_voronoi(self, node, out, stack):
        self._dimensions(node)
        noise = core_module("shaders.noise")
        feature, metric = noise.VORONOI_FEATURES.index(node.feature), noise.VORONOI_METRICS.index(node.distance)
        subs = {"Distance": (0, SCALAR), "Radius": (0, SCALAR), "Color": (1, TRIPLE), "Position": (2, TRIPLE)}
        if out.identifier not in subs:
            raise Unsupported(f"Voronoi's {out.name} output")
        import bpy
        detail = node.inputs.get("Detail")
        if detail is not None and (detail.is_linked or detail.default_value != 0):
            raise Unsupported("Voronoi with Detail above 0")
        vec = self.coordinates(node, stack, "GENERATED")
        scale, rnd = self.ins(node, stack, ("Scale", SCALAR), ("Randomness", SCALAR))
        exponent = self.ins(node, stack, ("Exponent", SCALAR))[0] if metric == 3 else self.prog.const(1.0)
        smooth = self.ins(node, stack, ("Smoothness", SCALAR))[0] if feature == 2 else self.prog.const(0.0)
        sub, kind = subs[out.identifier]
        legacy = bpy.app.version < (5, 0, 0)      # Blender 5 hashes the cells anew
        sub |= int(legacy) << 2 | feature << 3 | metric << 6 | int(bool(getattr(node, "normalize", False))) << 8
        return self.prog.emit(self.P.VORONOI, vec, scale, rnd, exponent, smooth, sub=sub), kind
