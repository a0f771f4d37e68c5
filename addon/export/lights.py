"""Blender lights in the units Cycles gives them (light-transport doc, section 6).

Every unit conversion lives here, as small pure functions of floats/arrays (tested
without Blender), followed by `export_light`, which reads a Blender light object and
builds the core's emitters, converting once into what each core class takes:
PointLight and SpotLight (radius 0) an intensity in W/sr, SphereLight and SpotLight
(radius > 0) a radiance, RectLight / DiskLight a radiance, SunLight an irradiance in W/m^2.
Where the core lacks a feature (ellipses, spread, Cycles < 4's spot cosine) the nearest
supported emitter is used, with a warning.

Symbols: P = strength in W (color x energy x 2^exposure x light-node emission),
A = world-space area of an area light, r = radius.
"""
from __future__ import annotations

import math

import numpy as np

from .report import grouped
from .._core import core_import

# ----------------------------------------------------------------------------- conversions


def point_intensity(power):
    """Point light of radius 0: intensity I = P / (4 pi) W/sr."""
    return np.asarray(power, np.float64) / (4 * math.pi)


def sphere_radiance(power, radius, normalize=True):
    """Point/spot light of radius r > 0 (a sphere): L = P / (4 pi^2 r^2).
    normalize=False (Blender >= 4.0 option): Cycles drops the 1/(pi r^2), L = P / (4 pi)."""
    p = np.asarray(power, np.float64)
    if not normalize:
        return p / (4 * math.pi)
    return p / (4 * math.pi ** 2 * float(radius) ** 2)


def area_radiance(power, area, normalize=True, legacy=False):
    """Area light, one-sided: L = P / (pi A) (Blender >= 4.0); legacy (< 4.0): L = P / (4 A).
    normalize=False: Cycles takes A = 1, L = P / pi."""
    p = np.asarray(power, np.float64)
    a = float(area) if normalize else 1.0
    return p / (4 * a) if legacy else p / (math.pi * a)


def sun_radiance(irradiance, angle):
    """Sun: strength = irradiance E (W/m^2 at normal incidence). For angle > 0 the disc of
    half-angle angle/2 carries L = E / (pi sin^2(angle/2)); angle 0 is a delta direction
    (None here)."""
    if angle <= 0:
        return None
    return np.asarray(irradiance, np.float64) / (math.pi * math.sin(angle / 2) ** 2)


def area_of(shape, size_u, size_v):
    """Area of an area light with edge lengths / diameters size_u, size_v (world space)."""
    if shape in ("DISK", "ELLIPSE"):
        return math.pi * size_u * size_v / 4
    return size_u * size_v


def legacy_spot_cosine() -> bool:
    """True when Cycles multiplies a spot's cone mask by the cosine to the axis (before 4.0:
    spot_light_attenuation returned dot(dir, N) x smoothstep). A behaviour, not an API."""
    import bpy
    return bpy.app.version < (4, 0, 0)


def legacy_area_units() -> bool:
    """True when Blender gives area lights P / (4A) (before 4.0). This is a change of
    behaviour with no API to test for, so it is the one place that reads the version."""
    import bpy
    return bpy.app.version < (4, 0, 0)


# ----------------------------------------------------------------------------- Blender side


def _light_node_factor(light, where, warn):
    """Colour x strength of the Emission node feeding a node-based light (1 without nodes)."""
    from .materials import SocketReader, uses_nodes
    if not uses_nodes(light):
        return np.ones(3)
    tree = light.node_tree
    out = None
    for node in tree.nodes:
        if node.type == "OUTPUT_LIGHT" and (out is None or getattr(node, "is_active_output", False)):
            out = node
    if out is None:
        return np.ones(3)
    reader = SocketReader(where, warn)
    node, _, stack = reader.source(out.inputs["Surface"])
    if node is None:
        warn(f"{where}: nothing is connected to the light output, so the light emits nothing (as in Cycles)")
        return np.zeros(3)
    if node.type in ("EMISSION", "BACKGROUND"):
        return reader.color(node.inputs["Color"], node, stack) * reader.value(node.inputs["Strength"], node, stack)
    warn(f"{where}: light node '{node.name}' ({node.bl_idname}) is not supported; using the light's own colour and power")
    return np.ones(3)


def light_power(light, where, warn):
    """P as RGB: color (x blackbody temperature colour) x energy x 2^exposure x node emission."""
    color = np.array(light.color[:3], np.float64)
    if getattr(light, "use_temperature", False) and hasattr(light, "temperature_color"):
        color = color * np.array(light.temperature_color[:3], np.float64)
    power = color * float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))
    power = power * _light_node_factor(light, where, warn)
    if np.any(power < 0):
        warn(f"{where}: negative light power {tuple(power)} is clamped to 0")
        power = np.maximum(power, 0)
    return power


def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else None


def _portal(obj, warn) -> bool:
    """Whether the light is a portal (which must never add light: in Cycles it only guides the
    world's sampling); says what else of the light the core ignores."""
    from .settings import is_portal, light_settings
    if obj.data.type == "AREA" and is_portal(obj.data):
        grouped(warn, "light", obj.name, "a portal only guides Cycles' sampling of the world and emits nothing; "
                                         "ignored by the core")
        return True
    light_settings(obj, warn)
    return False


class _Light:
    """One light instance as the exporters of its kind read it."""

    def __init__(self, obj, matrix, power):
        self.obj, self.light, self.name = obj, obj.data, obj.name
        self.where = f"light '{obj.name}'"
        # Ray Visibility > Camera (off by default for lights): the core hides the light from
        # camera rays only, as Cycles does; lights block no ray in either
        self.seen = bool(getattr(obj, "visible_camera", True))
        self.m = np.asarray(matrix, np.float64)
        self.pos = self.m[:3, 3]
        self.power = power
        self.normalize = bool(getattr(obj.data, "normalize", True))
        self.axis = _unit(-self.m[:3, 2])   # Blender lights shine along their object's -Z


def export_light(obj, matrix, warn):
    """Core emitters for one light instance. `matrix` is the instance's 4x4 world matrix."""
    if _portal(obj, warn):
        return []
    power = light_power(obj.data, f"light '{obj.name}'", warn)
    if not np.any(power > 0):
        return []
    kind = obj.data.type
    export = {"POINT": _point_or_spot, "SPOT": _point_or_spot, "SUN": _sun, "AREA": _area}.get(kind)
    if export is None:
        warn(f"light '{obj.name}': light type {kind} is not supported; skipped")
        return []
    return export(_Light(obj, matrix, power), warn)


def _point_or_spot(lt: _Light, warn):
    PointLight, SphereLight, SpotLight = core_import("scene", "PointLight", "SphereLight", "SpotLight")
    light, pos, axis = lt.light, lt.pos, lt.axis
    radius = max(float(getattr(light, "shadow_soft_size", 0.0)), 0.0)
    intensity = point_intensity(lt.power)
    radiance = sphere_radiance(lt.power, radius, lt.normalize) if radius > 0 else None
    if radius > 0 and getattr(light, "use_soft_falloff", True):
        what = ("Soft Falloff (on)" if hasattr(light, "use_soft_falloff")
                else "this Blender's Cycles model of a point light with a radius (a disk facing each shading point)")
        grouped(warn, "light", lt.name, f"{what} darkens surfaces near the light in Cycles; the core's sphere "
                                        f"light is a true sphere (Cycles' Soft Falloff off), up to a few percent "
                                        f"brighter within a few radii")
    if light.type == "POINT":
        if radius > 0:
            return [SphereLight(position=pos, radius=radius, radiance=radiance, name=lt.name, camera_visible=lt.seen)]
        return [PointLight(position=pos, intensity=intensity, name=lt.name)]
    if axis is None:
        warn(f"{lt.where}: spot light has a zero-scale orientation; rendered as a point light")
        return [PointLight(position=pos, intensity=intensity, name=lt.name)]
    scale = np.linalg.norm(lt.m[:3, :2], axis=0)
    if abs(scale[0] - scale[1]) > 1e-6 * max(scale.max(), 1e-30):
        warn(f"{lt.where}: non-uniform X/Y scale (an elliptical spot cone) is not supported by the core; "
             f"using a round cone of spot size {math.degrees(light.spot_size):.1f} deg")
    if legacy_spot_cosine():
        grouped(warn, "light", lt.name, "this Blender's Cycles multiplies the spot cone by the cosine to its "
                                        "axis, the core's spot (as Cycles >= 4.0) does not; off-axis light is "
                                        "brighter than in Cycles here")
    spot_size = min(max(float(light.spot_size), 1e-6), math.pi)
    blend = min(max(float(light.spot_blend), 0.0), 1.0)
    if radius > 0:
        return [SpotLight(position=pos, direction=axis, spot_size=spot_size, spot_blend=blend,
                          radius=radius, radiance=radiance, name=lt.name, camera_visible=lt.seen)]
    return [SpotLight(position=pos, direction=axis, spot_size=spot_size, spot_blend=blend,
                      intensity=intensity, name=lt.name)]


def _sun(lt: _Light, warn):
    SunLight = core_import("scene", "SunLight")
    if lt.axis is None:
        warn(f"{lt.where}: sun has a zero-scale orientation; skipped")
        return []
    angle = min(max(float(getattr(lt.light, "angle", 0.0)), 0.0), math.pi - 1e-6)
    # strength is the irradiance at normal incidence; the core wants the direction to the sun
    return [SunLight(direction=-lt.axis, irradiance=lt.power, angle=angle, name=lt.name, camera_visible=lt.seen)]


def _area(lt: _Light, warn):
    DiskLight, RectLight = core_import("scene", "DiskLight", "RectLight")
    light, m, where = lt.light, lt.m, lt.where
    shape = light.shape
    # the light's edges follow the object's X and Y axes, scaled; it emits along -Z
    sx = float(light.size)
    sy = float(light.size_y) if shape in ("RECTANGLE", "ELLIPSE") else sx
    eu = m[:3, 0] * sx
    ev = m[:3, 1] * sy
    lu, lv = float(np.linalg.norm(eu)), float(np.linalg.norm(ev))
    if lu <= 0 or lv <= 0:
        warn(f"{where}: area light has zero size; skipped")
        return []
    direction = lt.axis if lt.axis is not None else _unit(np.cross(eu, ev))
    area = area_of(shape, lu, lv)
    radiance = area_radiance(lt.power, area, lt.normalize, legacy_area_units())
    spread = getattr(light, "spread", math.pi)
    if spread < math.pi - 1e-6:
        warn(f"{where}: spread {math.degrees(spread):.1f} deg is not supported by the core yet; emitting a full hemisphere")
    if shape in ("DISK", "ELLIPSE"):
        if abs(lu - lv) > 1e-6 * max(lu, lv):
            warn(f"{where}: elliptical area light ({lu:g} x {lv:g}) is not supported by the core yet; "
                 f"rendered as a disk of the same area and radiance")
        radius = math.sqrt(area / math.pi)
        return [DiskLight(center=lt.pos, normal=direction, radius=radius, radiance=radiance, name=lt.name,
                          camera_visible=lt.seen)]
    # wind the rectangle so cross(edge_u, edge_v) points along the emitting side
    if np.dot(np.cross(eu, ev), direction) < 0:
        ev = -ev
    corner = lt.pos - 0.5 * eu - 0.5 * ev
    return [RectLight(corner=corner, edge_u=eu, edge_v=ev, radiance=radiance, name=lt.name, camera_visible=lt.seen)]
