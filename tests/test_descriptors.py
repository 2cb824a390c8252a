"""Descriptors proven on analytic shapes at two resolutions (tolerances tighten with resolution),
on invariances, and on the real snow scan."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from scipy.special import ellipeinc, ellipkinc

from grains.descriptors.convexity import Convexity
from grains.descriptors.curvature import principal_curvatures
from grains.descriptors.diameters import Diameters
from grains.descriptors.principal import EquivalentEllipsoid, PrincipalLengths, principal_lengths
from grains.descriptors.radii import NodeRadii, node_radii
from grains.descriptors.roundness import WadellRoundness, wadell_roundness
from grains.descriptors.star import StarShapedness, ray_exits
from grains.descriptors.volume_surface import VolumeSurface, volume_surface_ratio
from grains.geometry.sphere_mesh import sphere_mesh
from shapeclone.shape import Shape

ALL = [PrincipalLengths, EquivalentEllipsoid, VolumeSurface, Diameters, Convexity, StarShapedness, WadellRoundness, NodeRadii]


def grid(n: int, half: float) -> tuple[np.ndarray, float, float]:
    x = np.linspace(-half, half, n)
    return np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1), x[0], x[1] - x[0]


def levelset_shape(sdf, n: int, half: float) -> tuple[Shape, float]:
    P, lo, h = grid(n, half)
    return Shape.from_levelset(sdf(P), origin=(lo,) * 3, spacing=h), h


def sphere_sdf(R):
    return lambda P: np.linalg.norm(P, axis=-1) - R


def rounded_box_sdf(L, r):
    """Exact SDF of the cube [-L, L]³ with edges and corners rounded to radius r."""

    def f(P):
        q = np.abs(P) - (L - r)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0) - r

    return f


def ellipsoid_area(a, b, c):
    """Exact surface area of the ellipsoid with semi-axes a > b > c (Legendre's form)."""
    phi = np.arccos(c / a)
    k2 = a * a * (b * b - c * c) / (b * b * (a * a - c * c))
    s = np.sin(phi)
    return 2 * np.pi * c * c + 2 * np.pi * a * b / s * (ellipeinc(phi, k2) * s * s + ellipkinc(phi, k2) * np.cos(phi) ** 2)


def ellipsoid_mesh(a, b, c, subdivisions):
    m = trimesh.creation.icosphere(subdivisions)
    m.apply_scale([a, b, c])
    return Shape(mesh=m)


def test_ellipsoid_area_formula_reduces_to_sphere():
    assert ellipsoid_area(1.0 + 1e-9, 1.0, 1.0 - 1e-9) == pytest.approx(4 * np.pi, rel=1e-6)


# -- sphere --------------------------------------------------------------------------------
@pytest.mark.parametrize("n,tol", [(24, 0.04), pytest.param(48, 0.015, marks=pytest.mark.slow)])
def test_sphere_levelset(n, tol):
    R = 1.0
    s, h = levelset_shape(sphere_sdf(R), n, 1.25)
    vs = VolumeSurface().compute(s)
    assert vs["volume"] == pytest.approx(4 / 3 * np.pi, rel=tol)
    assert vs["sphericity"] == pytest.approx(1.0, abs=tol)
    assert vs["volume_surface_ratio"] == pytest.approx(R / 3, rel=tol)
    w = WadellRoundness().compute(s)
    assert w["roundness"] == pytest.approx(1.0, abs=tol)
    assert w["inscribed_radius"] == pytest.approx(R, rel=tol)
    r = node_radii(s, sphere_mesh())
    assert np.abs(r - R).max() < tol * R
    assert StarShapedness().compute(s)["star_shapedness"] == 1.0
    assert Convexity().compute(s)["convexity"] == pytest.approx(1.0, abs=tol)
    d = Diameters().compute(s)
    assert d["equivalent_diameter"] == pytest.approx(2 * R, rel=tol)
    assert d["sieve_diameter"] == pytest.approx(2 * R, rel=tol)


@pytest.mark.parametrize("sub,tol", [(3, 0.01), (5, 0.003)])
def test_sphere_mesh_path(sub, tol):
    """A regular (icosphere) mesh without a level set: the mesh curvature fit (roundness, which reads
    a level set, is checked on a bare icosphere in tests/test_roundness_exact.py)."""
    s = Shape(mesh=trimesh.creation.icosphere(sub, radius=2.0))
    k1, k2 = principal_curvatures(s.mesh)
    assert np.median(k1) == pytest.approx(0.5, rel=tol) and np.median(k2) == pytest.approx(0.5, rel=tol)
    assert volume_surface_ratio(s) == pytest.approx(2.0 / 3.0, rel=3 * tol)


# -- ellipsoid -----------------------------------------------------------------------------
@pytest.mark.parametrize("sub,tol", [(3, 0.01), (5, 0.001)])
def test_ellipsoid_mesh(sub, tol):
    a, b, c = 3.0, 2.0, 1.0
    s = ellipsoid_mesh(a, b, c, sub)
    np.testing.assert_allclose(principal_lengths(s), [2 * a, 2 * b, 2 * c], rtol=1e-9)  # vertices lie on the axes' tips
    pl = PrincipalLengths().compute(s)
    assert (
        pl["aspect_ratio"] == pytest.approx(c / a)
        and pl["elongation"] == pytest.approx(b / a)
        and pl["flatness"] == pytest.approx(c / b)
    )
    vs = VolumeSurface().compute(s)
    assert vs["volume"] == pytest.approx(4 / 3 * np.pi * a * b * c, rel=3 * tol)
    assert vs["area"] == pytest.approx(ellipsoid_area(a, b, c), rel=3 * tol)
    ee = EquivalentEllipsoid().compute(s)
    np.testing.assert_allclose([ee["ellipsoid_a"], ee["ellipsoid_b"], ee["ellipsoid_c"]], [2 * a, 2 * b, 2 * c], rtol=3 * tol)
    # node radii: analytic distance to an ellipsoid along unit direction u: 1/sqrt(sum (u/axes)²)
    sm = sphere_mesh()
    expected = 1.0 / np.sqrt(((sm.directions / np.array([a, b, c])) ** 2).sum(axis=1))
    assert np.abs(node_radii(s, sm) / expected - 1).max() < 3 * tol
    # principal curvatures at the tip (a, 0, 0): a/b² and a/c²
    k1, k2 = principal_curvatures(s.mesh)
    tip = int(np.argmax(s.mesh.vertices[:, 0]))
    assert k1[tip] == pytest.approx(a / c**2, rel=30 * tol) and k2[tip] == pytest.approx(a / b**2, rel=30 * tol)


@pytest.mark.parametrize("n,tol", [(30, 0.03), (60, 0.012)])
def test_ellipsoid_levelset(n, tol):
    a, b, c = 1.2, 0.8, 0.5
    s, h = levelset_shape(lambda P: c * (np.sqrt(((P / np.array([a, b, c])) ** 2).sum(axis=-1)) - 1.0), n, 1.35)
    np.testing.assert_allclose(principal_lengths(s), [2 * a, 2 * b, 2 * c], rtol=tol)
    vs = VolumeSurface().compute(s)
    assert vs["volume"] == pytest.approx(4 / 3 * np.pi * a * b * c, rel=tol)
    assert vs["area"] == pytest.approx(ellipsoid_area(a, b, c), rel=tol)


# -- cubes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("r", [0.3, 0.6])
@pytest.mark.parametrize("n", [40, 64])
def test_rounded_cube_roundness(n, r):
    """Cube of half-side L = 1 with edges rounded to r: roundness = r / L (= r / R) within 0.05, the
    bound of tests/test_roundness_exact.py (measured r = 0.3: 0.310 / 0.302, r = 0.6: 0.598 / 0.599 at
    40 / 64 points)."""
    L = 1.0
    s, h = levelset_shape(rounded_box_sdf(L, r), n, 1.3)
    w = WadellRoundness().compute(s)
    assert w["inscribed_radius"] == pytest.approx(L, abs=h)
    assert abs(w["roundness"] - r / L) < 0.05


def test_sharp_cube_is_angular():
    s, h = levelset_shape(rounded_box_sdf(1.0, 1e-6), 64, 1.3)
    assert wadell_roundness(s) <= 0.1  # true value 0, measured 0.052: sharp edges read a corner radius under a spacing
    assert VolumeSurface().compute(s)["sphericity"] == pytest.approx((np.pi / 6) ** (1 / 3), rel=0.03)  # 0.806 for a cube
    assert Convexity().compute(s)["convexity"] == pytest.approx(1.0, abs=1e-3)


# -- invariances ---------------------------------------------------------------------------
def scalar_row(shape):
    row = {}
    for D in ALL:
        row.update({k: v for k, v in D().compute(shape).items() if np.ndim(v) == 0})
    return row


def test_rigid_motion_and_scale_invariance():
    base = ellipsoid_mesh(3.0, 2.0, 1.2, 4)
    ref = scalar_row(base)
    R = Rotation.from_euler("xyz", [30, -50, 110], degrees=True).as_matrix()
    moved = scalar_row(base.rotated(R).translated([5.0, -3.0, 2.0]))
    # roundness reads the mesh's 45³ level set, re-sampled on the moved grid: 0.612 vs 0.614 here
    tol = {"roundness": 1e-2}
    for k, v in ref.items():
        assert moved[k] == pytest.approx(v, rel=tol.get(k, 2e-3), abs=1e-6), k
    k = 2.5
    scaled = scalar_row(base.scaled(k))
    units = {c: u for D in ALL for c, u in D.columns.items()}
    power = {"-": 0, "L": 1, "L^2": 2, "L^3": 3}
    for c, v in ref.items():
        assert scaled[c] == pytest.approx(v * k ** power[units[c]], rel=tol.get(c, 2e-3), abs=1e-6), c
    r0 = node_radii(base, sphere_mesh())
    np.testing.assert_allclose(node_radii(base.rotated(R), sphere_mesh()), r0, rtol=1e-4)


# -- star-shapedness -----------------------------------------------------------------------
def c_shape() -> Shape:
    """A slab with a through-slot off-centre: the centroid stays in the solid, but rays towards
    the slot leave the solid, cross the slot and re-enter (3 crossings)."""
    import manifold3d as m3d

    body = m3d.Manifold.cube([4.0, 4.0, 2.0], center=True)
    slot = m3d.Manifold.cube([1.0, 1.2, 3.0], center=True).translate((1.0, 0.0, 0.0))
    out = (body - slot).to_mesh()
    return Shape.from_mesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts))


def test_star_shapedness_of_non_star_and_convex():
    s = c_shape()
    st = StarShapedness().compute(s)["star_shapedness"]
    assert 0.2 < st < 0.95
    # off-axis directions: an exact axis ray hits triangle edges, which ray casters may count twice
    towards_slot, away = np.array([[1.0, 0.05, 0.03]]), np.array([[-1.0, 0.05, 0.03]])
    assert ray_exits(s, towards_slot)[0] == 3  # leaves the solid, crosses the slot, re-enters, leaves
    assert ray_exits(s, away)[0] == 1
    nr = NodeRadii().compute(s)
    # the outermost crossing fills the slot where a ray's line meets the outer wall (+) but rays
    # leaving through the slot's open top/bottom see its wall (-); measured +0.0002 net here
    assert abs(nr["radii_volume_error"]) < 0.05
    assert StarShapedness().compute(ellipsoid_mesh(3, 2, 1, 3))["star_shapedness"] == 1.0


# -- gradation -----------------------------------------------------------------------------
def test_gradation_summary_is_the_core_gradation_by_mass():
    from grains.report.gradation import percent_passing_curve
    from shapeclone import DNA

    d = np.array([1.0, 2.0, 3.0, 4.0])
    _, p = percent_passing_curve(d)  # by count, Hazen positions (i - 1/2) / n
    np.testing.assert_allclose(p, [12.5, 37.5, 62.5, 87.5])
    s = Diameters().summarize(DNA({"equivalent_diameter": d, "sieve_diameter": d, "volume": d**3}))
    # by mass: weights 1, 8, 27, 64 -> Hazen positions 0.5, 5, 22.5, 68 %; D60 interpolated in log d
    d60 = 3.0 * (4.0 / 3.0) ** ((60 - 22.5) / (68 - 22.5))
    d30 = 3.0 * (4.0 / 3.0) ** ((30 - 22.5) / (68 - 22.5))
    d10 = 2.0 * (3.0 / 2.0) ** ((10 - 5) / (22.5 - 5))
    assert s["equivalent_diameter_D60"] == pytest.approx(d60)
    assert s["equivalent_diameter_D10"] == pytest.approx(d10)
    assert s["equivalent_diameter_Cu"] == pytest.approx(d60 / d10)
    assert s["equivalent_diameter_Cc"] == pytest.approx(d30**2 / (d60 * d10))  # not D30/(D60 D10)


# -- the real scan -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def snow_dna():
    from grains.sources.xrct import XRCTSource

    pop = XRCTSource().load()
    dna = pop.measure([D() for D in ALL])
    return pop, dna


@pytest.mark.slow
def test_real_snow_grains(snow_dna):
    """Figures measured once on the bundled snow.tif (89 whole grains after XRCTSource's Otsu +
    h-maxima watershed, default parameters; native resolution): means a 25.5, b 17.6, c 13.6 voxels,
    sphericity 0.804, convexity 0.802, roundness 0.428, star_shapedness 0.992 with 52 of 89 grains
    (58 %) not fully star-shaped about their centroid (a few % of their directions cross the
    surface 3 times: snow grains are sintered, branchy). Tolerances are a few % so a segmentation
    tweak that moves the grain count a little passes, but a broken definition does not."""
    pop, dna = snow_dna
    assert 80 <= len(dna) <= 130
    assert np.mean(dna["a"]) == pytest.approx(25.5, rel=0.05)
    assert np.mean(dna["c"]) == pytest.approx(13.6, rel=0.05)
    assert np.all(dna["a"] >= dna["b"]) and np.all(dna["b"] >= dna["c"])
    assert np.mean(dna["sphericity"]) == pytest.approx(0.804, abs=0.02)
    assert np.all((dna["sphericity"] > 0) & (dna["sphericity"] < 1))
    assert np.mean(dna["convexity"]) == pytest.approx(0.802, abs=0.02)
    assert np.mean(dna["roundness"]) == pytest.approx(0.428, abs=0.03)
    assert np.all((dna["roundness"] > 0) & (dna["roundness"] <= 1))
    non_star = np.mean(dna["star_shapedness"] < 1)
    assert 0.35 < non_star < 0.75
    assert np.mean(dna["star_shapedness"]) > 0.95
    # equivalent diameters 9-24 voxels as the data README says (measured 9.8-24.2; the segmentation
    # being reworked in grains/sources gave one 7.9-voxel grain, hence the margin)
    assert dna["equivalent_diameter"].min() > 7 and dna["equivalent_diameter"].max() < 26
    assert dna.vectors["node_radii"].shape == (len(dna), 506)
    g = Diameters().summarize(dna)
    # a narrowly graded snow sample; by mass (the DNA summary's weighting) measured once on the 89
    # grains: Cu = 1.39, Cc = D30²/(D60·D10) = 1.11
    assert g["equivalent_diameter_Cu"] == pytest.approx(1.39, abs=0.04)
    assert g["equivalent_diameter_Cc"] == pytest.approx(1.11, abs=0.04)


# -- the hand-written roundness kernels against the library routes they replace ------------
@pytest.mark.parametrize("n", [30, 45])
def test_fast_levelset_curvature_equals_the_numpy_scipy_route(n):
    """The compiled kernel (node stencils + trilinear weights + closed-form tangent eigenvalues)
    gives the same k1, k2 as numpy.gradient on the whole grid, scipy map_coordinates and numpy
    eigh (to rounding), on a rotated ellipsoid whose curvatures vary over the surface."""
    from grains.descriptors.curvature import levelset_principal_curvatures, levelset_principal_curvatures_reference

    R = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
    sdf = lambda P: np.linalg.norm((P @ R) / np.array([1.0, 0.7, 0.45]), axis=-1) * 0.45 - 0.45  # noqa: E731
    s, _h = levelset_shape(sdf, n, 1.3)
    ls = s.levelset
    pts = np.asarray(s.mesh.vertices)
    fast = levelset_principal_curvatures(ls.values, ls.origin, ls.spacing, pts)
    ref = levelset_principal_curvatures_reference(ls.values, ls.origin, ls.spacing, pts)
    scale = np.abs(ref[0]).max()
    assert np.abs(fast[0] - ref[0]).max() < 1e-9 * scale
    assert np.abs(fast[1] - ref[1]).max() < 1e-9 * scale
    # and off the grid edges (points not on marching-cubes edges use all 8 corners)
    rng = np.random.default_rng(3)
    off = pts + rng.normal(scale=0.2 * ls.spacing, size=pts.shape)
    fast = levelset_principal_curvatures(ls.values, ls.origin, ls.spacing, off)
    ref = levelset_principal_curvatures_reference(ls.values, ls.origin, ls.spacing, off)
    assert np.abs(fast[0] - ref[0]).max() < 1e-9 * scale


@pytest.mark.parametrize("axes", [(1.0, 1.0, 1.0), (1.0, 0.6, 0.35)])
def test_levelset_inscribed_radius_is_the_largest_inner_sphere(axes):
    """The level-set-guided climb finds the inscribed sphere of an ellipsoid (radius = its
    shortest semi-axis, at its centre) at least as well as the bounding-box search on the mesh."""
    from grains.descriptors.roundness import levelset_mesh_inscribed_radius, mesh_inscribed_radius

    a = np.array(axes)
    sdf = lambda P: (np.linalg.norm(P / a, axis=-1) - 1.0) * a.min()  # noqa: E731 - exact on the short axis
    s, h = levelset_shape(sdf, 45, 1.2)
    m = s.mesh
    r_fast, c_fast = levelset_mesh_inscribed_radius(s.levelset, m.vertices, m.faces)
    r_box, _c = mesh_inscribed_radius(m.vertices, m.faces, m.vertex_normals)
    assert r_fast == pytest.approx(a.min(), rel=0.01)
    assert np.linalg.norm(c_fast) < 0.05 * a.max()
    assert r_fast >= r_box * (1 - 2e-3)


@pytest.mark.slow
def test_compiled_inscribed_climb_equals_the_cKDTree_climb(shared_data):
    """The brute force over the samples that can be nearest (triangle inequality) scores every
    trial point exactly as scipy's cKDTree does, so the two climbs end at the same sphere: on
    analytic ellipsoids and on the real snow grains at 45³ (where they differ, the pruning is
    wrong)."""
    from scipy.spatial import cKDTree

    from grains.descriptors.kernels import nearest_distances
    from grains.descriptors.roundness import levelset_mesh_inscribed_radius, levelset_mesh_inscribed_radius_reference
    from grains.sources.xrct import XRCTSource

    shapes = [levelset_shape(lambda P: (np.linalg.norm(P / np.array([1.0, 0.6, 0.35]), axis=-1) - 1.0) * 0.35, 45, 1.2)[0]]
    shapes += [
        Shape(levelset=s.with_levelset(45).levelset)
        for s in XRCTSource(path=str(shared_data / "xrct" / "snow.tif")).load().shapes[:12]
    ]
    for s in shapes:
        m = s.mesh
        r_fast, c_fast = levelset_mesh_inscribed_radius(s.levelset, m.vertices, m.faces)
        r_ref, c_ref = levelset_mesh_inscribed_radius_reference(s.levelset, m.vertices, m.faces)
        assert r_fast == pytest.approx(r_ref, rel=1e-12)
        np.testing.assert_allclose(c_fast, c_ref, atol=1e-12 * r_ref)
    rng = np.random.default_rng(0)
    V = np.asarray(shapes[-1].mesh.vertices)
    q = V.mean(axis=0) + rng.normal(scale=V.std(axis=0), size=(50, 3))
    np.testing.assert_allclose(nearest_distances(np.ascontiguousarray(V), q), cKDTree(V).query(q)[0], rtol=1e-12)


@pytest.mark.slow
def test_star_shapedness_from_inward_faces_equals_casting_every_triangle(shared_data):
    """A ray from inside crosses 1 + 2 × (inward-facing triangles hit) times, so casting the rays
    against the inward-facing triangles alone gives exactly the fraction of rays that cross the
    whole mesh once (every triangle cast): on the slotted slab, on the real grains (about a
    third of them not star-shaped at 45³) at native resolution and at 45³."""
    from grains.descriptors.rays import fibonacci_directions
    from grains.descriptors.star import star_shapedness
    from grains.sources.xrct import XRCTSource

    native = XRCTSource(path=str(shared_data / "xrct" / "snow.tif")).load().shapes[:20]
    shapes = [c_shape()] + native + [Shape(levelset=s.with_levelset(45).levelset) for s in native]
    d = fibonacci_directions(2000)
    values = []
    for s in shapes:
        full = float(np.mean(ray_exits(s, d) == 1))
        assert star_shapedness(s) == full
        values.append(full)
    assert min(values) < 0.95 and sum(v < 1 for v in values) >= 5  # the equality is tested on non-star shapes


def test_centroid_outside_gives_star_shapedness_zero_and_one_ray_counts_match_the_whole_mesh_count():
    """A thin spherical shell's centroid lies in its hollow: no ray leaves the solid exactly once
    (each crosses the inner and the outer wall), so star-shapedness is 0; and the compiled
    one-ray crossing count equals the whole-mesh count on random rays through the slotted slab."""
    from grains.descriptors.rays import count_crossings
    from grains.descriptors.star import crossings_along, star_shapedness

    outer = trimesh.creation.icosphere(3, radius=1.0)
    inner = trimesh.creation.icosphere(3, radius=0.8)
    inner.invert()
    shell = Shape(mesh=trimesh.util.concatenate([outer, inner]), validate=False)
    assert np.linalg.norm(shell.centroid) < 1e-9
    assert star_shapedness(shell) == 0.0
    s = c_shape()
    rng = np.random.default_rng(5)
    for _ in range(40):
        origin = rng.uniform(-2.5, 2.5, 3)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        expected = int(count_crossings(s.mesh, origin[None], direction[None])[0])
        assert crossings_along(s.mesh.vertices, s.mesh.faces, origin, direction) == expected


@pytest.mark.slow
def test_hull_volume_equals_scipy_qhull(shared_data):
    """manifold3d's hull volume (Shape.hull_volume) is scipy's qhull's on the real grains, whose
    marching-cubes vertices have many coplanar subsets, and on a non-convex slab."""
    from scipy.spatial import ConvexHull

    from grains.sources.xrct import XRCTSource

    native = XRCTSource(path=str(shared_data / "xrct" / "snow.tif")).load().shapes[:10]
    for s in [c_shape()] + native + [Shape(levelset=g.with_levelset(45).levelset) for g in native]:
        assert s.hull_volume == pytest.approx(ConvexHull(np.asarray(s.mesh.vertices)).volume, rel=1e-6)


def test_hull_volume_is_qhulls_and_degenerate_hulls_are_zero():
    s = Shape(mesh=trimesh.creation.box((1.0, 2.0, 3.0)))
    assert s.hull_volume == pytest.approx(6.0, rel=1e-12)
    flat = Shape(
        mesh=trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False), validate=False
    )
    assert flat.hull_volume == 0.0


# -- roundness does not depend on how the surface was meshed ------------------------------------
def _star_mesh_of(sdf, azimuthal: int, polar: int):
    """The star mesh on the embryo's node directions whose nodes lie on the zero set of ``sdf``
    (bisection along each ray), as a clone is: a CloneShape with its 45³ level set."""
    from grains.embryo.spherical import CloneShape

    sm = sphere_mesh(azimuthal, polar)
    d = sm.directions
    lo, hi = np.zeros(len(d)), np.full(len(d), 10.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        inside = sdf(mid[:, None] * d) < 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    s = CloneShape(
        mesh=trimesh.Trimesh(lo[:, None] * d, sm.faces, process=False), validate=False, levelset_resolution=45, levelset_padding=2
    )
    s.levelset  # noqa: B018 - the level-set path, as clones are measured
    return s


@pytest.mark.slow
def test_roundness_of_star_meshes_of_a_rounded_box():
    """The rounded box (L = 1, r = 0.5: roundness 0.5) meshed with 506, 2018 and 8066 nodes on the
    embryo's directions. On the exact 45³ signed distance of each mesh they read 0.514, 0.499 and
    0.504. On the clones' banded field (exact within two spacings, an upper bound beyond, where the
    corner curvature is read) the clones' 506-node mesh reads 0.516; the 8066-node one 0.292 (a
    limit of the banded field, docs/descriptors.md)."""
    from shapeclone.geometry.levelset import mesh_to_levelset

    f = rounded_box_sdf(1.0, 0.5)
    shapes = [_star_mesh_of(f, az, pol) for az, pol in ((28, 18), (56, 36), (112, 72))]
    exact = np.array(
        [wadell_roundness(Shape(mesh=s.mesh, levelset=mesh_to_levelset(s.mesh, 45, 2), validate=False)) for s in shapes]
    )
    assert np.ptp(exact) < 0.02 and np.abs(exact - 0.5).max() < 0.03
    assert abs(wadell_roundness(shapes[0]) - exact[0]) < 0.03


def test_midpoint_subdivision_is_trimesh_subdivide():
    from grains.descriptors.roundness import midpoint_subdivision

    m = trimesh.creation.icosphere(2)
    m.vertices *= np.array([1.0, 0.7, 0.4])
    V, F = midpoint_subdivision(m.vertices, m.faces)
    v2, f2 = trimesh.remesh.subdivide(m.vertices, m.faces)

    def triangles(V, F):  # each triangle as its corners in cyclic order from the smallest: the winding is kept
        out = set()
        for tri in np.round(V[F], 12).tolist():
            k = tri.index(min(tri))
            out.add(tuple(map(tuple, tri[k:] + tri[:k])))
        return out

    assert V.shape == v2.shape and F.shape == f2.shape
    assert triangles(V, F) == triangles(v2, f2)
    sub = trimesh.Trimesh(V, F, process=False)
    assert (
        sub.is_winding_consistent and sub.is_watertight and sub.volume == pytest.approx(trimesh.Trimesh(v2, f2).volume, rel=1e-12)
    )
