"""A fast signed-distance kernel for closed clone meshes: exact near the surface, cheap far away.

Why: open3d's exact ``compute_signed_distance`` on every grid point (the reference path in
``shapeclone.geometry.levelset.mesh_to_levelset``) costs 80-180 ms per 45³ grid on one core,
more than the rest of a clone. Only the points near the zero level need the exact distance (the
DEM contact and the marching-cubes surface live there); the rest only needs the right sign and
a field with |grad phi| = 1. So:

1. *Sign* (exact): open3d ``compute_occupancy`` (ray parity, ~5 ms per 45³ grid).
2. *Band*: grid points within ``band`` spacings (exact Euclidean distance transform,
   scipy.ndimage) of the surface seeds: the inside/outside boundary of that occupancy plus the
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
from scipy import ndimage

from shapeclone.geometry.levelset import LevelSet, fit_grid, grid_points


def _scene(vertices: np.ndarray, faces: np.ndarray):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene, o3d


def banded_signed_distance(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float,
                           shape: tuple[int, int, int], band: float = 2.0) -> np.ndarray:
    """Signed distance (negative inside) of a closed mesh on the grid ``origin + spacing*(i,j,k)``:
    exact within ``band`` spacings of the surface, |phi(nearest band point)| + distance beyond."""
    scene, o3d = _scene(vertices, faces)
    pts = grid_points(np.asarray(origin, float), spacing, shape).astype(np.float32)
    inside = scene.compute_occupancy(o3d.core.Tensor(pts)).numpy().reshape(shape).astype(bool)
    if not inside.any() or inside.all():
        d = scene.compute_distance(o3d.core.Tensor(pts)).numpy().reshape(shape)
        return np.where(inside, -d, d)
    boundary = inside ^ ndimage.binary_erosion(inside)
    boundary |= ~inside & ndimage.binary_dilation(inside)
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    seeds_xyz = np.vstack([np.asarray(vertices, float), tri.mean(axis=1), 0.5 * (tri + np.roll(tri, 1, axis=1)).reshape(-1, 3)])
    ijk = np.clip(np.rint((seeds_xyz - origin) / spacing).astype(np.int64), 0, np.array(shape) - 1)
    boundary[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    in_band = ndimage.distance_transform_edt(~boundary) <= band
    phi = np.empty(shape, dtype=np.float64)
    d = scene.compute_distance(o3d.core.Tensor(pts[in_band.ravel()])).numpy()
    sgn = np.where(inside, -1.0, 1.0)
    phi[in_band] = sgn[in_band] * d
    if not in_band.all():
        edt, nearest = ndimage.distance_transform_edt(~in_band, sampling=spacing, return_indices=True)
        far = ~in_band
        phi[far] = (sgn * (np.abs(phi[tuple(nearest)]) + edt))[far]
    return phi


def fast_levelset(vertices: np.ndarray, faces: np.ndarray, resolution: int = 45, padding: int = 2, band: float = 2.0) -> LevelSet:
    """:func:`banded_signed_distance` on the cubic grid that
    :func:`shapeclone.geometry.levelset.fit_grid` fits to the mesh (the grid of ``mesh_to_levelset``)."""
    vertices = np.asarray(vertices, float)
    bounds = np.array([vertices.min(axis=0), vertices.max(axis=0)])
    origin, spacing, shape = fit_grid(bounds, resolution, padding)
    return LevelSet(banded_signed_distance(vertices, faces, origin, spacing, shape, band).astype(np.float32), origin, spacing)
