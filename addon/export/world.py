"""The World: background radiance L = color x strength (light-transport doc, section 6).

A Background (or Emission) node with a constant colour becomes a constant core
Environment; an Environment Texture node feeding its Color becomes an Environment with
the image's pixels (float32, linear: byte images in sRGB are decoded here, float images are
already scene linear), rows flipped from Blender's bottom-up order to the core's top row =
+Z. The core's equirect mapping is Blender's default (u = 0.5 along +X, u = 0.25 along +Y).
Any other world setup gives one warning and the constant colour of the Background node."""
from __future__ import annotations

import numpy as np


def srgb_to_linear(c):
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0) + 0.055) / 1.055) ** 2.4).astype(np.float32)


def image_pixels(image):
    """(H, W, C) float32 of a Blender image, rows bottom-up as Blender stores them; None
    when the image has no pixels (missing file)."""
    w, h = (int(v) for v in image.size)
    c = int(image.channels)
    if w < 1 or h < 1 or c < 1:
        return None
    buf = np.empty(w * h * c, np.float32)
    image.pixels.foreach_get(buf)
    return buf.reshape(h, w, c)


def image_is_srgb(image, where, warn):
    """Whether the pixels read from `image` are sRGB encoded (and need decoding). Float
    images (EXR, HDR) hold scene-linear values whatever their colour space says."""
    space = image.colorspace_settings.name
    if getattr(image, "is_float", False):
        return False
    if space in ("sRGB",):
        return True
    if space in ("Non-Color", "Linear", "Linear Rec.709", "Linear CIE-XYZ E", "Raw", "Linear Rec.2020"):
        return False
    warn(f"{where}: image '{image.name}' colour space '{space}' is not supported; read as sRGB")
    return True


def world_output_surface(world):
    from .materials import uses_nodes
    tree = world.node_tree if uses_nodes(world) else None
    if tree is None:
        return None, None
    out = tree.get_output_node("CYCLES") if hasattr(tree, "get_output_node") else None
    if out is None:
        out = next((n for n in tree.nodes if n.type == "OUTPUT_WORLD"), None)
    return tree, out


def world_light(world, warn):
    """(radiance rgb, strength, image or None) of the world: the constant colour when there is
    no image. None when the world emits nothing."""
    if world is None:
        return None
    where = f"world '{world.name}'"
    from .materials import SocketReader
    tree, out = world_output_surface(world)
    if tree is None:
        return np.array(world.color[:3], np.float64), 1.0, None
    if out is None:
        return None
    reader = SocketReader(where, warn)
    node, _, stack = reader.source(out.inputs["Surface"])
    if node is None:
        return None
    if node.type not in ("BACKGROUND", "EMISSION"):
        warn(f"{where}: world shader '{node.name}' ({node.bl_idname}) is not supported; rendered black")
        return None
    strength = reader.value(node.inputs["Strength"], node, stack)
    color = node.inputs["Color"]
    src, sock, sstack = reader.source(color, stack)
    if src is not None and src.type == "TEX_ENVIRONMENT":
        img = _environment_image(src, reader, sstack, where, warn)
        if img is not None:
            return np.ones(3), strength, img
        return np.array(color.default_value[:3], np.float64), strength, None
    if src is not None and src.type not in ("RGB", "VALUE"):
        warn(f"{where}: node '{src.name}' ({src.bl_idname}) feeding the background colour is not supported; "
             f"using the constant colour {tuple(np.round(color.default_value[:3], 4))}")
        return np.array(color.default_value[:3], np.float64), strength, None
    return reader.color(color, node, stack), strength, None


def _environment_image(node, reader, stack, where, warn):
    """Linear float32 (H, W, 3), top row first, of an Environment Texture node; None (with a
    warning) when it cannot be used."""
    label = f"{where}, node '{node.name}'"
    image = getattr(node, "image", None)
    if image is None:
        warn(f"{label}: no image; using the background's constant colour")
        return None
    if getattr(node, "projection", "EQUIRECTANGULAR") != "EQUIRECTANGULAR":
        warn(f"{label}: {node.projection.lower()} projection is not supported (equirectangular only); "
             f"using the background's constant colour")
        return None
    vec = node.inputs.get("Vector")
    if vec is not None and vec.is_linked:
        src, _, _ = reader.source(vec, stack)
        if src is not None:
            warn(f"{label}: a mapped texture vector ('{src.name}') is not supported; using the default mapping")
    px = image_pixels(image)
    if px is None:
        warn(f"{label}: image '{image.name}' has no pixels (missing file?); using the background's constant colour")
        return None
    if px.shape[2] >= 3:
        rgb = px[..., :3]
    else:
        rgb = np.repeat(px[..., :1], 3, axis=2)
    if image_is_srgb(image, label, warn):
        rgb = srgb_to_linear(rgb)
    rgb = np.nan_to_num(np.maximum(rgb, 0), nan=0.0, posinf=0.0)
    return np.ascontiguousarray(rgb[::-1], np.float32)       # Blender's rows run bottom-up


def world_radiance(world, warn):
    """Constant background radiance (RGB) of a world, or None when it is not constant."""
    if world is None:
        return np.zeros(3)
    lit = world_light(world, lambda m: None)
    if lit is None:
        return np.zeros(3)
    color, strength, image = lit
    tree, out = world_output_surface(world)
    if image is not None:
        return None
    if tree is not None and out is not None:
        from .materials import SocketReader
        reader = SocketReader("", lambda m: None)
        node, _, stack = reader.source(out.inputs["Surface"])
        src, _, _ = reader.source(node.inputs["Color"], stack) if node is not None else (None, None, None)
        if src is not None and src.type not in ("RGB", "VALUE"):
            return None
    return np.asarray(color, np.float64) * strength


def export_world(world, warn):
    """The core Environment of the world (a list of at most one), nothing when it is black."""
    from core.scene import Environment
    lit = world_light(world, warn)
    if lit is None:
        return []
    color, strength, image = lit
    color = np.maximum(np.asarray(color, np.float64), 0)
    strength = max(float(strength), 0.0)
    if strength <= 0 or not np.any(color > 0) or (image is not None and not np.any(image > 0)):
        return []
    return [Environment(color=color, strength=strength, image=image, name=world.name)]
