"""Volume, surface area, their ratio and the true (Wadell) sphericity."""

from __future__ import annotations

from typing import Any

import numpy as np

from shapeclone.errors import ShapeError
from shapeclone.interfaces import Descriptor
from shapeclone.shape import Shape


def sphericity_from(volume: float | np.ndarray, area: float | np.ndarray) -> float | np.ndarray:
    """True sphericity pi^(1/3) (6V)^(2/3) / A: area of the equal-volume sphere over the area."""
    return np.pi ** (1.0 / 3.0) * (6.0 * np.asarray(volume, float)) ** (2.0 / 3.0) / np.asarray(area, float)


def volume_surface_ratio(shape: Shape) -> float:
    """V / A of the shape's closed surface mesh (R/3 for a sphere of radius R)."""
    if shape.area <= 0:
        raise ShapeError(f"surface area {shape.area} is not positive")
    return float(shape.volume / shape.area)


class VolumeSurface(Descriptor):
    """Volume, surface area, their ratio V/A and the true sphericity of a closed mesh.

    Volume V (divergence theorem on the closed mesh, trimesh), surface area A (sum of triangle
    areas), volume_surface_ratio = V/A and true sphericity = pi^(1/3) (6V)^(2/3) / A (Wadell
    1935; 1 for a sphere, < 1 otherwise). Marching-cubes meshes of level sets overestimate A
    slightly (a few tenths of a percent at 20 voxels across, see tests)."""

    columns = {"volume": "L^3", "area": "L^2", "volume_surface_ratio": "L", "sphericity": "-"}
    summary_columns = ("volume_surface_ratio", "sphericity")

    def compute(self, shape: Shape) -> dict[str, Any]:
        V, A = float(shape.volume), float(shape.area)
        if V <= 0 or A <= 0:
            raise ShapeError(f"volume {V} and area {A} must be positive")
        return {"volume": V, "area": A, "volume_surface_ratio": V / A, "sphericity": float(sphericity_from(V, A))}
