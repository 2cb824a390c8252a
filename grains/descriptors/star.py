"""Star-shapedness with respect to the centroid."""
from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from shapeclone.interfaces import Descriptor, Params
from shapeclone.shape import Shape

from .rays import count_crossings, fibonacci_directions


def ray_exits(shape: Shape, directions: np.ndarray) -> np.ndarray:
    """Number of times the ray from the centroid along each direction crosses the surface."""
    return count_crossings(shape.mesh, shape.centroid, np.asarray(directions, float))


def star_shapedness(shape: Shape, n_directions: int = 2000) -> float:
    """Fraction of ``n_directions`` Fibonacci directions whose centroid ray crosses the surface
    exactly once (1 for a shape star-shaped about its centroid)."""
    return float(np.mean(ray_exits(shape, fibonacci_directions(n_directions)) == 1))


class StarShapedness(Descriptor):
    """star_shapedness = fraction of a fixed quasi-uniform (Fibonacci spiral) set of directions
    from the centroid whose ray leaves the surface exactly once (open3d ray casting). 1 for convex
    shapes and any shape star-shaped about its centroid; < 1 when some rays cross the surface
    three or more times (or, if the centroid lies outside, an even number of times)."""

    columns = {"star_shapedness": "-"}

    class Params(Params):
        n_directions: int = Field(2000, ge=10, le=200000, description="number of Fibonacci ray directions from the centroid")

    def compute(self, shape: Shape) -> dict[str, Any]:
        return {"star_shapedness": star_shapedness(shape, self.params.n_directions)}
