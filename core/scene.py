"""The scene as the renderer's callers describe it: plain dataclasses of numpy arrays.

Nothing here traces rays; `core.prepared.PreparedScene` turns a Scene into the flat
arrays and the Embree scene the integrators use. Units are the renderer's own:
lengths in scene units, radiance in W/(m² sr), intensity in W/sr (the add-on converts
Blender's light powers).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np


class SceneError(ValueError):
    """Bad scene input: the message names the object, material or file at fault."""


def _rgb(value, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: expected a finite RGB triple, got {value!r}")
    if np.any(arr < 0):
        raise SceneError(f"{what}: negative colour {tuple(arr)}")
    return arr


def _vec3(value, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: expected a finite 3-vector, got {value!r}")
    return arr


# ----------------------------------------------------------------------------- BSDFs

@dataclass
class Diffuse:
    """Lambertian reflection, two-sided."""
    color: Sequence[float] = (0.8, 0.8, 0.8)


@dataclass
class Mirror:
    """Ideal specular reflection scaled by an RGB reflectance."""
    color: Sequence[float] = (1.0, 1.0, 1.0)


@dataclass
class Glass:
    """Smooth dielectric: Fresnel-weighted specular reflection and refraction.

    The geometric normal (triangle winding) points to the outside (IOR 1)."""
    ior: float = 1.5
    color: Sequence[float] = (1.0, 1.0, 1.0)


@dataclass
class Black:
    """Absorbs everything (the backing of an area light)."""


@dataclass
class Glossy:
    """Rough conductor (Blender's Glossy BSDF, GGX): alpha = roughness^2, Schlick-style
    tint F = color + (1 - color)(1 - cos)^5, single scattering (Blender's 'Multiscatter
    GGX' maps here too, darker at high roughness). Roughness < ~0.03 is the ideal mirror."""
    color: Sequence[float] = (0.8, 0.8, 0.8)
    roughness: float = 0.5


@dataclass
class RoughGlass:
    """Blender's Glass BSDF (reflection + refraction, `refraction_only=False`) or
    Refraction BSDF (`refraction_only=True`: transmission only, no Fresnel) with GGX
    roughness; roughness < ~0.03 is the smooth one. Normals point to the outside (IOR 1)."""
    ior: float = 1.5
    color: Sequence[float] = (1.0, 1.0, 1.0)
    roughness: float = 0.0
    refraction_only: bool = False


@dataclass
class Principled:
    """Blender's Principled BSDF (inputs of the same names) as Cycles layers it in Blender
    >= 4.0 (core.bsdfs.principled): diffuse base under a GGX dielectric specular layer,
    blended to a rough conductor by `metallic` and to rough glass by `transmission`.
    `specular` scales the layer's F0 (Blender's Specular IOR Level x 2: 1.0 = the IOR's own
    Fresnel); `multiscatter`: distribution 'Multiscatter GGX' (Blender's default) rather
    than 'GGX'. `v1`: the Principled BSDF of Blender < 4.0 instead (Disney diffuse, an
    unlayered specular lobe of F0 0.04 x `specular`, no energy compensation).
    Emission is Material.emission."""
    base_color: Sequence[float] = (0.8, 0.8, 0.8)
    metallic: float = 0.0
    roughness: float = 0.5
    ior: float = 1.5
    transmission: float = 0.0
    specular: float = 1.0
    multiscatter: bool = True
    v1: bool = False
    # Blender 4's coat: a GGX dielectric layer of that roughness and IOR over everything,
    # weighted by `coat`, tinting what it covers by coat_tint^(optical depth) (Cycles'
    # approximation; not with v1)
    coat: float = 0.0
    coat_roughness: float = 0.03
    coat_ior: float = 1.5
    coat_tint: Sequence[float] = (1.0, 1.0, 1.0)

    @property
    def color(self):
        return self.base_color

    @color.setter
    def color(self, value):
        self.base_color = value


@dataclass
class Mix:
    """Blender's Mix Shader: (1 - factor) a + factor b. `a` and `b` are indices into
    Scene.materials or BSDF objects (Diffuse, Glossy, Mix, ...) given inline; the
    components' own textures, vertex colours and emission are not used, the Mix material's
    are (its texture x vertex colour multiplies both components' colours)."""
    a: object = 0
    b: object = 0
    factor: float = 0.5


@dataclass
class Texture:
    """An image a shader program reads (Material.base_color_texture: looked up bilinearly
    at the mesh's UVs with REPEAT wrapping, Blender's Image Texture defaults). `pixels` is
    (H, W, 3 or 4), float or uint8 (uint8 / 255), row 0 at v = 0 (the bottom row, the
    order of Blender's Image.pixels). `srgb`: the pixels are sRGB encoded (Blender's
    colour space 'sRGB'; bytes are decoded after filtering, as Cycles does); False for
    linear data ('Non-Color', EXR)."""
    pixels: np.ndarray
    srgb: bool = True
    name: str = "texture"
    # what a 4th channel means (Blender's Alpha mode): STRAIGHT (the core premultiplies, as
    # Cycles does), PREMUL (already), or NONE (data, channel packed: left alone)
    alpha: str = "STRAIGHT"

    def validate(self, where: str) -> None:
        px = np.asarray(self.pixels)
        if px.ndim != 3 or px.shape[2] not in (3, 4) or px.shape[0] < 1 or px.shape[1] < 1:
            raise SceneError(f"{where}: texture '{self.name}' pixels must have shape (H, W, 3 or 4), got {px.shape}")
        if not (np.issubdtype(px.dtype, np.floating) or px.dtype == np.uint8):
            raise SceneError(f"{where}: texture '{self.name}' pixels must be float or uint8, got {px.dtype}")
        if np.issubdtype(px.dtype, np.floating) and not np.all(np.isfinite(px)):
            raise SceneError(f"{where}: texture '{self.name}' pixels contain NaN or Inf")
        if self.alpha not in ("STRAIGHT", "PREMUL", "NONE"):
            raise SceneError(f"{where}: texture '{self.name}' alpha must be STRAIGHT, PREMUL or NONE, got {self.alpha!r}")


def _unit_interval(value, what: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and 0.0 <= v <= 1.0):
        raise SceneError(f"{what} must be in [0, 1], got {value!r}")
    return v


BSDF_TYPES = (Diffuse, Mirror, Glass, Black, Glossy, RoughGlass, Principled, Mix)


def validate_bsdf(b, where: str, n_materials: int, depth: int = 0) -> None:
    if not isinstance(b, BSDF_TYPES):
        raise SceneError(f"{where}: unsupported BSDF {type(b).__name__}")
    if isinstance(b, Mix):
        if depth > 16:
            raise SceneError(f"{where}: Mix nested deeper than 16 levels")
        b.factor = _unit_interval(b.factor, f"{where}: Mix factor")
        for part in (b.a, b.b):
            if isinstance(part, (int, np.integer)):
                if not 0 <= int(part) < n_materials:
                    raise SceneError(f"{where}: Mix component index {part} out of range 0..{n_materials - 1}")
            else:
                validate_bsdf(part, where, n_materials, depth + 1)
        return
    if not isinstance(b, Black):
        b.color = _rgb(b.color, f"{where} colour")
    if isinstance(b, (Glass, RoughGlass, Principled)):
        ior = float(b.ior)
        if not np.isfinite(ior) or ior <= 0:
            raise SceneError(f"{where}: IOR must be positive, got {b.ior!r}")
    if isinstance(b, (Glossy, RoughGlass, Principled)):
        b.roughness = _unit_interval(b.roughness, f"{where}: roughness")
    if isinstance(b, Principled):
        b.metallic = _unit_interval(b.metallic, f"{where}: metallic")
        b.transmission = _unit_interval(b.transmission, f"{where}: transmission")
        sp = float(b.specular)
        if not (np.isfinite(sp) and sp >= 0):
            raise SceneError(f"{where}: specular must be >= 0, got {b.specular!r}")
        b.coat = _unit_interval(b.coat, f"{where}: coat")
        b.coat_roughness = _unit_interval(b.coat_roughness, f"{where}: coat_roughness")
        ci = float(b.coat_ior)
        if not (np.isfinite(ci) and ci >= 1.0):
            raise SceneError(f"{where}: coat_ior must be >= 1, got {b.coat_ior!r}")
        b.coat_tint = _rgb(b.coat_tint, f"{where}: coat_tint")
        if b.coat > 0 and b.v1:
            raise SceneError(f"{where}: coat is Blender 4's layer; a v1 Principled has none")


@dataclass
class Material:
    name: str = "material"
    bsdf: object = field(default_factory=Diffuse)
    emission: Sequence[float] = (0.0, 0.0, 0.0)     # radiance, W/(m² sr)
    emission_two_sided: bool = True                 # Blender's Emission shader is two-sided
    # the shading colour is bsdf colour x texture(uv) x vertex colour, each factor when
    # given (a node that replaces Base Color: pass the BSDF colour (1, 1, 1))
    base_color_texture: Optional[Texture] = None
    use_vertex_color: bool = False
    # the shading colour as a shader program computes it (core.shaders.program.Program;
    # replaces bsdf colour x texture x vertex colour)
    color_program: object = None
    # a Mix material's per-point colour (its colour program, texture, vertex colours)
    # tints its first (0) or second (1) component only (a textured BSDF mixed with an
    # untextured one); None: every component
    color_side: Optional[int] = None
    # the BSDF's (roughness, metallic, transmission) as a shader program computes them per
    # point: its result's three components, each clamped to [0, 1] (a Glossy or a RoughGlass
    # reads the roughness, a Principled all three, a Mix the first as its factor; they
    # replace the BSDF's own values)
    input_program: object = None
    # the shading normal as a shader program computes it (a Normal Map): its result, a unit
    # world-space vector, replaces the mesh's own normal for the BSDF
    normal_program: object = None
    # the emitted radiance as a shader program computes it (an emission texture): emission x
    # its result at each point of the material's faces, negative components 0 (the faces
    # emit only where emission is positive)
    emission_program: object = None
    # coverage: rays pass straight through the surface with probability 1 - alpha (a
    # cut-out leaf, a decal), the alpha program's result (its first component, clamped to
    # [0, 1]) at each point where given, replacing alpha
    alpha: float = 1.0
    alpha_program: object = None
    # Blender's Holdout: a camera ray that meets the surface sees a hole in the film (no
    # coverage, Film > Transparent's alpha 0); give it a Black BSDF, as other rays find it
    holdout: bool = False
    # a mapped normal whose mirror direction of the view falls below the surface is turned
    # back towards it on camera paths (Cycles' Bump Map Correction)
    valid_normals: bool = True
    pass_index: int = 0                     # the Material Index pass's value (Blender's Pass Index)

    def validate(self, n_materials: int = 0) -> None:
        where = f"material '{self.name}'"
        validate_bsdf(self.bsdf, where, n_materials)
        if self.base_color_texture is not None:
            if not isinstance(self.base_color_texture, Texture):
                raise SceneError(f"{where}: base_color_texture must be a Texture, got {type(self.base_color_texture).__name__}")
            self.base_color_texture.validate(where)
        from .shaders.program import Program
        for name in ("color_program", "input_program", "normal_program", "emission_program", "alpha_program"):
            prog = getattr(self, name)
            if prog is None:
                continue
            if not isinstance(prog, Program):
                raise SceneError(f"{where}: {name} must be a core.shaders.program.Program, got {type(prog).__name__}")
            prog.validate(where)
        if self.color_side is not None and (self.color_side not in (0, 1) or not isinstance(self.bsdf, Mix)):
            raise SceneError(f"{where}: color_side is 0 or 1, the component of a Mix the colour tints; got "
                             f"{self.color_side!r} on a {type(self.bsdf).__name__}")
        if self.input_program is not None and not isinstance(self.bsdf, (Glossy, RoughGlass, Principled, Mix)):
            raise SceneError(f"{where}: input_program gives roughness, metallic and transmission (a Mix's factor), "
                             f"which a {type(self.bsdf).__name__} does not have (only Glossy, RoughGlass, "
                             f"Principled and Mix)")
        self.emission = _rgb(self.emission, f"{where} emission")
        a = float(self.alpha)
        if not 0.0 <= a <= 1.0:
            raise SceneError(f"{where}: alpha must be in [0, 1], got {self.alpha!r}")
        if (a < 1.0 or self.alpha_program is not None) and max(self.emission) > 0:
            raise SceneError(f"{where}: an emitting material cannot have alpha (the core's emitters are opaque)")
        if self.emission_program is not None and not max(self.emission) > 0:
            raise SceneError(f"{where}: emission_program multiplies emission, which is {tuple(self.emission)}: "
                             f"nothing would emit (set emission, e.g. (1, 1, 1))")


# ----------------------------------------------------------------------------- geometry

@dataclass
class Mesh:
    """A triangle mesh. `transform` (4x4, object to world) is applied when the scene is
    prepared; `normals` are per-vertex shading normals (None: flat shading);
    `material` is one index into Scene.materials or one per triangle."""
    positions: np.ndarray
    indices: np.ndarray
    material: object = 0
    normals: Optional[np.ndarray] = None
    transform: Optional[np.ndarray] = None
    name: str = "mesh"
    uvs: Optional[np.ndarray] = None        # (N, 2) per vertex: texture coordinates
    colors: Optional[np.ndarray] = None     # (N, 3) per vertex: linear RGB vertex colour
    # (N, 4) per vertex: the tangent of the UV map a normal map reads (object space, as
    # Blender's MikkTSpace tangents) and the bitangent sign (+-1)
    tangents: Optional[np.ndarray] = None
    # what shader programs read of the object: its texture space ((centre, half size) in
    # object space, Generated coordinates span it; None: the mesh's box) and Object Info's
    # Color and Random
    texture_space: Optional[tuple] = None
    object_color: Optional[Sequence[float]] = None
    object_random: float = 0.0
    pass_index: int = 0                     # the Object Index pass's value (Blender's Pass Index)
    # Blender's object (or collection) Holdout: where a camera ray meets the mesh first the
    # film has a hole (black, alpha 0); every other ray sees its material as it is
    holdout: bool = False
    # Blender's Visibility > Ray Visibility > Camera: off, camera rays pass the mesh as if it
    # were not there (every other ray meets it)
    camera_visible: bool = True

    def validate(self, n_materials: int) -> None:
        where = f"mesh '{self.name}'"
        p = np.asarray(self.positions, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise SceneError(f"{where}: positions must have shape (N, 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise SceneError(f"{where}: positions contain NaN or Inf")
        idx = np.asarray(self.indices)
        if idx.ndim != 2 or idx.shape[1] != 3 or not np.issubdtype(idx.dtype, np.integer):
            raise SceneError(f"{where}: indices must be integer with shape (M, 3), got {idx.dtype} {idx.shape}")
        if idx.size and (idx.min() < 0 or idx.max() >= len(p)):
            raise SceneError(f"{where}: triangle indices out of range 0..{len(p) - 1}")
        mat = np.asarray(self.material)
        if mat.ndim == 0:
            mat = np.full(len(idx), int(mat))
        if mat.shape != (len(idx),):
            raise SceneError(f"{where}: material must be one index or one per triangle ({len(idx)})")
        if mat.size and (mat.min() < 0 or mat.max() >= n_materials):
            raise SceneError(f"{where}: material index out of range 0..{n_materials - 1}")
        if self.normals is not None:
            n = np.asarray(self.normals, dtype=np.float64)
            if n.shape != p.shape or not np.all(np.isfinite(n)):
                raise SceneError(f"{where}: normals must be finite with the shape of positions {p.shape}")
        if self.uvs is not None:
            uv = np.asarray(self.uvs, dtype=np.float64)
            if uv.shape != (len(p), 2) or not np.all(np.isfinite(uv)):
                raise SceneError(f"{where}: uvs must be finite with shape ({len(p)}, 2) (one per vertex), got {uv.shape}")
        if self.tangents is not None:
            tg = np.asarray(self.tangents, dtype=np.float64)
            if tg.shape != (len(p), 4) or not np.all(np.isfinite(tg)):
                raise SceneError(f"{where}: tangents must be finite with shape ({len(p)}, 4) (tangent and sign per "
                                 f"vertex), got {tg.shape}")
        if self.colors is not None:
            c = np.asarray(self.colors, dtype=np.float64)
            if c.ndim != 2 or c.shape[0] != len(p) or c.shape[1] not in (3, 4) or not np.all(np.isfinite(c)):
                raise SceneError(f"{where}: colors must be finite with shape ({len(p)}, 3) (one RGB per vertex), got {c.shape}")
            if np.any(c < 0):
                raise SceneError(f"{where}: colors must not be negative")
        if self.transform is not None:
            t = np.asarray(self.transform, dtype=np.float64)
            if t.shape != (4, 4) or not np.all(np.isfinite(t)):
                raise SceneError(f"{where}: transform must be a finite 4x4 matrix")
        if self.texture_space is not None:
            ts = np.asarray(self.texture_space, dtype=np.float64)
            if ts.shape != (2, 3) or not np.all(np.isfinite(ts)):
                raise SceneError(f"{where}: texture_space must be finite (centre, half size), two 3-vectors")
        if self.object_color is not None:
            self.object_color = _rgb(self.object_color, f"{where} object colour")
        if not np.isfinite(float(self.object_random)):
            raise SceneError(f"{where}: object_random must be finite, got {self.object_random!r}")

    def check_materials(self, materials) -> None:
        """A material with a texture needs UVs (named errors, at prepare time)."""
        mat = np.unique(np.asarray(self.material).reshape(-1))
        for i in mat:
            m = materials[int(i)]
            if m.base_color_texture is not None and self.uvs is None:
                raise SceneError(f"mesh '{self.name}': material '{m.name}' has a base colour texture but the mesh has no uvs")


# ----------------------------------------------------------------------------- emitters
# Light objects (rectangles, disks, spheres, spots) are not geometry, as in Cycles: they block
# no ray, a ray that meets one collects its emission and goes on. `camera_visible` False
# hides a light from camera rays only (Blender's Ray Visibility > Camera, off by default for
# lights): paths of one edge, camera to light, are left out of every technique.

@dataclass
class PointLight:
    """Delta-position light of radiant intensity `intensity` (W/sr), isotropic."""
    position: Sequence[float]
    intensity: Sequence[float]
    name: str = "point"


@dataclass
class RectLight:
    """One-sided rectangle: corner + edge_u + edge_v, emitting `radiance` along
    normalize(cross(edge_u, edge_v))."""
    corner: Sequence[float]
    edge_u: Sequence[float]
    edge_v: Sequence[float]
    radiance: Sequence[float]
    name: str = "rect"
    camera_visible: bool = True


@dataclass
class DiskLight:
    """One-sided disk emitting `radiance` along `normal`."""
    center: Sequence[float]
    normal: Sequence[float]
    radius: float
    radiance: Sequence[float]
    name: str = "disk"
    camera_visible: bool = True


@dataclass
class SphereLight:
    """Sphere of radius `radius` emitting `radiance` (W/(m² sr)) outwards, uniformly
    (Blender's point light with a radius: L = P / (4 pi² r²), the add-on converts)."""
    position: Sequence[float]
    radius: float
    radiance: Sequence[float]
    name: str = "sphere"
    camera_visible: bool = True

    def validate(self) -> None:
        where = f"light '{self.name}'"
        self.position = _vec3(self.position, f"{where} position")
        if not (np.isfinite(float(self.radius)) and float(self.radius) > 0):
            raise SceneError(f"{where}: sphere radius must be positive, got {self.radius!r}")
        self.radiance = _rgb(self.radiance, f"{where} radiance")


@dataclass
class SpotLight:
    """Blender's spot: a point light (radius 0: `intensity` in W/sr on the axis) or a sphere
    light (radius > 0: `radiance`), masked by the cone of full angle `spot_size` around
    `direction` with Cycles' smoothstep edge of relative width `spot_blend`. The mask does
    not concentrate power: on the axis it equals the unmasked light."""
    position: Sequence[float]
    direction: Sequence[float]
    spot_size: float
    spot_blend: float = 0.15
    intensity: Sequence[float] = (0.0, 0.0, 0.0)    # radius 0
    radius: float = 0.0
    radiance: Sequence[float] = (0.0, 0.0, 0.0)     # radius > 0
    name: str = "spot"
    camera_visible: bool = True

    def validate(self) -> None:
        where = f"light '{self.name}'"
        self.position = _vec3(self.position, f"{where} position")
        d = _vec3(self.direction, f"{where} direction")
        if np.linalg.norm(d) == 0:
            raise SceneError(f"{where}: zero spot direction")
        if not (0 < float(self.spot_size) <= np.pi):
            raise SceneError(f"{where}: spot_size must be in (0, pi] radians, got {self.spot_size!r}")
        if not (0 <= float(self.spot_blend) <= 1):
            raise SceneError(f"{where}: spot_blend must be in [0, 1], got {self.spot_blend!r}")
        if not (np.isfinite(float(self.radius)) and float(self.radius) >= 0):
            raise SceneError(f"{where}: radius must be >= 0, got {self.radius!r}")
        self.intensity = _rgb(self.intensity, f"{where} intensity")
        self.radiance = _rgb(self.radiance, f"{where} radiance")


@dataclass
class SunLight:
    """Directional light arriving from `direction` (pointing from the scene towards the
    sun) with irradiance `irradiance` (W/m², at normal incidence). `angle` is the sun's
    full angular diameter: 0 is a delta direction, > 0 a uniform cone of radiance
    L = E / (pi sin²(angle/2))."""
    direction: Sequence[float]
    irradiance: Sequence[float]
    angle: float = 0.0
    name: str = "sun"
    camera_visible: bool = True       # the sun's disc seen straight from the camera (angle > 0)

    def validate(self) -> None:
        where = f"light '{self.name}'"
        d = _vec3(self.direction, f"{where} direction")
        if np.linalg.norm(d) == 0:
            raise SceneError(f"{where}: zero sun direction")
        if not (0 <= float(self.angle) < np.pi):
            raise SceneError(f"{where}: angle must be in [0, pi) radians, got {self.angle!r}")
        self.irradiance = _rgb(self.irradiance, f"{where} irradiance")


@dataclass
class Environment:
    """Distant light from every direction (Blender's World): radiance color x strength,
    times an optional equirectangular image (H, W, 3) float32 in Blender's Environment
    Texture mapping (u = 0.5 looks along +X, u = 0.25 along +Y, top row +Z). `rotation`
    (3x3, optional) maps world directions into the image's frame."""
    color: Sequence[float] = (1.0, 1.0, 1.0)
    strength: float = 1.0
    image: Optional[np.ndarray] = None
    rotation: Optional[np.ndarray] = None
    name: str = "world"
    camera_visible: bool = True       # False: camera rays that leave the scene see black

    def validate(self) -> None:
        where = f"environment '{self.name}'"
        self.color = _rgb(self.color, f"{where} color")
        if not (np.isfinite(float(self.strength)) and float(self.strength) >= 0):
            raise SceneError(f"{where}: strength must be finite and >= 0, got {self.strength!r}")
        if self.image is not None:
            img = np.asarray(self.image, np.float32)
            if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
                raise SceneError(f"{where}: image must have shape (H, W, 3), got {img.shape}")
            if not np.all(np.isfinite(img)) or np.any(img < 0):
                raise SceneError(f"{where}: image holds NaN, Inf or negative values")
            self.image = img
        if self.rotation is not None:
            r = np.asarray(self.rotation, np.float64)
            if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-5):
                raise SceneError(f"{where}: rotation must be a 3x3 rotation matrix")
            self.rotation = r


# ----------------------------------------------------------------------------- sensor

@dataclass
class PixelFilter:
    """Film > Pixel Filter, as Cycles defines it (core.sensors.filter): 'box',
    'gaussian' or 'blackman_harris' of `width` pixels (Blender's Filter Size)."""
    kind: str = "box"
    width: float = 1.0

    def validate(self, where: str) -> None:
        if self.kind not in ("box", "gaussian", "blackman_harris"):
            raise SceneError(f"{where}: pixel filter must be box, gaussian or blackman_harris, got {self.kind!r}")
        if not (np.isfinite(float(self.width)) and 0.01 <= float(self.width) <= 100.0):
            raise SceneError(f"{where}: pixel filter width must be in [0.01, 100] pixels, got {self.width!r}")


@dataclass
class PinholeCamera:
    """A pinhole camera. `fov` (radians) spans the film along `fov_axis` ('x', 'y', or
    'auto' = the larger film dimension, as Blender's sensor fit AUTO). `shift` moves the
    film window in units of its larger dimension (Blender's lens shift). `crop` =
    (x0, y0, x1, y1) in pixels, top-left origin, end exclusive: only that window is rendered.
    The camera sees what lies between `clip_start` and `clip_end` along its view axis (view
    depth, as Blender's clipping): nearer and farther surfaces are invisible to it, and
    light from beyond clip end arrives only from lights at infinity."""
    position: Sequence[float]
    look_at: Sequence[float]
    up: Sequence[float] = (0.0, 1.0, 0.0)
    width: int = 256
    height: int = 256
    fov: float = np.radians(40.0)
    fov_axis: str = "auto"
    shift: Sequence[float] = (0.0, 0.0)
    pixel_aspect: float = 1.0                       # pixel width / pixel height
    crop: Optional[Sequence[int]] = None
    name: str = "camera"
    clip_start: float = 0.0
    clip_end: float = float("inf")
    pixel_filter: PixelFilter = field(default_factory=PixelFilter)

    def validate(self) -> None:
        where = f"camera '{self.name}'"
        if not isinstance(self.pixel_filter, PixelFilter):
            raise SceneError(f"{where}: pixel_filter must be a PixelFilter, got {type(self.pixel_filter).__name__}")
        self.pixel_filter.validate(where)
        start, end = float(self.clip_start), float(self.clip_end)
        if not (0.0 <= start < end) or np.isnan(end):
            raise SceneError(f"{where}: clipping must satisfy 0 <= clip_start < clip_end, got {start:g} .. {end:g}")
        p = _vec3(self.position, f"{where} position")
        t = _vec3(self.look_at, f"{where} look_at")
        u = _vec3(self.up, f"{where} up")
        f = t - p
        if np.linalg.norm(f) == 0:
            raise SceneError(f"{where}: look_at equals position")
        if np.linalg.norm(np.cross(f, u)) < 1e-9 * np.linalg.norm(f) * max(np.linalg.norm(u), 1e-30):
            raise SceneError(f"{where}: up vector is parallel to the view direction")
        if int(self.width) < 1 or int(self.height) < 1:
            raise SceneError(f"{where}: resolution must be positive, got {self.width}x{self.height}")
        if not (0 < float(self.fov) < np.pi):
            raise SceneError(f"{where}: field of view must be in (0, pi) radians, got {self.fov}")
        if self.fov_axis not in ("x", "y", "auto"):
            raise SceneError(f"{where}: fov_axis must be 'x', 'y' or 'auto', got {self.fov_axis!r}")
        if not float(self.pixel_aspect) > 0:
            raise SceneError(f"{where}: pixel_aspect must be positive")
        if self.crop is not None:
            x0, y0, x1, y1 = (int(c) for c in self.crop)
            if not (0 <= x0 < x1 <= self.width and 0 <= y0 < y1 <= self.height):
                raise SceneError(f"{where}: crop {tuple(self.crop)} is not inside {self.width}x{self.height}")


@dataclass
class ThinLensCamera(PinholeCamera):
    """A pinhole camera with a thin lens of radius `aperture_radius` focused at
    `focus_distance` along the view axis (Blender: radius = lens mm 1e-3 / (2 fstop))."""
    aperture_radius: float = 0.01
    focus_distance: float = 1.0

    def validate(self) -> None:
        super().validate()
        where = f"camera '{self.name}'"
        if float(self.clip_start) > 0 or np.isfinite(float(self.clip_end)):
            # a light path reaches the lens through the near region (t = 0): not clipped
            raise SceneError(f"{where}: a thin lens camera does not clip; clip_start and clip_end must be 0 and inf")
        if not (np.isfinite(float(self.aperture_radius)) and float(self.aperture_radius) > 0):
            raise SceneError(f"{where}: aperture_radius must be positive, got {self.aperture_radius!r}")
        if not (np.isfinite(float(self.focus_distance)) and float(self.focus_distance) > 0):
            raise SceneError(f"{where}: focus_distance must be positive, got {self.focus_distance!r}")


@dataclass
class OrthographicCamera(PinholeCamera):
    """Parallel projection along the view axis; `ortho_scale` is the film's extent along
    the fitted axis (Blender's Orthographic Scale, sensor fit as `fov_axis`); `fov` unused.
    Rays start on the plane through `position`."""
    ortho_scale: float = 1.0

    def validate(self) -> None:
        super().validate()
        where = f"camera '{self.name}'"
        if not (np.isfinite(float(self.ortho_scale)) and float(self.ortho_scale) > 0):
            raise SceneError(f"{where}: ortho_scale must be positive, got {self.ortho_scale!r}")


@dataclass
class Mist:
    """The Mist pass's ramp (Blender's World > Mist Pass): 0 at `start` from the camera, 1
    at start + `depth`, shaped by `falloff` (2: quadratic, 1: linear, 0.5: inverse
    quadratic, the exponent Cycles raises the ramp to)."""
    start: float = 5.0
    depth: float = 25.0
    falloff: float = 2.0

    def validate(self) -> None:
        for name in ("start", "depth", "falloff"):
            if not np.isfinite(float(getattr(self, name))):
                raise SceneError(f"mist: {name} must be finite, got {getattr(self, name)!r}")
        if float(self.depth) < 0 or float(self.falloff) <= 0:
            raise SceneError(f"mist: depth must be >= 0 and falloff > 0, got {self.depth!r} and {self.falloff!r}")


@dataclass
class Scene:
    meshes: list = field(default_factory=list)
    materials: list = field(default_factory=list)
    lights: list = field(default_factory=list)
    camera: Optional[PinholeCamera] = None
    # how many surfaces of alpha < 1 a ray passes at most (Cycles' Transparent bounces);
    # the next one holds it (core.transparency)
    transparent_max_bounces: int = 64
    mist: Mist = field(default_factory=Mist)

    def validate(self) -> None:
        if self.camera is None:
            raise SceneError("scene has no camera")
        self.mist.validate()
        self.camera.validate()
        for m in self.materials:
            m.validate(len(self.materials))
        for mesh in self.meshes:
            mesh.validate(len(self.materials))
            mesh.check_materials(self.materials)
        for light in self.lights:
            where = f"light '{getattr(light, 'name', '?')}'"
            if isinstance(light, PointLight):
                _vec3(light.position, f"{where} position")
                light.intensity = _rgb(light.intensity, f"{where} intensity")
            elif isinstance(light, RectLight):
                _vec3(light.corner, f"{where} corner")
                eu, ev = _vec3(light.edge_u, f"{where} edge_u"), _vec3(light.edge_v, f"{where} edge_v")
                if np.linalg.norm(np.cross(eu, ev)) <= 0:
                    raise SceneError(f"{where}: edges are parallel or zero (no area)")
                light.radiance = _rgb(light.radiance, f"{where} radiance")
            elif isinstance(light, DiskLight):
                _vec3(light.center, f"{where} center")
                if np.linalg.norm(_vec3(light.normal, f"{where} normal")) == 0:
                    raise SceneError(f"{where}: zero normal")
                if not float(light.radius) > 0:
                    raise SceneError(f"{where}: radius must be positive, got {light.radius}")
                light.radiance = _rgb(light.radiance, f"{where} radiance")
            elif isinstance(light, (SphereLight, SpotLight, SunLight, Environment)):
                light.validate()
            else:
                raise SceneError(f"{where}: unsupported light type {type(light).__name__}")
        if sum(isinstance(l, Environment) for l in self.lights) > 1:
            raise SceneError("scene has more than one Environment (the World is one light)")
