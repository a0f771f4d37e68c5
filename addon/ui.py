"""Duality's panels in the Render and Light properties, and Blender's own panels that apply.

Blender's generic panels (output, format, dimensions, colour management, camera lens,
object data, ...) list 'BLENDER_RENDER' in COMPAT_ENGINES; Duality joins those, plus the
few EEVEE panels that only draw engine-neutral data (material slots and surface node,
world surface, spot shape). Cycles' panels list only 'CYCLES' and stay hidden.
"""
from __future__ import annotations

import bpy

ENGINE = "DUALITY"

# generic panels that do not apply to Duality (freestyle, light type only)
EXCLUDE = {"DATA_PT_light", "NODE_DATA_PT_light", "RENDER_PT_freestyle", "VIEWLAYER_PT_freestyle"}
# (not VIEWLAYER_PT_filter: the core honours none of its toggles; the export warns when one is off)
EXTRA = ("EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface", "EEVEE_WORLD_PT_surface",
         "DATA_PT_spot", "MATERIAL_PT_preview", "WORLD_PT_preview", "DATA_PT_preview",
         "VIEWLAYER_PT_layer_passes")     # the empty parent of the passes panels

_added = []      # panels whose COMPAT_ENGINES we extended, to undo on unregister


def split(layout):
    """`layout` with labels left of the values, as Blender's own panels have them."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout


class EnginePanel:
    """A panel shown while Duality is the render engine."""
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class DualityPanel(EnginePanel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"


class DUALITY_RENDER_PT_sampling(DualityPanel, bpy.types.Panel):
    bl_label = "Sampling"

    def draw(self, context):
        layout = split(self.layout)
        props = context.scene.duality
        from .engine import dependency_problem
        problem = dependency_problem()
        if problem:
            box = layout.box()
            box.alert = True
            box.label(text="Duality cannot render:", icon="ERROR")
            box.label(text=problem)
        col = layout.column()
        col.prop(props, "integrator")
        col.prop(props, "samples")
        col.prop(props, "time_limit")
        col.prop(props, "denoise")
        row = col.row(align=True)
        row.prop(props, "seed")
        row.prop(props, "use_animated_seed", text="", icon="TIME")


class DUALITY_RENDER_PT_sampling_advanced(DualityPanel, bpy.types.Panel):
    bl_label = "Advanced"
    bl_parent_id = "DUALITY_RENDER_PT_sampling"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = split(self.layout)
        layout.prop(context.scene.duality, "sampling_pattern")


class DUALITY_RENDER_PT_sampling_viewport(DualityPanel, bpy.types.Panel):
    bl_label = "Viewport"
    bl_parent_id = "DUALITY_RENDER_PT_sampling"

    def draw(self, context):
        layout = split(self.layout)
        props = context.scene.duality
        col = layout.column()
        col.prop(props, "viewport_integrator")
        col.prop(props, "viewport_samples", text="Samples")
        col.prop(props, "viewport_max_length")
        sub = col.column()
        sub.active = props.viewport_integrator == "BPT"
        sub.prop(props, "viewport_mis")
        col.prop(props, "viewport_start_resolution")
        col.prop(context.scene.render, "preview_pixel_size", text="Pixel Size")
        col.prop(props, "preview_samples")


def draw_view_technique(layout, props) -> None:
    """What the rendered viewport shows: Combined, one technique or the carrier map."""
    col = layout.column()
    col.prop(props, "viewport_show")
    if props.viewport_show == "TECHNIQUE":
        row = col.row(align=True)
        row.prop(props, "viewport_technique_s")
        row.prop(props, "viewport_technique_t")
        col.prop(props, "viewport_unweighted")
        s, t = props.viewport_technique_s, props.viewport_technique_t
        col.label(text=f"Path length {max(s + t - 1, 0)}: {s} light, {t} camera vertices")
    elif props.viewport_show == "CARRIER":
        col.prop(props, "technique_max_length")


class DUALITY_VIEW3D_PT_view(EnginePanel, bpy.types.Panel):
    """The rendered viewport's Duality panel (the 3D view's sidebar, N): which technique it shows."""
    bl_label = "Duality"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Duality"

    def draw(self, context):
        props = context.scene.duality
        layout = split(self.layout)
        layout.prop(props, "viewport_pause", icon="PAUSE")
        draw_view_technique(layout, props)
        layout.prop(props, "viewport_integrator")


class DUALITY_RENDER_PT_light_paths(DualityPanel, bpy.types.Panel):
    bl_label = "Light Paths"

    def draw(self, context):
        layout = split(self.layout)
        props = context.scene.duality
        col = layout.column()
        col.prop(props, "max_length")
        col.prop(props, "rr_start")
        sub = col.column()
        sub.active = props.integrator == "BPT"       # PT and LT have one technique per length
        sub.prop(props, "mis")


class DUALITY_RENDER_PT_technique_passes(DualityPanel, bpy.types.Panel):
    bl_label = "Technique Passes"
    bl_options = {"DEFAULT_CLOSED"}

    def draw_header(self, context):
        self.layout.prop(context.scene.duality, "technique_passes", text="")

    def draw(self, context):
        layout = split(self.layout)
        props = context.scene.duality
        layout.active = props.technique_passes
        col = layout.column()
        col.prop(props, "technique_max_length")
        col.prop(props, "technique_unweighted")
        from .passes import camera_has_lens, render_passes
        n = len(render_passes(props, camera_has_lens(context.scene.camera))) if props.technique_passes else 0
        col.label(text=f"{n} passes: s{{s}}_t{{t}} (s light, t camera vertices)")


class DUALITY_VIEWLAYER_PT_passes_data(EnginePanel, bpy.types.Panel):
    """The data passes Duality writes (addon.passes.DATA), under View Layer > Passes."""
    bl_label = "Data"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"
    bl_parent_id = "VIEWLAYER_PT_layer_passes"

    def draw(self, context):
        from .passes import DATA
        layout = split(self.layout)
        view_layer = context.view_layer
        col = layout.column(heading="Include", align=True)
        for attr, *_ in DATA:
            col.prop(view_layer, attr)
        cycles = getattr(view_layer, "cycles", None)
        if cycles is not None and hasattr(cycles, "denoising_store_passes"):
            col.prop(cycles, "denoising_store_passes", text="Denoising Data")


class DUALITY_RENDER_PT_pixel_filter(DualityPanel, bpy.types.Panel):
    """Cycles' pixel filter setting (the one a .blend file carries), which Duality renders."""
    bl_label = "Pixel Filter"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return super().poll(context) and hasattr(context.scene, "cycles")

    def draw(self, context):
        layout = split(self.layout)
        cyc = context.scene.cycles
        layout.prop(cyc, "pixel_filter_type", text="Type")
        if cyc.pixel_filter_type != "BOX":
            layout.prop(cyc, "filter_width", text="Width")


class DUALITY_RENDER_PT_performance(DualityPanel, bpy.types.Panel):
    bl_label = "Performance"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = split(self.layout)
        props = context.scene.duality
        cluster = bool(props.dask_scheduler.strip())
        col = layout.column()
        col.active = not cluster            # the cluster's workers render, not this machine's threads
        col.prop(props, "threads")
        col.prop(props, "parallel")
        layout.prop(props, "dask_scheduler")


class DUALITY_LIGHT_PT_light(EnginePanel, bpy.types.Panel):
    """Only the light settings Duality reads (what each version of Blender has)."""
    bl_label = "Light"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return context.light is not None and super().poll(context)

    def draw(self, context):
        layout = self.layout
        light = context.light
        layout.row().prop(light, "type", expand=True)
        layout.use_property_split = True
        col = layout.column()
        if hasattr(light, "use_temperature"):
            row = col.row(heading="Temperature")
            row.prop(light, "use_temperature", text="")
            sub = row.row()
            sub.active = light.use_temperature
            sub.prop(light, "temperature", text="")
        col.prop(light, "color")
        col.prop(light, "energy")
        for name in ("exposure", "normalize"):
            if hasattr(light, name):
                col.prop(light, name)
        col.separator()
        if light.type in {"POINT", "SPOT"}:
            col.prop(light, "shadow_soft_size", text="Radius")
            if hasattr(light, "use_soft_falloff"):
                col.prop(light, "use_soft_falloff")
        elif light.type == "SUN":
            col.prop(light, "angle")
        elif light.type == "AREA":
            col.prop(light, "shape")
            sub = col.column(align=True)
            if light.shape in {"SQUARE", "DISK"}:
                sub.prop(light, "size")
            else:
                sub.prop(light, "size", text="Size X")
                sub.prop(light, "size_y", text="Y")
        obj = context.object
        if obj is not None and hasattr(obj, "visible_camera"):
            # Cycles draws ray visibility in a panel of its own; Duality reads the camera flag
            col.separator()
            col.prop(obj, "visible_camera", text="Visible to Camera")


classes = (DUALITY_RENDER_PT_sampling, DUALITY_RENDER_PT_sampling_viewport, DUALITY_RENDER_PT_sampling_advanced,
           DUALITY_RENDER_PT_light_paths, DUALITY_RENDER_PT_technique_passes, DUALITY_RENDER_PT_pixel_filter,
           DUALITY_RENDER_PT_performance, DUALITY_LIGHT_PT_light, DUALITY_VIEW3D_PT_view,
           DUALITY_VIEWLAYER_PT_passes_data)


def _compatible_panels():
    out = []
    for name in dir(bpy.types):
        if name in EXCLUDE:
            continue
        cls = getattr(bpy.types, name, None)
        engines = getattr(cls, "COMPAT_ENGINES", None)
        if isinstance(engines, set) and ("BLENDER_RENDER" in engines or name in EXTRA):
            out.append(cls)
    return out


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for panel in _compatible_panels():
        if ENGINE not in panel.COMPAT_ENGINES:
            panel.COMPAT_ENGINES.add(ENGINE)
            _added.append(panel)


def unregister():
    while _added:
        _added.pop().COMPAT_ENGINES.discard(ENGINE)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
