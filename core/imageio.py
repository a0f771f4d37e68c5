"""Image files through OpenImageIO: a multi-layer EXR (the combined image and one named
layer per technique) and a tonemapped sRGB PNG."""
from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio

from .data_passes import BLENDER


def technique_name(s: int, t: int, unweighted: bool = False) -> str:
    return f"s{s}_t{t}" + ("_unweighted" if unweighted else "")


def _write(path: str, pixels: np.ndarray, channels: list, fmt: str) -> None:
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.channelnames = tuple(channels)
    if path.lower().endswith(".exr"):
        spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise OSError(f"cannot write image '{path}': {oiio.geterror()}")
    try:
        if not out.open(path, spec):
            raise OSError(f"cannot write image '{path}': {out.geterror()}")
        if not out.write_image(np.ascontiguousarray(pixels)):
            raise OSError(f"cannot write image '{path}': {out.geterror()}")
    finally:
        out.close()


def write_exr(path: str, result) -> None:
    """Combined as R, G, B; each data pass as Blender names its layer ('Depth.Z', 'Normal.X'...),
    the image before denoising as 'Noisy Image.R/G/B', each technique as layer
    's{s}_t{t}[_unweighted].R/G/B'."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    layers = [result.image]
    names = ["R", "G", "B"]
    for name, img in getattr(result, "data", {}).items():
        layer, channels, _ = BLENDER[name]
        layers.append(img)
        names += [f"{layer}.{c}" for c in channels]
    if getattr(result, "noisy", None) is not None:
        layers.append(result.noisy)
        names += [f"Noisy Image.{c}" for c in "RGB"]
    for (s, t), img in sorted(result.techniques.items()):
        layers.append(img)
        names += [f"{technique_name(s, t)}.{c}" for c in "RGB"]
    for (s, t), img in sorted(result.unweighted.items()):
        layers.append(img)
        names += [f"{technique_name(s, t, True)}.{c}" for c in "RGB"]
    _write(path, np.concatenate(layers, axis=2).astype(np.float32), names, "float")


def srgb(linear: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear RGB to 8-bit sRGB (clamped, no tone curve beyond the transfer function)."""
    x = np.clip(np.nan_to_num(linear * (2.0 ** exposure)), 0, 1)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return (s * 255 + 0.5).astype(np.uint8)


def write_png(path: str, image: np.ndarray, exposure: float = 0.0) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    _write(path, srgb(image, exposure), ["R", "G", "B"], "uint8")


def read_image(path: str) -> dict:
    """All channels of an image file, every part of a multi-part EXR included (Blender 5
    writes one part per pass), as {channel name: (H, W) float32 array}."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(f"cannot read image '{path}': {oiio.geterror()}")
    out = {}
    try:
        part = 0
        while inp.seek_subimage(part, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(part, 0, 0, spec.nchannels, "float"))
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            prefix = ""
            name = spec.getattribute("name")
            for i, ch in enumerate(spec.channelnames):
                # parts named after a layer may carry bare channel names
                key = ch if ("." in ch or not name or part == 0) else f"{name}.{ch}"
                out.setdefault(prefix + key, px[:, :, i])
            part += 1
    finally:
        inp.close()
    return out
