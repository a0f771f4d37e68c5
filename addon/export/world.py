"""The World: background radiance L = color x strength (light-transport doc, section 6).

A Background (or Emission) node with a constant colour becomes a constant core
Environment; an Environment Texture node feeding its Color becomes an Environment with
the image's pixels (float32, linear: byte images in sRGB are decoded here, float images are
already scene linear), rows flipped from Blender's bottom-up order to the core's top row =
+Z. The core's equirect mapping is Blender's default (u = 0.5 along +X, u = 0.25 along +Y).
A Mapping node on the texture's vector becomes the Environment's rotation. Any other world
setup gives one warning and the constant colour of the Background node (for shader mixes:
the first Background along the first shader inputs; else the world's viewport colour)."""
from __future__ import annotations

import numpy as np

from .._core import core_import
from .images import Images


def srgb_to_linear(c):
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0) + 0.055) / 1.055) ** 2.4).astype(np.float32)


def has_pixels(image) -> bool:
    """False for an image without pixels (a missing file)."""
    w, h = (int(v) for v in image.size)
    return w >= 1 and h >= 1 and int(image.channels) >= 1


def image_pixels(image):
    """(H, W, C) float32 of a Blender image, rows bottom-up as Blender stores them; None
    when the image has no pixels (missing file)."""
    if not has_pixels(image):
        return None
    w, h = (int(v) for v in image.size)
    c = int(image.channels)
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


def world_light(world, warn, images: Images = None):
    """(radiance rgb, strength, image or None, rotation or None) of the world: the constant
    colour when there is no image. None when the world emits nothing. `images`: what the
    export reads of each image."""
    if world is None:
        return None
    where = f"world '{world.name}'"
    from .materials import SocketReader
    tree, out = world_output_surface(world)
    if tree is None:
        return np.array(world.color[:3], np.float64), 1.0, None, None
    if out is None:
        return None
    reader = SocketReader(where, warn)
    node, _, stack = reader.source(out.inputs["Surface"])
    if node is None:
        return None
    if node.type not in ("BACKGROUND", "EMISSION"):
        # e.g. a Mix Shader of two backgrounds (light-path tricks): the first background found
        # along the first shader inputs stands for the world
        first = node
        for _ in range(32):
            if first is None or first.type in ("BACKGROUND", "EMISSION"):
                break
            shader_in = next((i for i in first.inputs if i.type == "SHADER"), None)
            first, _, stack = reader.source(shader_in, stack) if shader_in is not None else (None, None, stack)
        if first is None or first.type not in ("BACKGROUND", "EMISSION"):
            warn(f"{where}: world shader '{node.name}' ({node.bl_idname}) is not supported; "
                 f"using the world colour {tuple(np.round(world.color[:3], 4))}")
            return np.array(world.color[:3], np.float64), 1.0, None, None
        warn(f"{where}: world shader '{node.name}' ({node.bl_idname}) is not supported; "
             f"using its first background '{first.name}'")
        node = first
    strength = reader.value(node.inputs["Strength"], node, stack)
    color = node.inputs["Color"]
    src, sock, sstack = reader.source(color, stack)
    if src is not None and src.type == "TEX_ENVIRONMENT":
        img, rotation = _environment_image(src, reader, sstack, where, warn, images)
        if img is MISSING:
            from .materials import MISSING_IMAGE
            return np.array(MISSING_IMAGE), strength, None, None
        if img is not None:
            return np.ones(3), strength, img, rotation
        return np.array(color.default_value[:3], np.float64), strength, None, None
    if src is not None and src.type not in ("RGB", "VALUE"):
        warn(f"{where}: node '{src.name}' ({src.bl_idname}) feeding the background colour is not supported; "
             f"using the constant colour {tuple(np.round(color.default_value[:3], 4))}")
        return np.array(color.default_value[:3], np.float64), strength, None, None
    return reader.color(color, node, stack), strength, None, None


MISSING = "missing"        # _environment_image's pixels when the image has none (Cycles: magenta)


def _environment_image(node, reader, stack, where, warn, images=None):
    """(pixels, rotation): linear float32 (H, W, 3), top row first, of an Environment Texture
    node and the rotation of a Mapping node on its vector (or None); pixels None (with a
    warning) when the image cannot be used, MISSING when there are no pixels (Cycles renders
    magenta)."""
    label = f"{where}, node '{node.name}'"
    image = getattr(node, "image", None)
    if image is None:
        from .materials import MISSING_IMAGE
        warn(f"{label}: no image: rendered magenta {MISSING_IMAGE}, as Cycles does")
        return MISSING, None
    if getattr(node, "projection", "EQUIRECTANGULAR") != "EQUIRECTANGULAR":
        warn(f"{label}: {node.projection.lower()} projection is not supported (equirectangular only); "
             f"using the background's constant colour")
        return None, None
    rotation = None
    vec = node.inputs.get("Vector")
    if vec is not None and vec.is_linked:
        src, out, sstack = reader.source(vec, stack)
        if src is not None and src.type == "MAPPING":
            rotation = _mapping_rotation(src, reader, sstack, label, warn)
        elif src is not None and not (src.type == "TEX_COORD" and out is not None and out.name == "Generated"):
            warn(f"{label}: texture vector from '{src.name}' ({src.bl_idname}) is not supported; using the default mapping")
    if not has_pixels(image):
        from .materials import MISSING_IMAGE, image_source
        warn(f"{label}: image '{image.name}' ({image_source(image)}) has no pixels (file not found or packed "
             f"data missing): rendered magenta {MISSING_IMAGE}, as Cycles does")
        return MISSING, None
    srgb = image_is_srgb(image, label, warn)
    return (images or Images()).get(("environment", srgb), image, lambda: _environment_pixels(image, srgb)), rotation


def _environment_pixels(image, srgb: bool):
    """Linear float32 (H, W, 3), top row first, of an environment image (with pixels)."""
    px = image_pixels(image)
    if px.shape[2] >= 3:
        rgb = px[..., :3]
    else:
        rgb = np.repeat(px[..., :1], 3, axis=2)
    if srgb:
        rgb = srgb_to_linear(rgb)
    rgb = np.nan_to_num(np.maximum(rgb, 0), nan=0.0, posinf=0.0)
    return np.ascontiguousarray(rgb[::-1], np.float32)      # Blender's rows run bottom-up


def euler_xyz(rx, ry, rz):
    """Blender's XYZ Euler rotation matrix Rz Ry Rx."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _mapping_rotation(node, reader, stack, label, warn):
    """The rotation a Mapping node applies to the world direction before the Environment
    Texture looks it up (the core's Environment.rotation: world -> image frame), or None.
    Point / Vector / Normal types rotate by R, Texture by R^-1; a location or a non-uniform or
    negative scale is not a rotation of directions and gives a warning."""
    where = f"{label}, mapping '{node.name}'"
    inner = node.inputs.get("Vector")
    if inner is not None and inner.is_linked:
        src, out, _ = reader.source(inner, stack)
        if src is not None and not (src.type == "TEX_COORD" and out is not None and out.name == "Generated"):
            warn(f"{where}: vector from '{src.name}' is not supported; using the view direction")
    kind = getattr(node, "vector_type", "POINT")
    rot = node.inputs.get("Rotation")
    loc = node.inputs.get("Location")
    scale = node.inputs.get("Scale")
    r = np.array(reader.color(rot, node, stack) if rot is not None else np.zeros(3), np.float64)
    if loc is not None and kind in ("POINT", "TEXTURE") and np.any(np.abs(reader.color(loc, node, stack)) > 1e-9):
        warn(f"{where}: a location offset does not rotate directions; ignored")
    if scale is not None:
        sc = np.array(reader.color(scale, node, stack), np.float64)
        if np.any(sc <= 0) or np.ptp(sc) > 1e-6 * np.abs(sc).max():
            warn(f"{where}: non-uniform or negative scale {tuple(np.round(sc, 4))} is not supported; ignored")
    R = euler_xyz(*r)
    if kind == "TEXTURE":
        R = R.T
    return None if np.allclose(R, np.eye(3), atol=1e-12) else R


def world_radiance(world, warn):
    """Constant background radiance (RGB) of a world, or None when it is not constant."""
    if world is None:
        return np.zeros(3)
    lit = world_light(world, lambda m: None)
    if lit is None:
        return np.zeros(3)
    color, strength, image, _ = lit
    tree, out = world_output_surface(world)
    if image is not None:
        return None
    if tree is not None and out is not None:
        from .materials import SocketReader
        reader = SocketReader("", lambda m: None)
        node, _, stack = reader.source(out.inputs["Surface"])
        col = node.inputs.get("Color") if node is not None else None
        src, _, _ = reader.source(col, stack) if col is not None else (None, None, None)
        if src is not None and src.type not in ("RGB", "VALUE"):
            return None
    return np.asarray(color, np.float64) * strength


def export_world(world, warn, transparent=False, images: Images = None):
    """The core Environment of the world (a list of at most one), nothing when it is black."""
    Environment = core_import("scene", "Environment")
    _, out = world_output_surface(world) if world is not None else (None, None)
    vol = out.inputs.get("Volume") if out is not None else None
    if vol is not None and vol.is_linked:
        warn(f"world '{world.name}': the world volume (a medium filling the scene) is not rendered by the core; "
             f"ignored")
    lit = world_light(world, warn, images)
    if lit is None:
        return []
    color, strength, image, rotation = lit
    color = np.maximum(np.asarray(color, np.float64), 0)
    strength = max(float(strength), 0.0)
    if strength <= 0 or not np.any(color > 0) or (image is not None and not np.any(image > 0)):
        return []
    vis = getattr(world, "cycles_visibility", None)     # World > Ray Visibility > Camera
    # a transparent film shows no sky (alpha 0 there); the world still lights the scene
    seen = bool(getattr(vis, "camera", True)) and not transparent
    return [Environment(color=color, strength=strength, image=image, rotation=rotation, name=world.name,
                        camera_visible=seen)]
