"""Shader programs: what a material's node graph computes at a shading point, as a short
list of operations over registers (Cycles' SVM has the same shape). The add-on compiles a
node tree into one; the core runs it in compiled code at every surface hit
(core.shaders.run) for whatever the material reads from it.

A register holds three float32 values: a colour, a vector, or a scalar in its first
component. Each instruction is ten int32: the operation (OP), its variant (SUB: a Math
operation, a blend mode, an output of a node), the register it writes (OUT), up to six
registers it reads (A .. F, -1: none) and an offset K into the program's data (constants,
colour ramp stops) or its image list. Programs are in static single assignment: every
instruction writes a new register, the last instruction's register is the result.

Building one (Program) dedupes constants and folds a program whose result reads nothing
of the shading point into a constant (`constant`), so a material without textures costs
what a plain colour does."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WIDTH = 10
OP, SUB, OUT, A, B, C, D, E, F, K = range(WIDTH)

# operations (run.py dispatches on these)
CONST = 0           # OUT = data[K : K + 3]
UV = 1              # the mesh's UV map (u, v, 0)
POSITION = 2        # world-space position
NORMAL = 3          # world-space shading normal
OBJECT = 4          # position in the object's space
GENERATED = 5       # position in the object's texture space, [0, 1] over its box
VERTEX_COLOR = 6    # the mesh's colour attribute (RGB)
OBJECT_INFO = 7     # SUB: 0 location, 1 colour, 2 random (scalar)
TRUE_NORMAL = 8     # world-space geometric normal
OBJECT_NORMAL = 9   # the shading normal in object space (Texture Coordinate > Normal)
MATH = 10           # SUB: a math operation (mathops.MATH_OPS); A, B, C scalars; K 1: clamp
VECTOR_MATH = 11    # SUB: a vector operation (mathops.VECTOR_OPS); A, B, C vectors, D scale
MIX_FLOAT = 12      # A factor, B, C values; K 1: clamp the factor
MIX_VECTOR = 13     # A factor (vector when SUB is 1: non-uniform), B, C; K 1: clamp the factor
MIX_COLOR = 14      # SUB: blend mode (color.BLEND_MODES); A factor, B, C; K bit 0: clamp factor, bit 1: result
COLOR_RAMP = 15     # A factor; SUB bit 0: alpha (else colour), bit 1: constant; data at K: count n, n RGBA
MAP_RANGE = 16      # SUB: 0 linear, 1 stepped, 2 smoothstep, 3 smootherstep; A value, B..E from/to, F steps; K 1: clamp
CLAMP = 17          # SUB: 0 min-max, 1 range; A value, B min, C max
INVERT = 18         # A factor, B colour
GAMMA = 19          # A colour, B gamma
BRIGHT_CONTRAST = 20  # A colour, B bright, C contrast
HSV = 21            # A hue, B saturation, C value, D factor, E colour
RGB_TO_BW = 22      # A colour -> scalar
SEPARATE = 23       # SUB: component 0, 1, 2 of A (SUB 3..5: of A's HSV, 6..8: of its HSL)
COMBINE = 24        # A, B, C scalars -> vector (SUB 1: from HSV, 2: from HSL)
MAPPING = 25        # SUB: 0 point, 1 texture, 2 vector, 3 normal; A vector, B location, C rotation, D scale
TO_FLOAT = 26       # SUB: 0 colour -> scalar (luminance), 1 vector -> scalar (average)
TO_VECTOR = 27      # scalar A -> (a, a, a)
IMAGE = 30          # image K at vector A's (x, y); SUB: interpolation | extension << 2 | alpha output << 4
                    # | unassociate alpha << 5
CHECKER = 31        # A vector, B colour 1, C colour 2, D scale; SUB: 0 colour, 1 factor
GRADIENT = 32       # SUB: type (textures.GRADIENT_TYPES); A vector -> factor
NOISE = 33          # A vector, B scale, C detail, D roughness, E (lacunarity, offset, gain), F distortion;
                    # SUB: output | normalize << 1 | type << 2 (noise.NOISE_TYPES)
WHITE_NOISE = 34    # A vector; SUB: 0 value, 1 colour
VORONOI = 35        # A vector, B scale, C randomness, D exponent, E smoothness; SUB: 0 distance, 1 colour,
                    # 2 position | hash before 5.0 << 2 | feature << 3 | metric << 6 | normalize << 8
                    # (noise.VORONOI_FEATURES, VORONOI_METRICS)
IMAGE_BOX = 37      # image K projected from a box: A coordinates, B object-space normal, C blend; SUB as IMAGE's
WAVE = 38           # A vector, B (scale, distortion, detail), C (detail scale, detail roughness, phase);
                    # SUB: textures.wave's kind -> factor
MAGIC = 39          # A vector, B scale, C distortion, K turbulence depth; SUB: 0 colour, 1 factor
VECTOR_ROTATE = 45  # A vector, B centre, C axis, D angle, E Euler rotation; SUB: type (VECTOR_ROTATE_TYPES)
                    # | invert << 3
VECTOR_MAP_RANGE = 46  # SUB: as MAP_RANGE's; A vector, B..E from/to (vectors), F steps (vector); K 1: clamp
WAVELENGTH = 44     # A wavelength (nm) -> linear RGB (color.wavelength)
BACKFACING = 43     # 1 where the ray meets the triangle's back (against its winding's normal), else 0
BRICK = 42          # A vector (scaled), B (mortar size, mortar smooth, bias), C (brick width, row height),
                    # D (offset, offset frequency), E (squash, squash frequency) -> (tint, mortar, 0)
RGB_CURVES = 28     # A factor, B colour; SUB 1: extrapolate; data at K: count n, min x, max x, n RGB entries
BLACKBODY = 29      # A temperature (kelvin) -> linear RGB
NORMAL_MAP = 40     # A colour, B strength -> world-space unit normal; SUB: space (NORMAL_MAP_SPACES)
                    # | Blender < 4's strength (a blend in world space, all spaces) << 3
BUMP = 41           # A height at the point, B, C heights a step along the triangle's first and second
                    # edge (BUMP_STEP), D strength, E distance, F normal in -> unit normal; SUB 1: invert
# The input operations UV, POSITION, OBJECT, GENERATED and VERTEX_COLOR read the point a
# step along the triangle's first (K = 1) or second (K = 2) edge instead of the point
# itself (K = 0): a Bump's heights there (Cycles evaluates them a ray differential away).


# operations that read the shading point (a program that reaches none of them is constant)
VARYING = frozenset({UV, POSITION, NORMAL, OBJECT, GENERATED, VERTEX_COLOR, OBJECT_INFO, TRUE_NORMAL,
                     OBJECT_NORMAL, NORMAL_MAP, BUMP, BACKFACING})
# the rotation types of VECTOR_ROTATE, as Blender's Vector Rotate node names them
VECTOR_ROTATE_TYPES = ("AXIS_ANGLE", "X_AXIS", "Y_AXIS", "Z_AXIS", "EULER_XYZ")
# the spaces of NORMAL_MAP, as Blender's Normal Map node names them
NORMAL_MAP_SPACES = ("TANGENT", "OBJECT", "WORLD", "BLENDER_OBJECT", "BLENDER_WORLD")
# interpolation and extension codes of IMAGE
LINEAR, CLOSEST, CUBIC = 0, 1, 2
REPEAT, EXTEND, CLIP, MIRROR = 0, 1, 2, 3


@dataclass(eq=False)
class Program:
    """A shader program being built, or built. `images` holds core.scene.Texture objects
    (IMAGE's K indexes it); `uses_uv` / `uses_vertex_color`: the program reads the mesh's
    UV map / colour attribute (a mesh without one reads zeros / white)."""
    name: str = "shader"
    code: list = field(default_factory=list)
    data: list = field(default_factory=list)
    images: list = field(default_factory=list)
    _consts: dict = field(default_factory=dict, repr=False)

    @property
    def n_registers(self) -> int:
        return len(self.code)

    @property
    def result(self) -> int:
        return len(self.code) - 1

    def const(self, value) -> int:
        """The register of a constant (a scalar or three values)."""
        v = np.broadcast_to(np.asarray(value, np.float32).reshape(-1), 3) if np.ndim(value) == 0 or \
            np.size(value) == 1 else np.asarray(value, np.float32).reshape(3)
        key = tuple(float(x) for x in v)
        if key not in self._consts:
            self._consts[key] = self.emit(CONST, k=self.put(key))
        return self._consts[key]

    def put(self, values) -> int:
        """Append floats to the program's data; their offset."""
        at = len(self.data)
        self.data.extend(float(x) for x in values)
        return at

    def image(self, texture) -> int:
        for i, t in enumerate(self.images):
            if t is texture:
                return i
        self.images.append(texture)
        return len(self.images) - 1

    def emit(self, op: int, *inputs: int, sub: int = 0, k: int = 0) -> int:
        """Append an instruction reading registers `inputs`; the register it writes."""
        if len(inputs) > 6:
            raise ValueError(f"{self.name}: an instruction reads at most 6 registers, got {len(inputs)}")
        out = len(self.code)
        ins = [int(r) for r in inputs] + [-1] * (6 - len(inputs))
        if any(r >= out for r in ins):
            raise ValueError(f"{self.name}: an instruction reads a register not written before it")
        self.code.append([int(op), int(sub), out] + ins + [int(k)])
        return out

    def reads(self, op: int) -> bool:
        return any(ins[OP] == op for ins in self.live())

    def live(self) -> list:
        """The instructions the result depends on, in order."""
        if not self.code:
            return []
        need = {self.result}
        for ins in reversed(self.code):
            if ins[OUT] in need:
                need.update(r for r in ins[A:K] if r >= 0)
        return [ins for ins in self.code if ins[OUT] in need]

    def varying(self) -> bool:
        return any(ins[OP] in VARYING for ins in self.live())

    def arrays(self):
        """(code (n, WIDTH) int32 of the live instructions, registers renumbered; data
        float32): what the compiled core reads."""
        live = self.live()
        renumber = {ins[OUT]: i for i, ins in enumerate(live)}
        code = np.array([[ins[OP], ins[SUB], renumber[ins[OUT]]]
                         + [renumber[r] if r >= 0 else -1 for r in ins[A:K]] + [ins[K]] for ins in live],
                        np.int32).reshape(-1, WIDTH)
        return code, np.asarray(self.data, np.float32)

    def validate(self, where: str) -> None:
        from ..scene import SceneError, Texture
        if not self.code:
            raise SceneError(f"{where}: shader program '{self.name}' is empty")
        for t in self.images:
            if not isinstance(t, Texture):
                raise SceneError(f"{where}: shader program '{self.name}' images must be Textures")
            t.validate(where)
        for ins in self.code:
            if ins[OP] in (IMAGE, IMAGE_BOX) and not 0 <= ins[K] < len(self.images):
                raise SceneError(f"{where}: shader program '{self.name}' reads image {ins[K]} of {len(self.images)}")
            if ins[OP] in (CONST, COLOR_RAMP, RGB_CURVES) and not 0 <= ins[K] < len(self.data):
                raise SceneError(f"{where}: shader program '{self.name}' reads data at {ins[K]} of {len(self.data)}")
