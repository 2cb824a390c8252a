"""The compiled signed distance, inside test and ray casting (shapeclone.geometry.distance) against
trimesh's exact queries: analytic shapes and real snow grains."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from shapeclone.geometry.distance import points_inside, ray_hits, signed_distance
from shapeclone.geometry.levelset import fit_grid, grid_points, mesh_to_levelset


def _rotated(mesh: trimesh.Trimesh, angles, offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    R = np.eye(4)
    R[:3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
    return mesh.apply_transform(R).apply_translation(offset)


MESHES = {
    "sphere": lambda: trimesh.creation.icosphere(3, 1.0),  # axis-aligned: grid lines hit its pole vertices
    "box": lambda: trimesh.creation.box((1.0, 2.0, 3.0)),  # grid lines lie in its faces
    "rotated_ellipsoid": lambda: _rotated(
        trimesh.creation.icosphere(3, 1.0).apply_scale([1.5, 1.0, 0.6]), [0.3, 0.9, -0.4], (0.31, -0.17, 2.2)
    ),
    "torus": lambda: _rotated(trimesh.creation.torus(1.0, 0.3), [0.2, -0.5, 0.9]),
}


def _reference(mesh, points):
    return -trimesh.proximity.signed_distance(mesh, points)  # trimesh: positive inside


# the torus and the turned ellipsoid: trimesh's reference distances alone take seconds
CASES = [pytest.param(n, marks=pytest.mark.slow) if n in ("torus", "rotated_ellipsoid") else n for n in MESHES]


@pytest.mark.parametrize("name", CASES)
def test_exact_signed_distance_equals_trimesh(name):
    """Every node of a 24³ grid: the distance to rounding, the sign wherever the point is off the surface."""
    mesh = MESHES[name]()
    origin, spacing, shape = fit_grid(mesh.bounds, 24, 2)
    ref = _reference(mesh, grid_points(origin, spacing, shape)).reshape(shape)
    phi = signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape, exact=True)
    assert np.abs(np.abs(phi) - np.abs(ref)).max() < 1e-5 * spacing  # trimesh's closest points carry ~1e-6 spacings
    off = np.abs(ref) > 1e-6 * spacing
    assert np.array_equal(phi[off] < 0, ref[off] < 0)
    assert 0.05 < np.mean(phi < 0) < 0.7


@pytest.mark.parametrize("name", CASES)
def test_banded_signed_distance_is_exact_near_the_surface_and_an_upper_bound_beyond(name):
    mesh = MESHES[name]()
    origin, spacing, shape = fit_grid(mesh.bounds, 24, 2)
    ref = _reference(mesh, grid_points(origin, spacing, shape)).reshape(shape)
    phi = signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape, band=2.0)
    near = np.abs(ref) < 2.0 * spacing
    assert np.abs(phi - ref)[near & (np.abs(ref) > 1e-6 * spacing)].max() < 1e-5 * spacing
    assert np.all(np.abs(phi) >= np.abs(ref) - 1e-5 * spacing)
    assert np.abs(phi - ref).max() < 1.01 * spacing


def test_grid_that_cuts_the_mesh_and_a_mesh_between_grid_points():
    """A grid holding only part of the shape, and a sphere smaller than a cell (no band point): exact."""
    mesh = _rotated(trimesh.creation.icosphere(3, 1.0).apply_scale([1.4, 1.0, 0.8]), [0.2, -0.5, 0.9])
    origin, spacing, shape = np.array([-0.3, -1.3, -0.2]), 0.1, (15, 20, 15)
    ref = _reference(mesh, grid_points(origin, spacing, shape)).reshape(shape)
    phi = signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape, exact=True)
    assert np.abs(phi - ref).max() < 1e-5 * spacing and 0.2 < np.mean(phi < 0) < 0.8
    tiny = trimesh.creation.icosphere(2, 0.01).apply_translation((0.033, 0.041, 0.052))
    origin, spacing, shape = np.zeros(3), 0.1, (10, 10, 10)
    phi = signed_distance(tiny.vertices, tiny.faces, origin, spacing, shape, exact=True)
    ref = _reference(tiny, grid_points(origin, spacing, shape)).reshape(shape)
    assert np.abs(phi - ref).max() < 1e-9 and np.all(phi > 0)


def test_winding_number_inside_test_equals_trimesh_contains():
    mesh = MESHES["torus"]()
    pts = np.random.default_rng(0).uniform(mesh.bounds[0] - 0.1, mesh.bounds[1] + 0.1, (3000, 3))
    assert np.array_equal(points_inside(mesh.vertices, mesh.faces, pts), mesh.contains(pts))


def _assert_ray_hits_equal_trimesh(mesh, origins, directions):
    """Crossing counts and first-hit distances of ``ray_hits`` against trimesh's ray queries."""
    n = len(origins)
    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    loc, idx, _tri = mesh.ray.intersects_location(origins, directions, multiple_hits=True)
    np.testing.assert_array_equal(ray_hits(V, F, origins, directions, False), np.bincount(idx, minlength=n))
    t = np.full(n, np.inf)
    np.minimum.at(t, idx, np.einsum("ij,ij->i", loc - origins[idx], directions[idx]))
    np.testing.assert_allclose(ray_hits(V, F, origins, directions, True), t, rtol=1e-9, atol=1e-12)


def test_ray_hits_equal_trimesh_ray_queries():
    rng = np.random.default_rng(1)
    origins = rng.uniform(-1.5, 1.5, (300, 3))
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    _assert_ray_hits_equal_trimesh(MESHES["torus"](), origins, directions)


def test_ray_hits_along_grid_axes_equal_trimesh():
    """Rays with zero direction components (the hierarchy's slab test divides by them) on a
    5120-triangle sphere, from inside and outside, counted and first hits against trimesh."""
    origins = np.random.default_rng(2).uniform(-1.3, 1.3, (240, 3))
    directions = np.repeat(np.vstack([np.eye(3), -np.eye(3)]), 40, axis=0)
    _assert_ray_hits_equal_trimesh(trimesh.creation.icosphere(4), origins, directions)


@pytest.mark.slow
def test_real_snow_grains_at_45_equal_trimesh(shared_data):
    """Ten segmented snow grains on their 45³ grids: the exact field against trimesh at 2 000 nodes each
    (half of them within two spacings of the surface), and the banded field exact there."""
    from grains.sources.xrct import XRCTSource

    rng = np.random.default_rng(2)
    for s in XRCTSource(path=str(shared_data / "xrct" / "snow.tif")).load().shapes[:10]:
        mesh = s.mesh
        ls = mesh_to_levelset(mesh, 45, 2)
        banded = mesh_to_levelset(mesh, 45, 2, method="banded")
        flat = np.concatenate(
            [
                rng.choice(ls.values.size, 1000, replace=False),
                rng.choice(np.flatnonzero(np.abs(ls.values) < 2 * ls.spacing), 1000),
            ]
        )
        ref = _reference(mesh, ls.grid_points()[flat])
        got = ls.values.ravel()[flat]
        assert np.abs(got - ref).max() < 1e-5 * ls.spacing + 1e-6 * np.abs(ref).max()  # float32 storage
        off = np.abs(ref) > 1e-4 * ls.spacing
        assert np.array_equal(got[off] < 0, ref[off] < 0)
        near = np.abs(ref) < 1.5 * ls.spacing
        assert np.abs(banded.values.ravel()[flat] - ref)[near].max() < 1e-5 * ls.spacing + 1e-6 * np.abs(ref).max()
