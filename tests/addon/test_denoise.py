"""Denoising: blend_scenes/cornell_box.blend rendered in Blender with Denoise on, 16 samples,
is at least 5x closer (relative MSE) to a 4096-sample render of the same exported scene than
the noisy image it came from, which Blender gets as the Noisy Image pass; technique passes
stay as rendered (they still sum to the noisy Combined, not to the denoised one)."""
from __future__ import annotations

import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import bpy_scenes as S  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SIZE = 128


def _rel_mse(image, ref):
    return float(np.mean((image - ref) ** 2 / (ref ** 2 + 1e-2)))


def test_denoised_cornell_box_is_five_times_closer_to_the_reference(duality):
    from addon.engine import LAST_RENDER
    from core.render import RenderSettings, render
    bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "blend_scenes", "cornell_box.blend"), load_ui=False)
    sc = bpy.context.scene
    sc.render.resolution_x = sc.render.resolution_y = SIZE
    sc.render.resolution_percentage = 100
    d = sc.duality
    d.integrator, d.samples, d.seed, d.denoise = "PT", 16, 1, True
    d.technique_passes, d.technique_max_length, d.technique_unweighted = True, 2, False
    layers = S.render_to_exr(sc, "denoised")
    assert LAST_RENDER["error"] is None and LAST_RENDER["ok"], LAST_RENDER["error"]
    combined, noisy = S.rgb(layers, "ViewLayer", "Combined"), S.rgb(layers, "ViewLayer", "Noisy Image")
    out = LAST_RENDER["result"]
    assert np.allclose(noisy, out.noisy, atol=1e-6) and not np.allclose(combined, noisy, atol=1e-3)
    techniques = sum(S.rgb(layers, "ViewLayer", f"s{s}_t{t}") for s, t in out.techniques)
    direct = out.noisy - sum(out.techniques.values())       # paths longer than the technique passes
    assert np.allclose(techniques + direct, noisy, atol=1e-5)
    scene = LAST_RENDER["export"].scene
    ref = render(scene, RenderSettings(integrator="pt", spp=4096, seed=7, max_length=d.max_length,
                                       rr_start=d.rr_start)).image
    noisy_err, denoised_err = _rel_mse(noisy, ref), _rel_mse(combined, ref)
    assert denoised_err * 5 <= noisy_err, (noisy_err, denoised_err)
