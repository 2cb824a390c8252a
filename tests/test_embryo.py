"""Embryo: an all-identical ellipsoid population is cloned back exactly, seeds reproduce, the fast
level-set kernel agrees with the exact signed distance."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grains.embryo.radii import ellipsoid_radius, gaussian_radii, node_correlations
from grains.embryo.spherical import CloneShape, SphericalMeshEmbryo, is_star_shaped, target_lengths
from grains.embryo.star_sdf import banded_signed_distance, fast_levelset
from grains.geometry.sphere_mesh import sphere_mesh
from shapeclone.errors import ConfigError, InputError
from shapeclone.geometry.levelset import mesh_to_levelset
from shapeclone.population import DNA, Population

AXES = np.array([12.0, 8.0, 5.0])  # full principal lengths a, b, c


def ellipsoid_parents(n: int, lengths=AXES, noise: float = 0.0, seed: int = 0) -> Population:
    """DNA of n parents whose node radii are those of one ellipsoid (times optional noise)."""
    sm = sphere_mesh(28, 18)
    rng = np.random.default_rng(seed)
    rho = 1.0 + noise * rng.standard_normal((n, sm.n_nodes))
    r = ellipsoid_radius(sm.directions, lengths)[None] * rho
    cols = {"a": np.full(n, lengths[0]), "b": np.full(n, lengths[1]), "c": np.full(n, lengths[2])}
    # the same relative relief in both frames (1 everywhere: the ellipsoid itself)
    return Population(dna=DNA(cols, vectors={"node_radii": r, "affine_node_radii": rho}))


def principal_lengths(shape) -> np.ndarray:
    from grains.descriptors.principal import principal_lengths as pl

    return pl(shape)


@pytest.mark.parametrize("mode", ["gaussian", "thesis"])
def test_identical_ellipsoids_are_cloned_back(mode):
    emb = SphericalMeshEmbryo(radii_mode=mode).fit(ellipsoid_parents(5))
    np.testing.assert_allclose(emb.rho_, 1.0)
    np.testing.assert_allclose(emb.weights_, 0.0)  # constant radii: correlations undefined -> 0
    shape = emb.grow({"a": 12.0, "b": 8.0, "c": 5.0}, np.random.default_rng(0))
    assert isinstance(shape, CloneShape) and shape.mesh.is_watertight and shape.mesh.is_winding_consistent
    np.testing.assert_allclose(principal_lengths(shape), AXES, rtol=1e-6)  # matched exactly
    # the Loop-subdivided 28 x (18+2) ellipsoid encloses the analytic volume to < 1 %
    assert shape.volume == pytest.approx(np.pi / 6 * AXES.prod(), rel=0.01)
    assert is_star_shaped(shape.mesh.vertices, shape.mesh.faces, shape.centroid)


def test_targets_from_aspect_ratio_and_c_scale_the_ellipsoid():
    emb = SphericalMeshEmbryo().fit(ellipsoid_parents(3))
    assert emb.intermediate_fraction_ == pytest.approx((8 - 5) / (12 - 5))
    shape = emb.grow({"aspect_ratio": 0.25, "c": 4.0}, np.random.default_rng(1))
    a, b, c = principal_lengths(shape)
    assert (a, c) == (pytest.approx(16.0), pytest.approx(4.0))
    assert b == pytest.approx(4.0 + (3 / 7) * 12.0)
    with pytest.raises(InputError, match="'c'"):
        target_lengths({"a": 1.0}, 0.5)


def test_same_seed_same_clone_and_different_seeds_differ():
    emb = SphericalMeshEmbryo().fit(ellipsoid_parents(40, noise=0.05))
    t = {"a": 12.0, "b": 8.0, "c": 5.0, "volume_surface_ratio": 1.2}
    v1 = emb.grow(t, np.random.default_rng(42)).mesh.vertices
    v2 = emb.grow(t, np.random.default_rng(42)).mesh.vertices
    v3 = emb.grow(t, np.random.default_rng(43)).mesh.vertices
    np.testing.assert_array_equal(v1, v2)
    assert np.abs(v1 - v3).max() > 1e-3


def test_gaussian_radii_keep_the_parents_covariance():
    rng = np.random.default_rng(2)
    rho = 1.0 + 0.1 * rng.standard_normal((30, 6)) @ rng.standard_normal((6, 6))
    draws = gaussian_radii(rho, rng, 40000)
    np.testing.assert_allclose(draws.mean(axis=0), rho.mean(axis=0), atol=0.005)
    np.testing.assert_allclose(np.cov(draws, rowvar=False), np.cov(rho, rowvar=False), atol=0.004)


def test_node_correlations_of_a_smooth_field_are_high():
    sm = sphere_mesh(28, 18)
    rng = np.random.default_rng(3)
    # radii varying only with a random smooth (degree-1) function of the direction: neighbours agree
    g = rng.standard_normal((200, 3))
    rho = 1.0 + 0.1 * g @ sm.directions.T
    w = node_correlations(rho, sm.grid_neighbours())
    assert np.median(w) > 0.95


def test_fast_levelset_matches_the_exact_field():
    emb = SphericalMeshEmbryo().fit(ellipsoid_parents(40, noise=0.06, seed=4))
    shape = emb.grow({"a": 20.0, "b": 14.0, "c": 9.0}, np.random.default_rng(5))
    ref = mesh_to_levelset(shape.mesh, 45, 2)
    fast = shape.on_grid(45, 2).levelset
    assert fast.shape == (45, 45, 45)
    np.testing.assert_allclose(fast.origin, ref.origin)
    assert fast.spacing == pytest.approx(ref.spacing)
    assert np.array_equal(fast.values < 0, ref.values < 0)  # the sign everywhere
    near = np.abs(ref.values) < 1.5 * ref.spacing
    assert np.abs(fast.values - ref.values)[near].max() < 1e-3 * ref.spacing  # exact in the band
    # beyond the band: an upper bound through the nearest band point; measured max 1.2 spacings
    # (deep inside, where the closest surface point turns away from the band point's)
    assert np.all(np.abs(fast.values) >= np.abs(ref.values) - 1e-4)
    assert np.abs(fast.values - ref.values).max() < 1.5 * ref.spacing
    assert np.abs(fast.values - ref.values).mean() < 0.2 * ref.spacing
    g = fast.gradient_norm_near_surface()
    assert np.median(g) == pytest.approx(1.0, abs=0.05)
    # honours resolution and padding
    other = fast_levelset(shape.mesh.vertices, shape.mesh.faces, 30, 3)
    assert other.shape == (30, 30, 30) and other.inside_fraction_at_border() == 0.0


@pytest.mark.slow
def test_banded_distance_seeds_sub_voxel_spikes():
    # a thin spike no grid point falls inside must still get exact distances around it
    sm = sphere_mesh(28, 18)
    r = np.full(sm.n_nodes, 5.0)
    r[sm.node(9, 3)] = 9.0
    m = trimesh.Trimesh(sm.directions * r[:, None], sm.faces, process=False)
    ref = mesh_to_levelset(m, 45, 2)
    phi = banded_signed_distance(m.vertices, m.faces, ref.origin, ref.spacing, ref.shape)
    near = np.abs(ref.values) < 1.5 * ref.spacing
    assert np.abs(phi - ref.values)[near].max() < 1e-3 * ref.spacing


def test_config_and_input_errors():
    with pytest.raises(ConfigError, match="azimuthal_zones: must be >= 4"):
        SphericalMeshEmbryo(azimuthal_zones=3)
    with pytest.raises(InputError, match="node_radii"):
        SphericalMeshEmbryo().fit(Population(dna=DNA({"a": [1.0], "b": [1.0], "c": [1.0]})))
    with pytest.raises(InputError, match="506"):
        SphericalMeshEmbryo(azimuthal_zones=16, polar_zones=8).fit(ellipsoid_parents(2))


def test_ellipsoid_volume_surface_is_exact():
    from grains.embryo.radii import ellipsoid_volume_surface

    assert ellipsoid_volume_surface(np.array([6.0, 6.0, 6.0])) == pytest.approx(1.0, rel=1e-12)  # sphere: V/A = D/6
    # a fine triangulated ellipsoid (icosphere of 10 242 vertices stretched) agrees to 0.1 %
    m = trimesh.creation.icosphere(subdivisions=5)
    m.apply_scale(np.asarray(AXES) / 2.0)
    assert ellipsoid_volume_surface(AXES) == pytest.approx(m.volume / m.area, rel=1e-3)


def test_weighted_gaussian_radii_equal_weights_and_concentrated_weights():
    from grains.embryo.radii import kernel_weights, weighted_gaussian_radii

    rng = np.random.default_rng(3)
    rho = 1.0 + 0.1 * rng.standard_normal((30, 6))
    # equal weights: the same draw as gaussian_radii from the same generator state
    np.testing.assert_allclose(
        weighted_gaussian_radii(rho, np.full(30, 1 / 30), np.random.default_rng(9), 5),
        gaussian_radii(rho, np.random.default_rng(9), 5),
        rtol=1e-12,
    )
    # a target at an isolated parent's feature: that parent carries (almost) all the weight
    features = np.r_[np.zeros(29), 10.0][:, None]
    w = kernel_weights(features, np.array([10.0]), 0.5)
    assert w.sum() == pytest.approx(1.0) and w[-1] > 1 - 1e-12
    draws = weighted_gaussian_radii(rho, w, np.random.default_rng(1), 3)
    np.testing.assert_allclose(draws, np.broadcast_to(rho[-1], draws.shape), atol=1e-6)


def test_kernel_widens_until_enough_parents_carry_the_weight():
    # 1-D features 0..99: at bandwidth 0.05 sd (~1.4 features) about 5 parents carry the weight of
    # a target at 50; asking for 20 widens the kernel until Kish's 1/sum(w²) is 20 (bisection to
    # 1e-6), centred on the same target; asking for more than there are gives every parent alike;
    # enough already: the weights are unchanged
    from grains.embryo.radii import kernel_weights

    features = np.arange(100.0)[:, None]
    narrow = kernel_weights(features, np.array([50.0]), 0.05)
    # Gaussian weights of width s on a unit grid: 1/sum(w²) -> 2 sqrt(pi) s = 5.12 for s = 0.05 x 28.87
    assert 1.0 / np.sum(narrow**2) == pytest.approx(2.0 * np.sqrt(np.pi) * 0.05 * np.arange(100.0).std(), abs=0.05)
    wide = kernel_weights(features, np.array([50.0]), 0.05, min_effective=20)
    assert 1.0 / np.sum(wide**2) == pytest.approx(20.0, rel=1e-5)
    assert int(np.argmax(wide)) == 50 and wide[40] == pytest.approx(wide[60])
    every = kernel_weights(features, np.array([50.0]), 0.05, min_effective=1e6)
    assert 1.0 / np.sum(every**2) == pytest.approx(100.0, rel=1e-3)
    np.testing.assert_array_equal(kernel_weights(features, np.array([50.0]), 0.05, min_effective=3), narrow)


def test_cross_validated_bandwidth_conditions_only_where_it_predicts():
    # 300 parents: a response that follows the feature (sin, plus noise) is best predicted by a
    # narrow kernel (measured: 0.125 sd leaves 2 % of the variance, no kernel 101 %); one
    # independent of it gains nothing from any kernel (measured: the best, 2.8 sd, 1.00657 vs
    # 1.00670 without; narrow kernels only add noise, 1.04 at 0.125 sd)
    from grains.embryo.radii import cross_validated_bandwidth

    rng = np.random.default_rng(4)
    x = rng.uniform(0.0, 1.0, (300, 1))
    candidates = np.r_[np.geomspace(0.125, 8.0, 13), np.inf]
    follows = np.sin(6.0 * x) + 0.1 * rng.standard_normal((300, 1))
    bw, err = cross_validated_bandwidth(x, follows, candidates)
    assert bw == 0.125 and err[-1] > 40 * err.min()
    independent = rng.standard_normal((300, 2))
    bw, err = cross_validated_bandwidth(x, independent, candidates)
    assert err.min() > 0.999 * err[-1] and err[0] > 1.03
    # no kernel: the leave-one-out mean, whose error is exactly (n / (n - 1))² times the variance
    assert err[-1] == pytest.approx((300 / 299) ** 2, rel=1e-9)


def test_conditioned_field_follows_the_target_roughness():
    # 20 smooth and 20 rough ellipsoid parents with their measured V/A: a V/A target at the rough
    # parents' fraction of the ellipsoid V/A draws its field from them, so the grown candidates'
    # V/A sits much nearer the target than without conditioning
    from grains.embryo.radii import ellipsoid_volume_surface
    from grains.embryo.spherical import shape_fractions

    sm = sphere_mesh(28, 18)
    smooth, rough = ellipsoid_parents(20, noise=0.005, seed=1), ellipsoid_parents(20, noise=0.12, seed=2)
    R = np.vstack([smooth.dna.vectors["node_radii"], rough.dna.vectors["node_radii"]])
    # each parent's DNA measured on its own star mesh, as real parents are measured
    from shapeclone.shape import Shape

    meshes = [Shape(mesh=trimesh.Trimesh(r[:, None] * sm.directions, sm.faces, process=False), validate=False) for r in R]
    va = np.array([m.volume / m.area for m in meshes])
    L = np.array([principal_lengths(m) for m in meshes])
    from grains.descriptors.radii import affine_node_radii

    A = np.array([affine_node_radii(m, sm) for m in meshes])
    parents = Population(
        dna=DNA(
            {"a": L[:, 0], "b": L[:, 1], "c": L[:, 2], "volume_surface_ratio": va},
            vectors={"node_radii": R, "affine_node_radii": A},
        )
    )
    frac = shape_fractions(L, {"volume_surface_ratio": va})["volume_surface_ratio"]
    np.testing.assert_allclose(frac, va / ellipsoid_volume_surface(L))
    assert frac[20:].max() < frac[:20].min()  # the rough half is less compact for its lengths
    k = 20 + int(np.argsort(frac[20:])[10])  # a typical rough parent gives the target
    target = {"a": L[k, 0], "b": L[k, 1], "c": L[k, 2], "volume_surface_ratio": float(va[k])}
    # on V/A alone (these parents share one set of axes, so their length ratios are noise)
    cond = SphericalMeshEmbryo(candidates=16, condition_on=["volume_surface_ratio"]).fit(parents)
    flat = SphericalMeshEmbryo(candidates=16, condition_on=[]).fit(parents)
    w = cond.parent_weights(target, L[k])
    assert w[20:].sum() > 0.95  # measured 1.00: the rough half
    assert flat.parent_weights(target, L[k]) is None

    def candidate_error(emb):
        alts = emb.grow(target, np.random.default_rng(4)).alternatives
        vol = np.array([trimesh.Trimesh(v, emb.faces_, process=False).volume for v in alts])
        area = np.array([trimesh.Trimesh(v, emb.faces_, process=False).area for v in alts])
        return np.median(np.abs(vol / area / target["volume_surface_ratio"] - 1))

    # measured: median |V/A / target - 1| of the 16 candidates 25 % conditioned vs 52 % not
    assert candidate_error(cond) < 0.5 * candidate_error(flat)


def test_spectral_bands_partition_an_orthonormal_laplacian_basis():
    from grains.embryo.radii import band_energies, spectral_bands

    sm = sphere_mesh(28, 18)
    U, band = spectral_bands(sm.n_nodes, sm.faces, 8)
    np.testing.assert_allclose(U.T @ U, np.eye(sm.n_nodes), atol=1e-10)
    assert band[0] == 0 and band[-1] == 7 and np.all(np.diff(band) >= 0)
    counts = np.bincount(band)
    assert counts.min() >= 50 and counts.max() <= 80  # 506 / 8 = 63, boundaries moved to eigenvalue gaps
    # the first eigenvector is the constant field (eigenvalue 0): a sphere's radius is all band 0
    np.testing.assert_allclose(np.abs(U[:, 0]), 1 / np.sqrt(sm.n_nodes), rtol=1e-8)
    E = band_energies(np.ones((1, sm.n_nodes)), U, band)
    assert E[0, 0] == pytest.approx(sm.n_nodes) and np.abs(E[0, 1:]).max() < 1e-18 * sm.n_nodes + 1e-12
    # Parseval: band energies sum to the field's squared norm
    f = np.random.default_rng(0).standard_normal((3, sm.n_nodes))
    np.testing.assert_allclose(band_energies(f, U, band).sum(axis=1), np.sum(f**2, axis=1), rtol=1e-10)
    # node-scale noise lives in the high bands, a smooth (l = 1-like) field in the lowest
    smooth = sm.directions[:, 2][None]
    assert band_energies(smooth, U, band)[0, 0] > 0.99 * np.sum(smooth**2)


def rough_and_smooth_fields(n_each: int = 30, seed: int = 5) -> np.ndarray:
    """Normalised radius fields on the 28 x (18 + 2) mesh: n_each smooth (node noise 0.005) then
    n_each rough (0.05) ones, each also with a random large-scale (x, y, z-linear) bulge."""
    sm = sphere_mesh(28, 18)
    rng = np.random.default_rng(seed)
    bulge = 0.05 * rng.standard_normal((2 * n_each, 3)) @ sm.directions.T
    noise = np.r_[np.full(n_each, 0.005), np.full(n_each, 0.05)][:, None] * rng.standard_normal((2 * n_each, sm.n_nodes))
    return 1.0 + bulge + noise


def test_banded_draw_equals_gaussian_radii_for_equal_weights():
    from grains.embryo.radii import banded_weighted_gaussian_radii, spectral_bands

    sm = sphere_mesh(28, 18)
    U, band = spectral_bands(sm.n_nodes, sm.faces, 8)
    rho = rough_and_smooth_fields()
    n = len(rho)
    np.testing.assert_allclose(
        banded_weighted_gaussian_radii(rho, np.full(n, 1 / n), U, band, 0.0, np.random.default_rng(9), 4),
        gaussian_radii(rho, np.random.default_rng(9), 4),
        rtol=0,
        atol=1e-12,
    )


def test_banded_draw_has_full_rank_roughness_and_follows_the_weighted_parents():
    # weights on 2 rough parents (ess 2): the kernel draw is a combination of 2 deviations, so its
    # node-scale energy is chi-square with ~1 degree of freedom (coefficient of variation ~1.4);
    # the banded draw rescales a full-rank draw, so its energy varies little; both aim at the rough
    # parents' energy (the banded one shrunk towards the population's with prior_parents)
    from grains.embryo.radii import band_energies, banded_weighted_gaussian_radii, spectral_bands, weighted_gaussian_radii

    sm = sphere_mesh(28, 18)
    U, band = spectral_bands(sm.n_nodes, sm.faces, 8)
    rho = rough_and_smooth_fields()
    w2 = np.zeros(len(rho))
    w2[[40, 41]] = 0.5
    kernel = band_energies(weighted_gaussian_radii(rho, w2, np.random.default_rng(1), 400) - rho.mean(0), U, band)[:, -1]
    banded = band_energies(
        banded_weighted_gaussian_radii(rho, w2, U, band, 0.0, np.random.default_rng(1), 400) - rho.mean(0), U, band
    )[:, -1]
    cv = lambda x: x.std() / x.mean()  # noqa: E731
    assert cv(kernel) > 0.8  # measured 1.03 (a chi-square with 1 degree of freedom has 1.41)
    # measured 0.28: the full-rank draw combines all 60 parents' deviations, whose top-band energy
    # sits in the 30 rough ones (chi-square with ~30 degrees of freedom: sqrt(2/30) = 0.26)
    assert cv(banded) < 0.4
    # conditioning kept: weights on the 30 rough parents give their top-band energy, not the mean of all
    rough = np.r_[np.zeros(30), np.full(30, 1 / 30)]
    top = band_energies(rho - rho.mean(0), U, band)[:, -1]  # each parent's fluctuation energy, top band
    drawn = band_energies(
        banded_weighted_gaussian_radii(rho, rough, U, band, 0.0, np.random.default_rng(2), 200) - rho.mean(0), U, band
    )[:, -1]
    assert drawn.mean() == pytest.approx(top[30:].mean(), rel=0.1)  # measured +2.6 %; all parents' mean is ~half
    assert top[30:].mean() > 1.8 * top.mean()  # measured 1.97
    # shrinkage: with prior_parents = ess the target energy is halfway between the rough and all parents'
    half = band_energies(
        banded_weighted_gaussian_radii(rho, rough, U, band, 30.0, np.random.default_rng(2), 200) - rho.mean(0), U, band
    )[:, -1]
    assert half.mean() == pytest.approx(0.5 * (drawn.mean() + top.sum() / (len(rho) - 1)), rel=0.1)  # measured -0.4 %


def _superellipsoid(lengths, p: float = 4.0, subdivisions: int = 5):
    """|x/A|^p + |y/B|^p + |z/C|^p = 1 with full axes ``lengths`` (mirror-symmetric, so its
    principal frame is the coordinate frame whatever the axes)."""
    from shapeclone.shape import Shape

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = np.asarray(s.vertices)
    v = u / (np.sum(np.abs(u) ** p, axis=1) ** (1.0 / p))[:, None]
    return Shape(mesh=trimesh.Trimesh(v * (0.5 * np.asarray(lengths, float)), s.faces, process=False), validate=False)


def test_affine_node_radii_are_the_relief_of_the_unit_sphere_image():
    """affine_node_radii: the shape mapped onto the unit sphere by its principal-length ellipsoid;
    1 at every node for an ellipsoid, and the same field for one shape stretched along its axes
    (the radial ratio field r(d) / r_ellipsoid(d) is not)."""
    from grains.descriptors.radii import affine_node_radii, node_radii

    sm = sphere_mesh(28, 18)
    ell = _superellipsoid([20.0, 14.0, 10.0], p=2.0)
    np.testing.assert_allclose(affine_node_radii(ell, sm), 1.0, atol=2e-3)  # icosphere chords
    boxy, squat = _superellipsoid([20.0, 14.0, 10.0]), _superellipsoid([13.0, 12.0, 4.0])
    a, b = affine_node_radii(boxy, sm), affine_node_radii(squat, sm)
    assert a.max() > 1.25  # the corners of the box stand out of the ellipsoid (3^(1/4) = 1.32 at the diagonal)
    np.testing.assert_allclose(a, b, atol=1e-4)  # measured 4e-6
    ratio = [node_radii(s, sm) / ellipsoid_radius(sm.directions, L) for s, L in ((boxy, [20, 14, 10]), (squat, [13, 12, 4]))]
    assert np.abs(ratio[0] - ratio[1]).max() > 0.05  # measured 0.15


def test_one_relief_on_many_axes_is_cloned_onto_new_axes():
    """Parents: one boxy shape stretched to 20 different axes. In the affine frame every parent has
    the same field, so a clone on new axes is that shape stretched to them (V/A exact to the mesh);
    in the radial frame the parents' fields differ with their axes and the clone is not."""
    from grains.descriptors.principal import PrincipalLengths
    from grains.descriptors.radii import NodeRadii

    rng = np.random.default_rng(3)
    shapes = [_superellipsoid(np.sort(rng.uniform(6, 20, 3))[::-1], subdivisions=4) for _ in range(20)]
    parents = Population(shapes=shapes)
    parents.measure([PrincipalLengths(), NodeRadii()])
    target = np.array([18.0, 9.0, 6.0])
    truth = _superellipsoid(target)
    err = {}
    for frame in ("affine", "radial"):
        emb = SphericalMeshEmbryo(candidates=1, radius_frame=frame, condition_on=[]).fit(parents)
        clone = emb.grow({"a": target[0], "b": target[1], "c": target[2]}, np.random.default_rng(0))
        np.testing.assert_allclose(principal_lengths(clone), target, rtol=1e-5)
        err[frame] = abs(clone.volume / clone.area / (truth.volume / truth.area) - 1)
    # measured 0.74 % (the 506-node mesh cuts the box's corners) against 1.31 %
    assert err["affine"] < 0.01 and err["affine"] < 0.7 * err["radial"]


def _mixed_parents(flat_lengths=(12.0, 10.0, 4.0), round_lengths=(12.0, 10.0, 9.0)):
    """20 smooth parents on flat axes and 20 rough parents on round axes, all measured with one
    roundness value (so only their lengths and fields tell them apart)."""
    flat = ellipsoid_parents(20, lengths=np.array(flat_lengths), noise=0.005, seed=1)
    rough = ellipsoid_parents(20, lengths=np.array(round_lengths), noise=0.1, seed=2)
    cols = {c: np.r_[flat.dna[c], rough.dna[c]] for c in ("a", "b", "c")}
    cols["roundness"] = np.full(40, 0.7)
    vec = {k: np.vstack([flat.dna.vectors[k], rough.dna.vectors[k]]) for k in ("node_radii", "affine_node_radii")}
    return Population(dna=DNA(cols, vectors=vec))


def test_shape_fractions_read_elongation_and_flatness_from_the_lengths():
    from grains.geometry.ellipsoid import shape_fractions

    L = np.array([[12.0, 9.0, 3.0], [10.0, 10.0, 10.0]])
    f = shape_fractions(L, {}, ("elongation", "flatness"))
    np.testing.assert_allclose(f["elongation"], [0.75, 1.0])
    np.testing.assert_allclose(f["flatness"], [1 / 3, 1.0])


def test_a_flat_target_draws_its_field_from_the_flat_parents():
    # the relief of a field depends on the axes it was measured on (the same field on flatter
    # axes makes sharper rims): conditioning on flatness, read from the target lengths, weights
    # the flat parents for a flat target even when the target holds no flatness column
    parents = _mixed_parents()
    target = {"a": 12.0, "b": 10.0, "c": 4.2}
    L = np.array([12.0, 10.0, 4.2])
    by_flatness = SphericalMeshEmbryo(candidates=4, condition_on=["flatness"]).fit(parents)
    w = by_flatness.parent_weights(target, L)
    assert w[:20].sum() > 0.99  # measured 1.00
    without = SphericalMeshEmbryo(candidates=4, condition_on=["roundness"]).fit(parents)
    assert without.parent_weights(target, L) is None  # no roundness target: nothing to condition on


def test_roundness_on_mesh_conditions_on_what_each_parents_field_gives():
    # every parent's DNA says roundness 0.7, but on the mesh the rough fields read far less round
    # than the smooth ones; 'on_mesh' conditioning then sends a low roundness target to the rough
    # parents, 'measured' cannot tell them apart (the roundness column is constant)
    from grains.descriptors.roundness import wadell_roundness

    parents = _mixed_parents(flat_lengths=(12.0, 10.0, 9.0))
    emb = SphericalMeshEmbryo(candidates=4, condition_on=["roundness"], condition_roundness="on_mesh").fit(parents)
    r = emb.condition_features_["roundness"]
    # each value is the roundness of the parent's own field grown on the mesh at its lengths
    L = parents.dna.matrix(["a", "b", "c"])
    grown = CloneShape(mesh=trimesh.Trimesh(emb.node_vertices(emb.rho_[25], L[25]), emb.faces_, process=False), validate=False)
    assert r[25] == pytest.approx(wadell_roundness(grown), abs=1e-12)
    assert r[:20].min() > r[20:].max() + 0.1  # measured: smooth 0.77-0.79, rough 0.36-0.41
    target = {"a": 12.0, "b": 10.0, "c": 9.0, "roundness": float(np.median(r[20:]))}
    w = emb.parent_weights(target, np.array([12.0, 10.0, 9.0]))
    assert w[20:].sum() > 0.99
    measured = SphericalMeshEmbryo(candidates=4, condition_on=["roundness"]).fit(parents)
    np.testing.assert_allclose(measured.parent_weights(target, np.array([12.0, 10.0, 9.0])), 1 / 40)


def test_kernel_scales_widen_one_feature_only():
    from grains.embryo.radii import kernel_weights

    rng = np.random.default_rng(8)
    X = rng.standard_normal((50, 2))
    t = np.array([0.3, -0.4])
    w = kernel_weights(X, t, 0.5, scales=np.array([1.0, 2.0]))
    z = (X - t) / X.std(axis=0) / np.array([0.5, 1.0])  # the second column at twice the width
    expected = np.exp(-0.5 * np.sum(z * z, axis=1))
    np.testing.assert_allclose(w, expected / expected.sum(), rtol=1e-10)
    np.testing.assert_allclose(kernel_weights(X, t, 0.5, scales=np.ones(2)), kernel_weights(X, t, 0.5), rtol=1e-12)


def test_parents_with_their_centroid_outside_are_named_and_sent_to_sdf_modes():
    pop = ellipsoid_parents(4)
    rho = np.array(pop.dna.vectors["affine_node_radii"])
    rho[2, :40] = 0.0  # rays from a centroid outside the solid find no surface
    dna = DNA(pop.dna.columns, vectors={"affine_node_radii": rho}, ids=["g1", "g2", "ring-7", "g4"])
    with pytest.raises(InputError, match=r"1 of 4 parents have no radius field .*: ring-7\. .*embryo: sdf_modes"):
        SphericalMeshEmbryo().fit(Population(dna=dna))
