"""Denoising: Intel Open Image Denoise (the denoiser Cycles uses), through the `pyoidn`
package, with the albedo and normal guides of core.data_passes.

OIDN's ray-tracing filter is given the HDR image and both guides, prefiltering the guides
itself (they are Monte Carlo estimates too: cleanAux off), at its high quality, as
Cycles' final renders run it. Inside Blender it runs in a worker process (core.workers):
Blender's own TBB would otherwise be the one OIDN calls."""
from __future__ import annotations

import os

import numpy as np

from .scene import SceneError

INSTALL = "pip install pyoidn (the project's own dependencies include it)"


MODULES = ("pycparser", "cffi", "pyoidn")


def available() -> str | None:
    """None when the denoiser can run, else what is missing. Where it would run in a
    process of its own (_foreign_tbb) it is only looked for here, not loaded."""
    import importlib
    import importlib.util
    for name in MODULES:
        try:
            if _foreign_tbb():
                if importlib.util.find_spec(name) is None:
                    raise ImportError(f"No module named {name!r}")
            else:
                importlib.import_module(name)
        except ImportError as e:
            return f"the {name} package does not import ({e}): {INSTALL}"
        except OSError as e:            # its shared libraries do not load
            return f"Open Image Denoise does not load ({e})"
    return None


def check() -> None:
    """SceneError, before a render, when it asks to denoise and cannot."""
    problem = available()
    if problem is not None:
        raise SceneError(f"render settings: denoise is on but {problem}")


def _pyoidn_folder() -> str | None:
    import importlib.util
    spec = importlib.util.find_spec("pyoidn")
    return os.path.dirname(spec.origin) if spec is not None and spec.origin else None


def _foreign_tbb() -> bool:
    """Whether this process has loaded a TBB (libtbb.so.12) other than the one pyoidn ships:
    Blender's own. OIDN would bind to it by its name, and a TBB of another version corrupts
    the heap (measured in Debian's Blender 3.4: free(): invalid size), so there OIDN runs in
    a worker process."""
    try:
        with open("/proc/self/maps") as f:
            maps = f.read()
    except OSError:
        return False
    own = _pyoidn_folder()
    for line in maps.splitlines():
        fields = line.split(maxsplit=5)
        path = fields[5].strip() if len(fields) == 6 else ""
        if os.path.basename(path).startswith("libtbb.so") and not (own and path.startswith(own)):
            return True
    return False


def _rgb(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.ascontiguousarray(np.clip(np.nan_to_num(a, nan=0.0, posinf=hi, neginf=lo), lo, hi), np.float32)


def denoise(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The (H, W, 3) linear image denoised, guided by its albedo (clamped to [0, 1]) and
    its normals (any fixed space, unit or shorter); in a worker process of its own where
    this process has another TBB (_foreign_tbb)."""
    if _foreign_tbb():
        from .workers import run_alone
        return run_alone("denoise", color, albedo, normal)[0]
    return denoise_here(color, albedo, normal)


def denoise_here(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """denoise, in this process."""
    import pyoidn
    big = float(np.finfo(np.float32).max)
    out = pyoidn.denoise(_rgb(color, 0.0, big), _rgb(albedo, 0.0, 1.0), _rgb(normal, -1.0, 1.0),
                         hdr=True, clean_aux=False, quality="high")
    return np.nan_to_num(np.maximum(out, 0.0), nan=0.0, posinf=0.0).astype(np.float32)
