"""Rendering through bpy.ops.render.render: passes, camera and border exactness, progress,
cancel (Esc), and the multilayer EXR Blender writes."""
from __future__ import annotations

import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402


def _technique_names(integrator, max_length, unweighted):
    from core.imageio import technique_name
    from core.render import technique_list
    sts = technique_list(max_length, integrator.lower())
    return [technique_name(s, t) for s, t in sts] + ([technique_name(s, t, True) for s, t in sts] if unweighted else [])


@pytest.mark.parametrize("kind", ["AREA_SQUARE", "POINT", "EMISSION"])
@pytest.mark.parametrize("integrator", ["PT", "LT", "BPT"])
def test_passes_exist_and_sum_to_combined(scene, kind, integrator):
    """Every technique pass is in the EXR under its s{s}_t{t} name, and with passes up to the
    maximum path length the MIS-weighted passes add up to Combined."""
    from addon.engine import LAST_RENDER
    S.open_box(kind)
    d = scene.duality
    d.integrator, d.samples, d.max_length = integrator, 2, 4
    d.technique_passes, d.technique_max_length, d.technique_unweighted = True, 4, True
    layers = S.render_to_exr(scene)
    assert LAST_RENDER["ok"] and not LAST_RENDER["cancelled"]
    names = _technique_names(integrator, 4, True)
    assert LAST_RENDER["passes"] == ["Combined"] + names
    in_file = {k.split(".")[1] for k in layers}
    assert in_file == {"Combined"} | set(names)
    if integrator == "PT":
        assert all(int(n.split("_")[0][1:]) <= 1 for n in names)        # PT: s = 0, 1 only
    if integrator == "LT":
        assert all(n.split("_")[1] == "t1" for n in names)               # LT: t = 1 only
    combined = S.rgb(layers, "ViewLayer", "Combined")
    assert combined.shape == (24, 24, 3) and combined.mean() > 0
    weighted = sum(S.rgb(layers, "ViewLayer", n) for n in names if not n.endswith("_unweighted"))
    np.testing.assert_allclose(weighted, combined, rtol=1e-4, atol=1e-4 * combined.mean())
    np.testing.assert_allclose(weighted.sum(), combined.sum(), rtol=1e-4)
    assert np.all(layers["ViewLayer.Combined.A"] == 1.0)


def test_passes_registered_for_compositor(scene):
    """update_render_passes: the Render Layers node lists the technique passes, following
    the settings."""
    if hasattr(scene, "compositing_node_group"):          # Blender >= 5.0
        tree = bpy.data.node_groups.new("comp", "CompositorNodeTree")
        scene.compositing_node_group = tree
    else:
        scene.use_nodes = True
        tree = scene.node_tree
    node = tree.nodes.new("CompositorNodeRLayers")
    node.scene = scene

    def outputs():
        return [o.name for o in node.outputs if o.enabled]

    d = scene.duality
    d.technique_passes, d.technique_max_length, d.integrator = False, 2, "BPT"
    assert "s1_t1" not in outputs()
    d.technique_passes = True
    assert [o for o in outputs() if o.startswith("s")] == _technique_names("BPT", 2, False)
    d.technique_unweighted = True
    d.integrator = "PT"
    assert [o for o in outputs() if o.startswith("s")] == _technique_names("PT", 2, True)


CAMERAS = [
    dict(width=24, height=16),
    dict(width=16, height=24),
    dict(width=20, height=12, aspect_x=2.0),
    dict(width=12, height=20, aspect_y=1.5),
    dict(width=20, height=14, shift=(0.1, -0.05)),
    dict(width=20, height=14, fit="VERTICAL"),
    dict(width=14, height=20, fit="HORIZONTAL", shift=(0.05, 0.1)),
]


@pytest.mark.parametrize("cam", CAMERAS, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_camera_matches_blender_view_plane(scene, cam):
    """Emissive cells laid on Blender's pixel grid: with PT and direct emission only the image
    is exact, so sensor fit, pixel aspect, shift and orientation are checked to the pixel."""
    scene.duality.integrator, scene.duality.samples = "PT", 2
    expected = S.pixel_grid_scene(**cam)
    img = S.rgb(S.render_to_exr(scene), "ViewLayer", "Combined")
    np.testing.assert_allclose(img[..., 0], expected, atol=1e-5)


@pytest.mark.parametrize("crop_to_border", [False, True])
def test_border_render(scene, crop_to_border):
    """Border render: Blender's truncated pixel window, cropped or placed in the full frame."""
    from addon.engine import LAST_RENDER
    scene.duality.integrator, scene.duality.samples = "PT", 1
    expected = S.pixel_grid_scene(width=30, height=20)
    r = scene.render
    r.use_border, r.use_crop_to_border = True, crop_to_border
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.13, 0.71, 0.26, 0.93
    layers = S.render_to_exr(scene)
    # Blender: x from int(0.13 * 30) = 3 to int(0.71 * 30) = 21; y from the bottom int(0.26 * 20) = 5
    # to int(0.93 * 20) = 18, i.e. rows 2 .. 15 counted from the top
    x0, y0, x1, y1 = 3, 2, 21, 15
    assert LAST_RENDER["crop"] == (x0, y0, x1, y1) and LAST_RENDER["size"] == (18, 13)
    img = S.rgb(layers, "ViewLayer", "Combined")[..., 0]
    if crop_to_border:
        assert img.shape == (13, 18)
        np.testing.assert_allclose(img, expected[y0:y1, x0:x1], atol=1e-5)
    else:
        full = np.zeros_like(expected)
        full[y0:y1, x0:x1] = expected[y0:y1, x0:x1]
        assert img.shape == (20, 30)
        np.testing.assert_allclose(img, full, atol=1e-5)


def test_every_view_layer_gets_its_passes(scene):
    S.open_box("POINT")
    scene.view_layers.new("Second")
    scene.duality.samples, scene.duality.technique_passes, scene.duality.technique_max_length = 1, True, 2
    names = {k.rsplit(".", 1)[0] for k in S.render_to_exr(scene)}
    for layer in ("ViewLayer", "Second"):
        assert {f"{layer}.{p}" for p in ["Combined"] + _technique_names("BPT", 2, False)} <= names


def test_resolution_percentage(scene):
    from addon.engine import LAST_RENDER
    S.open_box("POINT")
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 50, 30, 50
    scene.duality.samples = 1
    img = S.rgb(S.render_to_exr(scene), "ViewLayer", "Combined")
    assert img.shape == (15, 25, 3) and LAST_RENDER["frame"] == (25, 15)


def _slow_scene(scene, samples=2000):
    S.open_box("AREA_SQUARE")
    scene.render.resolution_x = scene.render.resolution_y = 32
    d = scene.duality
    d.integrator, d.samples, d.max_length = "BPT", samples, 6


def test_progressive_updates_and_stats(scene):
    """The image is updated while rendering, and the stats line shows samples, rays/s and
    the time remaining (the engine keeps its update_stats lines in LAST_RENDER)."""
    from addon import engine
    _slow_scene(scene, samples=300)
    bpy.ops.render.render()
    rec = engine.LAST_RENDER
    assert rec["ok"]
    # the first batch is shown at once, then at most every UPDATE_INTERVAL; a second update
    # is certain only when the render outlasts a few intervals (300 spp here: ~2 s idle, 21 batches)
    wall = rec["stats"]["wall_seconds"]
    lower = 2 if wall >= 3 * engine.UPDATE_INTERVAL else 1
    assert lower <= rec["image_updates"] <= 1 + wall / engine.UPDATE_INTERVAL, (rec["image_updates"], wall)
    sampling = [s for s in rec["status"] if "Sample" in s]
    assert len(sampling) > 2 and "rays/s" in sampling[-1] and "Remaining" in sampling[0]
    assert "Sample 300/300" in sampling[-1]
    assert rec["status"][-1].startswith("Duality BPT | Done | 300 spp")


def test_cancel_returns_quickly_and_next_render_works(scene, monkeypatch):
    """test_break turning true mid-render stops it within a second; the next render works."""
    from addon import engine
    _slow_scene(scene)
    state = {"t0": None}

    def cancel_requested(eng):
        if state["t0"] is None:
            state["t0"] = time.perf_counter()
        state["last"] = time.perf_counter() - state["t0"]
        return state["last"] > 0.5

    monkeypatch.setattr(engine, "cancel_requested", cancel_requested)
    t = time.perf_counter()
    bpy.ops.render.render()
    elapsed = time.perf_counter() - t
    rec = engine.LAST_RENDER
    assert rec["ok"] and rec["cancelled"]
    assert rec["result"].spp < 2000
    assert elapsed < 0.5 + 1.0 + rec["stats"]["export_seconds"] + rec["stats"]["prepare_seconds"], elapsed

    # Esc during the export stops before any sampling
    state["t0"] = time.perf_counter() - 10
    bpy.ops.render.render()
    assert engine.LAST_RENDER["cancelled"] and engine.LAST_RENDER["result"] is None

    monkeypatch.undo()
    scene.duality.samples = 2
    bpy.ops.render.render()
    rec = engine.LAST_RENDER
    assert rec["ok"] and not rec["cancelled"] and rec["result"].spp == 2


def test_time_limit(scene):
    from addon import engine
    _slow_scene(scene)
    scene.duality.time_limit = 0.4
    t = time.perf_counter()
    bpy.ops.render.render()
    assert time.perf_counter() - t < 3.0
    rec = engine.LAST_RENDER
    assert rec["ok"] and 1 <= rec["result"].spp < 2000 and rec["result"].spp == int(rec["result"].spp)


def test_a_render_bigger_than_the_memory_is_refused_before_blender_allocates_it(scene, monkeypatch):
    """7680x4320 with technique passes on a machine with 8 GB free: the films and Blender's
    passes are estimated after the export and the render refused with the estimate and
    what to turn off, before any render result is asked of Blender."""
    import core.render
    from addon import engine
    monkeypatch.setattr(core.render, "available_memory", lambda: 8 * 2 ** 30)
    S.open_box("AREA_SQUARE")
    scene.render.resolution_x, scene.render.resolution_y = 7680, 4320
    d = scene.duality
    d.technique_passes, d.technique_unweighted, d.technique_max_length = True, True, 4
    with pytest.raises(RuntimeError, match="not enough memory"):
        bpy.ops.render.render()
    rec = engine.LAST_RENDER
    msg = rec["error"]
    assert rec["size"] is None and rec["result"] is None           # no result was begun
    assert "7680x4320" in msg and "8.0 GB is available" in msg and "Blender's passes" in msg, msg
    assert "Technique Passes" in msg and "Unweighted" in msg and "Max Pass Length" in msg, msg
    films = core.render.estimate_bytes(engine.settings_from_scene(scene), 7680, 4320)
    passes = engine.blender_pass_bytes(7680, 4320, 28)
    assert f"{(films + passes) / 2 ** 30:.1f} GB" in msg, msg
    monkeypatch.undo()
    scene.render.resolution_x = scene.render.resolution_y = 16
    bpy.ops.render.render()
    assert engine.LAST_RENDER["ok"]
