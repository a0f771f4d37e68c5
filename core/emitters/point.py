"""Point light: delta position, isotropic radiant intensity I (W/sr), power 4 pi I."""
import numpy as np

from ..geometry import luminance
from ..sampling import uniform_sphere


def power(intensity: np.ndarray) -> np.ndarray:
    return 4 * np.pi * np.maximum(luminance(intensity.astype(np.float64)), 0)


def sample_direction(u1, u2):
    return uniform_sphere(u1, u2)
