"""Denoising: Intel Open Image Denoise (the denoiser Cycles uses), through the `pyoidn`
package, with the albedo and normal guides of core.data_passes.

OIDN's ray-tracing filter is given the HDR image and both guides, prefiltering the guides
itself (they are Monte Carlo estimates too: cleanAux off), at its high quality, as
Cycles' final renders run it."""
from __future__ import annotations

import numpy as np

from .scene import SceneError

INSTALL = "pip install pyoidn (the project's own dependencies include it)"


def available() -> str | None:
    """None when the denoiser can run, else what is missing."""
    try:
        import pyoidn  # noqa: F401
    except ImportError as e:
        return f"the pyoidn package does not import ({e}): {INSTALL}"
    except OSError as e:            # its shared libraries do not load
        return f"Open Image Denoise does not load ({e})"
    return None


def check() -> None:
    """SceneError, before a render, when it asks to denoise and cannot."""
    problem = available()
    if problem is not None:
        raise SceneError(f"render settings: denoise is on but {problem}")


def _rgb(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.ascontiguousarray(np.clip(np.nan_to_num(a, nan=0.0, posinf=hi, neginf=lo), lo, hi), np.float32)


def denoise(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The (H, W, 3) linear image denoised, guided by its albedo (clamped to [0, 1]) and
    its normals (any fixed space, unit or shorter)."""
    import pyoidn
    big = float(np.finfo(np.float32).max)
    out = pyoidn.denoise(_rgb(color, 0.0, big), _rgb(albedo, 0.0, 1.0), _rgb(normal, -1.0, 1.0),
                         hdr=True, clean_aux=False, quality="high")
    return np.nan_to_num(np.maximum(out, 0.0), nan=0.0, posinf=0.0).astype(np.float32)
