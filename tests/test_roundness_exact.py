"""3-D Wadell roundness where the answer is known (exact signed-distance level sets, n points
across 2.6 half-widths of the largest half-width) and the same answer whatever the route
(exact level set, a fine marching-cubes mesh alone, that mesh re-gridded at the clones' 45³)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from analytic_sdf import capped_cylinder, on_grid, rounded_box, sphere
from scipy.spatial.transform import Rotation

from grains.descriptors.roundness import facet_width, trimmed_mean, wadell_roundness, wadell_roundness_details
from shapeclone.shape import Shape

# name: (sdf, largest half-width, exact roundness = corner radius / inscribed radius)
SHAPES = {
    "sphere": (sphere(1.0), 1.0, 1.0),
    "cube, sharp": (rounded_box((1, 1, 1)), 1.0, 0.0),
    "cube, r = 0.1": (rounded_box((1, 1, 1), 0.1), 1.0, 0.1),
    "cube, r = 0.5": (rounded_box((1, 1, 1), 0.5), 1.0, 0.5),
    "cube, r = 0.8": (rounded_box((1, 1, 1), 0.8), 1.0, 0.8),
    "box 1.5 x 1 x 0.6, r = 0.15": (rounded_box((1.5, 1, 0.6), 0.15), 1.5, 0.25),
    "box 1.5 x 1 x 0.6, r = 0.3": (rounded_box((1.5, 1, 0.6), 0.3), 1.5, 0.5),
    "box 1.5 x 1 x 0.6, r = 0.45": (rounded_box((1.5, 1, 0.6), 0.45), 1.5, 0.75),
    "cylinder r = 1, h = 3, sharp": (capped_cylinder(1.0, 1.5), 1.5, 0.0),
    "cylinder r = 1, h = 3, rims r = 0.3": (capped_cylinder(1.0, 1.5, 0.3), 1.5, 0.3),
    "disc r = 1, h = 1, sharp": (capped_cylinder(1.0, 0.5), 1.0, 0.0),
}


def measured(name: str, n: int) -> float:
    sdf, half_width, _exact = SHAPES[name]
    return wadell_roundness(on_grid(sdf, n, half_width)[0])


def check(name: str, value: float) -> None:
    exact = SHAPES[name][2]
    if exact == 1.0:
        assert value >= 0.97
    elif exact == 0.0:
        assert value <= 0.1
    else:
        assert abs(value - exact) <= 0.05


@pytest.mark.parametrize("name", list(SHAPES))
def test_exact_levelset_at_48(name):
    check(name, measured(name, 48))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SHAPES))
def test_exact_levelset_at_96(name):
    check(name, measured(name, 96))


@pytest.mark.parametrize("name", list(SHAPES))
def test_exact_levelset_at_45(name):
    """The clones' grid."""
    check(name, measured(name, 45))


SHARP = ["cube, sharp", "cylinder r = 1, h = 3, sharp", "disc r = 1, h = 1, sharp"]


@pytest.mark.parametrize("name", SHARP)
def test_sharp_edges_read_sharp_at_every_grid(name):
    """Sharp edges fall at every fraction of a cell across these grids; each reads under 0.1."""
    values = {n: measured(name, n) for n in (40, 42, 44, 45, 46, 47, 48, 52, 56, 64)}
    assert max(values.values()) <= 0.1, values


# the parents' route: a fine mesh alone (given its level set at the default 45³) and re-gridded as
# measure_parents does (shape.on_grid(45, 2)); both read the same 45³ exact signed distance of the mesh
ROUTES = ["sphere", "cube, sharp", "cube, r = 0.1", "box 1.5 x 1 x 0.6, r = 0.3", "cylinder r = 1, h = 3, rims r = 0.3"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ROUTES)
def test_same_value_whatever_the_route(name):
    sdf, half_width, _exact = SHAPES[name]
    exact = wadell_roundness(on_grid(sdf, 96, half_width)[0])
    mesh = Shape(mesh=on_grid(sdf, 64, half_width)[0].mesh, validate=False)
    regridded = wadell_roundness(mesh.on_grid(45, 2))
    assert abs(regridded - exact) <= 0.02
    assert abs(wadell_roundness(mesh) - regridded) <= 1e-12  # a mesh alone gets the same 45³ level set
    check(name, regridded)


# sharp shapes as the exact meshes a CAD file gives (flat faces of any size, a cylinder of 256
# sections): their level set is the mesh's exact signed distance at 45³, turned two ways
EXACT_MESHES = {
    "cube, sharp": lambda: trimesh.creation.box((2.0, 2.0, 2.0)),
    "cylinder r = 1, h = 3, sharp": lambda: trimesh.creation.cylinder(1.0, 3.0, sections=256),
    "disc r = 1, h = 1, sharp": lambda: trimesh.creation.cylinder(1.0, 1.0, sections=256),
}


def turned(mesh: trimesh.Trimesh, angles) -> trimesh.Trimesh:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
    return mesh.copy().apply_transform(T)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(EXACT_MESHES))
def test_exact_meshes_of_sharp_shapes_read_sharp(name):
    """Long flat faces are no facets: an exact mesh reads as sharp as the exact level set, within
    the phase noise of a sharp edge on a 45³ grid (0.02-0.05 across grids)."""
    at_45 = measured(name, 45)
    for angles in ([0.0, 0.0, 0.0], [0.3, -0.7, 1.1]):
        value = wadell_roundness(Shape(mesh=turned(EXACT_MESHES[name](), angles), validate=False))
        check(name, value)
        assert abs(value - at_45) <= 0.05


def test_facet_width_is_the_width_of_the_bending_facets():
    """A box bends only at its edges (no facet width however large its faces); a 256-section
    cylinder bends across its side strips, each one chord wide; an icosphere's facets are its
    triangles' heights, ~0.87 of an edge."""
    box = trimesh.creation.box((4.0, 2.0, 1.0))
    assert facet_width(box.vertices, box.faces) == 0.0
    cyl = trimesh.creation.cylinder(1.0, 3.0, sections=256)
    assert facet_width(cyl.vertices, cyl.faces) == pytest.approx(2 * np.sin(np.pi / 256), rel=1e-6)
    ico = trimesh.creation.icosphere(3)
    edge = float(np.median(ico.edges_unique_length))
    assert 0.8 * edge < facet_width(ico.vertices, ico.faces) < 0.9 * edge


def test_roundness_does_not_depend_on_orientation_or_grid_offset():
    """The rounded box r = 0.3 (exact 0.5) turned and shifted against the grid."""
    values = []
    for k, angles in enumerate(([0, 0, 0], [0.3, -0.7, 1.1], [1.2, 0.4, -0.5])):
        R = Rotation.from_euler("xyz", angles).as_matrix()
        shift = 0.013 * k
        f = rounded_box((1.5, 1, 0.6), 0.3)
        values.append(wadell_roundness(on_grid(lambda P: f((P - shift) @ R), 48, 1.5, span=3.4)[0]))  # noqa: B023
    assert np.ptp(values) < 0.03 and abs(np.mean(values) - 0.5) < 0.05


def test_inscribed_radius_is_exact():
    d = wadell_roundness_details(on_grid(rounded_box((1.5, 1, 0.6), 0.3), 48, 1.5)[0])
    assert d["inscribed_radius"] == pytest.approx(0.6, rel=0.01)


def test_level_kernel_equals_the_numpy_route():
    """The compiled level curvatures (narrowest stencils, linear continuation past the grid) equal
    whole-grid numpy differences and numpy eigh, on a turned rounded box whose grid leaves one cell
    of padding, so the band at 3 spacings leaves the grid."""
    from grains.descriptors.curvature import level_curvatures_reference
    from grains.descriptors.kernels import level_curvatures

    R = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
    f = rounded_box((1.0, 0.7, 0.5), 0.2)
    s, h = on_grid(lambda P: f(P @ R), 30, 1.0, span=2.1)
    ls = s.levelset
    phi = np.ascontiguousarray(ls.values, dtype=float)
    fast = level_curvatures(phi, np.asarray(ls.origin, float), h, 3 * h, 4, 1.0)
    ref = level_curvatures_reference(phi, ls.origin, h, 3 * h, 4, 1.0)
    u = (fast[0] - ls.origin) / h
    assert u.min() < -0.5 or u.max() > phi.shape[0] - 0.5  # some nodes lie past the grid
    order_f, order_r = np.lexsort(fast[0].T), np.lexsort(ref[0].T)
    assert len(order_f) == len(order_r) > 100
    np.testing.assert_allclose(fast[0][order_f], ref[0][order_r], atol=1e-9 * h)
    scale = np.abs(ref[1]).max()
    assert np.abs(fast[1][order_f] - ref[1][order_r]).max() < 1e-9 * scale
    np.testing.assert_allclose(fast[2][order_f], ref[2][order_r], atol=1e-12)
    np.testing.assert_allclose(fast[3][order_f], ref[3][order_r], rtol=1e-9, atol=1e-15)


def test_trimmed_mean():
    x = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    assert trimmed_mean(x, np.ones(5), 0.0) == pytest.approx(3.2)
    assert trimmed_mean(x, np.ones(5), 0.2) == pytest.approx(2.0)  # the lowest and highest fifth left out
    assert trimmed_mean(x, np.ones(5), 0.1) == pytest.approx((0.5 * 0 + 1 + 2 + 3 + 0.5 * 10) / 4)


def test_bare_icosphere_gets_its_level_set():
    """A mesh alone is measured on its exact signed distance at shape.levelset_resolution (45³);
    its facets (3 spacings) are smoothed over, not read as corners."""
    s = Shape(mesh=trimesh.creation.icosphere(3, radius=2.0), validate=False)
    d = wadell_roundness_details(s)
    assert d["roundness"] >= 0.97 and d["inscribed_radius"] == pytest.approx(2.0, rel=0.01)


def test_inscribed_radius_of_a_sparse_mesh_is_its_distance_to_the_faces():
    """A 162-vertex icosphere of radius 1: its largest inner sphere touches the faces, not the
    vertices (0.982 here, where the nearest vertex says 1)."""
    m = trimesh.creation.icosphere(2, radius=1.0)
    R = wadell_roundness_details(Shape(mesh=m, validate=False))["inscribed_radius"]
    face_distance = float(trimesh.proximity.closest_point(m, [[0.0, 0.0, 0.0]])[1][0])
    assert R == pytest.approx(face_distance, abs=2e-3) and R < 0.99


def test_nearest_triangle_distance_is_trimesh_closest_point():
    from grains.descriptors.kernels import nearest_triangle_distance

    m = trimesh.creation.icosphere(2, radius=1.0)
    m.vertices *= np.array([1.0, 0.7, 0.4])
    P = np.random.default_rng(1).uniform(-1.2, 1.2, size=(50, 3))
    fast = [nearest_triangle_distance(np.asarray(m.vertices), np.asarray(m.faces, np.int64), p) for p in P]
    np.testing.assert_allclose(fast, trimesh.proximity.closest_point(m, P)[1], atol=1e-10)
