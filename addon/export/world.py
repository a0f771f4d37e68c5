"""The World: background radiance L = color x strength (light-transport doc, section 6).

The core has no environment emitter yet (issue 4), so a world that emits is reported and
rendered black; `world_radiance` already gives the exact value for when it has one."""
from __future__ import annotations

import numpy as np


def world_radiance(world, warn):
    """Constant background radiance (RGB) of a world, or None when it is not constant."""
    if world is None:
        return np.zeros(3)
    where = f"world '{world.name}'"
    from .materials import SocketReader, uses_nodes
    tree = world.node_tree if uses_nodes(world) else None
    if tree is None:
        return np.array(world.color[:3], np.float64)
    out = tree.get_output_node("CYCLES") if hasattr(tree, "get_output_node") else None
    if out is None:
        out = next((n for n in tree.nodes if n.type == "OUTPUT_WORLD"), None)
    if out is None:
        return np.zeros(3)
    reader = SocketReader(where, warn)
    node, _, stack = reader.source(out.inputs["Surface"])
    if node is None:
        return np.zeros(3)
    if node.type in ("BACKGROUND", "EMISSION"):
        color = node.inputs["Color"]
        if color.is_linked:
            src, _, _ = reader.source(color, stack)
            if src is not None and src.type not in ("RGB", "VALUE"):
                return None                     # a texture: not a constant colour
        return reader.color(color, node, stack) * reader.value(node.inputs["Strength"], node, stack)
    return None


def export_world(world, warn):
    """Core emitters for the world (none yet), with a warning when it would emit light."""
    radiance = world_radiance(world, lambda msg: None)
    if radiance is not None and not np.any(radiance > 0):
        return []
    what = "a textured background" if radiance is None else f"background radiance {tuple(np.round(radiance, 4))}"
    warn(f"world '{world.name}': world lighting ({what}) is not supported by the core yet; the background is black")
    return []
