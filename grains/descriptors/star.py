"""Star-shapedness with respect to the centroid.

Why only the inward-facing triangles are ray cast: along a ray from a point inside a closed,
outward-wound surface, every crossing either leaves the solid (through a face whose normal points
along the ray) or re-enters it (normal against the ray), and the ray leaves once more than it
enters. A planar triangle faces the same way for every ray from the centroid c: the sign of
n · (x - c) is the same at each of its points x. So the number of crossings is 1 + 2 × (the
number of *inward-facing* triangles, n · (x - c) < 0, that the ray hits), and a direction leaves
once exactly when it hits none of them. Those triangles are a few per thousand on the snow grains
(median 0.09 % at 45³), so casting the rays against them alone, with the same ray caster,
gives the same fraction for a tenth of the cost of casting against the whole mesh (2.8 -> ~0.3 ms
per 45³ grain; equal results in tests/test_descriptors.py, timings in
benchmarks/descriptor_speed.py). When the centroid is outside the solid (winding number 0) no
ray leaves exactly once and the fraction is 0.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.interfaces import Descriptor, Params
from shapeclone.shape import Shape

from .rays import count_crossings, fibonacci_directions

trimesh = module("trimesh")

if TYPE_CHECKING:  # pragma: no cover
    from shapeclone.population import DNA


def ray_exits(shape: Shape, directions: np.ndarray) -> np.ndarray:
    """Number of times the ray from the centroid along each direction crosses the surface (all
    triangles ray cast)."""
    return count_crossings(shape.mesh, shape.centroid, np.asarray(directions, float))


def crossings_along(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> int:
    """Number of triangles the half-line origin + t·direction (t > 0) passes through (compiled
    2-D point-in-triangle test, :func:`grains.descriptors.kernels.crossings_along`). One ray
    against a whole mesh: ~0.05 ms
    (tested against the whole-mesh count in tests/test_descriptors.py)."""
    from .kernels import crossings_along as kernel

    d = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    return int(
        kernel(
            np.ascontiguousarray(vertices, dtype=float),
            np.ascontiguousarray(faces, dtype=np.int64),
            np.asarray(origin, float),
            e1,
            np.cross(d, e1),
            d,
        )
    )


def inward_facing(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Mask of the triangles whose outward normal points towards ``point`` (n · (x - point) < 0)."""
    from .kernels import inward_facing as kernel

    return kernel(
        np.ascontiguousarray(vertices, dtype=float), np.ascontiguousarray(faces, dtype=np.int64), np.asarray(point, float)
    )


@lru_cache(maxsize=8)
def _directions(n: int) -> np.ndarray:
    d = fibonacci_directions(n)
    d.flags.writeable = False
    return d


def star_shapedness(shape: Shape, n_directions: int = 2000) -> float:
    """Fraction of ``n_directions`` Fibonacci directions whose centroid ray crosses the surface
    exactly once (1 for a shape star-shaped about its centroid); see the module docstring."""
    mesh = shape.mesh
    centroid = shape.centroid
    inward = inward_facing(mesh.vertices, mesh.faces, centroid)
    if not inward.any():
        return 1.0  # from an outside point, a ray that meets the solid enters it through an inward face
    directions = _directions(n_directions)
    back = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[inward], process=False, validate=False)
    clear = count_crossings(back, centroid, directions) == 0
    if not clear.any():
        return 0.0
    # a ray that enters nowhere crosses the surface once from inside, never from outside
    if crossings_along(mesh.vertices, mesh.faces, centroid, directions[np.argmax(clear)]) != 1:
        return 0.0
    return float(np.mean(clear))


class StarShapedness(Descriptor):
    """Fraction of directions from the centroid whose ray leaves the surface exactly once.

    star_shapedness = fraction of a fixed quasi-uniform (Fibonacci spiral) set of directions
    from the centroid whose ray leaves the surface exactly once. 1 for convex shapes and any
    shape star-shaped about its centroid; < 1 when some rays cross the surface three or more
    times, 0 when the centroid lies outside the solid. Computed by casting the rays (compiled)
    against the inward-facing triangles only: a ray leaves once exactly when it hits none."""

    columns = {"star_shapedness": "-"}

    class Params(Params):
        n_directions: int = Field(2000, ge=10, le=200000, description="number of Fibonacci ray directions from the centroid")

    def compute(self, shape: Shape) -> dict[str, Any]:
        return {"star_shapedness": star_shapedness(shape, self.params.n_directions)}

    def summarize(self, dna: DNA) -> dict[str, float]:
        return {"not_star_shaped": int(np.sum(dna["star_shapedness"] < 1.0))} if "star_shapedness" in dna else {}

    def notes(self, dna: DNA) -> list[str]:
        n = self.summarize(dna).get("not_star_shaped", 0)
        if not n:
            return []
        return [
            f"{n} of {len(dna)} shapes are not star-shaped from their centroid (some rays leave the surface more "
            "than once); their node radii take the outermost crossing"
        ]
