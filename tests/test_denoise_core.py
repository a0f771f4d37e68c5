"""The denoiser in the core: it changes Combined and keeps the raw image, never touches
the technique films, and gives the same image where it runs in a worker process of its own
(as inside Blender, whose TBB OIDN must not share) as in the render's process."""
from __future__ import annotations

import numpy as np

from core import denoise
from core.canonical import cornell_box
from core.render import RenderSettings, render

SETTINGS = dict(integrator="pt", spp=4, seed=3, threads=1, parallel="threads", max_length=3,
                technique_films=True, technique_max_length=3, technique_unweighted=False)


def test_denoise_keeps_the_noisy_image_and_the_technique_films():
    scene = cornell_box(32, 32)
    plain = render(scene, RenderSettings(**SETTINGS))
    out = render(scene, RenderSettings(denoise=True, **SETTINGS))
    assert out.noisy is not None and np.array_equal(out.noisy, plain.image)
    assert not np.allclose(out.image, plain.image, atol=1e-3) and np.isfinite(out.image).all()
    for st, img in plain.techniques.items():
        assert np.array_equal(out.techniques[st], img), st
    np.testing.assert_allclose(sum(out.techniques.values()), out.noisy, rtol=1e-5, atol=1e-6)
    assert not out.data                                     # the guides were not asked for as passes


def test_denoise_in_a_worker_process_equals_this_process(monkeypatch):
    scene = cornell_box(24, 24)
    here = render(scene, RenderSettings(denoise=True, **SETTINGS))
    monkeypatch.setattr(denoise, "_foreign_tbb", lambda: True)
    alone = render(scene, RenderSettings(denoise=True, **SETTINGS))
    np.testing.assert_allclose(alone.image, here.image, rtol=1e-5, atol=1e-6)
