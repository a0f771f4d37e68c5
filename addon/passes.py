"""The render passes Duality writes, named in one place.

`update_render_passes` (so the compositor and the View Layer list them) and the render
itself (so they land in the result and in multilayer EXR) both take their list from
`render_passes(settings)`. A technique (s, t) has s light vertices and t camera vertices;
its path has k = s + t - 1 edges. The names come from core.imageio.technique_name so the
EXRs written by the core and by Blender agree.
"""
from __future__ import annotations

from dataclasses import dataclass

from ._core import core_import

COMBINED = "Combined"


@dataclass(frozen=True)
class TechniquePass:
    name: str           # pass name in Blender, e.g. "s1_t2" or "s1_t2_unweighted"
    s: int
    t: int
    unweighted: bool


def techniques(integrator: str, max_length: int, lens: bool = False):
    """(s, t) pairs the integrator ('PT', 'LT', 'BPT', any case) uses up to max_length edges;
    with a hittable lens (depth of field) BPT adds t = 0. None when the core cannot be
    imported (then only Combined is offered)."""
    try:
        technique_list = core_import("render", "technique_list")
    except ImportError:
        return None
    if lens:
        return technique_list(int(max_length), str(integrator).lower(), lens=True)
    return technique_list(int(max_length), str(integrator).lower())


def camera_has_lens(camera) -> bool:
    """Whether a Blender camera object exports as the core's thin lens (see export.camera)."""
    cam = getattr(camera, "data", None)
    if getattr(camera, "type", None) != "CAMERA" or cam is None or getattr(cam, "type", "PERSP") != "PERSP":
        return False
    dof = getattr(cam, "dof", None)
    return bool(dof is not None and getattr(dof, "use_dof", False) and float(getattr(dof, "aperture_fstop", 0)) > 0)


def technique_passes(integrator: str, max_length: int, unweighted: bool, lens: bool = False):
    """The per-technique passes, weighted first, then (optionally) the unweighted ones."""
    sts = techniques(integrator, max_length, lens)
    if not sts:
        return []
    try:
        technique_name = core_import("imageio", "technique_name")
    except ImportError:     # OpenImageIO missing: the render cannot write files, passes are still named
        def technique_name(s, t, unw=False):
            return f"s{s}_t{t}" + ("_unweighted" if unw else "")
    out = [TechniquePass(technique_name(s, t), s, t, False) for s, t in sts]
    if unweighted:
        out += [TechniquePass(technique_name(s, t, True), s, t, True) for s, t in sts]
    return out


def render_passes(props, lens: bool = False):
    """Technique passes for a `scene.duality` property group (empty when technique passes are
    off); `lens`: the camera is a thin lens (depth of field), so BPT has techniques t = 0."""
    if props is None or not props.technique_passes:
        return []
    return technique_passes(props.integrator, props.technique_max_length, props.technique_unweighted, lens)


@dataclass(frozen=True)
class DataPass:
    name: str           # Blender's pass name, e.g. "Depth"
    core: str           # the core's data pass (core.data_passes), or NOISY
    channels: str       # channel ids, as Cycles registers the pass ("Z", "XYZ", "RGB"...)
    kind: str           # "VALUE", "VECTOR" or "COLOR"


NOISY = "noisy"         # Combined before denoising

# (view layer setting, the core's data pass) as Cycles' Data panel lists them; the names,
# channels and kinds are core.data_passes.BLENDER's
DATA = (("use_pass_z", "depth"), ("use_pass_mist", "mist"), ("use_pass_position", "position"),
        ("use_pass_normal", "normal"), ("use_pass_uv", "uv"), ("use_pass_object_index", "object_index"),
        ("use_pass_material_index", "material_index"))
DENOISING_DATA = ("denoising_normal", "denoising_albedo", "denoising_depth")   # Cycles' Denoising Data
BEFORE_5 = {"Object Index": "IndexOB", "Material Index": "IndexMA"}
# view layer settings whose passes Duality writes (the others are named in a warning)
WRITTEN = tuple(d[0] for d in DATA) + ("denoising_store_passes",)


def _data_pass(core: str) -> DataPass:
    import sys
    name, channels, kind = core_import("data_passes", "BLENDER")[core]
    bpy = sys.modules.get("bpy")
    if bpy is not None and tuple(bpy.app.version) < (5, 0, 0):
        name = BEFORE_5.get(name, name)
    return DataPass(name, core, channels, kind)


def data_passes(view_layer, props):
    """The data passes a view layer asks for (its Data passes, Cycles' Denoising Data) and,
    when Duality denoises, the Noisy Image."""
    wanted = [core for attr, core in DATA if view_layer is not None and getattr(view_layer, attr, False)]
    if getattr(getattr(view_layer, "cycles", None), "denoising_store_passes", False):
        wanted += DENOISING_DATA
    try:
        out = [_data_pass(core) for core in wanted]
    except ImportError:         # the core does not import: the render says why
        return []
    if props is not None and getattr(props, "denoise", False):
        out.append(DataPass("Noisy Image", NOISY, "RGBA", "COLOR"))
    return out


def core_data_passes(passes) -> tuple:
    """The core's names of data passes (RenderSettings.data_passes)."""
    return tuple(p.core for p in passes if p.core != NOISY)
