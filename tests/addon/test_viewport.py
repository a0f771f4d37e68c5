"""The rendered viewport's logic with the bpy module: the view's camera, what each depsgraph
update reads again, restarts, the sample count, and that the view converges to the render.

The session is driven as Blender drives it: view_update from a depsgraph_update_post
handler (where depsgraph.updates is valid), view_draw's view check with a context of the
view's region and matrices (the camera's own: calc_matrix_camera)."""
from __future__ import annotations

import gc
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402


class _Engine:
    """What the session asks of a RenderEngine: tag_redraw and a readable property."""
    is_preview = False

    def __init__(self):
        self.redraws = 0

    def tag_redraw(self):
        self.redraws += 1


class _Region:
    def __init__(self, width, height):
        self.width, self.height = width, height


class _View:
    def __init__(self, view_matrix, window_matrix, perspective="CAMERA"):
        self.view_matrix, self.window_matrix = view_matrix, window_matrix
        self.view_perspective = perspective


class _Context:
    preferences = None
    space_data = None

    def __init__(self, region, region_data):
        self.region, self.region_data = region, region_data


def camera_context(cam, width, height):
    """The context of a 3D view in camera view, its region the render's size."""
    dg = bpy.context.evaluated_depsgraph_get()
    window = cam.calc_matrix_camera(dg, x=width, y=height)
    return _Context(_Region(width, height), _View(cam.matrix_world.inverted(), window))


def wait_idle(session, timeout=300.0):
    loop = session.loop
    t0 = time.time()
    time.sleep(0.05)
    while time.time() - t0 < timeout:
        if loop.idle and loop.frame is not None or loop.error:
            return loop
        time.sleep(0.05)
    raise AssertionError("the viewport render did not finish")


@pytest.fixture
def box(scene):
    S.open_box("AREA_SQUARE")
    cam = S.camera((0, -4.5, 0.9), (0, 0, 0.7))
    scene.duality.viewport_start_resolution = 16
    scene.duality.viewport_samples = 4
    bpy.context.view_layer.update()
    return scene, cam


class _Driver:
    """A session updated as Blender updates it: view_update from the depsgraph handler."""

    def __init__(self, scene, cam, width=48, height=36):
        import weakref
        from addon import viewport
        self.engine = _Engine()
        self.session = viewport.ViewSession(viewport._redraw_of(self.engine), warn=lambda m: None)
        weakref.finalize(self.engine, self.session.loop.stop)     # as viewport.view_update
        self.context = camera_context(cam, width, height)
        self.scene = scene
        bpy.app.handlers.depsgraph_update_post.append(self._handler)
        self.session.update(bpy.context.evaluated_depsgraph_get(), self.context)

    def _handler(self, scene, depsgraph):
        self.session.update(depsgraph, self.context)

    def change(self, edit):
        """Apply `edit`, let the depsgraph evaluate it, wait for the render to end."""
        edit()
        bpy.context.view_layer.update()
        self.session.draw_view(self.context, bpy.context.evaluated_depsgraph_get())
        return wait_idle(self.session)

    def close(self):
        bpy.app.handlers.depsgraph_update_post.remove(self._handler)
        self.session.stop(5.0)


@pytest.fixture
def driver(box):
    d = _Driver(*box)
    wait_idle(d.session)
    yield d
    d.close()


def test_the_view_camera_sees_as_the_render_camera(scene):
    """view_camera on a camera view's matrices makes the camera export_camera makes of the
    camera object: world points land on the same raster positions (perspective with lens
    shift and a vertical sensor fit, orthographic), and they clip at the same depths."""
    from addon.export.camera import export_camera, film_from_render
    from addon.view_camera import region_camera
    from core.prepared import sensor
    cam = S.camera((0.3, -4.0, 1.2), (0, 0, 0.5), lens=42.0)
    cam.data.shift_x, cam.data.shift_y = 0.12, -0.07
    cam.data.clip_start, cam.data.clip_end = 0.5, 30.0
    pts = np.random.default_rng(1).uniform(-1, 1, (50, 3)).astype(np.float32)
    for kind, fit, (w, h) in (("PERSP", "AUTO", (64, 40)), ("PERSP", "VERTICAL", (40, 64)), ("ORTHO", "AUTO", (64, 40))):
        cam.data.type, cam.data.sensor_fit, cam.data.ortho_scale = kind, fit, 3.0
        scene.render.resolution_x, scene.render.resolution_y = w, h
        bpy.context.view_layer.update()
        ctx = camera_context(cam, w, h)
        view_cam = region_camera(ctx.region_data, w, h)
        from_view = sensor(view_cam).raster(pts)
        render_cam = export_camera(cam, scene.render, film_from_render(scene.render), print)
        from_render = sensor(render_cam).raster(pts)
        assert np.allclose(from_view, from_render, atol=2e-3 * max(w, h)), kind
        # the ortho view starts on its near plane and clips from there
        moved = float(np.dot(np.subtract(view_cam.position, render_cam.position), cam.matrix_world.col[2][:3]) * -1)
        assert np.isclose(view_cam.clip_start + moved, 0.5, rtol=1e-4), kind
        assert np.isclose(view_cam.clip_end + moved, 30.0, rtol=1e-4), kind
    # a wide clipping range: the float32 matrix loses its far plane, the camera's own is kept
    from addon.view_camera import view_clip
    cam.data.type, cam.data.clip_start, cam.data.clip_end = "PERSP", 0.001, 1e5
    bpy.context.view_layer.update()
    ctx = camera_context(cam, 64, 40)
    assert view_clip(ctx, scene) == pytest.approx((0.001, 1e5))
    exact = region_camera(ctx.region_data, 64, 40, clip=view_clip(ctx, scene))
    assert (exact.clip_start, exact.clip_end) == pytest.approx((0.001, 1e5))


def test_the_render_region_of_the_camera_view_is_the_renders_border(box):
    """In camera view the scene's Render Region is found within the camera frame: with the
    frame filling the view it is the border an F12 render crops to, and the view renders
    that window alone. A free view's own render region is read from the 3D view."""
    from addon.export.camera import film_from_render
    from addon.viewport import view_border
    from addon.view_camera import render_region
    scene, cam = box
    r = scene.render
    r.resolution_x, r.resolution_y = 48, 36
    r.use_border, r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = True, 0.25, 0.75, 0.1, 0.6
    ctx = camera_context(cam, 48, 36)
    assert render_region(view_border(ctx, scene), 48, 36) == film_from_render(r).crop
    driver = _Driver(scene, cam)
    try:
        frame = wait_idle(driver.session).frame
        assert frame.rgba.shape == (18, 24, 4)
        assert np.allclose(frame.window, (0.25, 0.1, 0.75, 0.6), atol=1 / 36)
    finally:
        driver.close()

    class Space:
        use_render_border = True
        render_border_min_x, render_border_min_y, render_border_max_x, render_border_max_y = 0.5, 0.0, 1.0, 0.5
    ctx.region_data.view_perspective, ctx.space_data = "PERSP", Space()
    assert render_region(view_border(ctx, scene), 40, 20) == (20, 10, 40, 20)


def _edit_mesh(name):
    mesh = bpy.data.objects[name].data
    mesh.vertices[0].co.z += 0.05
    mesh.update()


def test_updates_read_again_only_what_changed(driver):
    """A moved object re-exports without reading a mesh and moves its Embree geometry; a
    material edit keeps Embree; a mesh edit reads that mesh alone (and moves its geometry
    while the triangle count stays); a new object builds Embree anew; a camera move and a
    changed setting restart the render without exporting; a selection does nothing."""
    s, loop = driver.session, driver.session.loop
    assert sorted(s.exports[-1]) == ["back", "block", "floor", "left", "right"]
    builds, moves, exports = loop.accel_builds, loop.accel_moves, len(s.exports)

    driver.change(lambda: setattr(bpy.data.objects["block"], "location", (0.1, 0.0, 0.0)))
    assert len(s.exports) == exports + 1 and s.exports[-1] == []
    assert (loop.accel_builds, loop.accel_moves) == (builds, moves + 1)

    green = bpy.data.materials["green"].node_tree.nodes["Diffuse BSDF"].inputs["Color"]
    driver.change(lambda: setattr(green, "default_value", (0.1, 0.2, 0.8, 1.0)))
    assert len(s.exports) == exports + 2 and s.exports[-1] == []
    assert (loop.accel_builds, loop.accel_moves) == (builds, moves + 1)    # the same triangles: kept

    driver.change(lambda: _edit_mesh("block"))
    assert s.exports[-1] == ["block"]
    assert (loop.accel_builds, loop.accel_moves) == (builds, moves + 2)

    def add_cube():
        bpy.ops.mesh.primitive_cube_add(size=0.2, location=(0.3, 0.3, 0.3))
    driver.change(add_cube)
    assert loop.accel_builds == builds + 1

    exports, restarts = len(s.exports), loop.restarts
    cam = driver.scene.camera
    cam.location.x += 0.1
    bpy.context.view_layer.update()
    driver.context = camera_context(cam, 48, 36)
    driver.session.draw_view(driver.context, bpy.context.evaluated_depsgraph_get())
    wait_idle(s)
    assert len(s.exports) == exports and loop.restarts == restarts + 1

    driver.change(lambda: setattr(driver.scene.duality, "viewport_max_length", 3))
    assert len(s.exports) == exports and loop.restarts == restarts + 2

    driver.change(lambda: bpy.data.objects["block"].select_set(True))
    assert len(s.exports) == exports and loop.restarts == restarts + 2


def test_images_are_read_once_and_again_when_they_change(driver):
    """The images of materials and of the world are read by the export that first meets
    them: a moved object reads none again, the Embree geometry and the texels are kept; an
    image whose pixels changed is the one read again."""
    s, loop = driver.session, driver.session.loop
    px = np.full((4, 8, 4), 0.5, np.float32)
    wood, sky = S.image_from_pixels("wood", px), S.image_from_pixels("sky", px)

    def texture_and_sky():
        bpy.data.objects["floor"].material_slots[0].material = S.textured_material("wood", wood)
        world = bpy.data.worlds.new("sky") if driver.scene.world is None else driver.scene.world
        driver.scene.world = world
        world.use_nodes = True
        env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
        env.image = sky
        world.node_tree.links.new(env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    driver.change(texture_and_sky)
    assert sorted(s.images_read[-1]) == ["sky", "wood"]
    texels = loop.prepared_scene.geometry.tex_texels
    driver.change(lambda: setattr(bpy.data.objects["block"], "location", (0.1, 0.0, 0.0)))
    assert s.images_read[-1] == [] and loop.accel_moves >= 1
    assert loop.prepared_scene.geometry.tex_texels is texels

    def repaint():        # as painting does: new pixels, the image tagged for the depsgraph
        wood.pixels.foreach_set(np.full(px.size, 0.8, np.float32))
        wood.update_tag()
    driver.change(repaint)
    assert s.images_read[-1] == ["wood"]
    assert loop.prepared_scene.geometry.tex_texels is not texels


def test_the_view_refines_to_its_sample_count_and_waits(driver):
    """Passes at a coarser resolution first, then samples at the view's until the viewport's
    sample count: then the loop waits (no more passes) and the header says how far it is."""
    s, loop = driver.session, driver.session.loop
    driver.change(lambda: setattr(driver.scene.duality, "viewport_samples", 7))
    frame = loop.frame
    assert frame.level == 1 and frame.spp == 7 and frame.rgba.shape == (36, 48, 4)
    assert np.isfinite(frame.rgba).all() and frame.rgba[..., :3].mean() > 0
    passes = loop.passes
    time.sleep(0.6)
    assert loop.passes == passes and loop.idle
    assert "Sample 7/7" in s.header(driver.scene)
    assert driver.engine.redraws >= 2


def _block_means(img, k=6):
    h, w = img.shape[:2]
    return img[: h // k * k, : w // k * k, :3].reshape(h // k, k, w // k, k, 3).mean(axis=(1, 3))


def test_the_view_converges_to_the_render(box):
    """The viewport's image (the camera view at the render's size) and F12 renders agree
    as two independent estimates do: the view's difference to a render is no larger than
    that of two renders with different seeds."""
    from addon.engine import LAST_RENDER
    scene, cam = box
    d = scene.duality
    d.integrator = d.viewport_integrator = "PT"
    d.max_length = d.viewport_max_length = 4
    d.samples = d.viewport_samples = 32
    w, h = scene.render.resolution_x, scene.render.resolution_y = 48, 36
    renders = []
    for seed in (1, 2):
        d.seed = seed
        bpy.ops.render.render()
        renders.append(LAST_RENDER["result"].image)
    driver = _Driver(scene, cam, w, h)
    try:
        view = wait_idle(driver.session).frame
        assert view.spp == 32
        image = view.rgba[::-1, :, :3]                  # bottom row first -> top row first
    finally:
        driver.close()
    noise = np.sqrt(np.mean((_block_means(renders[0]) - _block_means(renders[1])) ** 2))
    diff = np.sqrt(np.mean((_block_means(image) - _block_means(renders[0])) ** 2))
    assert diff < 1.6 * noise, (diff, noise)


def test_technique_view_and_carrier_map(box):
    """The technique view shows the MIS-weighted technique (s, t) the render's pass holds,
    and in the box lit from above the carrier map colours most lit pixels as next-event
    estimation of direct light, (s, t) = (1, 2)."""
    from addon.engine import LAST_RENDER
    from addon.progressive import carrier_color
    scene, cam = box
    d = scene.duality
    d.integrator = d.viewport_integrator = "PT"
    d.max_length = d.viewport_max_length = 4
    d.samples = d.viewport_samples = 16
    d.technique_passes, d.technique_max_length = True, 3
    w, h = scene.render.resolution_x, scene.render.resolution_y = 48, 36
    renders = []
    for seed in (1, 2):
        d.seed = seed
        bpy.ops.render.render()
        renders.append(LAST_RENDER["result"].techniques[(1, 2)])
    d.viewport_show, d.viewport_technique_s, d.viewport_technique_t = "TECHNIQUE", 1, 2
    driver = _Driver(scene, cam, w, h)
    try:
        view = wait_idle(driver.session).frame.rgba[::-1, :, :3]
        assert "Technique s=1 t=2" in driver.session.header(scene)
        driver.change(lambda: setattr(d, "viewport_show", "CARRIER"))
        carriers = driver.session.loop.frame.rgba[::-1, :, :3]
    finally:
        driver.close()
    noise = np.sqrt(np.mean((_block_means(renders[0]) - _block_means(renders[1])) ** 2))
    diff = np.sqrt(np.mean((_block_means(view) - _block_means(renders[0])) ** 2))
    assert diff < 1.6 * noise, (diff, noise)
    lit = np.any(carriers > 0, axis=2)                  # the rest: the empty world around the box
    direct = np.all(np.isclose(carriers, carrier_color(1, 2)), axis=2)
    assert lit.mean() > 0.2 and direct[lit].mean() > 0.8


def test_data_blocks_are_sorted_without_id_type():
    """Blender 3.4's data-blocks have no id_type: their RNA class names the kind."""
    from addon.view_updates import id_type, sort_updates

    class Light:
        pass

    class AreaLight(Light):
        name = "key"

    class Update:
        id, is_updated_geometry, is_updated_transform, is_updated_shading = AreaLight(), False, False, True
    assert id_type(AreaLight()) == "LIGHT" and id_type(bpy.data.objects.new("o", None)) == "OBJECT"
    assert sort_updates([Update()]).export


def test_carrier_map_picks_the_brightest_technique():
    from addon.progressive import carrier_color, carrier_map
    a = np.zeros((2, 2, 3), np.float32)
    b = np.zeros((2, 2, 3), np.float32)
    a[0, 0] = 1.0
    b[0, 1] = 1.0
    a[1, 0], b[1, 0] = 0.2, 0.3
    out = carrier_map({(0, 2): a, (1, 1): b}, 1.0)
    assert np.allclose(out[0, 0], carrier_color(0, 2)) and np.allclose(out[0, 1], carrier_color(1, 1))
    assert np.allclose(out[1, 0], carrier_color(1, 1)) and np.all(out[1, 1] == 0)
    assert not np.allclose(carrier_color(0, 2), carrier_color(1, 1))


def test_the_loop_ends_when_the_engine_is_freed(box):
    """Blender frees the engine when the view leaves Rendered shading: the loop, holding no
    reference to it, sees it gone and ends, even in the middle of a pass or paused (the
    bound only catches a loop that never ends; the test prints how long it took)."""
    scene, cam = box
    scene.duality.viewport_samples = 0                   # no end: only the engine's end stops it
    driver = _Driver(scene, cam)
    loop = driver.session.loop
    try:
        t0 = time.time()
        while loop.frame is None and time.time() - t0 < 300:
            time.sleep(0.05)
        scene.duality.viewport_pause = True              # a paused loop waits without a timeout
        while not loop.paused and time.time() - t0 < 300:
            time.sleep(0.02)
        driver.engine = None
        gc.collect()
        t0 = time.time()
        while loop.alive and time.time() - t0 < 30.0:
            time.sleep(0.02)
        print(f"the loop ended {time.time() - t0:.2f} s after the engine was freed")
        assert not loop.alive
    finally:
        driver.close()


def test_a_scene_that_cannot_render_is_said_in_the_header(scene):
    """A view of nothing: the header says why; nothing is raised into Blender's redraw."""
    from addon import viewport
    cam = S.camera((0, -4, 1), (0, 0, 0))
    engine = _Engine()
    stats = []
    engine.update_stats = lambda a, b: stats.append(b)
    ctx = camera_context(cam, 32, 24)
    viewport.view_update(engine, ctx, bpy.context.evaluated_depsgraph_get())
    assert stats and "nothing to render" in stats[-1]
    engine._view_session.stop(2.0)


def test_pause_holds_the_view_and_goes_on_from_there(driver):
    """Viewport > Pause: the loop holds after its pass (no Python runs in it meanwhile, so a
    script may call Blender's screenshot operator); unpaused, it goes on to the sample count
    without starting over. Another scene's Pause holds only its own views."""
    s, loop = driver.session, driver.session.loop
    d = driver.scene.duality
    d.viewport_samples = 0                      # no end: only the pause holds it
    driver.session.draw_view(driver.context, bpy.context.evaluated_depsgraph_get())
    t0 = time.time()
    while (loop.frame is None or loop.frame.level != 1) and time.time() - t0 < 300:
        time.sleep(0.02)
    other = bpy.data.scenes.new("other")
    other.duality.viewport_pause = True
    time.sleep(0.3)
    assert not loop.paused and loop.passes > 0
    bpy.data.scenes.remove(other)
    d.viewport_pause = True
    while not loop.paused and time.time() - t0 < 300:
        time.sleep(0.02)
    held, passes = loop.frame, loop.passes
    time.sleep(0.5)
    assert loop.paused and loop.passes == passes and loop.frame is held
    assert "Paused" in s.header(driver.scene)
    restarts = loop.restarts
    d.viewport_pause = False
    while loop.frame.spp <= held.spp and time.time() - t0 < 300:
        time.sleep(0.02)
    assert loop.restarts == restarts and loop.frame.spp > held.spp     # on from the held frame


def test_hiding_renaming_and_the_film_change_what_is_exported(driver):
    """A hidden object leaves the view; Film > Transparent (set from a script, without an
    update) exports the world again; a renamed object's edited mesh is read again under
    its new name, and nothing else is."""
    s = driver.session
    driver.change(lambda: setattr(bpy.data.objects["left"], "hide_viewport", True))
    assert "left" not in {m.name for m in s.exported.scene.meshes}
    exports = len(s.exports)
    driver.change(lambda: setattr(driver.scene.render, "film_transparent", True))
    assert len(s.exports) == exports + 1 and s.exports[-1] == []
    driver.change(lambda: setattr(bpy.data.objects["block"], "name", "cube"))
    driver.change(lambda: _edit_mesh("cube"))
    assert s.exports[-1] == ["cube"]


def test_the_kernels_load_before_the_first_frame(scene, monkeypatch):
    """A file rendering with Duality loads (load_post), and the viewport's kernels load in
    a background thread; changing the viewport's integrator loads that one's. Nothing
    happens in background mode, nor for a scene rendering with another engine."""
    from addon import warmup
    monkeypatch.setattr(warmup, "_STARTED", set())
    monkeypatch.setattr(warmup, "_THREADS", [])
    assert warmup.warm_for([scene]) is None                 # background mode: the bpy module
    monkeypatch.setattr(warmup, "background", lambda: False)
    scene.render.engine = "CYCLES"
    warmup._on_load()
    assert warmup._THREADS == []
    scene.render.engine = "DUALITY"
    warmup._on_load()
    (thread,) = warmup._THREADS
    thread.join(600)
    assert warmup._STARTED == {"pt"} and not thread.is_alive()
    warmup._on_load()                                       # loaded: nothing to do
    assert warmup._THREADS == [thread]
    scene.duality.viewport_integrator = "BPT"
    (second,) = warmup._THREADS                             # the finished one is dropped
    assert second is not thread and warmup._STARTED == {"pt", "bpt"}
    second.join(600)
    # an integrator whose load failed is tried again
    monkeypatch.setattr(warmup, "core_import", lambda *a: lambda integrators: ())
    scene.duality.viewport_integrator = "LT"
    warmup._THREADS[-1].join(60)
    assert warmup._STARTED == {"pt", "bpt"}


def test_this_blenders_gpu_module_has_what_the_display_draws_with():
    """display.py's calls exist in this Blender (the bpy module cannot draw: no window):
    a half-float texture format, the engine's display space shader, the texture preset
    and the blend modes; the 3D view's region data and render region."""
    import inspect
    import re

    import gpu
    from gpu_extras.presets import draw_texture_2d
    assert re.search(r"\bRGBA16F\b", gpu.types.GPUTexture.__doc__)       # its list of formats
    assert list(inspect.signature(draw_texture_2d).parameters)[:4] == ["texture", "position", "width", "height"]
    assert "ALPHA_PREMULT" in gpu.state.blend_set.__doc__
    functions = bpy.types.RenderEngine.bl_rna.functions.keys()
    assert {"bind_display_space_shader", "unbind_display_space_shader", "view_update", "view_draw"} <= set(functions)
    assert {"view_matrix", "window_matrix", "view_perspective"} <= set(bpy.types.RegionView3D.bl_rna.properties.keys())
    assert {"use_render_border", "render_border_min_x"} <= set(bpy.types.SpaceView3D.bl_rna.properties.keys())
    assert "preview_pixel_size" in bpy.types.RenderSettings.bl_rna.properties.keys()
