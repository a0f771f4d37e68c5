"""Loading the renderer's compiled kernels before the rendered viewport asks for a frame.

The first render in a Blender session loads the kernels from the disk cache (~1 s; after
an install, compiles them): a view switched to Rendered would wait that long for its first
frame. So a background thread loads those of the viewport's integrator as soon as a scene
renders with Duality: when a file using Duality is loaded, when a scene's engine becomes
Duality, when the viewport's integrator changes. Not in background mode (a farm's render
loads what it runs, in its own time)."""
from __future__ import annotations

import atexit
import threading
import time

import bpy
from bpy.app.handlers import persistent

from ._core import core_import

_STARTED: set = set()          # integrators whose kernels are loaded or loading
_THREADS: list = []
_OWNER = object()              # the msgbus subscription's owner


def warm(integrators) -> threading.Thread | None:
    """Load the kernels of the core integrators ("pt", "lt", "bpt") not loaded yet, in a
    daemon thread (returned; None when there is nothing to do). The renderer is imported
    here, in the main thread: two threads importing its modules at once (a view in
    Rendered shading as the file opens) could each see the other's half-made module."""
    if background():
        return None
    todo = tuple(i for i in dict.fromkeys(integrators) if i not in _STARTED)
    if not todo:
        return None
    try:
        load = core_import("render", "warm_kernels")
    except Exception:           # noqa: BLE001 - a missing dependency: the engine says so when asked to render
        return None
    _STARTED.update(todo)
    _THREADS[:] = [t for t in _THREADS if t.is_alive()]
    thread = threading.Thread(target=_load, args=(load, todo), name="duality-warm", daemon=True)
    thread.start()
    _THREADS.append(thread)
    return thread


def background() -> bool:
    """Blender runs without a window (-b, the bpy module): no viewport to warm for."""
    return bool(bpy.app.background)


def _load(load, integrators) -> None:
    done = load(integrators)
    _STARTED.difference_update(set(integrators) - set(done))     # failed: tried again next time


def warm_for(scenes) -> threading.Thread | None:
    """warm() the viewport integrators of those of `scenes` that render with Duality."""
    return warm([s.duality.viewport_integrator.lower() for s in scenes
                 if s.render.engine == "DUALITY" and hasattr(s, "duality")])


def _engine_changed() -> None:
    scene = getattr(bpy.context, "scene", None)
    if scene is not None:
        warm_for([scene])


def _subscribe() -> None:
    """Hear of every change of a scene's render engine (msgbus forgets its subscriptions
    when a file loads: load_post subscribes again)."""
    bpy.msgbus.clear_by_owner(_OWNER)
    bpy.msgbus.subscribe_rna(key=(bpy.types.RenderSettings, "engine"), owner=_OWNER, args=(),
                             notify=_engine_changed)


@persistent
def _on_load(*_args) -> None:
    _subscribe()
    warm_for(bpy.data.scenes)


def _join(timeout: float = 5.0) -> None:
    """At quit: let a load in progress end (a thread inside compiled code at interpreter
    shutdown can crash it), `timeout` seconds at most in all (a cold cache compiles for
    minutes: Blender then quits without waiting for it)."""
    end = time.monotonic() + timeout
    for thread in list(_THREADS):
        thread.join(max(0.0, end - time.monotonic()))


atexit.register(_join)


def register() -> None:
    if _on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_on_load)
    _subscribe()
    try:                        # enabled with a file open (at startup, load_post comes next)
        warm_for(bpy.data.scenes)
    except AttributeError:      # the restricted data of Blender's start-up
        pass


def unregister() -> None:
    if _on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_on_load)
    bpy.msgbus.clear_by_owner(_OWNER)
