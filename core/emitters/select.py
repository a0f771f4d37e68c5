"""Which emitter a sample uses: a step of its own, before a point is sampled on the chosen
emitter by its kind (dispatch.py), so another rule (a light tree for next-event
estimation) replaces these functions alone.

Today both light paths and next-event estimation pick emitter k with probability select[k]
proportional to its power (lights at infinity: the power through the disk of the scene's
bounding sphere), by binary search of the CDF; the same factor then enters the light-path
start pdf, s = 1 and s = 0.

Scalar functions (compiled), et: the EmitterTable:
    pick_origin(et, u) -> (k, probability)     the emitter a light path starts from
    pick_nee(et, u, xx, xy, xz) -> (k, probability)   the emitter next-event estimation
                                               from x joins
    nee_select_pdf(et, k, xx, xy, xz) -> probability that pick_nee from x picks k"""
from __future__ import annotations

import numpy as np

from ..kernels import _jit
from .warps import cdf_index


def _pick_origin(et, u):
    k = cdf_index(et.cdf, 0, len(et.cdf), np.float64(u))
    return k, et.select[k]


pick_origin = _jit(_pick_origin)


def _pick_nee(et, u, xx, xy, xz):
    return pick_origin(et, u)


pick_nee = _jit(_pick_nee)


def _nee_select_pdf(et, k, xx, xy, xz):
    return et.select[k]


nee_select_pdf = _jit(_nee_select_pdf)
