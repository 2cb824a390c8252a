"""The clones' level set: the core's banded signed distance on the grid fitted to the clone.

(The kernel itself lives in ``shapeclone.geometry.levelset.banded_signed_distance``; its
rationale is kept here.) A fast signed-distance kernel for closed clone meshes: exact near the
surface, cheap far away.

Why: open3d's exact ``compute_signed_distance`` on every grid point (the reference path in
``shapeclone.geometry.levelset.mesh_to_levelset``) costs 80-180 ms per 45³ grid on one core,
more than the rest of a clone. Only the points near the zero level need the exact distance (the
DEM contact and the marching-cubes surface live there); the rest only needs the right sign and
a field with |grad phi| = 1. So:

1. *Sign* (exact): ray parity along each grid line (one open3d ray per z line lists its
   crossings; ~1 ms per 45³ grid, where open3d's per-point ``compute_occupancy`` took ~5-10 ms).
2. *Band*: grid points within ``band`` spacings (a ball dilation, the same set as an exact EDT's)
   of the surface seeds: the inside/outside boundary of that occupancy plus the
   grid points nearest to every vertex, edge midpoint and face centroid (so sub-voxel spikes and
   dents that no grid point sees are still seeded).
3. *Distance in the band* (exact): open3d ``compute_distance`` on the band points only.
4. *Beyond the band*: the distance through the nearest band point, |phi(nearest)| + |p - nearest|
   (again one exact EDT with indices) — an upper bound of the true distance that is exact along
   straight normals and keeps |grad phi| = 1.

Measured on one core (benchmarks/clone_throughput.py): see docs/cloning.md. Tested against the
full open3d field in tests/test_embryo.py (|error| near the surface, sign everywhere).
"""
from __future__ import annotations

import numpy as np

from shapeclone.geometry.levelset import LevelSet, banded_signed_distance, fit_grid


def fast_levelset(vertices: np.ndarray, faces: np.ndarray, resolution: int = 45, padding: int = 2, band: float = 2.0) -> LevelSet:
    """:func:`banded_signed_distance` on the cubic grid that
    :func:`shapeclone.geometry.levelset.fit_grid` fits to the mesh (the grid of ``mesh_to_levelset``)."""
    vertices = np.asarray(vertices, float)
    bounds = np.array([vertices.min(axis=0), vertices.max(axis=0)])
    origin, spacing, shape = fit_grid(bounds, resolution, padding)
    return LevelSet(banded_signed_distance(vertices, faces, origin, spacing, shape, band).astype(np.float32), origin, spacing)
