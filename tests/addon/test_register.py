"""Registering the add-on: twice in one process, panels, settings, missing dependencies."""
from __future__ import annotations

import sys

import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402
from bpy.props import BoolProperty, IntProperty, PointerProperty  # noqa: E402


def _engine_registered():
    from addon.engine import DualityRenderEngine
    return DualityRenderEngine.is_registered


def _set_engine(scene):
    try:
        scene.render.engine = "DUALITY"
        return True
    except TypeError:
        return False


def test_register_unregister_twice(duality):
    """Unregister and register twice in one process; each state is complete and clean."""
    sc = S.empty_scene()
    generic = bpy.types.DATA_PT_lens             # a Blender panel that applies to every renderer
    eevee_surface = getattr(bpy.types, "EEVEE_MATERIAL_PT_surface", None)
    for _ in range(2):
        duality.unregister()
        assert not _engine_registered()
        assert not hasattr(bpy.types.Scene, "duality")
        assert getattr(bpy.types, "DUALITY_RENDER_PT_sampling", None) is None
        assert "DUALITY" not in generic.COMPAT_ENGINES
        if eevee_surface is not None:
            assert "DUALITY" not in eevee_surface.COMPAT_ENGINES
        sc.render.engine = "BLENDER_WORKBENCH"
        assert not _set_engine(sc)
        duality.unregister()                     # a second unregister is harmless

        duality.register()
        duality.register()                       # and so is a second register
        assert _engine_registered()
        assert hasattr(sc, "duality")
        assert getattr(bpy.types, "DUALITY_RENDER_PT_sampling", None) is not None
        assert "DUALITY" in generic.COMPAT_ENGINES
        if eevee_surface is not None:
            assert "DUALITY" in eevee_surface.COMPAT_ENGINES
        assert _set_engine(sc)
    # still renders after the cycles
    S.open_box("POINT")
    sc.render.resolution_x = sc.render.resolution_y = 16
    sc.duality.samples = 1
    bpy.ops.render.render()
    from addon.engine import LAST_RENDER
    assert LAST_RENDER["ok"] and LAST_RENDER["error"] is None


def test_cycles_panels_stay_hidden(duality):
    for name in dir(bpy.types):
        engines = getattr(getattr(bpy.types, name), "COMPAT_ENGINES", None)
        if isinstance(engines, set) and name.startswith("CYCLES_"):
            assert "DUALITY" not in engines, name
    assert "DUALITY" in bpy.types.RENDER_PT_format.COMPAT_ENGINES
    assert "DUALITY" in bpy.types.RENDER_PT_color_management.COMPAT_ENGINES
    assert "DUALITY" in bpy.types.DATA_PT_camera.COMPAT_ENGINES


def test_settings_defaults_and_core_settings(scene):
    d = scene.duality
    d.property_unset("integrator")
    assert d.integrator == "BPT"
    assert {i.identifier for i in d.bl_rna.properties["integrator"].enum_items} == {"PT", "LT", "BPT"}
    assert {i.identifier for i in d.bl_rna.properties["mis"].enum_items} == {"BALANCE", "POWER", "UNIFORM"}
    for name in ("samples", "max_length", "rr_start", "seed", "time_limit", "threads",
                 "technique_passes", "technique_max_length", "technique_unweighted"):
        assert name in d.bl_rna.properties, name
    d.integrator, d.mis, d.samples, d.max_length, d.seed = "LT", "POWER", 7, 5, 3
    d.technique_passes, d.technique_unweighted, d.time_limit, d.threads = True, True, 2.5, 1
    from addon.engine import settings_from_scene
    s = settings_from_scene(scene)
    assert (s.integrator, s.mis, s.spp, s.max_length, s.seed) == ("lt", "power", 7, 5, 3)
    assert s.technique_films and s.technique_unweighted and s.time_limit == 2.5 and s.threads == 1
    d.technique_passes = False
    assert not settings_from_scene(scene).technique_unweighted     # no films, no unweighted films
    assert {i.identifier for i in d.bl_rna.properties["parallel"].enum_items} == {"PROCESSES", "THREADS"}
    d.property_unset("parallel")
    assert d.parallel == "PROCESSES" and settings_from_scene(scene).parallel == "auto"
    d.parallel = "THREADS"
    assert settings_from_scene(scene).parallel == "threads"
    d.property_unset("parallel")
    assert {i.identifier for i in d.bl_rna.properties["sampling_pattern"].enum_items} == {"SOBOL", "RANDOM"}
    d.property_unset("sampling_pattern")
    assert d.sampling_pattern == "SOBOL" and settings_from_scene(scene).sampling_pattern == "sobol"
    d.sampling_pattern = "RANDOM"
    assert settings_from_scene(scene).sampling_pattern == "random"
    d.property_unset("sampling_pattern")


def test_settings_saved_under_their_earlier_names_open_under_the_new_ones(duality, tmp_path):
    """A file saved when the technique passes were called strategy passes opens with its
    values under the new names (and the old names are gone from the file's settings); a
    value saved under the new name is not overwritten."""
    from addon.properties import RENAMED

    class OldDualitySettings(bpy.types.PropertyGroup):
        strategy_passes: BoolProperty(default=False)
        strategy_max_length: IntProperty(default=4)
        strategy_unweighted: BoolProperty(default=False)
        samples: IntProperty(default=16)

    path = str(tmp_path / "saved_before_the_rename.blend")
    duality.unregister()
    try:
        bpy.utils.register_class(OldDualitySettings)
        bpy.types.Scene.duality = PointerProperty(type=OldDualitySettings)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        sc = bpy.context.scene
        sc.duality.strategy_passes, sc.duality.strategy_max_length = True, 7
        sc.duality.strategy_unweighted, sc.duality.samples = True, 5
        bpy.ops.wm.save_as_mainfile(filepath=path)
        del bpy.types.Scene.duality
        bpy.utils.unregister_class(OldDualitySettings)
    finally:
        duality.register()
    bpy.ops.wm.open_mainfile(filepath=path)
    d = bpy.context.scene.duality
    assert (d.technique_passes, d.technique_max_length, d.technique_unweighted, d.samples) == (True, 7, True, 5)
    from addon.properties import _stored
    assert not set(RENAMED) & set(_stored(d).keys())
    # both names saved: the new one is the user's latest choice
    _stored(d)["strategy_max_length"] = 3
    from addon.properties import migrate_renamed
    assert migrate_renamed(d) == ["strategy_max_length"] and d.technique_max_length == 7
    # a script using the earlier names sets the new settings
    d.strategy_passes, d.strategy_max_length, d.strategy_unweighted = False, 2, False
    assert (d.technique_passes, d.technique_max_length, d.technique_unweighted) == (False, 2, False)
    assert d.strategy_max_length == 2 and not set(RENAMED) & set(_stored(d).keys())


def test_missing_native_module_is_named(scene, monkeypatch):
    """With embreex unimportable the add-on still registers, and a render fails with a
    message naming the module."""
    import addon
    from addon import engine
    monkeypatch.setitem(sys.modules, "embreex", None)
    monkeypatch.setitem(sys.modules, "core.render", None)
    assert "embreex" in engine.dependency_problem()
    addon.unregister()
    addon.register()
    scene.render.engine = "DUALITY"
    S.open_box("POINT")
    with pytest.raises(RuntimeError, match="embreex"):
        bpy.ops.render.render()
    assert "embreex" in engine.LAST_RENDER["error"]
    monkeypatch.undo()
    assert engine.dependency_problem() is None
    bpy.ops.render.render()
    assert engine.LAST_RENDER["ok"]


class _Layout:
    """Stands in for a UILayout: checks every prop() names a real property of its data."""

    def __init__(self, seen):
        self.seen = seen
        self.use_property_split = self.use_property_decorate = self.active = self.alert = False

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.seen.append(name)

    def label(self, **kw):
        pass

    def separator(self, **kw):
        pass

    def column(self, **kw):
        return _Layout(self.seen)

    row = box = split = column


class _Context:
    def __init__(self, scene, light=None, obj=None):
        self.scene, self.light, self.object, self.engine = scene, light, obj, "DUALITY"
        self.view_layer = scene.view_layers[0]


def test_panels_draw_real_properties(scene):
    """Every Duality panel draws (for each light type) with properties that exist in this Blender."""
    from addon import ui
    seen = []
    for cls in ui.classes:
        for kind in ("POINT", "SPOT", "SUN", "AREA"):
            light = bpy.data.lights.new(kind.lower(), kind)
            ctx = _Context(scene, light, bpy.data.objects.new(kind.lower(), light))
            assert cls.poll(ctx)
            panel = type("P", (), {"layout": _Layout(seen)})()
            if hasattr(cls, "draw_header"):
                cls.draw_header(panel, ctx)
            cls.draw(panel, ctx)
    for name in ("integrator", "samples", "max_length", "mis", "technique_max_length", "threads", "energy", "size",
                 "visible_camera", "pixel_filter_type", "sampling_pattern", "viewport_integrator", "viewport_samples",
                 "viewport_mis", "viewport_show", "viewport_pause", "preview_samples", "preview_pixel_size",
                 "denoise", "use_pass_z", "use_pass_mist", "use_pass_normal", "use_pass_object_index", "dask_scheduler"):
        assert name in seen, name
