"""Frames issued ahead to a Dask cluster (`duality render --frames A..B --dask ADDRESS`).

While frame f renders, frame f + 1 is exported and its chunks issued (at a lower priority),
so the workers go on to it as the last chunks of frame f finish instead of waiting for the
next export. The export goes through Blender's render of that frame (`issue`: Blender
evaluates the frame for rendering, the engine exports it and issues its chunks and renders
nothing), so it is the export the frame's own render would make; the frame's render then
takes the job (`take`) instead of exporting again. That render runs without the compositor
and the sequencer (it has nothing to show); Blender's render handlers run for it as for any
render."""
from __future__ import annotations

import copy
import threading
from dataclasses import dataclass

ISSUING = threading.Event()      # set while `issue` runs Blender's render: the engine only issues


@dataclass
class Ahead:
    exported: object             # addon.export.ExportResult
    job: object                  # core.cluster.Job
    settings: dict               # the RenderSettings it was issued with (vars)


_AHEAD: dict = {}                # (scene, view layer, frame, address) -> Ahead


def _key(scene, view_layer: str, address: str) -> tuple:
    return scene.name, view_layer, int(scene.frame_current), address


def keep(scene, view_layer: str, address: str, exported, job, settings) -> None:
    """The engine, while ISSUING: keep the frame's job for its render."""
    old = _AHEAD.pop(_key(scene, view_layer, address), None)
    if old is not None:
        old.job.cancel()
    _AHEAD[_key(scene, view_layer, address)] = Ahead(exported, job, dict(vars(settings)))


# settings that say how this machine renders, not what: a cluster job ignores them
_LOCAL_ONLY = ("parallel", "threads")


def _what(settings: dict) -> dict:
    return {k: v for k, v in settings.items() if k not in _LOCAL_ONLY}


def take(scene, view_layer: str, address: str, settings):
    """The Ahead of this frame, if it was issued with these settings (else None, and a job
    issued with others is cancelled). The job's settings are validated: so is a copy of
    these before they are compared."""
    ahead = _AHEAD.pop(_key(scene, view_layer, address), None)
    if ahead is None:
        return None
    fresh = copy.copy(settings)
    fresh.validate()
    if _what(ahead.settings) != _what(dict(vars(fresh))):
        ahead.job.cancel()
        return None
    return ahead


def issue(bpy, scene, frame: int) -> None:
    """Export `frame` of `scene` through Blender's render and issue its chunks (every view
    layer Blender renders); the scene is left at that frame."""
    scene.frame_set(frame)
    r = scene.render
    # the render issues and shows nothing: the compositor (its File Output nodes would
    # write this frame's files from an empty result) and the sequencer stay out of it
    kept = r.use_compositing, r.use_sequencer
    r.use_compositing = r.use_sequencer = False
    ISSUING.set()
    try:
        bpy.ops.render.render(write_still=False, scene=scene.name)
    finally:
        ISSUING.clear()
        r.use_compositing, r.use_sequencer = kept


def drop_all() -> None:
    """Cancel every job issued ahead (the render ended early: Ctrl-C, an error)."""
    while _AHEAD:
        _, ahead = _AHEAD.popitem()
        ahead.job.cancel()
