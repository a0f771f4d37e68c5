"""The rendered viewport's render loop: a background thread that refines the view.

A Job is what to render (the exported core Scene, the view's camera, the settings, what to
show); `restart(job)` replaces it and the loop drops what it was doing within the core's
cancel poll (core.render.POLL). The loop renders the view first at a reduced resolution
(the larger side about `start_resolution` pixels), doubling it pass by pass up to the
view's (the camera's, in render pixels), then adds samples at the view's resolution until the
job's sample count (0: without end). Each pass is one call of core.render in threads of
Blender's process: the kernels, Embree and numpy release the GIL, so the UI stays free.

What is shown (Frame.rgba) is the mean of the passes at the current resolution: Combined,
one technique (s, t), weighted or unweighted, or the map of the technique that carries the
most light in each pixel (CARRIER_COLORS, by path length and s)."""
from __future__ import annotations

import math
import threading
import time
import traceback
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from ._core import core_import

COMBINED, TECHNIQUE, CARRIER = "combined", "technique", "carrier"
PROBE = 0.25          # seconds between the checks that the view still exists


@dataclass
class Job:
    scene: object                     # core Scene (its camera is replaced by `camera`)
    camera: object                    # core camera at the view's full resolution
    settings: object                  # core RenderSettings of the passes (their spp unused)
    samples: int = 0                  # samples per pixel to stop at (0: no end)
    show: str = COMBINED              # COMBINED, TECHNIQUE or CARRIER
    technique: tuple = (1, 1)         # (s, t) shown with TECHNIQUE
    unweighted: bool = False          # ... its unweighted estimate
    start_resolution: int = 64        # larger side of the first pass, in pixels


@dataclass
class Frame:
    rgba: np.ndarray                  # (h, w, 4) float32, bottom row first (as OpenGL's textures)
    spp: float                        # samples per pixel in it
    level: int                        # resolution divider of this frame (1: the view's own)
    note: str = ""                    # a line for the viewport's header (the technique shown)
    window: tuple = (0.0, 0.0, 1.0, 1.0)  # where it lies in the view (progressive.window)


@dataclass
class _Sums:
    """Running sums of the passes at one resolution."""
    combined: np.ndarray
    alpha: np.ndarray
    techniques: dict = field(default_factory=dict)
    spp: float = 0.0

    def add(self, out, spp: float, images: dict) -> None:
        self.combined += out.image * spp
        if out.alpha is not None:
            self.alpha += out.alpha * spp
        for st, img in images.items():
            self.techniques[st] = self.techniques.get(st, 0.0) + img * spp
        self.spp += spp


def dividers(width: int, height: int, start_resolution: int) -> list:
    """The resolution dividers of the passes: powers of two from the one that brings the
    larger side to about start_resolution down to 1."""
    big = max(width, height)
    out = [1]
    while big // (out[-1] * 2) >= max(start_resolution, 1) and out[-1] < 64:
        out.append(out[-1] * 2)
    return out[::-1]


def scaled_camera(camera, divider: int):
    """The camera with its resolution divided (the same view, coarser pixels; its render
    region widened to whole coarse pixels)."""
    if divider == 1:
        return camera
    w, h = max(1, camera.width // divider), max(1, camera.height // divider)
    crop = camera.crop
    if crop is not None:                    # the coarse pixels covering the region
        x0, y0, x1, y1 = crop
        sx, sy = w / camera.width, h / camera.height
        crop = (min(int(x0 * sx), w - 1), min(int(y0 * sy), h - 1),
                min(math.ceil(x1 * sx), w), min(math.ceil(y1 * sy), h))
    return replace(camera, width=w, height=h, crop=crop)


def window(camera) -> tuple:
    """Where a camera's render region lies in the view: fractions (x0, y0, x1, y1), y up."""
    x0, y0, x1, y1 = camera.crop if camera.crop is not None else (0, 0, camera.width, camera.height)
    w, h = camera.width, camera.height
    return x0 / w, 1.0 - y1 / h, x1 / w, 1.0 - y0 / h


CARRIER_COLORS = np.array([      # (path length - 1, s) -> colour of the carrier map
    (0.90, 0.10, 0.10), (0.10, 0.75, 0.10), (0.15, 0.35, 0.95), (0.95, 0.80, 0.10), (0.80, 0.20, 0.85),
    (0.10, 0.85, 0.85), (1.00, 0.50, 0.10), (0.55, 0.30, 0.15), (0.60, 0.60, 0.60), (1.00, 1.00, 1.00)], np.float32)


def carrier_color(s: int, t: int) -> np.ndarray:
    """The colour a technique has in the carrier map (techniques numbered as the passes)."""
    k = s + t - 1
    index = (k * (k + 1)) // 2 + s       # the techniques of the shorter lengths come first
    return CARRIER_COLORS[index % len(CARRIER_COLORS)]


def carrier_map(techniques: dict, spp: float) -> np.ndarray:
    """(h, w, 3): each pixel in the colour of the technique with the largest weighted
    contribution (by luminance), black where no technique brought light."""
    keys = sorted(techniques)
    if not keys:
        return None
    luminance = core_import("geometry", "luminance")
    lum = np.stack([luminance(np.asarray(techniques[st], np.float32)) for st in keys])
    best = np.argmax(lum, axis=0)
    colors = np.stack([carrier_color(*st) for st in keys])
    out = colors[best]
    out[lum.max(axis=0) <= 0] = 0.0
    return out


class Progressive:
    """The background render loop of one rendered viewport. `redraw()` is called after
    each new frame; it returns False once the viewport is gone, which ends the loop."""

    def __init__(self, redraw: Callable[[], bool]):
        self._redraw = redraw
        self._cond = threading.Condition()
        self._job: Optional[Job] = None
        self._generation = 0
        self._stopped = False
        self._paused = False
        self.paused = False           # the loop is waiting in a pause (no pass running)
        self._prep = None             # the last PreparedScene and the Scene it was made of
        self._prep_scene = None
        self.frame: Optional[Frame] = None
        self.error: Optional[str] = None
        self.warnings: list = []
        self.restarts = 0             # how often a job replaced the one before
        self.passes = 0               # passes rendered (tests)
        self.prepared = 0             # PreparedScenes made (tests)
        self.accel_builds = 0         # ... of them with a new Embree scene
        self.accel_moves = 0          # ... of them with parts of the last one's moved
        self.reuse = True             # False: images read and each scene prepared anew (bench/viewport_edits.py)
        self._thread = threading.Thread(target=self._loop, name="duality-viewport", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ control
    def restart(self, job: Job) -> None:
        with self._cond:
            self._job = job
            self._generation += 1
            self.restarts += 1
            self.error = None
            self._idle = False          # until the loop has rendered this job
            self._cond.notify_all()

    def pause(self, paused: bool) -> None:
        """Hold the loop after the pass it is rendering (the frame stays), or go on."""
        with self._cond:
            self._paused = bool(paused)
            self._cond.notify_all()

    def _hold(self, generation: int) -> None:
        """While paused, wait (without a timeout: the thread runs no Python meanwhile) until
        unpaused, a new job or stop()."""
        with self._cond:
            while self._paused and not self._stopped and self._generation == generation:
                self.paused = True
                self._cond.wait()
            self.paused = False

    def stop(self, wait: float = 0.0) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
        if wait and self._thread is not threading.current_thread():
            self._thread.join(wait)

    @property
    def prepared_scene(self):
        """The PreparedScene the loop renders (None before its first job)."""
        return self._prep

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    @property
    def idle(self) -> bool:
        """The job is done (or failed): the loop waits for the next one."""
        with self._cond:
            return self._idle

    # ------------------------------------------------------------------ the loop
    _idle = True

    def _loop(self) -> None:
        done_generation = 0
        while True:
            with self._cond:
                while not self._stopped and (self._job is None or self._generation == done_generation):
                    self._idle = True
                    # paused: no timeout, so that this thread runs no Python until woken
                    self.paused = self._paused
                    self._cond.wait(None if self._paused else PROBE)
                    if not self._stopped and not self._paused and not self._alive_view():
                        self._stopped = True
                self.paused = False
                if self._stopped:
                    return
                self._idle = False
                job, generation = self._job, self._generation
            cancel = self._canceller(generation)
            try:
                self._render(job, cancel, generation)
            except Exception as exc:          # noqa: BLE001 - shown in the header, the loop goes on
                with self._cond:
                    current = not cancel()
                    if current:
                        self.error = f"{type(exc).__name__}: {exc}"
                if current:
                    traceback.print_exc()
                    self._redraw_or_stop()
            done_generation = generation

    def _canceller(self, generation: int):
        """cancel() for the core render: a new job, stop(), or the view gone (asked at most
        every PROBE seconds)."""
        last = [time.perf_counter()]

        def cancel() -> bool:
            if self._stopped or self._generation != generation:
                return True
            now = time.perf_counter()
            if now - last[0] >= PROBE:
                last[0] = now
                if not self._alive_view():
                    self._stopped = True
            return self._stopped
        return cancel

    def _alive_view(self, redraw: bool = False) -> bool:
        """Whether the view still exists (tagging it for a redraw with `redraw`)."""
        try:
            return self._redraw(redraw)
        except ReferenceError:
            return False

    def _redraw_or_stop(self) -> None:
        if not self._alive_view(True):
            self._stopped = True

    def _prepare(self, scene) -> None:
        """Make the PreparedScene of `scene`, keeping Embree's scenes of the last one when
        the triangles are the same bytes or moving the parts that changed."""
        PreparedScene = core_import("prepared", "PreparedScene")
        prep = PreparedScene(scene, reuse=self._prep if self.reuse else None, reusable=True)
        self.prepared += 1
        self.accel_builds += 0 if prep.accel_reused else 1
        self.accel_moves += 1 if prep.accel_moved else 0
        self._prep = prep
        self.warnings = list(prep.warnings)

    def _view(self, job: Job, camera):
        """The job's scene, prepared once, seen through `camera`."""
        if self._prep_scene is not job.scene:
            self._prepare(replace(job.scene, camera=job.camera))
            self._prep_scene = job.scene
        return self._prep.with_camera(camera)

    def _render(self, job: Job, cancel, generation: int) -> None:
        core_render = core_import("render", "render")
        settings = job.settings
        cam = job.camera
        levels = dividers(cam.width, cam.height, job.start_resolution)
        for i, divider in enumerate(levels):
            last = i == len(levels) - 1
            camera = scaled_camera(cam, divider)
            view = self._view(job, camera)
            sums, spp_per_pass, seed = None, 1, int(settings.seed)
            while not cancel():
                pass_settings = replace(settings, spp=spp_per_pass, seed=seed, parallel="threads",
                                        time_limit=0.0, **_films(job))
                out = core_render(view, pass_settings, cancel=cancel)
                if out.cancelled or cancel():
                    return
                self.passes += 1
                images = out.unweighted if job.unweighted and job.show == TECHNIQUE else out.techniques
                if sums is None:
                    sums = _Sums(np.zeros_like(out.image), np.zeros(out.image.shape[:2], np.float32))
                sums.add(out, spp_per_pass, images)
                frame = Frame(_rgba(job, sums, settings.alpha), sums.spp, divider, _note(job), window(camera))
                with self._cond:
                    if self._generation != generation:     # a new job came meanwhile: not its frame
                        return
                    self.frame = frame
                self._redraw_or_stop()
                self._hold(generation)
                seed += 1
                target = int(job.samples)
                if not last or (target and sums.spp >= target):
                    break
                # passes of more samples once the view settles: fewer calls, each still short
                spp_per_pass = min(spp_per_pass * 2, 16, max(target - int(sums.spp), 1) if target else 16)
            if cancel():
                return


def _films(job: Job) -> dict:
    """The technique films a job needs (none for Combined)."""
    if job.show == COMBINED:
        return dict(technique_films=False)
    length = max(1, sum(job.technique) - 1) if job.show == TECHNIQUE else job.settings.technique_max_length
    return dict(technique_films=True, technique_max_length=length,
                technique_unweighted=job.show == TECHNIQUE and job.unweighted)


def _rgba(job: Job, sums: _Sums, alpha: bool) -> np.ndarray:
    h, w = sums.combined.shape[:2]
    out = np.ones((h, w, 4), np.float32)
    if job.show == COMBINED:
        rgb = sums.combined / sums.spp
    elif job.show == TECHNIQUE:
        img = sums.techniques.get(tuple(job.technique))
        rgb = img / sums.spp if img is not None else np.zeros((h, w, 3), np.float32)
    else:
        rgb = carrier_map({st: v / sums.spp for st, v in sums.techniques.items()}, sums.spp)
        rgb = rgb if rgb is not None else np.zeros((h, w, 3), np.float32)
    out[:, :, :3] = rgb
    if alpha and job.show == COMBINED:
        out[:, :, 3] = sums.alpha / sums.spp
    return np.ascontiguousarray(out[::-1])


def _note(job: Job) -> str:
    if job.show == TECHNIQUE:
        s, t = job.technique
        techniques = core_import("render", "technique_list")(max(1, s + t - 1), job.settings.integrator, True)
        used = "" if (s, t) in techniques else f" (not a technique of {job.settings.integrator.upper()})"
        return f"Technique s={s} t={t}{' unweighted' if job.unweighted else ''}{used}"
    if job.show == CARRIER:
        return "Carrier map"
    return ""

