"""`scene.duality`: the render settings stored in the .blend.

The enum identifiers are upper case in Blender's style; `settings_dict` turns them into
the core's lower-case RenderSettings values (engine.settings_from_scene uses it)."""
from __future__ import annotations

import bpy
from bpy.app.handlers import persistent
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty


INTEGRATORS = (
    ("PT", "Path Tracing", "Camera paths with next-event estimation (techniques s = 0, 1): the fastest to a first image"),
    ("LT", "Light Tracing", "Light paths connected to the camera (techniques t = 1)"),
    ("BPT", "Bidirectional", "Bidirectional path tracing: every technique (s, t), combined with MIS"),
)
HEURISTICS = (
    ("BALANCE", "Balance", "Balance heuristic"),
    ("POWER", "Power", "Power heuristic (beta = 2)"),
    ("UNIFORM", "Uniform", "Equal weights for every technique able to make the path"),
)


def _update_pause(self, context):
    import sys
    viewport = sys.modules.get(f"{__package__}.viewport")
    if viewport is not None:
        viewport.pause_scene(self.viewport_pause, self.id_data.name)


def _update_viewport_integrator(self, context):
    import sys
    warmup = sys.modules.get(f"{__package__}.warmup")
    if warmup is not None:
        warmup.warm([self.viewport_integrator.lower()])


def _update_passes(self, context):
    # The compositor and the View Layer list passes only after the engine is asked again:
    # every view layer of the scene these settings belong to (the context's view layer may
    # be another scene's, e.g. a script setting another scene, or the CLI's --scene-name).
    scene = self.id_data
    for view_layer in getattr(scene, "view_layers", ()):
        if hasattr(view_layer, "update_render_passes"):
            view_layer.update_render_passes()


class DualitySceneSettings(bpy.types.PropertyGroup):
    integrator: EnumProperty(
        name="Integrator",
        description="Light transport algorithm",
        items=INTEGRATORS, default="BPT", update=_update_passes)
    samples: IntProperty(
        name="Samples", description="Samples per pixel (one light path per camera sample)",
        default=16, min=1, soft_max=4096)
    max_length: IntProperty(
        name="Max Path Length", description="Longest path in edges (2 = direct lighting only)",
        default=8, min=1, soft_max=64)
    rr_start: IntProperty(
        name="Russian Roulette", description="Russian roulette starts after this many edges",
        default=3, min=0, soft_max=64)
    mis: EnumProperty(
        name="MIS", description="Multiple importance sampling heuristic combining the techniques",
        items=HEURISTICS, default="BALANCE")
    sampling_pattern: EnumProperty(
        name="Pattern", description="How the random numbers of a pixel's samples are chosen",
        items=(
            ("SOBOL", "Sobol-Owen", "Owen-scrambled Sobol points: every power-of-two prefix of a pixel's samples is "
                                    "stratified, so noise falls faster (as Cycles' Sobol-Burley)"),
            ("RANDOM", "Random", "Independent uniform numbers (for studying convergence: noise falls as 1/sqrt(samples))"),
        ),
        default="SOBOL")
    denoise: BoolProperty(
        name="Denoise", description="Denoise the final render with Open Image Denoise, guided by the albedo and "
                                    "normal of what the camera sees (the raw image stays in the Noisy Image pass; "
                                    "technique passes are never denoised)",
        default=False, update=_update_passes)
    seed: IntProperty(name="Seed", description="Random seed (same seed, same image)", default=0, min=0)
    use_animated_seed: BoolProperty(
        name="Animated Seed", description="Mix the frame number into the seed (as Cycles), so that an animation's "
                                          "noise changes from frame to frame instead of staying fixed",
        default=False)
    time_limit: FloatProperty(
        name="Time Limit", description="Stop after this many seconds (0 = no limit); stops at a whole pass",
        default=0.0, min=0.0, soft_max=3600.0)
    threads: IntProperty(name="Threads", description="Render threads (0 = all cores)", default=0, min=0, soft_max=64)
    parallel: EnumProperty(
        name="Workers", description="Where the threads render: in worker processes of their own or in Blender's process",
        items=(
            ("PROCESSES", "Processes", "Worker processes (one Python each, a few seconds to start: faster on "
                                  "long renders) once a render is long enough to pay for them; threads in "
                                  "Blender's process before that, for short renders and when they cannot start"),
            ("THREADS", "Threads", "Threads in Blender's process only (one Python shared: no extra memory)"),
        ),
        default="PROCESSES")
    dask_scheduler: StringProperty(
        name="Dask Scheduler",
        description="Render on a Dask cluster: the address of its scheduler (tcp://host:8786), or local:N for N "
                    "worker processes on this machine; empty renders here. Each worker needs the project "
                    "installed from a checkout of the same version as this add-on, with its dask extra (pip install '.[dask]')",
        default="")
    technique_passes: BoolProperty(
        name="Technique Passes", description="Write one render pass per technique (s, t): its MIS-weighted contribution",
        default=False, update=_update_passes)
    technique_max_length: IntProperty(
        name="Max Pass Length", description="Technique passes for path lengths up to this many edges",
        default=4, min=1, soft_max=16, update=_update_passes)
    technique_unweighted: BoolProperty(
        name="Unweighted", description="Also write each technique's unweighted estimate (s{s}_t{t}_unweighted)",
        default=False, update=_update_passes)
    # the rendered viewport and the material previews
    viewport_integrator: EnumProperty(
        name="Integrator", description="Light transport algorithm of the rendered viewport and the previews",
        items=INTEGRATORS, default="PT", update=_update_viewport_integrator)
    viewport_mis: EnumProperty(
        name="MIS", description="Multiple importance sampling heuristic of the rendered viewport (BPT)",
        items=HEURISTICS, default="BALANCE")
    viewport_pause: BoolProperty(
        name="Pause", description="Hold the rendered viewport after its current pass (the image stays); "
                                  "it goes on from there when unpaused",
        default=False, update=_update_pause)
    viewport_samples: IntProperty(
        name="Viewport Samples", description="Samples per pixel the rendered viewport stops at (0 = no end)",
        default=1024, min=0, soft_max=4096)
    viewport_max_length: IntProperty(
        name="Max Path Length", description="Longest path in edges in the rendered viewport and the previews",
        default=8, min=1, soft_max=64)
    viewport_start_resolution: IntProperty(
        name="Start Resolution", description="The rendered viewport starts at this resolution (its larger side, "
                                             "in pixels) and doubles it pass by pass up to the view's",
        default=64, min=8, soft_max=1024)
    viewport_show: EnumProperty(
        name="Show", description="What the rendered viewport shows",
        items=(
            ("COMBINED", "Combined", "The image: every technique, MIS-weighted"),
            ("TECHNIQUE", "Technique", "One technique (s, t): s light vertices, t camera vertices"),
            ("CARRIER", "Carrier Map", "Each pixel in the colour of the technique that brings it the most light "
                                       "(path lengths up to Max Pass Length)"),
        ),
        default="COMBINED")
    viewport_technique_s: IntProperty(
        name="s", description="Light subpath vertices of the technique shown", default=1, min=0, soft_max=16)
    viewport_technique_t: IntProperty(
        name="t", description="Camera subpath vertices of the technique shown", default=1, min=0, soft_max=16)
    viewport_unweighted: BoolProperty(
        name="Unweighted", description="Show the technique's unweighted estimate (without its MIS weight)",
        default=False)
    preview_samples: IntProperty(
        name="Preview Samples", description="Samples per pixel of material, world and light previews",
        default=16, min=1, soft_max=1024)
    # The earlier names, for scripts written before the rename: hidden, read and written
    # through to the settings above, never stored
    strategy_passes: BoolProperty(
        name="Technique Passes (earlier name)", description="The setting technique_passes under its earlier name",
        get=lambda self: self.technique_passes, set=lambda self, v: setattr(self, "technique_passes", v),
        options={"HIDDEN"})
    strategy_max_length: IntProperty(
        name="Max Pass Length (earlier name)", description="The setting technique_max_length under its earlier name",
        get=lambda self: self.technique_max_length, set=lambda self, v: setattr(self, "technique_max_length", v),
        options={"HIDDEN"})
    strategy_unweighted: BoolProperty(
        name="Unweighted (earlier name)", description="The setting technique_unweighted under its earlier name",
        get=lambda self: self.technique_unweighted, set=lambda self, v: setattr(self, "technique_unweighted", v),
        options={"HIDDEN"})


# Settings saved under an earlier name -> their name now. A file saved before the rename
# keeps its values: they are moved to the new name when the file is opened (scripts may
# still use the earlier names: hidden aliases of the new settings).
RENAMED = {
    "strategy_passes": "technique_passes",
    "strategy_max_length": "technique_max_length",
    "strategy_unweighted": "technique_unweighted",
}


def _stored(props):
    """The container Blender keeps bpy.props values in (a separate one from Blender 5.0 on)."""
    get = getattr(props, "bl_system_properties_get", None)
    return get() if get is not None else props


def migrate_renamed(props) -> list:
    """Move values saved under an old name (RENAMED) to the new one; a value saved under the
    new name wins. Returns the old names found."""
    stored = _stored(props)
    if stored is None:
        return []
    found = [old for old in RENAMED if old in stored]
    for old in found:
        new = RENAMED[old]
        if new not in stored:
            setattr(props, new, type(getattr(props, new))(stored[old]))
        del stored[old]
    return found


@persistent
def _migrate_on_load(*_args):
    try:
        scenes = list(bpy.data.scenes)
    except AttributeError:       # registered at start-up: no file yet (load_post comes later)
        return
    for scene in scenes:
        props = getattr(scene, "duality", None)
        if props is not None:
            migrate_renamed(props)


M32 = 0xFFFFFFFF


def _rot(x, k):
    return ((x << k) | (x >> (32 - k))) & M32


def hash_uint2(kx: int, ky: int) -> int:
    """Cycles' hash_uint2 (Bob Jenkins' lookup3 final mix) on 32-bit unsigned integers."""
    a = b = c = (0xDEADBEEF + (2 << 2) + 13) & M32
    b = (b + ky) & M32
    a = (a + kx) & M32
    c ^= b
    c = (c - _rot(b, 14)) & M32
    a ^= c
    a = (a - _rot(c, 11)) & M32
    b ^= a
    b = (b - _rot(a, 25)) & M32
    c ^= b
    c = (c - _rot(b, 16)) & M32
    a ^= c
    a = (a - _rot(c, 4)) & M32
    b ^= a
    b = (b - _rot(a, 14)) & M32
    c ^= b
    c = (c - _rot(b, 24)) & M32
    return c


def animated_seed(seed: int, frame: int, subframe: float = 0.0) -> int:
    """The seed Cycles renders a frame with when Animated Seed is on (its Blender sync)."""
    out = hash_uint2(int(frame) & M32, int(seed) & M32)
    if subframe != 0.0:
        out += hash_uint2(int(subframe * 2147483647.0) & M32, int(seed) & M32)
    return out & M32


def frame_seed(props) -> int:
    """The seed to render with: the scene's frame mixed in when Animated Seed is on."""
    seed = int(props.seed)
    scene = getattr(props, "id_data", None)
    if not getattr(props, "use_animated_seed", False) or scene is None:
        return seed
    return animated_seed(seed, scene.frame_current, float(getattr(scene, "frame_subframe", 0.0)))


def settings_dict(props) -> dict:
    """Keyword arguments for core.render.RenderSettings from a DualitySceneSettings."""
    return dict(
        integrator=props.integrator.lower(), spp=int(props.samples), max_length=int(props.max_length),
        rr_start=int(props.rr_start), mis=props.mis.lower(), seed=frame_seed(props),
        sampling_pattern=props.sampling_pattern.lower(),
        threads=int(props.threads), parallel="threads" if props.parallel == "THREADS" else "auto", time_limit=float(props.time_limit),
        technique_films=bool(props.technique_passes), technique_max_length=int(props.technique_max_length),
        technique_unweighted=bool(props.technique_passes and props.technique_unweighted),
        denoise=bool(props.denoise))


classes = (DualitySceneSettings,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.duality = PointerProperty(type=DualitySceneSettings)
    if _migrate_on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_migrate_on_load)
    _migrate_on_load()           # the file open when the add-on is enabled


def unregister():
    if _migrate_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_migrate_on_load)
    if hasattr(bpy.types.Scene, "duality"):
        del bpy.types.Scene.duality
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
