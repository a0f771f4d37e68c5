"""Data passes: what the camera sees first at each pixel, as Cycles defines its passes, and
the guides a denoiser reads.

    depth             distance of the first surface along the view axis (background 1e10)
    position          its world position (background 0)
    object_index      its object's Pass Index, material_index its material's (background 0)
    normal            its shading normal (normal maps included), world space, facing the ray
    uv                (u, v, 1) of its UV map ((0, 0, 0) without one)
    mist              the Mist ramp at its distance (core.scene.Mist; background 1)
    denoising_albedo  the albedo of the first surface a glossy or diffuse lobe scatters
                      from, seen through mirrors and smooth glass (their colours and
                      Fresnel weights carried), plus the emission met on the way
    denoising_normal  that surface's shading normal in camera space (x right, y up, z
                      along the view, as Cycles writes it)
    denoising_depth   the length of each edge up to that surface, each times the mean
                      throughput arriving at its end (Cycles' sum)

Depth, position and the two indices are one sample's (each pixel's first), as Cycles writes
them, so an edge pixel holds one object's values, not a blend; the others average over the
pixel's samples, as Cycles' do. Every value comes from a camera path of its own (the
coverage's random stream, core.render), so PT, LT and BPT write the same passes. Alpha
cut-outs are passed through stochastically (core.transparency), where Cycles skips
surfaces below its alpha threshold: the averaged passes agree, the one-sample ones may take
either surface. The albedo is the BSDF's directional albedo by one sample of it (exact for
a diffuse lobe), so glossy layers count too, where Cycles keeps only lobes rougher than
0.075 and waits for the next bounce when those carry under a quarter of the weight."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bsdfs
from .emitters.triangles import uv_at
from .integrators.techniques import hit_emitter
from .kernels import njit
from .paths import ESCAPED, at, camera_subpath, vertex_bsdf, vertex_rows
from .sampling import uniform

# each pass as Blender names it (from 5.0; the indices were IndexOB and IndexMA before), its
# channel ids and the kind of its socket
BLENDER = {"depth": ("Depth", "Z", "VALUE"), "mist": ("Mist", "Z", "VALUE"),
           "position": ("Position", "XYZ", "VECTOR"), "normal": ("Normal", "XYZ", "VECTOR"),
           "uv": ("UV", "UVA", "VECTOR"), "object_index": ("Object Index", "X", "VALUE"),
           "material_index": ("Material Index", "X", "VALUE"),
           "denoising_normal": ("Denoising Normal", "XYZ", "VECTOR"),
           "denoising_albedo": ("Denoising Albedo", "RGB", "COLOR"),
           "denoising_depth": ("Denoising Depth", "Z", "VALUE")}
CHANNELS = {name: len(b[1]) for name, b in BLENDER.items()}
FIRST_SAMPLE = ("depth", "position", "object_index", "material_index")
DENOISING = ("denoising_albedo", "denoising_normal", "denoising_depth")
BACKGROUND = {"depth": 1e10, "mist": 1.0}     # a pass's value where the camera sees no surface
# the denoising guides look through at most this many mirror and glass surfaces
SPECULAR_VERTICES = 8


def check(names) -> tuple:
    """The pass names as a tuple, in CHANNELS' order; ValueError naming an unknown one."""
    names = tuple(names)
    bad = [n for n in names if n not in CHANNELS]
    if bad:
        raise ValueError(f"data passes {', '.join(repr(b) for b in bad)} do not exist (known: {', '.join(CHANNELS)})")
    return tuple(n for n in CHANNELS if n in names)


@dataclass
class Samples:
    """One batch's data pass values per camera sample: `values[name]` (n, channels), and
    `first` marks the samples that write the one-sample passes (each pixel's first)."""
    pixel: np.ndarray
    first: np.ndarray
    values: dict
    coverage: np.ndarray      # 1 where the camera sees a surface that is not a holdout


def sample(prep, pixel: np.ndarray, first: np.ndarray, names, rng) -> Samples:
    """The data passes `names` (check()) of camera samples through crop pixels `pixel`."""
    specular = any(n in DENOISING for n in names)
    V = SPECULAR_VERTICES + 1 if specular else 2
    cam = camera_subpath(prep, pixel, rng, V, V, None, specular_only=True)
    n = len(pixel)
    values = {name: np.full((n, CHANNELS[name]), BACKGROUND.get(name, 0.0)) for name in names}
    hit = np.flatnonzero((cam.length > 1) & (cam.light_id[1] != ESCAPED) & (cam.tri[1] >= 0))
    coverage = np.zeros(n)
    coverage[hit] = 1.0
    if len(prep.mat_holdout) and prep.mat_holdout.any():
        coverage[hit] = ~prep.mat_holdout[at(cam.mat, 1, hit)]
    if prep.tri_holdout is not None:
        coverage[hit] *= ~prep.tri_holdout[at(cam.tri, 1, hit)]
    if len(hit):
        _first_surface(prep, cam, hit, values)
    if specular:
        _denoising(prep, cam, values, rng)
    return Samples(pixel, first, values, coverage)


def _facing(cam, j, idx, name):
    """Normal `name` of vertex j of paths idx, turned towards the ray that arrived there."""
    n = np.asarray(vertex_rows(cam, name, j, idx), np.float64)
    w = vertex_rows(cam, "wprev", j, idx)
    ng = vertex_rows(cam, "ng", j, idx)
    flip = np.sum(w * ng, axis=1) < 0
    n[flip] *= -1
    return n


def _first_surface(prep, cam, hit, values) -> None:
    """The passes of the first surface of paths `hit`."""
    p = np.asarray(vertex_rows(cam, "p", 1, hit), np.float64)
    sensor = prep.camera
    rel = p - np.asarray(sensor.position, np.float64)
    along = rel @ np.asarray(sensor.forward, np.float64)
    tri = at(cam.tri, 1, hit).astype(np.intp)
    if "depth" in values:
        values["depth"][hit, 0] = along
    if "position" in values:
        values["position"][hit] = p
    if "object_index" in values:
        values["object_index"][hit, 0] = prep.part_pass_index[prep.tri_part[tri]]
    if "material_index" in values:
        values["material_index"][hit, 0] = prep.mat_pass_index[at(cam.mat, 1, hit)]
    if "normal" in values:
        values["normal"][hit] = _facing(cam, 1, hit, "ns")
    if "uv" in values:
        values["uv"][hit] = _uv(prep, tri, p)
    if "mist" in values:
        mist = prep.scene.mist
        dist = np.abs(along) if sensor.inf else np.linalg.norm(rel, axis=1)
        ramp = np.clip((dist - float(mist.start)) / max(float(mist.depth), 1e-30), 0.0, 1.0)
        values["mist"][hit, 0] = ramp ** float(mist.falloff)


def _near(prep, cam, idx) -> np.ndarray:
    """How far along the first edge of paths idx the camera's ray started: at the near
    clipping plane (Cycles' ray tmin, which its Denoising Depth leaves out)."""
    sensor = prep.camera
    start = float(getattr(sensor, "clip_start", 0.0))
    if start <= 0:
        return np.zeros(len(idx))
    if sensor.inf:
        return np.full(len(idx), start)
    cos = -np.asarray(vertex_rows(cam, "wprev", 1, idx), np.float64) @ np.asarray(sensor.forward, np.float64)
    return start / np.maximum(cos, 1e-6)


def _uv(prep, tri, p) -> np.ndarray:
    """(u, v, 1) of the meshes' UV maps at points p on triangles tri; (0, 0, 0) on meshes
    without one."""
    bary = np.empty((len(tri), 2), np.float32)
    _barycentrics(prep.p0, prep.e1, prep.e2, tri, np.ascontiguousarray(p, np.float32), bary)
    b1, b2 = bary[:, :1].astype(np.float64), bary[:, 1:].astype(np.float64)
    corners = prep.tri_uv[tri].astype(np.float64)
    uv = (1.0 - b1 - b2) * corners[:, 0] + b1 * corners[:, 1] + b2 * corners[:, 2]
    has = prep.part_has_uv[prep.tri_part[tri]]
    return np.where(has[:, None], np.column_stack([uv, np.ones(len(tri))]), 0.0)


@njit
def _barycentrics(p0, e1, e2, tri, p, out):
    for i in range(len(tri)):
        out[i, 0], out[i, 1] = uv_at(p0, e1, e2, tri[i], p[i, 0], p[i, 1], p[i, 2])


def _denoising(prep, cam, values, rng) -> None:
    """Albedo and normal at each path's last vertex (the walk stopped at the first that is
    not purely specular), and the emission the path met up to there."""
    albedo = np.zeros((cam.N, 3))
    normal = np.zeros((cam.N, 3))
    depth = np.zeros(cam.N)
    last = cam.length - 1
    for j in range(1, cam.V):
        on = np.flatnonzero((last >= j) & (cam.light_id[j] != ESCAPED) & (cam.tri[j] >= 0))
        if len(on):
            beta = np.asarray(vertex_rows(cam, "beta", j, on), np.float64).mean(1)
            depth[on] += beta * (np.sqrt(at(cam.d2prev, j, on)) - (_near(prep, cam, on) if j == 1 else 0.0))
        idx = np.flatnonzero((last == j) & (cam.light_id[j] != ESCAPED) & (cam.tri[j] >= 0))
        if not len(idx):
            continue
        m = vertex_bsdf(prep, cam, j, idx)
        idx, m = idx[~m.delta_only], m.take(np.flatnonzero(~m.delta_only))
        if not len(idx):
            continue
        wg, ns, ng = (vertex_rows(cam, name, j, idx) for name in ("wprev", "ns", "ng"))
        _, weight, pdf, _ = bsdfs.sample(m, wg, ns, ng, uniform(rng, len(idx), 3), bsdfs.RADIANCE)
        rho = np.where((pdf > 0)[:, None], np.asarray(weight, np.float64), 0.0)
        albedo[idx] = np.asarray(vertex_rows(cam, "beta", j, idx), np.float64) * rho
        normal[idx] = _facing(cam, j, idx, "ns")
    for t in range(2, cam.V + 1):
        seen = hit_emitter(prep, cam, t, "balance", "pt")
        if seen is not None and len(seen.sample):
            np.add.at(albedo, seen.sample, np.nan_to_num(np.asarray(seen.value, np.float64)))
    if "denoising_albedo" in values:
        values["denoising_albedo"][:] = albedo
    if "denoising_depth" in values:
        values["denoising_depth"][:, 0] = depth
    if "denoising_normal" in values:
        s = prep.camera
        basis = np.array([s.right, s.up, s.forward], np.float64)
        basis /= np.linalg.norm(basis, axis=1, keepdims=True)
        values["denoising_normal"][:] = normal @ basis.T
