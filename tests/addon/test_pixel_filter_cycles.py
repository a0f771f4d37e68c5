"""The pixel filter of a .blend file (Render > Film > Pixel Filter) renders as in Cycles:
a camera facing an emission plane (strength 1) that fills the frame left of a vertical
edge placed between pixel boundaries; per column, over all rows, Duality's PT and BPT and
Cycles (in this process) agree with each other within 4 combined standard errors, for
Blackman-Harris 1.5 px (Cycles' default), Gaussian 1.5 px, Blackman-Harris 3 px and Box.
The wide filters change the columns beside the edge by up to 0.3 against the box."""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

W = H = 16
SPP = 512


def _scene(kind, width):
    sc = S.empty_scene(W, H, SPP, "PT")
    sc.cycles.pixel_filter_type, sc.cycles.filter_width = kind, width
    edge = 0.0137 * 4
    glow = S.emission_material("glow", (1.0, 1.0, 1.0), 1.0)
    S.quad("glow", [(-3, -3, -4), (edge, -3, -4), (edge, 3, -4), (-3, 3, -4)], glow)
    cam = S.camera((0, 0, 0), (0, 0, -1), lens=50, sensor=36)
    cam.data.sensor_fit = "HORIZONTAL"
    return sc


def _columns(sc, engine, integrator="PT"):
    sc.render.engine = engine
    if engine == "CYCLES":
        c = sc.cycles
        c.device, c.samples, c.use_adaptive_sampling, c.use_denoising, c.seed = "CPU", SPP, False, False, 2
        c.max_bounces = 0
    else:
        sc.duality.integrator, sc.duality.samples, sc.duality.max_length, sc.duality.seed = integrator, SPP, 1, 2
    img = S.rgb(S.render_to_exr(sc, engine.lower()), "ViewLayer", "Combined")[..., 0].astype(np.float64)
    se = np.maximum(img.std(0, ddof=1) / math.sqrt(H), 0.5 / math.sqrt(H * SPP))
    return img.mean(0), se


@pytest.mark.parametrize("kind, width", [("BLACKMAN_HARRIS", 1.5), ("GAUSSIAN", 1.5), ("BLACKMAN_HARRIS", 3.0),
                                         ("BOX", 1.5)])
def test_pixel_filter_matches_cycles(duality, kind, width):
    sc = _scene(kind, width)
    cycles, se_c = _columns(sc, "CYCLES")
    for integrator in ("PT", "BPT"):
        ours, se_d = _columns(sc, "DUALITY", integrator)
        z = (ours - cycles) / np.hypot(se_c, se_d)
        assert np.all(np.abs(z) < 4), (integrator, np.round(ours, 3), np.round(cycles, 3))
    edge = (cycles > 0.02) & (cycles < 0.98)
    assert edge.any()
