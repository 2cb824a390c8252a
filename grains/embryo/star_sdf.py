"""The clones' level set: the core's banded signed distance on the grid fitted to the clone.

The kernel itself lives in ``shapeclone.geometry.levelset.banded_signed_distance`` (its steps
are documented there and in docs/cloning.md, "Level-set kernel"). Why it exists: the exact
signed distance on every grid point (``method="exact"`` of
``shapeclone.geometry.levelset.mesh_to_levelset``) costs ~200 ms per 45³ grid on one core, more
than the rest of a clone, but only the points near the zero level need the exact distance (the
DEM contact and the marching-cubes surface live there); the rest needs the right sign and a
field with |grad phi| = 1. The banded kernel takes ~14 ms per 45³ grid
(benchmarks/levelset_speed.py). Tested against trimesh's exact field in tests/test_distance.py.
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
