"""Mesh <-> level set round trips on analytic shapes, at two resolutions with tightening tolerances."""

from __future__ import annotations

import operator

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from scipy.special import ellipeinc, ellipkinc

from shapeclone import Shape, ShapeError
from shapeclone.geometry.levelset import LevelSet, levelset_to_mesh, mesh_to_levelset


def ellipsoid_area(a: float, b: float, c: float) -> float:
    """Exact surface area of an ellipsoid with semi-axes a >= b >= c (Legendre's form)."""
    a, b, c = sorted([a, b, c], reverse=True)
    phi = np.arccos(c / a)
    m = (a * a * (b * b - c * c)) / (b * b * (a * a - c * c))
    return float(
        2 * np.pi * c * c
        + 2 * np.pi * a * b / np.sin(phi) * (ellipeinc(phi, m) * np.sin(phi) ** 2 + ellipkinc(phi, m) * np.cos(phi) ** 2)
    )


# (mesh, exact volume, exact area); the icosphere's own error (~1e-4) is far below the tolerances.
SPHERE = (lambda: trimesh.creation.icosphere(5, 1.0), 4 / 3 * np.pi, 4 * np.pi)
ELLIPSOID = (lambda: trimesh.creation.icosphere(5, 1.0).apply_scale([3, 2, 1]), 4 / 3 * np.pi * 6, ellipsoid_area(3, 2, 1))
CUBE = (lambda: trimesh.creation.box([2, 2, 2]), 8.0, 24.0)

# Relative tolerances measured once (errors shrink ~ h^2; the cube's marching-cubes edge
# edges are chamfered by about one cell: an O(h^2) volume loss but an O(h) area loss, halving
# with the spacing): coarse grid 24^3, fine grid 48^3.
CASES = [
    ("sphere", SPHERE, 24, 0.010, 0.006),
    ("sphere", SPHERE, 48, 0.003, 0.002),
    ("ellipsoid 3:2:1", ELLIPSOID, 24, 0.030, 0.018),
    ("ellipsoid 3:2:1", ELLIPSOID, 48, 0.007, 0.004),
    ("cube", CUBE, 24, 0.020, 0.070),
    ("cube", CUBE, 48, 0.005, 0.035),
]


@pytest.mark.parametrize("name,case,resolution,vol_tol,area_tol", CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def test_mesh_levelset_mesh_round_trip(name, case, resolution, vol_tol, area_tol):
    make, volume, area = case
    ls = mesh_to_levelset(make(), resolution=resolution, padding=2)
    assert ls.shape == (resolution,) * 3
    back = Shape(levelset=ls)
    assert back.mesh.is_watertight
    assert abs(back.volume / volume - 1) < vol_tol
    assert abs(back.area / area - 1) < area_tol
    # a signed distance: |grad phi| ~ 1 near the surface, negative inside
    g = ls.gradient_norm_near_surface()
    assert abs(np.median(g) - 1) < 0.02
    assert ls.values[resolution // 2, resolution // 2, resolution // 2] < 0


def test_sphere_levelset_values_are_distances():
    ls = mesh_to_levelset(trimesh.creation.icosphere(5, 1.0), resolution=32)
    pts = ls.grid_points()
    exact = np.linalg.norm(pts, axis=1) - 1.0
    assert np.max(np.abs(ls.values.ravel() - exact)) < 0.01


def test_ellipsoid_principal_frame_recovered():
    rot = Rotation.from_euler("zyx", [30, 20, 50], degrees=True).as_matrix()
    shape = Shape(mesh=trimesh.creation.icosphere(5, 1.0).apply_scale([3, 2, 1])).rotated(rot).translated([5.0, -2.0, 1.0])
    back = Shape(levelset=shape.with_levelset(48).levelset)
    frame = back.principal_frame
    for i in range(3):  # axis i of the frame is the i-th column of the rotation, up to sign
        assert abs(abs(frame.axes[i] @ rot[:, i]) - 1) < 1e-3
    assert np.allclose(back.centroid, [5.0, -2.0, 1.0], atol=0.01)
    local = back.in_principal_frame()
    ext = np.ptp(local.mesh.vertices, axis=0)
    assert np.allclose(ext, [6, 4, 2], rtol=0.01)
    # analytic inertia of a solid ellipsoid (unit density): I_x = V (b^2 + c^2) / 5
    V = 4 / 3 * np.pi * 6
    assert np.allclose(frame.moments, sorted([V * (4 + 1) / 5, V * (9 + 1) / 5, V * (9 + 4) / 5]), rtol=0.01)


def test_invalid_meshes_are_errors_not_numbers(tmp_path):
    box = trimesh.creation.box([1, 1, 1])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    with pytest.raises(ShapeError, match="not watertight"):
        Shape(mesh=open_box)
    inverted = box.copy()
    inverted.invert()
    with pytest.raises(ShapeError, match="inside-out"):
        Shape(mesh=inverted)
    flat = trimesh.Trimesh(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]], process=False
    )
    with pytest.raises(ShapeError):
        Shape(mesh=flat)
    # two overlapping boxes in one mesh: closed and consistently wound, but self-intersecting
    overlap = trimesh.util.concatenate([box, box.copy().apply_translation([0.5, 0, 0])])
    with pytest.raises(ShapeError, match="intersects itself"):
        Shape(mesh=overlap)
    path = tmp_path / "overlap.stl"
    overlap.export(path)
    with pytest.raises(ShapeError, match="overlap.stl"):
        Shape.load(path)
    repaired = Shape.load(path, repair=True)  # explicit repair: manifold3d's union, 1.5 x 1 x 1
    assert abs(repaired.volume - 1.5) < 1e-6
    assert "repaired" in repaired.meta


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".obj"])
def test_mesh_files_round_trip(tmp_path, suffix):
    shape = Shape(mesh=trimesh.creation.icosphere(3, 2.0))
    path = shape.save(tmp_path / f"s{suffix}")
    back = Shape.load(path)
    assert abs(back.volume - shape.volume) < 1e-4 * shape.volume
    assert abs(back.area - shape.area) < 1e-4 * shape.area


def test_levelset_rejects_bad_grids():
    with pytest.raises(ShapeError, match="spacing"):
        LevelSet(np.ones((4, 4, 4)), np.zeros(3), 0.0)
    with pytest.raises(ShapeError, match="NaN"):
        LevelSet(np.full((4, 4, 4), np.nan), np.zeros(3), 1.0)
    with pytest.raises(ShapeError, match="no zero crossing"):
        levelset_to_mesh(LevelSet(np.ones((4, 4, 4)), np.zeros(3), 1.0))


def test_shape_touching_grid_border_is_closed():
    # a level set whose inside reaches the grid border still meshes to a closed surface
    x = np.linspace(-1, 1, 21)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    ls = LevelSet(np.sqrt(X**2 + Y**2 + Z**2) - 1.05, [-1, -1, -1], 0.1)
    assert levelset_to_mesh(ls).is_watertight


def test_population_on_grid_keeps_meta_and_mesh():
    from shapeclone import Population

    pop = Population([Shape(mesh=trimesh.creation.icosphere(3, 1.0), meta={"id": "s1"})], name="p", length_unit="mm")
    grid = pop.on_grid(24, 2)
    assert grid.shapes[0].levelset.shape == (24, 24, 24)
    assert grid.shapes[0].meta == {"id": "s1"} and grid.length_unit == "mm"
    assert grid.shapes[0].mesh is pop.shapes[0].mesh


@pytest.mark.parametrize("make", [SPHERE[0], ELLIPSOID[0], CUBE[0]], ids=["sphere", "ellipsoid", "cube"])
def test_banded_levelset_matches_the_exact_one(make):
    """The default banded kernel against the exact field on every grid point."""
    mesh = make()
    exact = mesh_to_levelset(mesh, 32, 2, method="exact")
    banded = mesh_to_levelset(mesh, 32, 2, method="banded")
    h = exact.spacing
    # the same sign everywhere off the surface; nodes on it (grid lines lying in the cube's faces)
    # are zero in both, to rounding (-0.0 in one, -3e-17 in the other)
    on = np.abs(exact.values) < 1e-6 * h
    assert np.array_equal(exact.values[~on] < 0, banded.values[~on] < 0)
    assert np.all(np.abs(banded.values[on]) < 1e-6 * h)
    # exact within one spacing of the surface: every grid edge that the surface crosses has both
    # ends there, so marching cubes sees the exact field (measured: 0 error; up to 1 h beyond,
    # e.g. diagonally off a cube's edges)
    near = np.abs(exact.values) < h
    assert np.max(np.abs(banded.values[near] - exact.values[near])) < 1e-3 * h
    assert Shape(levelset=banded).volume == pytest.approx(Shape(levelset=exact).volume, rel=1e-6)
    assert np.all(banded.values[~near] * np.sign(exact.values[~near]) >= np.abs(exact.values[~near]) - 1e-3 * h)  # upper bound
    assert np.max(np.abs(banded.values - exact.values)) < 1.01 * h


@pytest.mark.parametrize(
    "make",
    [
        lambda: trimesh.creation.box((1.0, 2.0, 3.0)).apply_translation((50.0, -20.0, 7.0)),
        lambda: trimesh.creation.icosphere(3, radius=2.0),
        lambda: trimesh.creation.capsule(2.0, 0.5).apply_transform(
            np.block(
                [
                    [Rotation.from_euler("xyz", [0.4, -1.1, 0.7]).as_matrix(), np.zeros((3, 1))],
                    [np.zeros((1, 3)), np.ones((1, 1))],
                ]
            )
        ),
    ],
)
def test_mesh_integrals_equal_trimesh_mass_properties(make):
    """Shape's volume, area, centroid and inertia (geometry.inertia.mesh_integrals, Eberly's
    divergence-theorem sums) equal trimesh's mass_properties and area to rounding, and the box's
    analytic values: V = 6, A = 22, I = V/12 (b² + c², a² + c², a² + b²), far from the origin."""
    from shapeclone.geometry.inertia import mesh_integrals

    mesh = make()
    got = mesh_integrals(mesh.vertices, mesh.faces)
    mp = mesh.mass_properties
    assert got.volume == pytest.approx(mp["volume"], rel=1e-12)
    assert got.area == pytest.approx(mesh.area, rel=1e-12)
    np.testing.assert_allclose(got.centroid, mp["center_mass"], atol=1e-12 * np.abs(mesh.vertices).max())
    np.testing.assert_allclose(got.inertia, mp["inertia"], atol=1e-10 * np.abs(mp["inertia"]).max())
    s = Shape(mesh=mesh)
    assert (s.volume, s.area) == (got.volume, got.area)
    if len(mesh.vertices) == 8:  # the box
        assert got.volume == pytest.approx(6.0, rel=1e-12) and got.area == pytest.approx(22.0, rel=1e-12)
        np.testing.assert_allclose(np.diag(got.inertia), 6.0 / 12.0 * np.array([4 + 9, 1 + 9, 1 + 4]), rtol=1e-9)
        np.testing.assert_allclose(got.centroid, (50.0, -20.0, 7.0), atol=1e-9)


@pytest.mark.slow
def test_scanline_occupancy_equals_trimesh_contains():
    """Ray parity along the grid's z lines gives trimesh's per-point ``contains`` on nodes off the
    surface of meshes in general position (a rotated, offset ellipsoid and capsule); on an
    axis-aligned icosphere, whose pole vertex the centre line hits, the suspect lines take the
    parity along x or y or the winding number, as do the lines lying in an axis-aligned box's faces."""
    from shapeclone.geometry.levelset import banded_signed_distance, fit_grid, grid_points, scanline_occupancy

    R = np.eye(4)
    R[:3, :3] = Rotation.from_euler("xyz", [0.3, 0.9, -0.4]).as_matrix()
    meshes = [
        trimesh.creation.icosphere(4, 1.0).apply_scale([1.5, 1.0, 0.6]).apply_transform(R).apply_translation((0.31, -0.17, 2.2)),
        trimesh.creation.capsule(2.0, 0.5).apply_transform(R),
        trimesh.creation.icosphere(3, 1.0),
        trimesh.creation.box((2.0, 2.0, 2.0)),
    ]  # grid lines lie in its faces, seen edge-on
    rng = np.random.default_rng(0)
    for mesh in meshes:
        origin, spacing, shape = fit_grid(mesh.bounds, 37, 2)
        got = scanline_occupancy(mesh.vertices, mesh.faces, origin, spacing, shape)
        phi = banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape)
        # trimesh's contains on 3 000 nodes off the surface, half of them within two spacings of it
        off = np.flatnonzero(np.abs(phi.ravel()) > 1e-3 * spacing)
        near = off[np.abs(phi.ravel()[off]) < 2 * spacing]
        flat = np.concatenate([rng.choice(off, 1500, replace=False), rng.choice(near, 1500, replace=False)])
        reference = mesh.contains(grid_points(origin, spacing, shape)[flat])
        assert np.array_equal(got.ravel()[flat], reference)
        assert 0.05 < got.mean() < 0.7  # the box fills 65 % of its grid


def test_narrow_band_distances_equal_the_library_closest_points():
    """The compiled band kernel (point-triangle distance by Voronoi region, each triangle over its
    grown box) against trimesh's closest points: on a rough 1008-face star mesh, exact for every
    grid point within the radius, nothing within the radius missed; and a zero-area triangle
    (three collinear vertices) gives the distance to its segment."""
    from grains.geometry.sphere_mesh import sphere_mesh
    from shapeclone.geometry._compiled import narrow_band_sq_distances
    from shapeclone.geometry.levelset import fit_grid, grid_points

    sm = sphere_mesh(28, 18)
    r = 10.0 * (1.0 + 0.15 * np.random.default_rng(3).standard_normal(sm.n_nodes))
    mesh = trimesh.Trimesh(sm.directions * r[:, None] * [1.0, 0.7, 0.5], sm.faces, process=False)
    origin, h, shape = fit_grid(mesh.bounds, 30, 2)
    radius = 2.0 * h
    d = np.sqrt(
        narrow_band_sq_distances(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), origin, h, *shape, radius)
    ).ravel()
    pts = grid_points(origin, h, shape)
    near = d <= radius
    _, ref, _ = trimesh.proximity.closest_point(mesh, pts[near])
    np.testing.assert_allclose(d[near], ref, atol=1e-9 * h)
    # every grid point within the radius is reached (the kernel's larger values, finite or inf,
    # belong to points farther away)
    far_pts = pts[~near][:: max(1, int((~near).sum()) // 4000)]
    _, far_ref, _ = trimesh.proximity.closest_point(mesh, far_pts)
    assert np.all(far_ref > radius)
    # a zero-area triangle: the distance to the segment from (0,0,0) to (2,0,0)
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    seg = narrow_band_sq_distances(V, np.array([[0, 1, 2]]), np.array([-1.0, -1.0, -1.0]), 0.5, 9, 5, 5, 3.0)
    g = grid_points(np.array([-1.0, -1.0, -1.0]), 0.5, (9, 5, 5))
    t = np.clip(g[:, 0], 0.0, 2.0)
    exact = (g[:, 0] - t) ** 2 + g[:, 1] ** 2 + g[:, 2] ** 2
    np.testing.assert_allclose(seg.ravel(), exact, atol=1e-12)


def test_band_extension_distances_equal_scipys_feature_transform():
    """The compiled feature transform behind the far field: on a random band (lines with no band
    point included), |phi| beyond the band is |phi(q)| + |p - q| for a band point q at exactly
    scipy's Euclidean distance; with |phi(q)| = 0 it is scipy's distance itself, and the sign is
    the point's own."""
    from scipy import ndimage

    from shapeclone.geometry._compiled import extend_beyond_band

    rng = np.random.default_rng(5)
    in_band = rng.random((23, 17, 30)) < 0.01
    in_band[:, 3, :] = False  # whole planes without a band point
    sign = np.where(rng.random(in_band.shape) < 0.5, -1.0, 1.0)
    edt = ndimage.distance_transform_edt(~in_band, sampling=0.3)
    zero_band = extend_beyond_band(np.where(in_band, 0.0, sign), in_band, 0.3)
    np.testing.assert_allclose(np.abs(zero_band), np.where(in_band, 0.0, edt), atol=1e-12)
    assert np.array_equal(np.sign(zero_band[~in_band]), sign[~in_band])
    # with band values: |phi(q)| + |p - q| with q one of the nearest band points
    band_vals = np.where(in_band, sign * rng.uniform(0.0, 0.3, in_band.shape), sign)
    full = extend_beyond_band(band_vals, in_band, 0.3)
    _, nearest = ndimage.distance_transform_edt(~in_band, sampling=0.3, return_indices=True)
    ref = sign * (np.abs(band_vals[tuple(nearest)]) + edt)
    ties = np.abs(full - ref) > 1e-12
    assert ties.mean() < 0.05  # only where two band points are equally near
    assert np.all(np.abs(full) >= edt - 1e-12) and np.all(np.abs(full) <= edt + 0.3 + 1e-12)
    assert np.array_equal(full[in_band], band_vals[in_band])


@pytest.mark.slow
def test_banded_distance_on_a_grid_that_cuts_the_mesh():
    """A grid holding only part of the shape (a user-given origin and size): crossings below the
    grid still set the parity and triangles outside it still give the band, so the sign and the
    band's distances are trimesh's exact signed distance."""
    from shapeclone.geometry.levelset import banded_signed_distance, grid_points

    R = np.eye(4)
    R[:3, :3] = Rotation.from_euler("xyz", [0.2, -0.5, 0.9]).as_matrix()
    mesh = trimesh.creation.icosphere(3, 1.0).apply_scale([1.4, 1.0, 0.8]).apply_transform(R)
    origin, spacing, shape = np.array([-0.3, -1.3, -0.2]), 0.05, (30, 40, 30)  # z from -0.2: the lower part is cut off
    phi = banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape)
    ref = -trimesh.proximity.signed_distance(mesh, grid_points(origin, spacing, shape)).reshape(shape)
    off = np.abs(ref) > 1e-3 * spacing
    assert np.array_equal((phi < 0)[off], (ref < 0)[off])
    near = np.abs(ref) < 1.5 * spacing
    assert np.abs(phi[near] - ref[near]).max() < 1e-5 * spacing
    assert 0.2 < (ref < 0).mean() < 0.8  # the grid really cuts the shape


def _measured_sphere() -> Shape:
    s = Shape(
        mesh=trimesh.creation.icosphere(3, 2.0),
        meta={"id": "ball", "targets": {"roundness": 0.5}, "seed": {"spawn_key": [3]}, "vectors": {"r": np.ones(4)}},
        levelset_resolution=20,
    )
    s.levelset, s.principal_frame, s.principal_extents  # noqa: B018 - cached
    return s


def test_a_shape_cannot_be_changed():
    s = _measured_sphere()
    volume, values = s.volume, s.levelset.values.copy()
    for array in (
        s.mesh.vertices,
        s.mesh.faces,
        s.levelset.values,
        s.levelset.origin,
        s.centroid,
        s.inertia,
        s.principal_frame.axes,
        s.principal_extents,
        s.bounds,
        s.meta["vectors"]["r"],
    ):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    for change in (
        lambda: operator.setitem(s.meta, "id", "x"),
        lambda: s.meta["targets"].__setitem__("roundness", 0.9),
        lambda: s.meta["targets"].update(a=1.0),
        lambda: s.meta["seed"]["spawn_key"].append(4),
    ):
        with pytest.raises(TypeError):
            change()
    for name in ("levelset_resolution", "levelset_padding", "meta", "mesh", "levelset"):
        with pytest.raises(AttributeError, match="immutable"):
            setattr(s, name, None)
    assert s.volume == volume and np.array_equal(s.levelset.values, values) and s.levelset_resolution == 20
    assert s.meta["seed"] == {"spawn_key": [3]} and s.meta["targets"] == {"roundness": 0.5}
    # trimesh keeps working on the frozen arrays: a copy is writeable, the original unchanged
    moved = s.translated([1.0, 0.0, 0.0])
    np.testing.assert_allclose(moved.centroid, s.centroid + [1.0, 0.0, 0.0], atol=1e-12)
    assert moved.volume == pytest.approx(volume) and moved.meta["targets"] == s.meta["targets"]


def test_with_meta_is_a_new_shape_sharing_the_data_and_caches():
    s = _measured_sphere()
    t = s.with_meta(id="other", descriptors={"volume": 1.0})
    assert t is not s and type(t) is type(s)
    assert s.meta["id"] == "ball" and "descriptors" not in s.meta
    assert t.meta["id"] == "other" and t.meta["targets"] == {"roundness": 0.5} and t.meta["descriptors"] == {"volume": 1.0}
    assert t.mesh is s.mesh and t.levelset is s.levelset and t.principal_frame is s.principal_frame
    assert t.levelset_resolution == s.levelset_resolution == 20
    with pytest.raises(TypeError):
        t.meta["descriptors"]["volume"] = 2.0


def test_on_grid_and_with_levelset_change_the_grid_of_a_new_shape():
    s = _measured_sphere()
    assert s.on_grid(20, 2) is s
    t = s.on_grid(30, 3)
    assert (t.levelset_resolution, t.levelset_padding) == (30, 3) and t.levelset.shape == (30, 30, 30)
    assert s.levelset.shape == (20, 20, 20) and s.levelset_resolution == 20
    assert t.mesh is s.mesh and t.volume == s.volume
    u = s.with_levelset(24)
    assert u.levelset.shape == (24, 24, 24) and u.levelset_resolution == 24 and u.meta["id"] == "ball"
    # a shape made from a level set only: its mesh is derived (from that grid) before the regrid
    v = Shape(levelset=s.levelset).on_grid(30, 2)
    assert v.levelset.shape == (30, 30, 30) and v.volume == pytest.approx(s.volume, rel=0.05)


def test_a_pickled_shape_stays_immutable():
    import pickle

    s = _measured_sphere()
    t = pickle.loads(pickle.dumps(s))
    assert t.meta["seed"] == s.meta["seed"] and np.array_equal(t.meta["vectors"]["r"], s.meta["vectors"]["r"])
    assert np.array_equal(t.levelset.values, s.levelset.values) and t.volume == s.volume
    for array in (t.mesh.vertices, t.levelset.values, t.centroid, t.meta["vectors"]["r"]):
        assert not array.flags.writeable
    with pytest.raises(TypeError):
        t.meta["targets"]["roundness"] = 1.0
