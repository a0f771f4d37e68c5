"""Sensors: emitters of importance W_e. Each provides primary-ray sampling, W_e, the
directional pdf, and the connection light tracing needs (project a point to the raster)."""
# the compiled helpers first: core.geometry (which lens.py reads) imports them, and they
# import the BSDFs, which import core.geometry
from .. import kernels  # noqa: F401
from .lens import Orthographic, ThinLens  # noqa: F401
from .pinhole import Pinhole  # noqa: F401
