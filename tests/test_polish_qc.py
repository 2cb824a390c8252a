"""Polisher reaches reachable roundness targets and reports unreachable ones; the quality
controls accept and reject exactly at their tolerance."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from test_embryo import ellipsoid_parents

from grains.descriptors.volume_surface import volume_surface_ratio
from grains.embryo.spherical import SphericalMeshEmbryo
from grains.geometry.sphere_mesh import sphere_mesh
from grains.polish.laplacian import LaplacianPolisher, measured_roundness
from grains.polish.smoothing import diffuse, graph_laplacian
from grains.quality.checks import DiameterCheck, VolumeSurfaceCheck
from grains.sampling.copula import GaussianCopulaSampler
from shapeclone.errors import InputError
from shapeclone.population import DNA, Population


@pytest.fixture(scope="module")
def rough_clone():
    emb = SphericalMeshEmbryo(candidates=1).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    return emb.grow({"a": 20.0, "b": 14.0, "c": 10.0}, np.random.default_rng(12))


def test_diffusion_is_laplacian_smoothing():
    sm = sphere_mesh(12, 6)
    x = np.random.default_rng(0).standard_normal((sm.n_nodes, 3))
    L = graph_laplacian(sm.n_nodes, sm.faces)
    # small time: one explicit umbrella step x - t L x, up to the t² L² x / 2 term (~2e-6 here)
    np.testing.assert_allclose(diffuse(x, sm.faces, 1e-4), x - 1e-4 * (L @ x), atol=1e-5)
    assert np.abs(diffuse(x, sm.faces, 1e-4) - x).max() > 1e-4  # and the step itself is resolved
    # it conserves the mean (L has the constant null vector) and tends to it
    np.testing.assert_allclose(diffuse(x, sm.faces, 1e3), np.broadcast_to(x.mean(axis=0), x.shape), atol=1e-8)


def test_polisher_reaches_a_reachable_target(rough_clone):
    # a target the smoothing provably attains: the roundness after diffusion time 1
    from grains.polish.smoothing import rescale_volume

    v = rescale_volume(
        diffuse(rough_clone.mesh.vertices, rough_clone.mesh.faces, 1.0), rough_clone.mesh.faces, rough_clone.volume
    )
    target = measured_roundness(rough_clone.with_vertices(v))
    assert target > measured_roundness(rough_clone) + 0.05
    # keep_lengths=False: the volume-preserving polisher (no stretch back to the raw lengths)
    res = LaplacianPolisher(tolerance=0.02, keep_lengths=False).polish(
        rough_clone, {"roundness": target}, np.random.default_rng(0)
    )
    assert res.reached, res.message
    assert abs(res.measured["roundness"] - target) <= 0.02
    assert abs(measured_roundness(res.shape) - target) <= 0.02
    assert res.shape.volume == pytest.approx(rough_clone.volume, rel=1e-9)  # volume-preserving
    assert 0 < res.measured["diffusion_time"] < 8.0 and 1 <= res.iterations <= 6


def test_polisher_reports_unreachable_targets(rough_clone):
    pol = LaplacianPolisher()
    raw = measured_roundness(rough_clone)
    low = pol.polish(rough_clone, {"roundness": raw - 0.2}, np.random.default_rng(0))
    assert not low.reached and "below" in low.message and low.shape is rough_clone
    high = pol.polish(rough_clone, {"roundness": 1.5}, np.random.default_rng(0))
    assert not high.reached and "gap" in high.message and "diffusion time 8.0" in high.message
    # roundness is not monotone in t: smoothing on from t = 2 to max_time = 8 made this clone less
    # round (0.81 -> 0.74), so the nearest surface tried, at t = 2, is kept, not the last one
    assert high.measured["diffusion_time"] == 2.0
    full = LaplacianPolisher(initial_time=8.0).polish(rough_clone, {"roundness": 1.5}, np.random.default_rng(0))
    assert full.measured["diffusion_time"] == 8.0  # tried: the raw clone and t = 8 only
    assert high.measured["roundness"] > full.measured["roundness"] + pol.params.tolerance
    same = pol.polish(rough_clone, {"c": 3.0}, np.random.default_rng(0))
    assert same.reached and same.shape is rough_clone


@pytest.fixture(scope="module")
def sphere_clone():
    sm = sphere_mesh(28, 18)
    r = np.full((3, sm.n_nodes), 5.0)
    pop = Population(
        dna=DNA({"a": [10.0] * 3, "b": [10.0] * 3, "c": [10.0] * 3}, vectors={"node_radii": r, "affine_node_radii": r / 5.0})
    )
    return SphericalMeshEmbryo().fit(pop).grow({"a": 10.0, "b": 10.0, "c": 10.0}, np.random.default_rng(0))


@pytest.mark.parametrize("err,accepted", [(0.0099, True), (0.0101, False)])
def test_volume_surface_check_at_the_tolerance_edge(sphere_clone, err, accepted):
    m = volume_surface_ratio(sphere_clone)
    qc = VolumeSurfaceCheck(tolerance=0.01).fit(None, None)
    v = qc.check(sphere_clone, {"volume_surface_ratio": m / (1.0 + err)}, np.random.default_rng(0))
    assert v.accepted is accepted
    assert v.measured["relative_error"] == pytest.approx(err, rel=1e-9)
    assert (v.reason == "") is accepted


def test_conditional_volume_surface_check_draws_given_c(sphere_clone):
    # parents are spheres: V/A = c/6 exactly, so V/A | c is degenerate and the reference is c/6
    c = np.linspace(6.0, 14.0, 200)
    sampler = GaussianCopulaSampler(columns=["c", "volume_surface_ratio"]).fit(DNA({"c": c, "volume_surface_ratio": c / 6.0}))
    qc = VolumeSurfaceCheck(mode="conditional", tolerance=0.01).fit(None, sampler)
    v = qc.check(sphere_clone, {}, np.random.default_rng(1))
    # c as measured: the polyhedral sphere's moments coincide, so its c is the minimum-volume box's side
    c_clone = float(sphere_clone.principal_extents[2])
    assert 9.9 < c_clone <= 10.0 and v.reference["volume_surface_ratio"] == pytest.approx(c_clone / 6.0, rel=1e-3)
    # the 2018-vertex polyhedron's V/A is 0.5 % below the sphere's R/3
    assert v.accepted and v.measured["relative_error"] < 0.01


def test_diameter_check_and_missing_target(sphere_clone):
    d = (6 * sphere_clone.volume / np.pi) ** (1 / 3)
    qc = DiameterCheck(tolerance=0.02).fit(None, None)
    assert qc.check(sphere_clone, {"equivalent_diameter": d / 1.019}, np.random.default_rng(0)).accepted
    assert not qc.check(sphere_clone, {"equivalent_diameter": d / 1.021}, np.random.default_rng(0)).accepted
    with pytest.raises(InputError, match="equivalent_diameter"):
        qc.check(sphere_clone, {"c": 1.0}, np.random.default_rng(0))


def test_batch_volume_surface_after_diffusion_matches_trimesh(rough_clone):
    from grains.polish.smoothing import batch_volume_area, rescale_volume, volume_surface_after_diffusion

    emb = SphericalMeshEmbryo(candidates=4).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    sibs = emb.grow({"a": 20.0, "b": 14.0, "c": 10.0}, np.random.default_rng(3)).alternatives
    faces = rough_clone.mesh.faces
    vol, area = batch_volume_area(sibs, faces)
    for k in range(len(sibs)):
        m = trimesh.Trimesh(sibs[k], faces, process=False)
        assert vol[k] == pytest.approx(m.volume, rel=1e-12) and area[k] == pytest.approx(m.area, rel=1e-12)
    times = [0.0, 0.25, 1.0]
    va = volume_surface_after_diffusion(sibs, faces, times)
    for i, t in enumerate(times):
        for k in range(len(sibs)):
            v = rescale_volume(diffuse(sibs[k], faces, t), faces, trimesh.Trimesh(sibs[k], faces, process=False).volume)
            m = trimesh.Trimesh(v, faces, process=False)
            assert va[i, k] == pytest.approx(m.volume / m.area, rel=2e-5)  # float32 products


@pytest.mark.slow
def test_volume_surface_pruning_rarely_changes_an_outcome():
    # the same clones polished with and without pruning. Pruning brackets from other times (the
    # end of the last V/A-feasible interval), so it can stop at another time inside the roundness
    # tolerance, where V/A differs: a verdict can flip when V/A sits at the edge of its window.
    # Measured: 0 of 10 verdicts differed with the earlier inscribed-radius search; 1 of 10
    # (V/A x 0.97, roundness + 0.04: the unpruned polisher stops at t = 0.051 with V/A + 0.97 %,
    # the pruned one at t = 0.0625 with + 2.8 %) with the level-set-guided one, which moves R by
    # ~0.5 %. Pruning spends fewer evaluations. An accepted clone may still miss its roundness
    # target: the sibling re-selected at the found time reads another roundness (gaps of 0.02-0.03
    # measured here), with and without pruning alike.
    emb = SphericalMeshEmbryo(candidates=8).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    qc = VolumeSurfaceCheck(tolerance=0.01).fit(None, None)
    grown = emb.grow({"a": 20.0, "b": 14.0, "c": 10.0}, np.random.default_rng(5))
    raw_va, raw_r = volume_surface_ratio(grown), measured_roundness(grown)
    verdicts, evals = {True: [], False: []}, {True: 0, False: 0}
    # targets around where smoothing takes V/A (measured on this clone: roundness + 0.043 at V/A + 12.5 %,
    # + 0.087 at + 21 %, + 0.166 at + 29.5 %), so some pairs can be met together and some cannot
    for va_factor in (0.97, 1.0, 1.19, 1.25, 1.3):
        for dr in (0.08, 0.12):
            t = {"a": 20.0, "b": 14.0, "c": 10.0, "roundness": raw_r + dr, "volume_surface_ratio": raw_va * va_factor}
            for prune in (True, False):
                shape = grown.with_vertices(grown.mesh.vertices).with_alternatives(grown.alternatives)
                # keep_lengths=False: see test_pruning_with_kept_lengths_rarely_changes_a_verdict
                res = LaplacianPolisher(
                    prune=prune, volume_surface_tolerance=0.01 if prune else None, match_volume_surface=False, keep_lengths=False
                ).polish(shape, t, np.random.default_rng(0))
                ok = qc.check(res.shape, t, np.random.default_rng(0)).accepted
                verdicts[prune].append((ok, res.reached if ok else None))
                evals[prune] += res.iterations
    differ = sum(a != b for a, b in zip(verdicts[True], verdicts[False]))
    assert differ <= 1  # the verdict and, for accepted clones, whether the roundness was reached
    n_ok = sum(ok for ok, _ in verdicts[True])
    assert 0 < n_ok < len(verdicts[True])
    assert evals[True] < evals[False]


def test_pruning_tolerance_comes_from_the_bound_quality_control():
    from grains.polish.laplacian import LaplacianPolisher
    from grains.quality.checks import DiameterCheck, VolumeSurfaceCheck

    default = LaplacianPolisher()  # pruning is off by default: bound or not, no tolerance
    default.bind_quality_controls([VolumeSurfaceCheck(tolerance=0.015)])
    assert default.va_tolerance is None
    pol = LaplacianPolisher(prune=True)
    assert pol.va_tolerance is None
    pol.bind_quality_controls([DiameterCheck(tolerance=0.02), VolumeSurfaceCheck(tolerance=0.015)])
    assert pol.va_tolerance == 0.015
    pol.bind_quality_controls([VolumeSurfaceCheck(tolerance=0.015, mode="conditional")])
    assert pol.va_tolerance is None  # a conditional reference is not the target V/A: no pruning
    assert LaplacianPolisher(prune=True, volume_surface_tolerance=0.03).va_tolerance == 0.03
    off = LaplacianPolisher(prune=False, volume_surface_tolerance=0.03)  # off wins over both sources
    off.bind_quality_controls([VolumeSurfaceCheck(tolerance=0.015)])
    assert off.va_tolerance is None


def test_polished_clone_keeps_the_embryos_principal_lengths(rough_clone):
    # diffusion pulls the extremes in; with keep_lengths (default) the polished clone is stretched
    # back along its principal axes, so its principal lengths equal the embryo's targets
    from grains.descriptors.principal import principal_lengths
    from grains.embryo.spherical import match_principal_lengths

    targets = np.array([20.0, 14.0, 10.0])
    np.testing.assert_allclose(principal_lengths(rough_clone), targets, rtol=1e-6)
    faces = rough_clone.mesh.faces
    v1 = match_principal_lengths(diffuse(rough_clone.mesh.vertices, faces, 1.0), faces, targets)
    target = measured_roundness(rough_clone.with_vertices(v1))  # reachable with the lengths kept
    kept = LaplacianPolisher(tolerance=0.02).polish(rough_clone, {"roundness": target}, np.random.default_rng(0))
    assert kept.reached, kept.message
    np.testing.assert_allclose(principal_lengths(kept.shape), targets, rtol=1e-5)
    free = LaplacianPolisher(tolerance=0.02, keep_lengths=False).polish(
        rough_clone, {"roundness": target}, np.random.default_rng(0)
    )
    shrink = 1.0 - principal_lengths(free.shape) / targets
    assert shrink[0] > 0.01  # measured: a and b shrink by several % at this roundness without it


def test_stretch_batch_sets_the_extents_along_fixed_axes(rough_clone):
    from grains.polish.laplacian import LaplacianPolisher as LP
    from grains.polish.smoothing import stretch_batch, volume_surface_after_diffusion

    faces = rough_clone.mesh.faces
    v = np.asarray(rough_clone.mesh.vertices)
    axes, lengths = LP()._length_frame(v, faces)
    smooth = np.stack([diffuse(v, faces, t) for t in (0.5, 2.0)])
    out = stretch_batch(smooth, axes, lengths)
    local = (out - out.mean(axis=1, keepdims=True)) @ axes.T
    np.testing.assert_allclose(np.sort(np.ptp(local, axis=1), axis=1)[:, ::-1], np.broadcast_to(lengths, (2, 3)), rtol=1e-12)
    # the pruning grid's V/A with the stretch agrees with the exact length matching to < 0.5 %
    # (the axes are held at the raw clone's; smoothing turns them by little)
    from grains.embryo.spherical import match_principal_lengths

    va = volume_surface_after_diffusion(v[None], faces, [0.5, 2.0], axes=axes, lengths=lengths)
    for i, t in enumerate((0.5, 2.0)):
        m = trimesh.Trimesh(match_principal_lengths(diffuse(v, faces, t), faces, lengths), faces, process=False)
        assert va[i, 0] == pytest.approx(m.volume / m.area, rel=5e-3)


@pytest.mark.slow
def test_pruning_with_kept_lengths_rarely_changes_a_verdict():
    # same clones as test_volume_surface_pruning_rarely_changes_an_outcome, lengths kept (the default):
    # pruning brackets from other times, and the stretch back to the raw lengths makes V/A more
    # sensitive to the final time within the roundness tolerance; measured: 2 of 10 verdicts
    # differ, both at the tolerance's edge (the unpruned polisher accepts V/A x 1.02, roundness
    # + 0.04; the pruned one accepts V/A x 1.05 at 0.98 % where the unpruned ends at 1.4 %; with
    # the level-set kernel before the compiled band only the first), evaluations still fewer
    emb = SphericalMeshEmbryo(candidates=8).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    qc = VolumeSurfaceCheck(tolerance=0.01).fit(None, None)
    grown = emb.grow({"a": 20.0, "b": 14.0, "c": 10.0}, np.random.default_rng(5))
    raw_va, raw_r = volume_surface_ratio(grown), measured_roundness(grown)
    differ, evals = 0, {True: 0, False: 0}
    # targets around where smoothing takes V/A (measured on this clone: roundness + 0.043 at V/A + 12.5 %,
    # + 0.087 at + 21 %, + 0.166 at + 29.5 %), so some pairs can be met together and some cannot
    for va_factor in (0.97, 1.0, 1.19, 1.25, 1.3):
        for dr in (0.08, 0.12):
            t = {"a": 20.0, "b": 14.0, "c": 10.0, "roundness": raw_r + dr, "volume_surface_ratio": raw_va * va_factor}
            ok = {}
            for prune in (True, False):
                shape = grown.with_vertices(grown.mesh.vertices).with_alternatives(grown.alternatives)
                res = LaplacianPolisher(
                    prune=prune, volume_surface_tolerance=0.01 if prune else None, match_volume_surface=False
                ).polish(shape, t, np.random.default_rng(0))
                ok[prune] = qc.check(res.shape, t, np.random.default_rng(0)).accepted
                evals[prune] += res.iterations
            differ += ok[True] != ok[False]
    assert differ <= 2
    assert evals[True] < evals[False]


def test_a_target_below_the_raw_roundness_is_met_by_a_sharper_sibling():
    """Smoothing only rounds: a target below the raw clone's roundness cannot be polished to. With
    siblings, the polisher measures them (nearest the V/A and diameter targets first) and polishes
    the first one not rounder than the target; without sharper_siblings it reports the gap."""
    emb = SphericalMeshEmbryo(candidates=16).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    targets = {"a": 20.0, "b": 14.0, "c": 10.0}
    grown = emb.grow(targets, np.random.default_rng(5))
    raw = np.array([measured_roundness(grown.with_vertices(v)) for v in grown.alternatives])
    assert raw[0] - raw.min() > 0.015  # measured: the primary 0.555, the sharpest sibling 0.534
    t = dict(targets, roundness=float(raw.min()) + 0.003)  # below the primary's, above the sharpest sibling's

    def polish(**kw):
        shape = grown.with_vertices(grown.mesh.vertices).with_alternatives(grown.alternatives)
        return LaplacianPolisher(tolerance=0.005, **kw).polish(shape, t, np.random.default_rng(0))

    kept = polish(sharper_siblings=0)
    assert not kept.reached and "below the raw clone" in kept.message
    switched = polish(sharper_siblings=16)
    assert switched.reached and abs(switched.measured["roundness"] - t["roundness"]) <= 0.005
    assert measured_roundness(switched.shape) == pytest.approx(switched.measured["roundness"], abs=1e-9)


def test_a_target_below_every_sibling_keeps_the_sharpest_one_measured():
    """When every sibling tried is rounder than the target too, the polisher keeps the sharpest of
    them (nearer the target than the raw clone), reported unreached; a raw clone already within
    the tolerance above its target is searched too with ``sharpen_above`` 0."""
    emb = SphericalMeshEmbryo(candidates=16).fit(ellipsoid_parents(40, noise=0.08, seed=11))
    targets = {"a": 20.0, "b": 14.0, "c": 10.0}
    grown = emb.grow(targets, np.random.default_rng(5))
    raw = np.array([measured_roundness(grown.with_vertices(v)) for v in grown.alternatives])

    def polish(t, **kw):
        shape = grown.with_vertices(grown.mesh.vertices).with_alternatives(grown.alternatives)
        return LaplacianPolisher(**kw).polish(shape, dict(targets, roundness=t), np.random.default_rng(0))

    below_all = polish(float(raw.min()) - 0.03, tolerance=0.005, sharper_siblings=16)
    assert not below_all.reached and "below the raw clone" in below_all.message
    assert below_all.measured["roundness"] == pytest.approx(raw.min(), abs=1e-9)  # the sharpest of the 16
    assert measured_roundness(below_all.shape) == pytest.approx(raw.min(), abs=1e-9)
    # within the tolerance above the target: kept as it is by default, searched with sharpen_above=0
    t = float(raw[0]) - 0.01
    assert polish(t, tolerance=0.02).measured["roundness"] == pytest.approx(raw[0], abs=1e-9)
    searched = polish(t, tolerance=0.02, sharpen_above=0.0)
    assert searched.reached and searched.measured["roundness"] <= t + 0.02
    assert searched.measured["roundness"] != pytest.approx(raw[0], abs=1e-6)


def test_split_detail_is_the_projection_off_the_lowest_laplacian_modes(rough_clone):
    from grains.polish.smoothing import laplacian_eigenbasis, split_detail

    v, faces = np.asarray(rough_clone.mesh.vertices), rough_clone.mesh.faces
    base, detail = split_detail(v, faces, 9)
    np.testing.assert_allclose(base + detail, v, atol=1e-12)
    w, U = laplacian_eigenbasis(len(v), faces)
    np.testing.assert_allclose(U[:, :9].T @ detail, 0.0, atol=1e-10)  # no part in the kept modes
    np.testing.assert_allclose(U[:, 9:].T @ base, 0.0, atol=1e-10)  # and the base none beyond
    # the lowest modes of the lat-long mesh's graph Laplacian are not the coordinate functions:
    # even an exact ellipsoid keeps a detail part (measured 14 % of its norm), so the gain also
    # reshapes it at large scale; the polisher's length matching afterwards restores a, b, c
    sm = sphere_mesh(28, 18)
    ell = sm.directions * np.array([20.0, 14.0, 10.0])
    b_ell, d_ell = split_detail(ell, sm.faces, 9)
    assert 0.1 < np.linalg.norm(d_ell) / np.linalg.norm(ell) < 0.2


@pytest.mark.parametrize("factor", [0.99, 1.0, 1.01])
def test_detail_gain_meets_the_target_volume_surface_ratio(rough_clone, factor):
    """match_volume_surface: each smoothed surface's detail (modes beyond the ellipsoid's) is
    scaled so its V/A is the target: the polished clone meets V/A to 2e-4 and its roundness
    target, keeps the embryo's lengths, and a larger gain (rougher) is needed for a lower V/A."""
    from grains.descriptors.principal import principal_lengths
    from grains.embryo.spherical import match_principal_lengths

    faces = rough_clone.mesh.faces
    v1 = match_principal_lengths(diffuse(rough_clone.mesh.vertices, faces, 0.5), faces, np.array([20.0, 14.0, 10.0]))
    s1 = rough_clone.with_vertices(v1)  # as the polisher makes it at t = 0.5 (gain 1)
    t = {"roundness": measured_roundness(s1), "volume_surface_ratio": factor * volume_surface_ratio(s1)}
    res = LaplacianPolisher(tolerance=0.02).polish(rough_clone, t, np.random.default_rng(0))
    assert res.reached, res.message
    assert volume_surface_ratio(res.shape) == pytest.approx(t["volume_surface_ratio"], rel=2e-4)
    assert abs(measured_roundness(res.shape) - t["roundness"]) <= 0.02
    np.testing.assert_allclose(principal_lengths(res.shape), [20.0, 14.0, 10.0], rtol=1e-5)
    g = res.measured["detail_gain"]
    assert 1 / 3 <= g <= 3
    # (measured: gains 1.15 / 1.0 / 0.59; this clone's detail at t = 0.5 moves V/A by ~2-7 % per unit of gain)
    assert (g > 1.1) if factor < 1 else (g < 0.9) if factor > 1 else (0.9 < g < 1.1)
    off = LaplacianPolisher(tolerance=0.02, match_volume_surface=False).polish(rough_clone, t, np.random.default_rng(0))
    assert "detail_gain" not in off.measured


def test_detail_gain_at_its_bound_leaves_the_verdict_to_the_check(rough_clone):
    # a V/A no gain in [1/3, 3] reaches (a sphere's V/A for this volume is the largest possible):
    # the nearest end is kept, the V/A misses and the quality control rejects the clone
    r = float(np.cbrt(3 * rough_clone.volume / (4 * np.pi)))
    t = {"roundness": measured_roundness(rough_clone) + 0.05, "volume_surface_ratio": 1.2 * r / 3}
    res = LaplacianPolisher(max_detail_gain=3.0).polish(rough_clone, t, np.random.default_rng(0))
    assert res.measured["detail_gain"] == pytest.approx(1 / 3)
    assert volume_surface_ratio(res.shape) < 0.99 * t["volume_surface_ratio"]
    verdict = VolumeSurfaceCheck(tolerance=0.01).fit(None, None).check(res.shape, t, np.random.default_rng(0))
    assert not verdict.accepted
    # and without a V/A target the polisher smooths to the roundness alone, with no gain
    plain = LaplacianPolisher().polish(rough_clone, {"roundness": t["roundness"]}, np.random.default_rng(0))
    assert "detail_gain" not in plain.measured


def test_inward_facing_triangles_count_folds():
    from grains.polish.smoothing import inward_facing_counts

    sm = sphere_mesh(28, 18)
    ell = sm.directions * np.array([20.0, 14.0, 10.0])
    folded = ell.copy()
    folded[100] = -0.5 * folded[100]  # one node pushed through to the other side of the centre
    counts = inward_facing_counts(np.stack([ell, folded]), sm.faces)
    assert counts[0] == 0  # an ellipsoid is star-shaped about its centre
    assert 1 <= counts[1] <= 6  # the triangles around the moved node now face the centre
    assert counts[1] == np.any(np.asarray(sm.faces) == 100, axis=1).sum()  # all of them (6), and no other


def test_detail_gain_does_not_fold_the_surface(rough_clone):
    """A V/A target far below the clone's needs the largest gain: applied along each vertex's ray
    (not to the vertex positions, which folded the surface: 186 triangles facing the centre here
    at gain 3) the clone stays star-shaped (every ray from its centroid crosses the surface once: no fold) and misses V/A, which
    the quality control then rejects; a tight min_radius_fraction stops the gain earlier."""
    from grains.descriptors.rays import count_crossings, fibonacci_directions
    from grains.polish.smoothing import inward_facing_counts

    t = {"roundness": measured_roundness(rough_clone) + 0.03, "volume_surface_ratio": 0.8 * volume_surface_ratio(rough_clone)}
    # (without the smoothing cap, which here would stop at t = 0.105, where a gain of 2.99 still
    # meets V/A: the gain at its bound is what is tested)
    res = LaplacianPolisher(cap_time_at_volume_surface=False).polish(rough_clone, t, np.random.default_rng(0))
    v, f = np.array(res.shape.mesh.vertices), np.array(res.shape.mesh.faces)  # open3d takes writeable arrays
    assert inward_facing_counts(v[None], f)[0] == 0
    assert np.all(count_crossings(res.shape.mesh, res.shape.centroid, fibonacci_directions(4000)) == 1)
    assert res.measured["detail_gain"] == pytest.approx(3.0)
    assert volume_surface_ratio(res.shape) > 1.01 * t["volume_surface_ratio"]
    tight = LaplacianPolisher(min_radius_fraction=0.95, cap_time_at_volume_surface=False).polish(
        rough_clone, t, np.random.default_rng(0)
    )
    assert 1.0 <= tight.measured["detail_gain"] < 3.0
    assert volume_surface_ratio(tight.shape) > volume_surface_ratio(res.shape)  # less detail, less area


def test_a_radial_gain_turns_no_triangle_towards_the_centre(rough_clone):
    # why the gain needs no fold check: along fixed rays from the vertex mean a triangle's triple
    # product only scales by r1 r2 r3 > 0, and the finish is affine about the vertex mean
    from grains.polish.smoothing import detail_gain_for_volume_surface, inward_facing_counts, split_detail

    faces = np.asarray(rough_clone.mesh.faces)
    v = np.asarray(diffuse(rough_clone.mesh.vertices, faces, 0.3))
    base, _ = split_detail(v, faces, 9)
    before = inward_facing_counts(v[None], faces)[0]
    stretch = np.diag([1.3, 1.0, 0.8])
    for target in (0.9, 0.97, 1.05):
        va = volume_surface_ratio(rough_clone.with_vertices(v))
        g, x, _ = detail_gain_for_volume_surface(
            v, base, faces, target * va, lambda b, approximate=False: (b - b.mean(axis=-2, keepdims=True)) @ stretch
        )
        assert inward_facing_counts(x[None], faces)[0] == before


def test_smoothing_stops_where_the_volume_surface_ratio_can_no_longer_be_met(rough_clone):
    """A roundness target that needs more smoothing than any admissible detail gain can give back
    the V/A for: with cap_time_at_volume_surface (default) the polisher smooths only as far as the
    V/A target can still be met (bisection on the gain solve) and reports the roundness unreached,
    so the clone passes the V/A check; without it, it smooths to the roundness and misses V/A."""
    va = volume_surface_ratio(rough_clone)
    t = {"roundness": 0.99, "volume_surface_ratio": va}
    capped = LaplacianPolisher().polish(rough_clone, t, np.random.default_rng(0))
    assert not capped.reached and "cannot be met" in capped.message
    assert volume_surface_ratio(capped.shape) == pytest.approx(va, rel=5e-3)
    qc = VolumeSurfaceCheck(tolerance=0.01).fit(None, None)
    assert qc.check(capped.shape, t, np.random.default_rng(0)).accepted
    # the clone kept is the nearest in roundness among those smoothed no further than the cap (amplified
    # detail restoring V/A at the cap can read sharper than the raw clone)
    t_cap = capped.measured["volume_surface_time_cap"]
    assert 0.0 < t_cap < 8.0 and capped.measured["diffusion_time"] <= t_cap
    # just beyond the cap no gain restores V/A: the surface made there at the largest admissible gain
    from grains.polish.laplacian import _PolishRun

    run = _PolishRun(LaplacianPolisher(cap_time_at_volume_surface=False), rough_clone, t)
    assert volume_surface_ratio(run.make(1.05 * t_cap)) > va * 1.005
    assert volume_surface_ratio(run.make(0.95 * t_cap)) == pytest.approx(va, rel=5e-3)
    free = LaplacianPolisher(cap_time_at_volume_surface=False).polish(rough_clone, t, np.random.default_rng(0))
    assert not qc.check(free.shape, t, np.random.default_rng(0)).accepted
    assert measured_roundness(free.shape) > capped.measured["roundness"]


def test_detail_gain_refines_a_crossing_the_batch_finish_missed(rough_clone):
    """The batch of gains is finished with the axes held (an approximation); where that batch sees
    no crossing of the target but the exact finish does between the nearest end and g = 1, the
    solver still refines it (measured on a default YAML run: a clone left 2 % off V/A at gain
    2.73 before, met exactly at 2.56 after)."""
    from grains.polish.smoothing import batch_volume_area, detail_gain_for_volume_surface, split_detail

    faces = np.asarray(rough_clone.mesh.faces)
    v = np.asarray(diffuse(rough_clone.mesh.vertices, faces, 0.3))
    base, _ = split_detail(v, faces, 9)

    g = 1.5
    # the surface at gain g, as the solver builds it (radius rb + g (r - rb) along each ray)
    centre = v.mean(axis=0)
    ray = v - centre
    r = np.linalg.norm(ray, axis=1)
    u = ray / r[:, None]
    rb = ((base - centre) * u).sum(axis=1)

    def surface(gain):
        return centre + (rb + gain * (r - rb))[:, None] * u

    def va(x):
        vo, ar = batch_volume_area(np.asarray(x)[None], faces)
        return float(vo[0] / ar[0])

    target = va(surface(g))
    assert va(surface(1.0)) > target > va(surface(3.0))
    s = 1.01 * va(surface(1.0)) / va(surface(3.0))  # the batch reads every gain's V/A too high
    finish = lambda b, approximate=False: centre + (b - centre) * (s if approximate else 1.0)  # noqa: E731
    gain, x, got = detail_gain_for_volume_surface(v, base, faces, target, finish, min_radius_fraction=0.0)
    assert got == pytest.approx(target, rel=2e-4)
    assert gain == pytest.approx(g, rel=0.02)


@pytest.fixture(scope="module")
def l_prism():
    """Three unit cubes in an L: volume 3, hull 3.5 (the 2 x 2 square less half a unit), so
    convexity 6/7 exactly."""
    from shapeclone.shape import Shape

    long_bar = trimesh.creation.box([2.0, 1.0, 1.0])
    long_bar.apply_translation([1.0, 0.5, 0.5])
    foot = trimesh.creation.box([1.0, 1.0, 1.0])
    foot.apply_translation([0.5, 1.5, 0.5])
    return Shape(mesh=trimesh.boolean.union([long_bar, foot], engine="manifold"))


@pytest.mark.parametrize(
    "relative,tolerance,target,accepted",
    [
        (True, 0.001, 6 / 7 * 1.0009, True),
        (True, 0.001, 6 / 7 * 1.0011, False),
        (False, 0.002, 6 / 7 - 0.0019, True),
        (False, 0.002, 6 / 7 + 0.0021, False),
    ],
)
def test_descriptor_check_compares_a_measured_descriptor_with_its_target(l_prism, relative, tolerance, target, accepted):
    from grains.quality.checks import DescriptorCheck

    sampler = GaussianCopulaSampler(columns=["c", "convexity"]).fit(
        DNA({"c": np.linspace(1.0, 2.0, 50), "convexity": np.linspace(0.8, 0.95, 50)})
    )
    qc = DescriptorCheck(descriptor="convexity", tolerance=tolerance, relative=relative).fit(None, sampler)
    v = qc.check(l_prism, {"convexity": target}, np.random.default_rng(0))
    assert v.measured["convexity"] == pytest.approx(6 / 7, abs=1e-12)
    assert v.accepted is accepted
    expected = abs(6 / 7 - target) / (target if relative else 1.0)
    assert v.measured["error"] == pytest.approx(expected, rel=1e-9)


def test_descriptor_check_says_what_is_missing():
    from grains.quality.checks import DescriptorCheck

    sampler = GaussianCopulaSampler(columns=["c", "roundness"]).fit(
        DNA({"c": np.linspace(1.0, 2.0, 50), "roundness": np.linspace(0.3, 0.7, 50)})
    )
    with pytest.raises(InputError, match="does not draw it.*add 'convexity' to the sampler's columns"):
        DescriptorCheck(descriptor="convexity", tolerance=0.01).fit(None, sampler)
    with pytest.raises(InputError, match="has no column 'sphericity'"):
        DescriptorCheck(descriptor="convexity", column="sphericity", tolerance=0.01).fit(None, sampler)
    with pytest.raises(InputError, match="say which one"):
        DescriptorCheck(descriptor="principal_lengths", tolerance=0.01).fit(None, sampler)
    # roundness also writes inscribed_radius: the column named like the descriptor is the default
    assert DescriptorCheck(descriptor="roundness", tolerance=0.01).fit(None, sampler).column_ == "roundness"


@pytest.mark.parametrize(
    "func, lo, hi, xtol, calls",
    [
        (lambda x: x**3 - 2.0 * x - 5.0, 2.0, 3.0, 1e-12, 30),  # Newton's cubic
        (lambda x: np.cos(x) - x, 0.0, 1.0, 1e-12, 12),
        (lambda x: np.exp(-x) - 0.2, 0.0, 10.0, 1e-12, 20),  # falling
        (lambda x: np.tanh(20.0 * (x - 0.3)), -1.0, 1.0, 1e-12, 30),  # steep: plain regula falsi stalls here, Illinois does not
        (lambda x: (x - 0.7) ** 5, 0.0, 1.0, 1e-3, 200),  # flat at its root: slow, the budget bounds it
    ],
)
def test_illinois_finds_the_root_brentq_finds(func, lo, hi, xtol, calls):
    from scipy.optimize import brentq

    from grains.polish.roots import illinois_root

    ref = brentq(func, lo, hi, xtol=1e-14, maxiter=1000)
    made = []
    root = illinois_root(lambda x: made.append(x) or func(x), lo, hi, xtol=1e-12, max_evaluations=200)
    assert root == pytest.approx(ref, abs=xtol)
    assert len(made) <= calls


def test_illinois_halves_the_stale_end_and_keeps_the_bracket():
    """The rule: the secant crossing of the level; a repeated side halves the other end's distance to the level."""
    from grains.polish.roots import Illinois

    search = Illinois(0.0, -1.0, 1.0, 3.0, level=0.0)  # y = 4x - 1 + ..., secant at 0.25
    assert search.next_x() == pytest.approx(0.25)
    search.update(0.25, -0.5)  # lo replaced
    search.update(0.4, -0.1)  # lo again: hi's distance halved
    assert (search.lo, search.y_lo, search.hi, search.y_hi) == (0.4, -0.1, 1.0, 1.5)
    level = Illinois(0.0, 0.5, 2.0, 0.9, level=0.6)  # the same around a level
    x = level.next_x()
    assert x == pytest.approx(0.5) and 0.0 < x < 2.0
    level.update(x, 0.7)
    assert (level.hi, level.y_hi) == (x, 0.7) and level.straddles
    with pytest.raises(ValueError, match="bracket"):
        from grains.polish.roots import illinois_root

        illinois_root(lambda x: x * x + 1.0, -1.0, 1.0)
