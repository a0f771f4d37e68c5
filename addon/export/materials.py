"""Blender materials (Cycles node trees) to core Materials.

A surface is read as a weighted list of lobes plus an emitted radiance, walking back from
the material output: Mix Shader scales both sides by (1 - fac, fac), Add Shader adds them,
and emission adds linearly, so emission is always exact. Lobes of one kind merge exactly
(a sum of Lambertian lobes is one Lambertian lobe; likewise mirrors and glasses of one
IOR). Until the core can mix BSDFs of different kinds, the kind with the largest weight
wins and the material gets one warning naming it and the nodes. Socket values are read
when unlinked or fed by RGB / Value nodes; any other input node (a texture, a math node)
gives a warning and the socket's own value. Nothing here raises on an unsupported node.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

# Rec. 709 luminance: Blender's colour-to-float socket conversion in the default colour space
LUMA = np.array([0.2126, 0.7152, 0.0722])
DEFAULT_GREY = (0.8, 0.8, 0.8)         # Cycles' surface for a missing material
SHARP = 0.25                           # roughness below which glossy / metal becomes a mirror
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


def _input(node, *names):
    """The first input present under one of `names` (socket names differ across versions)."""
    for n in names:
        s = node.inputs.get(n)
        if s is not None:
            return s
    return None


@dataclass
class Lobe:
    kind: str              # 'diffuse', 'mirror', 'glass'
    weight: float
    color: np.ndarray
    node: str              # node name, for messages
    ior: float = 1.5


@dataclass
class Surface:
    lobes: list = field(default_factory=list)
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def scaled(self, f: float) -> "Surface":
        return Surface([Lobe(l.kind, l.weight * f, l.color, l.node, l.ior) for l in self.lobes], self.emission * f)

    def __add__(self, other: "Surface") -> "Surface":
        return Surface(self.lobes + other.lobes, self.emission + other.emission)


class MaterialReader:
    """Reads one material's node tree into a Surface, collecting warnings."""

    def __init__(self, material, warn):
        self.mat = material
        self.where = f"material '{material.name}'"
        self.warn = warn
        self.sockets = SocketReader(self.where, warn)

    def note(self, node, text):
        self.warn(f"{self.where}, node '{node.name}': {text}")

    def surface(self) -> Surface:
        mat = self.mat
        tree = mat.node_tree if uses_nodes(mat) else None
        if tree is None:
            # no node tree: Cycles shades with a diffuse BSDF of the viewport colour
            return Surface([Lobe("diffuse", 1.0, np.array(mat.diffuse_color[:3], np.float64), "diffuse_color")])
        out = tree.get_output_node("CYCLES") if hasattr(tree, "get_output_node") else None
        if out is None:
            out = next((n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"), None)
        if out is None:
            self.warn(f"{self.where}: no Material Output node; rendered black (as in Cycles)")
            return Surface()
        for name in ("Volume", "Displacement"):
            s = out.inputs.get(name)
            if s is not None and s.is_linked:
                self.note(out, f"{name.lower()} is not supported by the core yet; ignored")
        return self.closure(out.inputs["Surface"], depth=0)

    def closure(self, socket, depth, stack=()) -> Surface:
        node, _, stack = self.sockets.source(socket, stack)
        if node is None:
            return Surface()
        if depth > 32:
            self.note(node, "shader tree is too deep; ignored below this node")
            return Surface()
        t = node.type

        def c(name_or_socket):
            sock = node.inputs[name_or_socket] if isinstance(name_or_socket, (str, int)) else name_or_socket
            return self.sockets.color(sock, node, stack)

        def v(name_or_socket):
            sock = node.inputs[name_or_socket] if isinstance(name_or_socket, (str, int)) else name_or_socket
            return self.sockets.value(sock, node, stack)

        if t == "MIX_SHADER":
            f = min(max(v(0), 0.0), 1.0)
            return (self.closure(node.inputs[1], depth + 1, stack).scaled(1 - f)
                    + self.closure(node.inputs[2], depth + 1, stack).scaled(f))
        if t == "ADD_SHADER":
            return self.closure(node.inputs[0], depth + 1, stack) + self.closure(node.inputs[1], depth + 1, stack)
        if t == "EMISSION":
            return Surface([], c("Color") * v("Strength"))
        if t == "BSDF_DIFFUSE":
            rough = _input(node, "Roughness")
            if rough is not None and v(rough) > 0:
                self.note(node, "Oren-Nayar roughness is not supported by the core yet; rendered Lambertian")
            return Surface([Lobe("diffuse", 1.0, c("Color"), node.name)])
        if t in GLOSSY_NODES:
            rough = _input(node, "Roughness")
            if rough is not None and v(rough) > 1e-3:
                self.note(node, "rough glossy reflection is not supported by the core yet; rendered as a mirror")
            return Surface([Lobe("mirror", 1.0, c("Color"), node.name)])
        if t in ("BSDF_GLASS", "BSDF_REFRACTION"):
            rough = _input(node, "Roughness")
            if rough is not None and v(rough) > 1e-3:
                self.note(node, "rough glass is not supported by the core yet; rendered smooth")
            if t == "BSDF_REFRACTION":
                self.note(node, "pure refraction is not supported by the core yet; rendered as glass (with Fresnel reflection)")
            return Surface([Lobe("glass", 1.0, c("Color"), node.name, v("IOR"))])
        if t == "BSDF_PRINCIPLED":
            return self.principled(node, c, v)
        if t in ("BSDF_TRANSPARENT", "HOLDOUT"):
            self.note(node, f"{node.bl_label} is not supported by the core yet; it contributes nothing")
            return Surface()
        color = _input(node, "Color", "Base Color")
        col = c(color) if color is not None else np.array(DEFAULT_GREY)
        if t in FALLBACK_NODES:
            self.note(node, f"{node.bl_label} is not supported by the core yet; rendered as diffuse")
        else:
            self.note(node, f"node type {node.bl_idname} is not supported as a shader; rendered as diffuse")
        return Surface([Lobe("diffuse", 1.0, col, node.name)])

    def principled(self, node, c, v) -> Surface:
        base = c("Base Color")
        metallic = min(max(v("Metallic"), 0.0), 1.0)
        rough = v("Roughness")
        trans_s = _input(node, "Transmission Weight", "Transmission")
        trans = min(max(v(trans_s), 0.0), 1.0) if trans_s is not None else 0.0
        ior = v("IOR")
        lobes = []
        if metallic > 0:
            lobes.append(Lobe("mirror" if rough < SHARP else "diffuse", metallic, base, node.name))
        if (1 - metallic) * trans > 0:
            lobes.append(Lobe("glass", (1 - metallic) * trans, base, node.name, ior))
        if (1 - metallic) * (1 - trans) > 0:
            lobes.append(Lobe("diffuse", (1 - metallic) * (1 - trans), base, node.name))
        em_c = _input(node, "Emission Color", "Emission")
        em_s = _input(node, "Emission Strength")
        emission = c(em_c) * (v(em_s) if em_s is not None else 1.0) if em_c is not None else np.zeros(3)
        alpha = _input(node, "Alpha")
        if alpha is not None and v(alpha) < 1:
            self.note(node, "alpha (transparency) is not supported by the core yet; rendered opaque")
        kinds = sorted({l.kind for l in lobes})
        rough_note = f", roughness {rough:.2f} ignored" if rough >= SHARP or "glass" in kinds else ""
        self.note(node, "Principled BSDF approximated by " + " + ".join(kinds)
                  + " (the core has no microfacet BSDF yet: specular, coat, sheen, subsurface ignored"
                  + rough_note + ")")
        return Surface(lobes, emission)


def core_material(name, surface: Surface, warn, where):
    """Core Material from a Surface: merge lobes of one kind, keep the dominant kind."""
    from core.scene import Black, Diffuse, Glass, Material, Mirror

    lobes = [l for l in surface.lobes if l.weight > 0]
    emission = np.maximum(surface.emission, 0)
    if not lobes:
        return Material(name=name, bsdf=Black(), emission=emission)
    groups = {}
    for l in lobes:
        key = (l.kind, round(l.ior, 6) if l.kind == "glass" else None)
        groups.setdefault(key, []).append(l)
    total = sum(l.weight for l in lobes)
    key, group = max(groups.items(), key=lambda kv: sum(l.weight for l in kv[1]))
    w = sum(l.weight for l in group)
    if len(groups) > 1:
        others = sorted({f"{l.kind} ('{l.node}')" for k, g in groups.items() if k != key for l in g})
        warn(f"{where}: mixes {key[0]} with {', '.join(others)}; the core cannot mix BSDFs of different kinds yet, "
             f"using {key[0]} (weight {w / total:.2f})")
    # one kind: the exact sum of its lobes; several: the dominant kind takes the total
    # weight, so the material keeps its brightness
    color = sum(l.weight * np.asarray(l.color, np.float64) for l in group) / w * total
    color = np.clip(color, 0, None)
    if key[0] == "diffuse":
        if np.any(color > 1):
            warn(f"{where}: diffuse albedo {tuple(np.round(color, 3))} above 1 is clamped (it would create energy)")
            color = np.minimum(color, 1)
        bsdf = Diffuse(color)
    elif key[0] == "mirror":
        bsdf = Mirror(np.minimum(color, 1))
    else:
        ior = float(group[0].ior)
        if not ior > 0:
            warn(f"{where}: IOR {ior} is not positive; using 1.5")
            ior = 1.5
        bsdf = Glass(ior, np.minimum(color, 1))
    return Material(name=name, bsdf=bsdf, emission=emission)


class MaterialTable:
    """Core materials in the order meshes index them; one entry per Blender material."""

    def __init__(self, warn):
        self.warn = warn
        self.materials = []
        self._index = {}

    def index(self, material) -> int:
        key = None if material is None else material.original.name_full if hasattr(material, "original") else material.name_full
        if key in self._index:
            return self._index[key]
        if material is None:
            from core.scene import Diffuse, Material
            mat = Material(name="(no material)", bsdf=Diffuse(DEFAULT_GREY))
        else:
            where = f"material '{material.name}'"
            try:
                surface = MaterialReader(material, self.warn).surface()
                mat = core_material(material.name, surface, self.warn, where)
            except Exception as exc:      # a node layout nobody foresaw must not stop the render
                self.warn(f"{where}: could not be read ({type(exc).__name__}: {exc}); rendered as grey diffuse")
                from core.scene import Diffuse, Material
                mat = Material(name=material.name, bsdf=Diffuse(DEFAULT_GREY))
        self._index[key] = len(self.materials)
        self.materials.append(mat)
        return self._index[key]
