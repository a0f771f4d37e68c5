"""Run inside Blender's window (xvfb-run blender FILE --python viewport_window.py): a user's
session with the rendered viewport, step by step on a timer, as test_viewport_window reads it.

It switches the first 3D view to camera view and Rendered shading, screenshots the view at
a few sample counts (and in Solid shading first; Viewport > Pause holds the render
meanwhile), moves the camera and then an object, goes back to Solid, renders the previews
of a material, the world and a light, and quits. Each step prints one `VIEWPORT {json}` line; the
screenshots go to $VIEWPORT_OUT. Nothing is asserted here."""
import json
import os
import sys
import threading
import time
import traceback

import bpy

OUT = os.environ["VIEWPORT_OUT"]
EARLY, LATE, REFERENCE = 2, 16, 128           # samples per pixel of the screenshots
TIMEOUT = float(os.environ.get("VIEWPORT_TIMEOUT", "600"))
state = {"step": "start", "t": time.time(), "t0": time.time()}


def say(**values):
    print("VIEWPORT " + json.dumps(values), flush=True)


def view3d():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                return window, area
    return None, None


def shot(name):
    """Screenshot the 3D view, the render paused and the kernels loaded meanwhile: Blender's
    screenshot operator, called from Python, redraws the window while another Python thread
    may run, which Blender's Python integration does not support (it can crash Blender)."""
    window, area = view3d()
    path = os.path.join(OUT, name)
    warmup = sys.modules.get("duality.warmup")
    for thread in warmup._THREADS if warmup else ():   # the kernels loading: a thread too
        thread.join()
    lp = loop()
    bpy.context.scene.duality.viewport_pause = True
    t0 = time.time()
    while lp is not None and lp.alive and not lp.paused and time.time() - t0 < 120:
        time.sleep(0.01)
    with bpy.context.temp_override(window=window, area=area):
        bpy.ops.screen.screenshot_area(filepath=path)
    bpy.context.scene.duality.viewport_pause = False
    return path


def loop():
    viewport = sys.modules.get("duality.viewport")
    sessions = list(viewport._SESSIONS) if viewport else []
    live = [s.loop for s in sessions if s.loop.alive]
    return live[0] if live else None


def render_threads():
    return [t.name for t in threading.enumerate() if t.name == "duality-viewport"]


def go(step):
    state["step"], state["t"] = step, time.time()


def step_start(window, area, space, scene, lp, frame):
    shading = [i.identifier for i in space.shading.bl_rna.properties["type"].enum_items]
    space.overlay.show_overlays = False
    space.region_3d.view_perspective = "CAMERA"
    scene.render.preview_pixel_size = "2"
    scene.duality.viewport_samples = REFERENCE
    say(step="start", shading=shading)
    go("solid")
    return 0.5


def step_solid(window, area, space, scene, lp, frame):
    say(step="solid", shot=shot("solid.png"))
    space.shading.type = "RENDERED"
    go("first")
    return 0.05


def step_first(window, area, space, scene, lp, frame):
    if frame is None:
        return 0.05
    say(step="first", seconds=time.time() - state["t"], level=frame.level)
    go("early")
    return step_samples(window, area, space, scene, lp, frame)


def step_samples(window, area, space, scene, lp, frame):
    step = state["step"]
    want = {"early": EARLY, "late": LATE, "reference": REFERENCE}[step]
    if frame is None or frame.level != 1 or frame.spp < want:
        return 0.05
    say(step=step, spp=frame.spp, shot=shot(step + ".png"), restarts=lp.restarts)
    go({"early": "late", "late": "reference", "reference": "move"}[step])
    return 0.05


def step_move(window, area, space, scene, lp, frame):
    state["restarts"], state["old_frame"], state["coarse"] = lp.restarts, frame, None
    scene.camera.location.x += 0.3
    go("moved")
    return 0.02


def step_moved(window, area, space, scene, lp, frame):
    if state["coarse"] is None and frame is not None and frame is not state["old_frame"]:
        state["coarse"] = time.time() - state["t"]
    if lp.restarts == state["restarts"] or frame is None or frame.level != 1:
        return 0.02
    say(step="moved", spp=frame.spp, restarts=lp.restarts - state["restarts"], shot=shot("moved.png"),
        seconds=time.time() - state["t"], first_seconds=state["coarse"])
    session = [s for s in sys.modules["duality.viewport"]._SESSIONS if s.loop is lp][0]
    state["exports"], state["restarts"] = len(session.exports), lp.restarts
    state["session"] = session
    obj = [o for o in scene.objects if o.type == "MESH"][0]
    obj.location.x += 0.05                  # a moved object: the scene again, no mesh read
    go("object")
    return 0.05


def step_object(window, area, space, scene, lp, frame):
    if lp.restarts == state["restarts"]:
        return 0.05
    session = state["session"]
    say(step="object", exports=len(session.exports) - state["exports"], meshes_read=session.exports[-1])
    space.shading.type = "SOLID"
    go("solid_again")
    return 0.02


def step_solid_again(window, area, space, scene, lp, frame):
    if render_threads() and time.time() - state["t"] < 10:
        return 0.02
    say(step="solid_again", seconds=time.time() - state["t"], threads=render_threads())
    sky = bpy.data.worlds.new("sky")                 # the file's own world is black
    sky.color = (0.3, 0.5, 0.8)
    state["previews"] = [("material", bpy.data.materials[0]), ("world", sky), ("black_world", scene.world),
                         ("light", [o.data for o in scene.objects if o.type == "LIGHT"][0])]
    return next_preview(window, area)


def next_preview(window, area):
    """Ask Blender for the preview of the next data-block on the list (as its Preview panel
    or a thumbnail does), or quit after the last."""
    if not state["previews"]:
        bpy.ops.wm.quit_blender()
        return None
    kind, block = state["previews"].pop(0)
    engine = sys.modules.get("duality.engine")
    state["preview"] = (kind, block.name, engine.PREVIEWS["count"] if engine else 0)
    go("preview")
    block.preview_ensure()
    with bpy.context.temp_override(window=window, area=area, id=block):
        bpy.ops.ed.lib_id_generate_preview()
    return 0.1


def step_preview(window, area, space, scene, lp, frame):
    kind, name, count = state["preview"]
    blocks = {"material": bpy.data.materials, "world": bpy.data.worlds, "black_world": bpy.data.worlds,
              "light": bpy.data.lights}[kind]
    block = blocks[name]
    pixels = list(block.preview.image_pixels_float) if block.preview else []
    lit = sum(1 for p in pixels[0::4] if p > 0)
    engine = sys.modules.get("duality.engine")
    done = (engine.PREVIEWS["count"] if engine else 0) > count
    if not (lit or done and kind == "black_world") and time.time() - state["t"] < 120:
        return 0.2
    say(step=f"preview_{kind}", name=name, size=list(block.preview.image_size), lit=lit,
        duality_previews=(engine.PREVIEWS["count"] if engine else 0) - count)
    return next_preview(window, area)


STEPS = {"start": step_start, "solid": step_solid, "first": step_first, "early": step_samples,
         "late": step_samples, "reference": step_samples, "move": step_move, "moved": step_moved,
         "object": step_object, "solid_again": step_solid_again, "preview": step_preview}


def tick():
    """One step of the session (STEPS by the current one); returns when to come again. An
    error ends the session (Blender drops a timer that raises: the window would wait)."""
    try:
        return _tick()
    except Exception:
        traceback.print_exc()
        say(step="error", at=state["step"])
        bpy.ops.wm.quit_blender()
        return None


def _tick():
    if time.time() - state["t0"] > TIMEOUT:
        say(step="timeout", at=state["step"])
        bpy.ops.wm.quit_blender()
        return None
    window, area = view3d()
    lp = loop()
    if lp is None and state["step"] in ("early", "late", "reference", "move", "moved", "object"):
        raise RuntimeError(f"the viewport's render loop ended during step {state['step']}")
    return STEPS[state["step"]](window, area, area.spaces.active, bpy.context.scene, lp, lp.frame if lp else None)


def watchdog():
    """Blender's end if the session could not quit it (a dialog waiting for a user)."""
    time.sleep(TIMEOUT + 60)
    say(step="watchdog", at=state["step"])
    os._exit(3)


threading.Thread(target=watchdog, daemon=True).start()
bpy.app.timers.register(tick, first_interval=2.0)
