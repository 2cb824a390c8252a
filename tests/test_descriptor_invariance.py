"""Every registered descriptor (the plugins' too) measures the shape, not how it lies on the grid.

Each shape is an analytic signed-distance function (or a spherical-harmonic grain's exact signed
distance) re-sampled on a fresh grid after a random rotation and translation, sub-voxel offsets
included, then measured: the values must equal those of the unrotated shape within the
discretisation's tolerance (TOLERANCE); the same pose at s times the size, sampled at the same
number of points across, must give dimensionless columns unchanged and a column of unit L^k
times s^k. The fast set is derandomized (the same examples every run); the slow one explores.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from shapeclone import registry
from shapeclone.geometry.levelset import banded_signed_distance
from shapeclone.shape import Shape

DESCRIPTORS = {name: info.load() for name, info in sorted(registry.available("descriptors").items())}
POWER = {"-": 0, "L": 1, "L^2": 2, "L^3": 3}
N_FAST, N_SLOW = 32, 56  # grid points across the shape's bounding cube
# no shrinking: a pose seed has no structure to shrink, and the failure names it
FAST = settings(max_examples=1, deadline=None, derandomize=True, database=None, phases=[Phase.generate])
SLOW = settings(max_examples=6, deadline=None, derandomize=True, database=None, phases=[Phase.generate])


# -- shapes: (signed distance of points (..., 3) in the shape's frame, radius of a ball holding it)
def ellipsoid(*axes):
    """The ellipsoid's implicit function over its gradient's norm: the distance to first order."""
    a = np.asarray(axes, float)

    def f(P):
        q = P / a
        n = np.linalg.norm(q, axis=-1)
        grad = np.linalg.norm(q / a, axis=-1) / np.maximum(n, 1e-12)
        return (n - 1.0) / np.maximum(grad, 1e-12)

    return f, float(a.max())


def rounded_box(half, r):
    """Exact distance to the box of half-sides ``half`` with edges and corners rounded to r."""
    L = np.asarray(half, float)

    def f(P):
        q = np.abs(P) - (L - r)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0) - r

    return f, float(np.linalg.norm(L))


def superellipsoid(axes, p):
    """|x/a|^p + |y/b|^p + |z/c|^p = 1, its implicit function over its gradient's norm."""
    a = np.asarray(axes, float)

    def f(P):
        q = np.abs(P) / a
        F = np.sum(q**p, axis=-1) ** (1.0 / p)
        grad = q ** (p - 1) * np.maximum(F, 1e-12)[..., None] ** (1 - p) / a
        return (F - 1.0) / np.maximum(np.linalg.norm(grad, axis=-1), 1e-12)

    return f, float(np.linalg.norm(a))


def two_spheres(c1, r1, c2, r2):
    """Union of two overlapping balls: non-convex (a neck), exact outside."""
    c1, c2 = np.asarray(c1, float), np.asarray(c2, float)

    def f(P):
        return np.minimum(np.linalg.norm(P - c1, axis=-1) - r1, np.linalg.norm(P - c2, axis=-1) - r2)

    return f, float(max(np.linalg.norm(c1) + r1, np.linalg.norm(c2) + r2))


def dented_ellipsoid():
    """An ellipsoid with a spherical bite out of one side: non-convex, no symmetry."""
    body, radius = ellipsoid(1.4, 1.0, 0.8)
    centre = np.array([0.3, 1.15, 0.2])
    return (lambda P: np.maximum(body(P), 0.55 - np.linalg.norm(P - centre, axis=-1))), radius


def cylinder(r, h):
    """Exact distance to the solid cylinder of radius r and half-height h along z."""

    def f(P):
        d = np.stack([np.linalg.norm(P[..., :2], axis=-1) - r, np.abs(P[..., 2]) - h], axis=-1)
        return np.minimum(d.max(axis=-1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=-1)

    return f, float(np.hypot(r, h))


SHAPES = {
    "ellipsoid_distinct": ellipsoid(1.4, 1.0, 0.6),
    "ellipsoid_prolate": ellipsoid(1.3, 0.8, 0.8),
    "ellipsoid_oblate": ellipsoid(1.2, 1.2, 0.7),
    "rounded_cube": rounded_box([1.0, 1.0, 1.0], 0.1),
    "rounded_box": rounded_box([1.2, 0.8, 0.5], 0.25),
    "superellipsoid": superellipsoid([1.3, 1.0, 0.7], 4.0),
    "two_spheres": two_spheres([-0.5, 0.0, 0.0], 0.8, [0.6, 0.1, 0.0], 0.6),
    "dented_ellipsoid": dented_ellipsoid(),
    "harmonic_grain": None,  # a spherical-harmonic grain, by its mesh's exact signed distance
}
DISTINCT_MOMENTS = ("ellipsoid_distinct", "rounded_box", "superellipsoid", "dented_ellipsoid", "harmonic_grain")


@cache
def harmonic_mesh():
    from grains.synthetic.harmonics import SphericalHarmonicParticles

    s = SphericalHarmonicParticles(subdivisions=3, diameter_median=2.0).shape(np.random.default_rng(7))
    v = np.asarray(s.mesh.vertices) - s.centroid
    return v, np.asarray(s.mesh.faces), float(np.linalg.norm(v, axis=1).max())


def sampled(name, n: int, rotation=None, offset=(0.0, 0.0, 0.0), scale: float = 1.0) -> tuple[Shape, float]:
    """The shape ``name`` (a key of SHAPES, or a (signed distance, radius) pair) rotated, scaled by ``scale`` and moved by ``scale * offset`` (offset in
    shape units: any sub-voxel part falls between the grid's points), re-sampled on n³ points
    across its bounding cube; returns it with the grid spacing."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, float)
    spec = SHAPES[name] if isinstance(name, str) else name
    radius = harmonic_mesh()[2] if spec is None else spec[1]
    half = 1.15 * radius * scale
    h = 2.0 * half / (n - 1)
    centre = scale * np.asarray(offset, float)
    origin = np.round(centre / h) * h - half  # nodes on multiples of h: the shape sits off them by the offset's fraction of h
    if spec is None:
        v, f, _ = harmonic_mesh()
        phi = banded_signed_distance(v @ R.T * scale + centre, f, origin, h, (n, n, n), exact=True)
    else:
        x = np.arange(n) * h
        P = origin + np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1)
        phi = spec[0](((P - centre) @ R) / scale) * scale
    return Shape.from_levelset(phi, origin=origin, spacing=h), h


def measure(shape: Shape) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """(scalar columns, vectors) of every registered descriptor."""
    scalars, vectors = {}, {}
    for cls in DESCRIPTORS.values():
        for key, value in cls().compute(shape).items():
            (vectors if np.ndim(value) else scalars)[key] = np.asarray(value, float) if np.ndim(value) else float(value)
    return scalars, vectors


UNITS = {col: unit for cls in DESCRIPTORS.values() for col, unit in {**cls.columns, **cls.vectors}.items()}

# Rigid-motion tolerance per column: |value - reference| <= rel * |reference| + h_abs * h + abs.
# Marching cubes puts each vertex on a grid edge within ~0.1 h of the surface, differently for
# every pose:
# - extents and radii (L) are extremes or ray hits of those vertices: 0.3 h;
# - volume (L^3) and the moments behind ellipsoid_* integrate that error, which averages out over
#   the surface: 0.3 %; area (L^2) does not average (a facet tilted against the grid adds area):
#   1 %, and the ratios built from it follow (V/A and sphericity 1 %, compactness ~A^-3 3 %);
# - ratios of extents 2 %; convexity 1 % (where the surface crosses the cubes obliquely, marching
#   cubes' triangles fold slightly inwards and the hull bridges the folds: up to 0.6 % at 32
#   points); star_shapedness 0.01 (rays grazing the surface flip);
# - roundness 0.05: what a correct Wadell roundness meets at these grids (a corner's radius is
#   read from the sigma = 1 voxel smoothed level set, which a rotation re-samples);
# - radii_volume_error 0.015: the 506 node rays sample a corner differently for every pose of
#   the principal frame (arbitrary for coinciding moments).
DEFAULT_TOLERANCE = {"-": (0.03, 0.0, 0.0), "L": (0.005, 0.3, 0.0), "L^2": (0.01, 0.0, 0.0), "L^3": (0.003, 0.0, 0.0)}
TOLERANCE = {
    "sphericity": (0.01, 0.0, 0.0),
    "volume_surface_ratio": (0.01, 0.3, 0.0),
    "convexity": (0.01, 0.0, 0.0),
    "star_shapedness": (0.0, 0.0, 0.01),
    "aspect_ratio": (0.02, 0.0, 0.0),
    "elongation": (0.02, 0.0, 0.0),
    "flatness": (0.02, 0.0, 0.0),
    "roundness": (0.0, 0.0, 0.05),
    "radii_volume_error": (0.0, 0.0, 0.015),
}


def allowed(column: str, reference: float, h: float) -> float:
    rel, h_abs, absolute = TOLERANCE.get(column, DEFAULT_TOLERANCE[UNITS[column]])
    return rel * abs(reference) + h_abs * h + absolute


@cache
def reference(name: str, n: int) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    return measure(sampled(name, n)[0])


def sign_flips(directions: np.ndarray) -> list[np.ndarray]:
    """Index maps of the node directions under the frame's proper axis-sign flips (the mesh is
    symmetric under each axis' reflection, so every flipped direction is a node)."""
    maps = []
    for flip in ([1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]):
        d = directions * flip
        maps.append(np.argmin(np.linalg.norm(directions[None, :, :] - d[:, None, :], axis=-1), axis=1))
    return maps


def assert_same_vectors(name: str, got: dict[str, np.ndarray], ref: dict[str, np.ndarray], h: float) -> None:
    """Node radii along the principal frame's directions, equal up to the frame's axis signs
    (chosen by the world components, which a rotation changes): 0.3 h + 1 % for the radii, 2 %
    for their affine field (over the principal lengths), on 98 % of the nodes (the outermost
    crossing jumps where a ray grazes the rim of a concavity, and a rotation moves the nodes)."""
    if name not in DISTINCT_MOMENTS or "node_radii" not in ref:
        return  # coinciding moments: the frame, and the node directions with it, are arbitrary
    from grains.geometry.sphere_mesh import sphere_mesh

    maps = sign_flips(sphere_mesh().directions)
    r, r0 = got["node_radii"], ref["node_radii"]
    best = min(maps, key=lambda m: np.median(np.abs(r[m] - r0)))
    assert np.quantile(np.abs(r[best] - r0), 0.98) <= 0.3 * h + 0.01 * r0.max(), (name, np.abs(r[best] - r0).max())
    a, a0 = got["affine_node_radii"][best], ref["affine_node_radii"]
    assert np.quantile(np.abs(a - a0), 0.98) <= 0.02 * a0.max(), (name, np.abs(a - a0).max())


def pose(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random rotation and a translation of up to 20 shape units (any fraction of a spacing)."""
    return Rotation.random(random_state=seed).as_matrix(), np.random.default_rng(seed).uniform(-20.0, 20.0, 3)


def check_rigid(name: str, n: int, seed: int, columns=None) -> None:
    shape, h = sampled(name, n, *pose(seed))
    got, vectors = measure(shape)
    ref, ref_vectors = reference(name, n)
    every = columns is None
    columns = list(ref) if every else columns
    bad = {c: (got[c], ref[c]) for c in columns if not abs(got[c] - ref[c]) <= allowed(c, ref[c], h)}
    assert not bad, f"{name} at pose seed {seed}: (moved, reference) {bad}"
    if every:
        assert_same_vectors(name, vectors, ref_vectors, h)


SEEDS = st.integers(0, 2**32 - 1)


def test_every_registered_descriptor_is_measured():
    assert {"principal_lengths", "roundness", "compactness"} <= set(DESCRIPTORS)  # compactness: plugins/
    row, _ = reference("ellipsoid_distinct", N_FAST)
    assert set(row) == {c for cls in DESCRIPTORS.values() for c in cls.columns}


@pytest.mark.parametrize("name", SHAPES)
@FAST
@given(seed=SEEDS)
def test_rotated_and_moved_shape_measures_the_same(name, seed):
    check_rigid(name, N_FAST, seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", SHAPES)
@SLOW
@given(seed=SEEDS)
def test_rotated_and_moved_shape_measures_the_same_finely(name, seed):
    check_rigid(name, N_SLOW, seed)


# roundness's corner weights are thresholded (r < 0.9 R) and trimmed: float rounding at another scale
# can move a node across, measured up to 1.2e-4 relative (ellipsoids at x0.01 and x96)
SCALE_RTOL = {"roundness": 1e-3}


def check_scale(name: str, n: int, seed: int, scale: float) -> None:
    """Same pose and grid in units of the shape's size: every value is a power of the scale."""
    small, _ = measure(sampled(name, n, *pose(seed))[0])
    large, _ = measure(sampled(name, n, *pose(seed), scale)[0])
    for c, v in small.items():
        expected = v * scale ** POWER[UNITS[c]]
        rel = SCALE_RTOL.get(c, 1e-5)
        assert large[c] == pytest.approx(expected, rel=rel, abs=1e-9 * scale ** POWER[UNITS[c]]), (name, c, scale)


@pytest.mark.parametrize("name", ["rounded_box", "harmonic_grain"])
@FAST
@given(seed=SEEDS, scale=st.floats(0.2, 50.0))
def test_scaled_shape_scales_by_its_units(name, seed, scale):
    check_scale(name, N_FAST, seed, scale)


@pytest.mark.slow
@pytest.mark.parametrize("name", SHAPES)
@SLOW
@given(seed=SEEDS, scale=st.floats(0.01, 1000.0))
def test_scaled_shape_scales_by_its_units_everywhere(name, seed, scale):
    check_scale(name, N_FAST, seed, scale)


# -- principal lengths where moments coincide ------------------------------------------------
@pytest.mark.parametrize(
    "name, sdf, lengths",
    [
        ("cube 2 x 2 x 2, r = 0.1", rounded_box([1.0, 1.0, 1.0], 0.1), [2.0, 2.0, 2.0]),
        ("square plate 2 x 2 x 1", rounded_box([1.0, 1.0, 0.5], 0.05), [2.0, 2.0, 1.0]),
        ("cylinder r = 1, h = 3", cylinder(1.0, 1.5), [3.0, 2.0, 2.0]),
    ],
)
def test_principal_lengths_do_not_depend_on_orientation_when_moments_coincide(name, sdf, lengths):
    """Two or three equal moments leave the principal axes arbitrary within their eigenspace;
    the extents there are the rotation-invariant box's (shapeclone.geometry.inertia.frame_extents):
    at 36 points across, 8 random poses agree to 1 % (a 2 x 2 x 2 cube gave 2.25-3.29 along
    arbitrary axes) and sit within 0.3 spacings of the true lengths."""
    from grains.descriptors.principal import principal_lengths

    got = []
    for seed in range(8):
        shape, h = sampled(sdf, 36, *pose(seed))
        got.append(principal_lengths(shape))
    got = np.array(got)
    assert np.ptp(got, axis=0).max() <= 0.01 * got.mean(axis=0).min(), (name, got)
    assert np.abs(got - lengths).max() <= 0.3 * h, (name, got)


def test_hull_volume_is_qhulls_where_manifolds_quickhull_wraps_the_points_twice():
    """Marching cubes of a rotated cylinder leaves large near-coplanar vertex patches on which
    manifold3d's quickhull returns a hull winding twice about the points (volume 1.6-1.8 x);
    Shape.hull_volume detects it and takes scipy's qhull."""
    import manifold3d as m3d
    from scipy.spatial import ConvexHull

    wrapped = 0
    for seed in range(4):
        shape, _ = sampled(cylinder(1.0, 1.5), 32, *pose(seed))
        points = np.ascontiguousarray(shape.mesh.vertices)
        qhull = ConvexHull(points).volume
        wrapped += m3d.Manifold.hull_points(points).volume() > 1.5 * qhull
        assert shape.hull_volume == pytest.approx(qhull, rel=1e-6)
        assert 0.99 < shape.volume / shape.hull_volume <= 1.0
    assert wrapped >= 1  # the fallback was exercised


def test_extents_are_the_principal_axes_own_where_moments_are_apart_and_the_box_rule_where_they_meet():
    import trimesh

    from shapeclone.geometry.inertia import extents_along, frame_extents, separations

    assert separations(np.array([1.0, 1.003, 2.0])).tolist() == [0.0, 1.0]
    assert separations(np.array([1.0, 1.0 / (1.0 - 0.0075), 5.0]))[0] == pytest.approx(0.5)
    ellipsoid_mesh = trimesh.creation.icosphere(3)
    ellipsoid_mesh.apply_scale([1.5, 1.0, 0.6])
    s = Shape(mesh=ellipsoid_mesh).rotated(Rotation.random(random_state=3).as_matrix())
    f = s.principal_frame
    assert np.array_equal(s.principal_extents, extents_along(s.mesh.vertices, f.axes, f.centroid))  # bit for bit
    plate = trimesh.creation.box((2.0, 2.0, 1.0))  # x, y moments equal: any in-plane axes are principal
    for angle in (10.0, 30.0, 45.0):
        turned = Shape(mesh=plate).rotated(Rotation.from_euler("xz", [angle, angle], degrees=True).as_matrix())
        np.testing.assert_allclose(
            np.sort(frame_extents(turned.mesh.vertices, turned.principal_frame)), [1.0, 2.0, 2.0], atol=1e-9
        )
