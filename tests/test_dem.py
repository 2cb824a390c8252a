"""Tests of grains/dem: clump generator, packing, mechanics and real (small) Yade runs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grains.dem import health, mechanics
from grains.dem.clumps import clump_from_levelset, fit_clump, union_mass_properties
from grains.dem.packing import check_no_overlap, jittered_lattice, random_sequential_packing
from grains.dem.triaxial import YadeTriaxial, check_levelset
from grains.dem.yade_run import check_log, run_yade_scene, yade_levelset_properties
from shapeclone.errors import ShapeError, SimulationError
from shapeclone.population import Population
from shapeclone.shape import Shape

pytestmark = pytest.mark.slow  # DEM runs on Yade

yade = pytest.mark.skipif(shutil.which("yade") is None, reason="yade is not installed")


def ellipsoid(axes=(2.0, 1.0, 1.0), res=30) -> Shape:
    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    m.apply_scale(axes)
    return Shape(mesh=m, levelset_resolution=res)


# ---------------------------------------------------------------- clumps (no Yade)
def test_clump_of_sphere_is_one_sphere():
    s = Shape(mesh=trimesh.creation.icosphere(subdivisions=3, radius=1.0), levelset_resolution=25)
    fit = clump_from_levelset(s.levelset, n_spheres=10)
    assert fit.n_spheres == 1
    h = s.levelset.spacing
    assert np.linalg.norm(fit.centers[0]) <= h
    assert abs(fit.radii[0] - 1.0) <= h
    assert fit.coverage > 0.97
    assert fit.surface_error_mean < 0.01


def test_clump_of_ellipsoid_improves_with_spheres():
    e = ellipsoid((2.0, 1.0, 1.0))
    fits = [clump_from_levelset(e.levelset, n_spheres=n) for n in (1, 4, 16)]
    cov = [f.coverage for f in fits]
    err = [f.surface_error_mean for f in fits]
    # one inscribed sphere of radius r fills r^3/(a b c) = r^3/2 of a 2:1:1 spheroid (r is below
    # b = 1 because no grid point sits on the centre); 16 spheres were measured at 0.92
    # coverage, 1.8 % surface error.
    assert 0.85 < fits[0].radii[0] <= 1.0
    assert cov[0] == pytest.approx(fits[0].radii[0] ** 3 / 2.0, abs=0.03)
    assert cov[0] < cov[1] < cov[2] and cov[2] > 0.88
    assert err[0] > err[1] > err[2] and err[2] < 0.03
    assert all(f.excess < 0.01 for f in fits)  # inscribed spheres do not poke out


def test_fitted_clump_of_sphere_is_the_sphere():
    s = Shape(mesh=trimesh.creation.icosphere(subdivisions=4, radius=1.0), levelset_resolution=25)
    fit = fit_clump(s.levelset)
    assert fit.n_spheres == 1
    assert np.linalg.norm(fit.centers[0]) < 1e-9 and fit.radii[0] == pytest.approx(1.0, abs=0.01)
    assert fit.coverage > 0.99 and fit.excess < 0.01
    assert fit.surface_rms < 0.005 and fit.union_surface_rms < 0.005


@pytest.mark.parametrize("axes,res", [((2.0, 1.0, 1.0), 30), ((1.6, 1.0, 0.8), 25)])
def test_fitted_clump_of_ellipsoid_meets_its_targets_with_grain_mass_and_inertia(axes, res):
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    m.apply_scale(axes)
    e = Shape(mesh=m, levelset_resolution=res)
    fit = fit_clump(e.levelset)  # targets: coverage >= 0.95, RMS surface distance <= 0.05 equivalent radii
    assert fit.n_spheres <= 50
    assert fit.coverage >= 0.95 and fit.surface_rms <= 0.05 and fit.union_surface_rms <= 0.05
    assert fit.excess < 0.06  # spheres poke out by at most half a cell
    # no inflation: the union has the grain's volume to the grid's resolution (measured 0.955 and
    # 0.972 of the analytic volume on a grid 3x finer); per unit mass, as the DEM uses it after
    # setting the clump's mass to the grain's, its principal inertia is the ellipsoid's within 4 %
    a, b, c = axes
    volume = 4.0 / 3.0 * np.pi * a * b * c
    mp = union_mass_properties(fit.centers, fit.radii, e.levelset.spacing / 3.0)
    assert mp["volume"] == pytest.approx(volume, rel=0.06)
    assert np.linalg.norm(mp["centroid"]) < 0.02 * a
    per_mass = np.sort(np.linalg.eigvalsh(mp["inertia"])) / mp["volume"]
    assert per_mass == pytest.approx(np.sort([b * b + c * c, a * a + c * c, a * a + b * b]) / 5.0, rel=0.04)
    tighter = fit_clump(e.levelset, target_rms=0.03)
    assert tighter.n_spheres > fit.n_spheres and tighter.surface_rms <= 0.03


def test_fitted_clump_of_box_is_capped_and_corners_stay_uncovered():
    # sharp corners are out of reach of spheres: 50 spheres cover 92 % of a 2:1:1 box (RMS 0.062 r_eq)
    box = Shape(mesh=trimesh.creation.box((2.0, 1.0, 1.0)), levelset_resolution=30)
    fit = fit_clump(box.levelset)
    assert fit.n_spheres == 50
    assert 0.9 < fit.coverage < 0.95 and fit.surface_rms < 0.07 and fit.excess < 0.03
    few = fit_clump(box.levelset, max_spheres=10)
    assert few.coverage < fit.coverage and few.surface_rms > fit.surface_rms
    with pytest.raises(ShapeError, match="max_spheres"):
        fit_clump(box.levelset, max_spheres=0)


# ---------------------------------------------------------------- time step and health (no Yade)
def test_stable_time_step_of_a_sphere_between_two_walls_includes_rotation():
    m, r, kn, ks = 2.0, 0.5, 100.0, 70.0
    inertia = np.full((1, 3), 0.4 * m * r * r)
    n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    dt_t, dt_r = health.body_critical_time_steps(np.array([m]), inertia, np.eye(3)[None], np.array([0, 0]), n, -r * n, kn, ks)
    # two springs kn along z: omega^2 = 2 kn / m; rotation about x: 2 ks r^2 / (0.4 m r^2)
    assert dt_t[0] == pytest.approx(np.sqrt(2.0) / np.sqrt(2 * kn / m))
    assert dt_r[0] == pytest.approx(np.sqrt(2.0) / np.sqrt(2 * ks / (0.4 * m)))
    assert dt_r[0] < dt_t[0]  # for spheres the rotation sets the step (ks/I vs kn/m)


def test_stable_time_step_of_a_rod_sees_the_lever_arm_of_an_end_contact():
    # a rod along its body x axis, turned 90 deg about z (world y), touched at one end along world z
    m, L, kn = 1.0, 2.0, 50.0
    inertia = np.array([[0.01, m * L * L / 12, m * L * L / 12]])
    rot = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    _, dt_r = health.body_critical_time_steps(
        np.array([m]), inertia, rot, np.array([0]), np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, L / 2, 0.0]]), kn, 0.0
    )
    assert dt_r[0] == pytest.approx(np.sqrt(2.0) / np.sqrt(kn * (L / 2) ** 2 / (m * L * L / 12)))
    none_t, none_r = health.body_critical_time_steps(
        np.ones(2), np.ones((2, 3)), np.tile(np.eye(3), (2, 1, 1)), [], np.zeros((0, 3)), np.zeros((0, 3)), kn, 0.0
    )
    assert np.isinf(none_t).all() and np.isinf(none_r).all()


def test_kinetic_energy_counts_rotation_and_check_interval_follows_the_walls():
    e_t, e_r = health.kinetic_energies([2.0], [[1.0, 0.0, 0.0]], [[1.0, 2.0, 3.0]], [[0.0, 1.0, 1.0]])
    assert (e_t, e_r) == (1.0, 2.5)
    # a wall at 1 m/s with dt 1e-6 s moves 1/4 of a 1 mm diameter in 250 steps: a multiple of the servo period
    assert health.check_interval(200, 10, 1.0, 1e-6, 1e-3) == 200
    assert health.check_interval(200, 10, 2.0, 1e-6, 1e-3) == 120
    assert health.check_interval(200, 10, 1e3, 1e-6, 1e-3) == 10
    assert health.check_interval(200, 10, 0.0, 1e-6, 1e-3) == 200


def test_escape_is_blamed_on_the_time_step_or_the_wall_speed_with_values():
    msg = health.escape_cause(4e-6, 1e-6, 0.1, 200, 1e-3, [-1e-4, 5e-3, 5e-3])
    assert "box inverted" in msg and "4 x the stable step" in msg and "timestep_safety" in msg
    msg = health.escape_cause(1e-6, 2e-6, 10.0, 200, 1e-3, [5e-3, 5e-3, 1e-2])
    assert msg.startswith("grains left the box") and "wall speed too large" in msg and "10 m/s" in msg
    assert "a gap between walls" in health.escape_cause(1e-6, 2e-6, 0.01, 200, 1e-3, [5e-3, 5e-3, 1e-2])


# ---------------------------------------------------------------- packing and mechanics
def test_lattice_packing_has_no_overlaps_and_check_catches_one(rng):
    r = rng.uniform(0.5, 1.0, size=100)
    c, lo, hi = jittered_lattice(r, aspect=2.0, gap=0.05, rng=rng)
    check_no_overlap(c, r, lo, hi)
    assert (hi[2] - lo[2]) / (hi[0] - lo[0]) == pytest.approx(2.0, rel=0.35)
    c[1] = c[0] + 0.1
    with pytest.raises(SimulationError, match="overlap") as exc:
        check_no_overlap(c, r, lo - 10, hi + 10)
    assert exc.value.phase == "packing"


def test_random_sequential_packing_is_dense_and_has_no_overlaps(rng):
    # snow-like spread of circumscribed radii (lognormal, 30 %): the lattice of the largest cell
    # holds them at a solid fraction of ~0.04, random sequential addition at the asked 0.3
    r = rng.lognormal(np.log(0.7), 0.3, size=400)
    c, lo, hi = random_sequential_packing(r, aspect=2.0, solid_fraction=0.3, rng=rng)
    check_no_overlap(c, r, lo, hi)
    fraction = float(np.sum(4.0 / 3.0 * np.pi * r**3) / np.prod(hi - lo))
    assert fraction == pytest.approx(0.3, rel=1e-9)  # placed at the first box size
    assert (hi[2] - lo[2]) / (hi[0] - lo[0]) == pytest.approx(2.0)
    c_lat, lo_lat, hi_lat = jittered_lattice(r, aspect=2.0, gap=0.0, rng=rng)
    assert np.sum(4.0 / 3.0 * np.pi * r**3) / np.prod(hi_lat - lo_lat) < 0.1
    with pytest.raises(SimulationError, match="packing_solid_fraction"):
        random_sequential_packing(r, 2.0, 0.6, rng)


def test_thesis_stress_invariants():
    # thesis §5: parents' stress after hydrostatic compression -> p = 4.11, J2 = 1.41
    inv = mechanics.stress_invariants(np.diag([3.39, 3.46, 5.49]))
    assert inv["p"] == pytest.approx(4.113, abs=1e-3)
    # the thesis rounds s to two decimals before J2 = s:s/2 (1.41; exact 1.4226)
    assert inv["J2"] == pytest.approx(1.41, abs=0.015)
    assert mechanics.stress_invariants(np.diag([-0.72, -0.65, 1.37]))["J2"] == pytest.approx(1.41, abs=2e-3)
    # clones: diag(4.78, 3.74, 3.56) -> p = 4.03, J2 = 0.44
    clones = mechanics.stress_invariants(np.diag([4.78, 3.74, 3.56]))
    assert clones["p"] == pytest.approx(4.03, abs=0.005) and clones["J2"] == pytest.approx(0.44, abs=0.01)
    assert mechanics.mobilised_friction_angle(np.array([3.0]), np.array([1.0]))[0] == pytest.approx(30.0)


def test_peak_smoothing_ignores_one_flickering_sample():
    eps = np.linspace(0.0, 0.1, 201)
    phi = 30.0 * np.exp(-(((eps - 0.03) / 0.02) ** 2))
    phi[150] = 80.0  # one sample where a wall lost its contacts, as seen in level-set runs
    p = mechanics.peak(eps, phi, 1e5 * (1 + phi / 30.0), window_strain=0.005)
    assert p["axial_strain_at_peak"] == pytest.approx(0.03, abs=1e-3)
    assert p["peak_friction_angle_deg"] == pytest.approx(30.0, abs=0.5)  # the 5-sample mean shaves 0.2 deg
    assert p["peak_friction_angle_raw_deg"] == 80.0
    assert mechanics.peak(eps, phi, phi)["axial_strain_at_peak"] == pytest.approx(0.075)


def test_critical_state_and_dilatancy_angle_of_analytic_curves():
    eps = np.linspace(0.0, 0.4, 801)
    phi = 30.0 + 10.0 * np.exp(-(((eps - 0.03) / 0.02) ** 2))  # peak 40 deg at 3 %, 30 deg at the end
    ev = np.where(eps < 0.3, -0.5 * eps, -0.15)  # dilating at dε_v/dε_a = -0.5, isochoric from 30 %
    cs = mechanics.critical_state(eps, phi, ev, 0.1)
    assert cs["critical_friction_angle_deg"] == pytest.approx(30.0, abs=1e-6)
    assert cs["critical_window_from_strain"] == pytest.approx(0.3, abs=1e-3) and cs["critical_dilatancy_rate"] == pytest.approx(
        0.0, abs=1e-3
    )
    d = mechanics.dilatancy_angle(eps, ev, 0.03, 0.01)
    # sin ψ = -s / (2 - s) with s = -0.5: ψ = asin(0.2) = 11.54 deg; an isochoric window gives 0
    assert d["dilatancy_rate_at_peak"] == pytest.approx(-0.5) and d["dilatancy_angle_deg"] == pytest.approx(11.537, abs=1e-3)
    assert mechanics.dilatancy_angle(eps, ev, 0.35, 0.01)["dilatancy_angle_deg"] == pytest.approx(0.0, abs=1e-9)
    # contraction at dε_v/dε_a = 1 (one-dimensional compression) is ψ = -asin(1) = -90 deg
    assert mechanics.dilatancy_angle(eps, eps, 0.2, 0.01)["dilatancy_angle_deg"] == pytest.approx(-90.0)


def test_secant_modulus_of_analytic_curves():
    eps = np.linspace(0.0, 0.2, 2001)
    # linear-elastic, perfectly plastic: E50 is the elastic modulus, reached at half the yield strain
    q = 1e3 + np.minimum(50e6 * eps, 2e5)
    e = mechanics.secant_modulus_50(eps, q)
    assert e["e50_Pa"] == pytest.approx(50e6, rel=1e-9) and e["axial_strain_at_e50"] == pytest.approx(0.002)
    # Duncan-Chang hyperbola q = ε / (1/Ei + ε/q_ult): at q50 = q(0.2)/2, E50 = Ei (1 - q50/q_ult)
    Ei, q_ult = 80e6, 5e5
    q = eps / (1.0 / Ei + eps / q_ult)
    q50 = 0.5 * q[-1]
    assert mechanics.secant_modulus_50(eps, q)["e50_Pa"] == pytest.approx(Ei * (1 - q50 / q_ult), rel=1e-3)
    assert np.isnan(mechanics.secant_modulus_50(eps, np.zeros_like(eps))["e50_Pa"])


def test_mohr_coulomb_envelope_recovers_friction_and_cohesion():
    phi, c = np.radians(33.0), 12e3
    s3 = np.array([50e3, 100e3, 200e3, 100e3])
    s1 = s3 * (1 + np.sin(phi)) / (1 - np.sin(phi)) + 2 * c * np.cos(phi) / (1 - np.sin(phi))
    env = mechanics.mohr_coulomb_envelope(s3, s1)
    assert env["friction_angle_deg"] == pytest.approx(33.0, abs=1e-9) and env["cohesion_Pa"] == pytest.approx(c, rel=1e-9)
    assert env["rms_residual_Pa"] == pytest.approx(0.0, abs=1e-6) and env["states"] == 4
    # cohesionless states: both fits give φ; one confining stress gives no cohesion
    s1 = s3 * (1 + np.sin(phi)) / (1 - np.sin(phi))
    assert mechanics.mohr_coulomb_envelope(s3, s1)["cohesion_Pa"] == pytest.approx(0.0, abs=1e-6)
    one = mechanics.mohr_coulomb_envelope(s3[:1], s1[:1])
    assert one["friction_angle_c0_deg"] == pytest.approx(33.0) and np.isnan(one["cohesion_Pa"])


def test_packing_rows_and_margins_of_the_twin_verdict():
    from grains.dem.triaxial import absolute_margins, packing_rows

    scalars = {"peak_friction_angle_deg": 40.0, "sigma1_at_peak_Pa": 4.6e5, "hydro_porosity": 0.37}
    rows = packing_rows([("parents", 7), ("clones", 9)], [(scalars, {}), (dict(scalars, peak_friction_angle_deg=41.0), {})])
    assert rows[0]["population"] == "parents" and rows[0]["seed"] == 7 and rows[0]["sigma1_peak_kpa"] == pytest.approx(460.0)
    assert rows[1]["peak_phi_deg"] == 41.0 and np.isnan(rows[1]["critical_phi_deg"])
    margins = absolute_margins(YadeTriaxial, [scalars, dict(scalars, sigma1_at_peak_Pa=5.4e5)])
    assert margins["sigma1_at_peak_Pa"] == pytest.approx(0.05 * 5.0e5) and margins["peak_friction_angle_deg"] == 1.0
    assert margins["critical_friction_angle_deg"] == margins["dilatancy_angle_deg"] == 1.0


def test_progress_is_relayed_line_by_line(tmp_path, caplog):
    from grains.dem.yade_run import relay_progress

    (tmp_path / "progress.log").write_text("  1.0 s  hydrostatic step 100  p = 5e4 Pa\n  2.0 s  triaxial step 2")
    with caplog.at_level("INFO", logger="grains"):
        done = relay_progress(tmp_path, 0)
        assert done == len("  1.0 s  hydrostatic step 100  p = 5e4 Pa\n")  # the unfinished line waits
        with open(tmp_path / "progress.log", "a") as fh:
            fh.write("00  axial strain 1.00 %\n")
        assert relay_progress(tmp_path, done) == (tmp_path / "progress.log").stat().st_size
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        f"yade {tmp_path.name}: 1.0 s  hydrostatic step 100  p = 5e4 Pa",
        f"yade {tmp_path.name}: 2.0 s  triaxial step 200  axial strain 1.00 %",
    ]
    assert relay_progress(tmp_path / "nowhere", 7) == 7


def test_auto_climbs_until_paired_pilots_show_the_change_inside_the_tolerance():
    from grains.dem.triaxial import rung_change

    spheres = [26.0, 29.5, 27.1]  # three packings' peaks, 1-3 deg apart as at 125 grains
    record: dict = {}
    ok, why = rung_change(spheres, [48.1, 51.0, 49.2], 1.0, record)
    assert not ok and record["change_deg"] == pytest.approx(21.9) and "reaches beyond ±1.0 deg" in why
    ok, why = rung_change([48.1, 51.0, 49.2], [48.4, 51.2, 49.3], 1.0, record)  # each packing moves by 0.1-0.3
    assert ok and record["equivalence"]["ci_high"] < 1.0 and "lies inside ±1.0 deg" in why
    ok, _ = rung_change([48.1, 51.0, 49.2], [49.6, 50.2, 48.9], 1.0, record)  # the same means' change, scattered
    assert not ok and record["change_deg"] < 1.0  # a small mean change is not shown small by noisy pairs
    ok, why = rung_change([48.1], [48.6], 1.0, record)
    assert ok and "on one pilot" in why


def test_log_check_rejects_errors_and_unknown_warnings():
    with pytest.raises(SimulationError, match="ERROR"):
        check_log("ok\n<\x1b[31mERROR\x1b[0m> LevelSet:348 0 voxels inside\n")
    with pytest.raises(SimulationError, match="WARNING"):
        check_log("<WARNING> something odd\n")
    assert check_log("<WARNING> benign thing\n", allowed_warnings=("benign",)) == ["<WARNING> benign thing"]
    # level-set ray-tracing notes of non-convex grains are recorded; the script checks node counts
    assert len(check_log("<WARNING> LevelSet:294 Ray tracing gave 204 boundary nodes instead of 200 asked for\n")) == 1


def test_invalid_levelset_is_rejected_before_yade():
    e = ellipsoid(res=20)
    ls = e.levelset
    flipped = type(ls)(np.abs(ls.values) + 0.1, ls.origin, ls.spacing)
    with pytest.raises(SimulationError, match="no inside point") as exc:
        check_levelset(flipped, 7)
    assert exc.value.phase == "setup"


# ---------------------------------------------------------------- real Yade runs
# small scenes have 3-10 contacts per wall and frictionless spheres collapse in sudden events
# (measured: 125 frictionless spheres, sigma3 13 % off for one sample at 3.6 % strain), so the
# sigma3 guard is looser here than the default 10 %; the servo itself is tested below
FAST = dict(max_axial_strain=0.05, inertial_number=5e-3, record_every=100, sigma3_tolerance=0.25)


@pytest.fixture(scope="module")
def spheres_pop() -> Population:
    # polydisperse spheres (radius 0.7-1.2): monodisperse ones crystallise in a small box
    return Population(
        shapes=[
            Shape(mesh=trimesh.creation.icosphere(subdivisions=2, radius=r), levelset_resolution=20)
            for r in (0.7, 0.85, 1.0, 1.2)
        ]
    )


@yade
@pytest.mark.yade
def test_sphere_packing_reaches_target_pressure_and_friction_matters(spheres_pop, tmp_path):
    fast = dict(FAST, max_axial_strain=0.08, packing_gap=0.2)
    frictional = YadeTriaxial(n_grains=125, fidelity="spheres", friction_deg=30.0, **fast)
    res = frictional.run(spheres_pop, np.random.default_rng(3), str(tmp_path / "mu30"))
    s = res.scalars
    assert s["hydro_pressure_walls_Pa"] == pytest.approx(100e3, rel=0.02)
    # the contact (Love-Weber) stress with the wall contacts equals the wall pressure
    assert s["hydro_p_Pa"] == pytest.approx(100e3, rel=0.03)
    # 125 grains in a 4x4x8 box: the wall layers keep the porosity high (measured 0.47-0.49
    # compacted at 30 deg, 0.46 with the frictionless compaction now the default)
    assert 0.35 < s["hydro_porosity"] < 0.55
    # compaction keeps the box's aspect (measured 2.02); one wall-speed cap for all axes once
    # squeezed a 1000-grain box into a column of aspect 10
    assert s["hydro_height_m"] / s["hydro_width_m"] == pytest.approx(2.0, rel=0.15)
    assert s["inertial_number"] == pytest.approx(5e-3)
    assert res.series["axial_strain"][-1] >= 0.08
    assert set(res.series) >= {"sigma1_Pa", "sigma3_Pa", "volumetric_strain", "friction_angle_deg", "coordination", "porosity"}
    frictionless = YadeTriaxial(n_grains=125, fidelity="spheres", friction_deg=0.0, **fast)
    res0 = frictionless.run(spheres_pop, np.random.default_rng(3), str(tmp_path / "mu0"))
    # measured: frictionless 16.2 deg (noisy, small box), frictional 22.5 deg
    assert res0.scalars["peak_friction_angle_deg"] < 18.0
    assert s["peak_friction_angle_deg"] > res0.scalars["peak_friction_angle_deg"] + 5.0
    assert (tmp_path / "mu30" / "friction_mobilisation.png").stat().st_size > 1000
    # the frictional packing's sigma3 is held (PI lateral servo; measured max 5.6 % at the start
    # of shearing, mean 1.4 %; rerun on 14 Dec 04:30: 8.5 % in the 4th sample, the same with
    # grains/dem as it was before, so a change outside grains/dem moved this chaotic 125-grain
    # scene; proportional-only walls lagged by tens of %), hence the clump level's 10 % guard
    rel = np.abs(res.series["sigma3_Pa"] - 100e3) / 100e3
    assert rel.max() < 0.10 and rel.mean() < 0.03


@yade
@pytest.mark.yade
def test_clump_scene_runs_with_mass_kept(tmp_path):
    pop = Population(shapes=[ellipsoid((1.6, 1.0, 0.8), res=25)])
    sim = YadeTriaxial(n_grains=27, fidelity="clumps", **FAST)
    res = sim.run(pop, np.random.default_rng(1), str(tmp_path))
    s = res.scalars
    # the scene's grains are scaled to metres first, so the grid (and the fit) differ in rounding only
    fit = fit_clump(pop.shapes[0].in_principal_frame().with_levelset(sim.params.clump_resolution).levelset)
    assert abs(s["clump_mean_spheres"] - fit.n_spheres) <= 1 and s["clump_mean_coverage"] == pytest.approx(
        fit.coverage, abs=0.005
    )
    assert s["hydro_pressure_walls_Pa"] == pytest.approx(100e3, rel=0.02)
    # the fitted clump is not inflated: its union has the grain's volume to ~5 %, so the porosity
    # with the union's volume and the one with the grain's differ by exactly that ratio
    assert 0.95 < s["clump_mean_union_volume_ratio"] < 1.05
    assert 1 - s["hydro_porosity"] == pytest.approx(s["clump_mean_union_volume_ratio"] * (1 - s["hydro_porosity_grain_volume"]))
    assert 0.3 < s["hydro_porosity"] < 0.55
    assert 0.0 < res.scalars["peak_friction_angle_deg"] < 60.0


@yade
@pytest.mark.yade
def test_yade_levelset_body_matches_project_volume_and_inertia(tmp_path):
    e = ellipsoid((1.5, 1.0, 0.7), res=40).in_principal_frame()
    e = e.with_levelset(40)
    props = yade_levelset_properties(e.levelset, tmp_path, surface_nodes=100)
    assert props["volume"] == pytest.approx(e.volume, rel=0.01)
    assert np.sort(props["inertia"]) == pytest.approx(np.sort(e.principal_frame.moments), rel=0.01)
    assert props["surface_nodes"] == 100


@yade
@pytest.mark.yade
def test_too_large_time_step_blows_up_with_clear_error(spheres_pop, tmp_path):
    sim = YadeTriaxial(n_grains=27, fidelity="spheres", timestep_safety=4.0, **FAST)
    with pytest.raises(SimulationError) as exc:
        sim.run(spheres_pop, np.random.default_rng(2), str(tmp_path))
    err = exc.value
    assert err.phase in ("loose compaction", "hydrostatic", "packing", "triaxial")
    assert err.step is not None and err.step > 0
    # the message names the time step against the stable step, whichever check caught it
    assert "x the stable step" in str(err) and "timestep_safety" in str(err) or "NaN" in str(err) or "kinetic" in str(err)
    assert err.state_file and (tmp_path / "failed_state.yade.gz").exists()


@yade
@pytest.mark.yade
def test_inside_out_levelset_is_caught_in_yade(tmp_path):
    pop = Population(shapes=[ellipsoid((1.3, 1.0, 0.9), res=20)])
    sim = YadeTriaxial(n_grains=8, fidelity="levelset", levelset_resolution=16, surface_nodes=50, **FAST)
    scene, arrays = sim.build_scene(pop, "levelset", 8, np.random.default_rng(0))
    arrays["ls_values"] = -arrays["ls_values"]  # negative outside: what a sign slip upstream gives
    import json

    (tmp_path / "scene.json").write_text(json.dumps(scene))
    np.savez(tmp_path / "scene.npz", **arrays)
    with pytest.raises(SimulationError) as exc:
        run_yade_scene(tmp_path, timeout_s=120)
    assert exc.value.phase == "setup"
    assert "level" in str(exc.value).lower()


@yade
@pytest.mark.yade
def test_auto_fidelity_climbs_ladder_and_reports_choice(spheres_pop, tmp_path):
    # A 27-grain pilot is chaotic (the same spheres built as 1-sphere clumps, radius 0.6 % smaller,
    # gave 22.9 vs 2.5 deg), so this checks the mechanism, not the physics: with a tolerance no
    # change can exceed, auto must stop after the first comparison and keep the cheaper level.
    # sigma3 of so few grains swings past FAST's 25 % on some machines (27.4 % seen): the guard is not what this tests
    sim = YadeTriaxial(
        n_grains=27,
        fidelity="auto",
        auto_pilots=1,
        auto_pilot_grains=27,
        auto_tolerance_deg=89.0,
        **dict(FAST, sigma3_tolerance=0.5),
    )
    res = sim.run(spheres_pop, np.random.default_rng(5), str(tmp_path))
    assert res.scalars["auto_level_index"] == 0.0
    assert "chose spheres" in res.log
    import json

    ladder = json.loads(open(res.files["auto_ladder"]).read())
    assert [step["fidelity"] for step in ladder["ladder"]] == ["spheres", "clumps"]
    assert ladder["ladder"][1]["change_deg"] == pytest.approx(
        abs(ladder["ladder"][1]["peak_friction_angle_deg"] - ladder["ladder"][0]["peak_friction_angle_deg"])
    )
    assert ladder["chosen"] == "spheres" and "89.0 deg" in ladder["reason"]


@yade
@pytest.mark.yade
def test_compare_mechanics_table_and_figure(spheres_pop, tmp_path):
    from grains.dem.triaxial import compare_mechanics

    elongated = Population(shapes=[ellipsoid((1.8, 1.0, 0.8), res=20)])
    sim = YadeTriaxial(n_grains=27, fidelity="clumps", clump_spheres=4, **FAST)
    out = compare_mechanics({"parents": spheres_pop, "clones": elongated}, sim, packings=2, seed=1, workers=2, out_dir=tmp_path)
    t = out["table"]["parents"]["peak_friction_angle_deg"]
    assert len(t["values"]) == 2 and t["ci_low"] <= t["mean"] <= t["ci_high"]
    d = out["differences"]["clones - parents"]["peak_friction_angle_deg"]
    assert d["difference"] == pytest.approx(np.mean(out["table"]["clones"]["peak_friction_angle_deg"]["values"]) - t["mean"])
    for f in ("mechanics.json", "mechanics.csv", "friction_mobilisation.png"):
        assert (tmp_path / f).stat().st_size > 100
    # one row per packing with the figures the verdict rests on, and TOST on each of the five
    rows = out["packings"]
    assert sorted(r["population"] for r in rows) == ["clones", "clones", "parents", "parents"]
    assert [r["peak_phi_deg"] for r in rows if r["population"] == "parents"] == t["values"]
    assert all(np.isfinite([r["critical_phi_deg"], r["dilatancy_deg"], r["porosity"], r["sigma1_peak_kpa"]]).all() for r in rows)
    eq = out["equivalence"]["clones - parents"]
    assert set(eq) == {
        "peak_friction_angle_deg",
        "critical_friction_angle_deg",
        "dilatancy_angle_deg",
        "hydro_porosity",
        "sigma1_at_peak_Pa",
    }
    s1 = np.mean(out["table"]["parents"]["sigma1_at_peak_Pa"]["values"])
    assert eq["sigma1_at_peak_Pa"]["margin"] == pytest.approx(0.05 * s1) and eq["hydro_porosity"]["margin"] == 0.008

    # the likeness report shows this result as its mechanics section (thesis Tables 8-10, Fig 15)
    from shapeclone.population import DNA
    from shapeclone.report import compare, write_report
    from shapeclone.report.mechanics import format_interval

    dna = {
        name: DNA({"volume": [s.volume for s in pop.shapes] * 3})
        for name, pop in (("parents", spheres_pop), ("clones", elongated))
    }
    comparison = compare(dna["parents"], dna["clones"], n_boot=50, rng=np.random.default_rng(0))
    index = write_report(comparison, tmp_path / "report", formats=("png",), extra_sections={"mechanics": out})
    page = index.read_text()
    assert "Mechanics: triaxial test" in page
    assert format_interval(t["mean"], t["ci_low"], t["ci_high"]) in page  # parents' peak, mean [95 % CI]
    assert f"{d['difference']:+.2f}°" in page  # the headline difference
    assert "clones − parents" in page
    manifest = (tmp_path / "report" / "manifest.json").read_text()
    assert "friction mobilisation" in manifest


@yade
@pytest.mark.yade
def test_envelope_curves_and_stiffness_of_a_twin_run(spheres_pop, tmp_path, caplog):
    """Three confining pressures give each population a Mohr-Coulomb envelope of its peaks that the
    stored rows reproduce; the cohesionless fit's angle is a weighted mean of the peaks' (within the
    σ3 servo's error); every packing has E50 and the mechanical coordination; the Yade runs'
    progress reaches the log while they run."""
    from grains.dem.triaxial import compare_mechanics

    sim = YadeTriaxial(
        n_grains=27,
        fidelity="spheres",
        envelope_pressures_Pa=(50e3, 200e3),
        envelope_packings=1,
        **dict(FAST, max_axial_strain=0.04),
    )
    with caplog.at_level("INFO", logger="grains"):
        out = compare_mechanics(
            {"parents": spheres_pop, "clones": spheres_pop}, sim, packings=1, seed=2, workers=1, out_dir=tmp_path
        )
    assert any("yade parents_50kPa_packing0:" in r.getMessage() and "axial strain" in r.getMessage() for r in caplog.records)
    env = out["envelope"]
    assert env["pressures_Pa"] == [50e3, 100e3, 200e3]
    for name, fit in env["populations"].items():
        rows = [r for r in out["packings"] + out["envelope_packings"] if r["population"] == name]
        again = mechanics.mohr_coulomb_envelope(
            [1e3 * r["confining_pressure_kpa"] for r in rows], [1e3 * r["sigma1_peak_kpa"] for r in rows]
        )
        assert fit["states"] == 3 and again["friction_angle_deg"] == pytest.approx(fit["friction_angle_deg"], rel=1e-9)
        assert again["cohesion_Pa"] == pytest.approx(fit["cohesion_Pa"], rel=1e-6, abs=1e-6)
        peaks = [r["peak_phi_deg"] for r in rows]
        assert min(peaks) - 2.0 <= fit["friction_angle_c0_deg"] <= max(peaks) + 2.0
    d = env["differences"]["clones - parents"]["friction_angle_deg"]
    assert d["ci_low"] <= d["difference"] <= d["ci_high"] or d["ci_low"] == d["ci_high"]
    assert sorted(r["confining_pressure_kpa"] for r in out["envelope_packings"]) == [50, 50, 200, 200]
    for r in out["packings"] + out["envelope_packings"]:
        assert r["e50_mpa"] > 0 and r["mechanical_coordination"] >= r["coordination"] >= 1.0
    for f in ("triaxial_curves.png", "mohr_coulomb.png"):
        assert (tmp_path / f).stat().st_size > 1000
    assert "Mohr-Coulomb envelope of the peaks at 50 / 100 / 200 kPa" in out["text"] and "Thesis (GSC 2.0" in out["text"]


@yade
@pytest.mark.yade
def test_periodic_cell_beside_the_walls(spheres_pop, tmp_path):
    """The same 64 spheres consolidated and sheared in a periodic cell and between walls: the cell
    holds the pressure (its servo), has no wall layers (denser, more contacts), and shears to the
    target strain; a level-set grain is refused in the cell before Yade starts."""
    runs = {
        b: YadeTriaxial(n_grains=64, fidelity="spheres", boundary=b, **FAST).run(
            spheres_pop, np.random.default_rng(3), str(tmp_path / b)
        )
        for b in ("periodic", "walls")
    }
    cell, walls = runs["periodic"].scalars, runs["walls"].scalars
    assert cell["periodic_cell"] == 1.0 and walls["periodic_cell"] == 0.0
    assert cell["hydro_pressure_walls_Pa"] == pytest.approx(100e3, rel=0.02)
    assert cell["hydro_porosity"] < walls["hydro_porosity"] - 0.05  # measured 0.357 against 0.474
    assert cell["hydro_coordination"] > walls["hydro_coordination"] + 1.0  # 5.9 against 2.8
    assert runs["periodic"].series["axial_strain"][-1] >= 0.05 and 20.0 < cell["peak_friction_angle_deg"] < 50.0
    assert cell["sigma3_mean_rel_error"] < 0.15
    with pytest.raises(SimulationError, match="boundary 'periodic' takes spheres and clumps"):
        YadeTriaxial(n_grains=8, fidelity="levelset", boundary="periodic").run(
            spheres_pop, np.random.default_rng(0), str(tmp_path / "ls")
        )


@yade
@pytest.mark.yade
def test_lateral_servo_holds_sigma3_and_drift_fails_loudly(tmp_path):
    # 27 elongated clumps sheared to 5 %: a dilating sample. With the PI lateral servo (default)
    # the recorded sigma3 stayed within 5.7 % of 100 kPa (mean 2.2 %; a 27-grain box has 3-6
    # contacts per wall, so the wall stress is noisy); the old proportional-only servo drifted to
    # +65 % (mean +40 %), which is what sigma3_tolerance must catch.
    pop = Population(shapes=[ellipsoid((1.6, 1.0, 0.8), res=25)])
    tight = dict(FAST, sigma3_tolerance=0.10)
    held = YadeTriaxial(n_grains=27, fidelity="clumps", clump_spheres=6, **tight)
    res = held.run(pop, np.random.default_rng(1), str(tmp_path / "pi"))
    rel = np.abs(res.series["sigma3_Pa"] - 100e3) / 100e3
    assert res.series["axial_strain"][-1] >= 0.05
    assert rel.max() < 0.10 and rel.mean() < 0.04
    assert res.scalars["sigma3_max_rel_error"] == pytest.approx(rel.max(), rel=1e-6)
    lagging = YadeTriaxial(n_grains=27, fidelity="clumps", clump_spheres=6, servo_integral_gain=0.0, **tight)
    with pytest.raises(SimulationError, match="sigma3") as exc:
        lagging.run(pop, np.random.default_rng(1), str(tmp_path / "p"))
    assert exc.value.phase == "triaxial" and exc.value.step > 0
    assert "off the confining pressure" in str(exc.value)


def test_levelset_level_has_its_own_defaults_and_explicit_values_win():
    from grains.dem.triaxial import LEVELSET_DEFAULTS

    sim = YadeTriaxial(n_grains=10)
    ls = sim.level_params("levelset")
    assert {k: getattr(ls, k) for k in LEVELSET_DEFAULTS} == LEVELSET_DEFAULTS
    assert sim.level_params("clumps") is sim.params and sim.params.servo_integral_gain == 0.5
    mine = YadeTriaxial(n_grains=10, servo_integral_gain=0.3, compaction_friction_deg=0.0).level_params("levelset")
    assert mine.servo_integral_gain == 0.3 and mine.compaction_friction_deg == 0.0
    assert mine.servo_integral_rate_limit == LEVELSET_DEFAULTS["servo_integral_rate_limit"]
    # the level-set sigma3 guard looks at the window the peak is taken on; other levels per sample
    assert ls.sigma3_check_window_strain == ls.peak_window_strain and sim.params.sigma3_check_window_strain == 0.0


@yade
@pytest.mark.yade
def test_windowed_sigma3_check_still_catches_a_lagging_servo(tmp_path):
    # The level-set guard tests the trailing mean over 0.5 % strain (transient bursts of a
    # one-node contact average out, docs/dem.md); a servo that really lags (proportional only:
    # sigma3 drifts to +65 % on these 27 clumps) is sustained, so the window must still catch it.
    pop = Population(shapes=[ellipsoid((1.6, 1.0, 0.8), res=25)])
    lagging = YadeTriaxial(
        n_grains=27,
        fidelity="clumps",
        clump_spheres=6,
        servo_integral_gain=0.0,
        **dict(FAST, sigma3_tolerance=0.10, sigma3_check_window_strain=0.005),
    )
    with pytest.raises(SimulationError, match="mean of the last") as exc:
        lagging.run(pop, np.random.default_rng(1), str(tmp_path / "p"))
    assert exc.value.phase == "triaxial" and exc.value.step > 0


@yade
@pytest.mark.yade
def test_levelset_servo_trace_and_hydrostatic_checkpoint(tmp_path):
    # 8 level-set ellipsoids: the opt-in servo trace (per lateral servo call) and the hydrostatic
    # checkpoint that lets a shearing experiment replay one packing (how issue #6 was diagnosed).
    import json

    pop = Population(shapes=[ellipsoid((1.3, 1.0, 0.9), res=20)])
    sim = YadeTriaxial(
        n_grains=8,
        fidelity="levelset",
        levelset_resolution=16,
        surface_nodes=50,
        servo_trace=True,
        **dict(FAST, max_axial_strain=0.02),
    )
    scene, arrays = sim.build_scene(pop, "levelset", 8, np.random.default_rng(0))
    assert scene["sigma3_check_window_strain"] == 0.005 and scene["servo_trace"] is True
    state = tmp_path / "hydro.yade.gz"
    first = tmp_path / "first"
    first.mkdir()
    (first / "scene.json").write_text(json.dumps(dict(scene, hydro_state_save=str(state))))
    np.savez(first / "scene.npz", **arrays)
    res1, series1, _ = run_yade_scene(first, timeout_s=120, allowed_warnings=("did not create",))
    again = tmp_path / "again"
    again.mkdir()
    (again / "scene.json").write_text(json.dumps(dict(scene, hydro_state_load=str(state))))
    np.savez(again / "scene.npz", **arrays)
    res2, series2, _ = run_yade_scene(again, timeout_s=120, allowed_warnings=("did not create",))
    # the replay starts from the saved packing: same hydrostatic state, same first sample (it is
    # measured one step after loading: porosity 0.4581430 vs 0.4581424 here, first sigma3 sample
    # 99369.854 vs 99369.855 Pa on snow grains)
    assert res2["hydro_porosity"] == pytest.approx(res1["hydro_porosity"], rel=1e-4)
    assert res2["hydro_steps"] == res1["hydro_steps"]
    assert series2["sigma3_Pa"][0] == pytest.approx(series1["sigma3_Pa"][0], rel=2e-3)  # 99940 vs 100058 Pa seen on 8 ellipsoids
    with np.load(first / "servo_trace.npz") as z:
        trace, columns = z["trace"], list(z["columns"])
    assert trace.shape[1] == len(columns) == 1 + 4 * 6 + 4
    assert np.all(np.diff(trace[:, 0]) == sim.params.servo_every)
    c = {n: i for i, n in enumerate(columns)}
    # each side wall's target force is sigma3 * its area, and the walls carry ~ that on average
    ratio = np.mean([trace[:, c[f"{w}_force_N"]] / trace[:, c[f"{w}_target_N"]] for w in ("x0", "x1", "y0", "y1")])
    assert 0.8 < ratio < 1.2
    assert (trace[:, c["kinetic_energy_J"]] > 0).all() and (trace[:, c["max_grain_overlap_over_d_mean"]] >= 0).all()
    # the guard's trailing mean can never be further off than the worst single sample
    assert res1["sigma3_max_rel_error_windowed"] <= res1["sigma3_max_rel_error"] + 1e-12
    assert res1["sigma3_check_window_samples"] >= 2


class _FailsInOneFolder(YadeTriaxial):
    """The real simulator, except that the packing run in a folder named ``fail_in`` raises as a failed Yade check does."""

    fail_in = "clones_packing1"

    def run(self, population, rng, workdir=None):
        if workdir is not None and Path(workdir).name == self.fail_in:
            raise SimulationError("Yade triaxial phase failed at step 7: sigma3 is 19 % off", phase="triaxial", step=7)
        return super().run(population, rng, workdir)


@yade
@pytest.mark.yade
def test_one_failed_packing_is_left_out_and_named_not_the_campaign_lost(spheres_pop, tmp_path):
    from grains.dem.triaxial import compare_mechanics

    sim = _FailsInOneFolder(n_grains=27, fidelity="spheres", **FAST)
    out = compare_mechanics({"parents": spheres_pop, "clones": spheres_pop}, sim, packings=3, seed=2, workers=1, out_dir=tmp_path)
    assert [(f["population"], Path(f["workdir"]).name) for f in out["failed_packings"]] == [("clones", "clones_packing1")]
    assert "sigma3 is 19 % off" in out["failed_packings"][0]["error"]
    assert len(out["table"]["parents"]["peak_friction_angle_deg"]["values"]) == 3
    assert len(out["table"]["clones"]["peak_friction_angle_deg"]["values"]) == 2
    assert sorted(r["population"] for r in out["packings"]) == ["clones"] * 2 + ["parents"] * 3
    assert "1 packing failed and is left out: clones seed" in out["text"]
    assert json.loads((tmp_path / "mechanics.json").read_text())["failed_packings"][0]["population"] == "clones"


def test_fewer_than_two_packings_left_is_an_error_naming_the_failures():
    from grains.dem.triaxial import drop_failed

    keys = [("parents", 1), ("clones", 2), ("parents", 3), ("clones", 4)]
    jobs = [(None, None, s, f"/w/{n}_packing{s}") for n, s in keys]
    ok, bad = ({"peak_friction_angle_deg": 30.0}, {}, None), ({}, {}, "servo lost sigma3")
    with pytest.raises(
        SimulationError, match=r"1 of 2 packings of clones ran, too few to compare: /w/clones_packing4: servo lost sigma3"
    ):
        drop_failed(keys, jobs, [ok, ok, ok, bad], ["parents", "clones"])
    kept_keys, kept, failed = drop_failed(
        keys + [("clones", 6)], jobs + [(None, None, 6, "/w/clones_packing6")], [ok, ok, ok, bad, ok], ["parents", "clones"]
    )
    assert kept_keys == [("parents", 1), ("clones", 2), ("parents", 3), ("clones", 6)] and len(kept) == 4
    assert failed == [{"population": "clones", "seed": 4, "workdir": "/w/clones_packing4", "error": "servo lost sigma3"}]
