"""Convexity: volume over convex-hull volume."""

from __future__ import annotations

from typing import Any

from shapeclone.errors import ShapeError
from shapeclone.interfaces import Descriptor
from shapeclone.shape import Shape


def convexity(shape: Shape) -> float:
    """V / V_hull, the hull from scipy's qhull through trimesh (``shape.hull_volume``)."""
    hull = float(shape.hull_volume)
    if hull <= 0:
        raise ShapeError(f"convex hull volume {hull} is not positive")
    return float(shape.volume / hull)


class Convexity(Descriptor):
    """Convexity V / V_hull: the shape's volume over that of its convex hull.

    Convexity = V / V_hull: the shape's volume over the volume of its convex hull (qhull via
    trimesh); 1 for convex shapes, < 1 for shapes with concavities. Same definition as the Sand
    Atlas' ``Convexity (-)`` column."""

    columns = {"convexity": "-"}
    summary_columns = ("convexity",)

    def compute(self, shape: Shape) -> dict[str, Any]:
        return {"convexity": convexity(shape)}
