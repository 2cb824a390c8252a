"""Ray casting against a shape's surface: the core's compiled float64 ray/triangle test
(``shapeclone.geometry.distance.ray_hits``), tested against trimesh's ray queries."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh


def _hits(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, first: bool) -> np.ndarray:
    from shapeclone.geometry.distance import ray_hits  # numba, imported on first use

    directions = np.ascontiguousarray(directions, dtype=float)
    origins = np.ascontiguousarray(np.broadcast_to(np.asarray(origins, float), directions.shape))
    return ray_hits(
        np.ascontiguousarray(mesh.vertices, dtype=float),
        np.ascontiguousarray(mesh.faces, dtype=np.int64),
        origins,
        directions,
        first,
    )


def count_crossings(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Number of surface crossings of each half-line origin + t*direction, t > 0."""
    return _hits(mesh, origins, directions, False).astype(np.int64)


def first_hit_distance(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Distance t to the first surface hit of each ray (unit directions); inf where it misses."""
    return _hits(mesh, origins, directions, True)


def fibonacci_directions(n: int) -> np.ndarray:
    """n quasi-uniform unit vectors on the sphere (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
