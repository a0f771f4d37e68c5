"""Canonical scenes built in code: the Cornell box, the furnace sphere, the lecture's glass
caustic, the glass slab and the smooth low-poly sphere. Tests, benchmarks and the demo
share them; the Blender versions live in blend_scenes/."""
from __future__ import annotations

import numpy as np

from .scene import Diffuse, Glass, Material, Mesh, Mirror, PinholeCamera, PointLight, RectLight, Scene, SphereLight

WHITE, RED, GREEN = (0.73, 0.73, 0.73), (0.63, 0.065, 0.05), (0.14, 0.45, 0.091)


def quads(quads_list):
    """Quads given as 4 corners each -> (positions, triangle indices)."""
    pts = np.asarray(quads_list, np.float64).reshape(-1, 3)
    idx = []
    for q in range(len(quads_list)):
        a = 4 * q
        idx += [[a, a + 1, a + 2], [a, a + 2, a + 3]]
    return pts, np.array(idx)


def box_walls(s=2.0):
    """The six walls of the cube [-s, s]^3 as quads wound to face inwards (a closed room)."""
    return quads([[[-s, -s, -s], [s, -s, -s], [s, -s, s], [-s, -s, s]],
                  [[-s, s, -s], [-s, s, s], [s, s, s], [s, s, -s]],
                  [[-s, -s, s], [s, -s, s], [s, s, s], [-s, s, s]],
                  [[-s, -s, -s], [-s, s, -s], [s, s, -s], [s, -s, -s]],
                  [[-s, -s, -s], [-s, -s, s], [-s, s, s], [-s, s, -s]],
                  [[s, -s, -s], [s, s, -s], [s, s, s], [s, -s, s]]])


def cornell_box(width=256, height=256, light_radiance=(17.0, 12.0, 4.0), fov_deg=39.3) -> Scene:
    """The Cornell box with the official measured geometry (mm) and camera."""
    floor = [[552.8, 0, 0], [0, 0, 0], [0, 0, 559.2], [549.6, 0, 559.2]]
    ceiling = [[556, 548.8, 0], [556, 548.8, 559.2], [0, 548.8, 559.2], [0, 548.8, 0]]
    back = [[549.6, 0, 559.2], [0, 0, 559.2], [0, 548.8, 559.2], [556, 548.8, 559.2]]
    green = [[0, 0, 559.2], [0, 0, 0], [0, 548.8, 0], [0, 548.8, 559.2]]
    red = [[552.8, 0, 0], [549.6, 0, 559.2], [556, 548.8, 559.2], [556, 548.8, 0]]
    short = [[[130, 165, 65], [82, 165, 225], [240, 165, 272], [290, 165, 114]],
             [[290, 0, 114], [290, 165, 114], [240, 165, 272], [240, 0, 272]],
             [[130, 0, 65], [130, 165, 65], [290, 165, 114], [290, 0, 114]],
             [[82, 0, 225], [82, 165, 225], [130, 165, 65], [130, 0, 65]],
             [[240, 0, 272], [240, 165, 272], [82, 165, 225], [82, 0, 225]]]
    tall = [[[423, 330, 247], [265, 330, 296], [314, 330, 456], [472, 330, 406]],
            [[423, 0, 247], [423, 330, 247], [472, 330, 406], [472, 0, 406]],
            [[472, 0, 406], [472, 330, 406], [314, 330, 456], [314, 0, 456]],
            [[314, 0, 456], [314, 330, 456], [265, 330, 296], [265, 0, 296]],
            [[265, 0, 296], [265, 330, 296], [423, 330, 247], [423, 0, 247]]]
    mats = [Material("white", Diffuse(WHITE)), Material("red", Diffuse(RED)), Material("green", Diffuse(GREEN))]
    meshes = []
    for name, qs, m in (("floor", [floor], 0), ("ceiling", [ceiling], 0), ("back", [back], 0),
                        ("green_wall", [green], 2), ("red_wall", [red], 1), ("short_block", short, 0),
                        ("tall_block", tall, 0)):
        p, i = quads(qs)
        meshes.append(Mesh(p, i, m, name=name))
    # the light sits just below the ceiling (the official data puts it in the ceiling plane)
    light = RectLight(corner=(343, 548.7, 227), edge_u=(0, 0, 105), edge_v=(-130, 0, 0),
                      radiance=light_radiance, name="light")
    cam = PinholeCamera(position=(278, 273, -800), look_at=(278, 273, 0), up=(0, 1, 0),
                        width=width, height=height, fov=np.radians(fov_deg), fov_axis="auto")
    return Scene(meshes, mats, [light], cam)


def uv_sphere(center, radius, n_u=48, n_v=24, smooth=False, inward=False):
    """A UV sphere; with smooth=True it carries its analytic per-vertex normals."""
    th = np.linspace(0, np.pi, n_v + 1)
    ph = np.linspace(0, 2 * np.pi, n_u + 1)[:-1]
    T, P = np.meshgrid(th, ph, indexing="ij")
    n = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    pts = np.asarray(center, float) + radius * n
    idx = []
    for i in range(n_v):
        for j in range(n_u):
            a, b = i * n_u + j, i * n_u + (j + 1) % n_u
            c, d = a + n_u, b + n_u
            if i > 0:
                idx.append([a, c, b])
            if i < n_v - 1:
                idx.append([b, c, d])
    idx = np.array(idx)
    if inward:
        idx = idx[:, [0, 2, 1]]
        n = -n
    return pts, idx, (n if smooth else None)


def furnace(width=32, height=32, emitting_walls=False) -> Scene:
    """Inside a closed diffuse sphere of radius 1 and albedo 0.5, lit either by a point light
    of intensity pi at its centre or by walls emitting 0.5: every pixel converges to 1."""
    pts, idx, _ = uv_sphere((0, 0, 0), 1.0, 128, 64, inward=True)
    mat = Material("wall", Diffuse((0.5, 0.5, 0.5)), emission=(0.5, 0.5, 0.5) if emitting_walls else (0, 0, 0))
    lights = [] if emitting_walls else [PointLight((0, 0, 0), (np.pi, np.pi, np.pi), "centre")]
    cam = PinholeCamera(position=(0, 0, 0.3), look_at=(0.3, 0.2, 1.0), up=(0, 1, 0),
                        width=width, height=height, fov=np.radians(70))
    return Scene([Mesh(pts, idx, 0, name="sphere")], [mat], lights, cam)


def glass_caustic(width=96, height=64, ior=1.5, light_radius=0.0, smooth=True, segments=(64, 32),
                  crop=None) -> Scene:
    """The lecture's figure 1: a point light above a glass sphere on a diffuse plane.
    light_radius > 0 makes the lamp a sphere light of the same intensity seen from afar
    (L = I / (pi r^2)), which path tracing can hit through the glass; `segments` the UV
    sphere's (n_u, n_v), `smooth` its interpolated normals (False: flat shading)."""
    floor = quads([[[-4, 0, -4], [-4, 0, 4], [4, 0, 4], [4, 0, -4]]])
    sp, si, sn = uv_sphere((0, 1.0, 0), 1.0, *segments, smooth=smooth)
    mats = [Material("floor", Diffuse((0.8, 0.8, 0.8))), Material("glass", Glass(ior))]
    intensity = 60.0
    if light_radius > 0:
        light = SphereLight((0.0, 4.0, 0.0), light_radius, (intensity / (np.pi * light_radius ** 2),) * 3, "lamp")
    else:
        light = PointLight((0.0, 4.0, 0.0), (intensity,) * 3, "lamp")
    cam = PinholeCamera(position=(0, 3.2, 7.0), look_at=(0, 0.6, 0), up=(0, 1, 0),
                        width=width, height=height, fov=np.radians(45), crop=crop)
    return Scene([Mesh(*floor, 0, name="floor"), Mesh(sp, si, 1, normals=sn, name="sphere")], mats, [light], cam)
