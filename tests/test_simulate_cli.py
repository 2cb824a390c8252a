"""`shapeclone simulate CONFIG` end to end: YAML -> mesh parents -> yade_triaxial.run_many ->
compare_mechanics' table, summary and figure (a tiny scene: spheres, 2 packings, 27 grains)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh
import yaml

from shapeclone.cli import main

pytestmark = pytest.mark.slow  # DEM runs on Yade

yade = pytest.mark.skipif(shutil.which("yade") is None, reason="yade is not installed")


@yade
@pytest.mark.yade
def test_simulate_command_writes_mechanics_table_and_figure(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    # four ellipsoids of different sizes: polydisperse volume-equivalent spheres, so 27 of them do
    # not crystallise in the small box
    for k, axes in enumerate([(1.6, 1.0, 0.8), (1.3, 1.0, 0.9), (1.0, 0.9, 0.8), (1.9, 1.2, 1.0)]):
        m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        m.apply_scale(axes)
        m.export(meshes / f"grain{k}.stl")
    out = tmp_path / "run"
    config = {
        "name": "tiny-simulate",
        "seed": 7,
        "output": str(out),
        "steps": ["extract", "simulate"],
        "parents": {"name": "mesh_folder", "path": str(meshes), "length_unit": "mm"},
        "descriptors": ["principal_lengths"],
        "simulate": {
            "packings": 2,
            "workers": 2,
            "populations": ["parents"],
            "simulator": {
                "name": "yade_triaxial",
                "fidelity": "spheres",
                "n_grains": 27,
                "packing_gap": 0.2,
                "max_axial_strain": 0.03,
                "inertial_number": 5e-3,
            },
        },
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["simulate", str(path), "--no-progress"]) == 0

    mech = out / "mechanics"
    summary = json.loads((mech / "mechanics_summary.json").read_text())
    peak = summary["populations"]["parents"]["peak_friction_angle_deg"]
    assert peak["n"] == 2
    assert np.isfinite([peak["mean"], peak["std"], peak["ci_low"], peak["ci_high"]]).all()
    assert peak["ci_low"] <= peak["mean"] <= peak["ci_high"]
    # the servo holds the confining pressure (100 kPa) to pressure_tol = 2 % in both packings
    p = summary["populations"]["parents"]["hydro_pressure_walls_Pa"]
    assert p["mean"] == pytest.approx(100e3, rel=0.02)
    assert (mech / "friction_mobilisation.png").stat().st_size > 1000
    rows = (mech / "mechanics.csv").read_text().splitlines()
    assert rows[0].startswith("population,metric,mean")
    assert any(r.startswith("parents,peak_friction_angle_deg,") for r in rows)
    # each packing is its own Yade run with its own folder
    assert sorted(d.name for d in mech.iterdir() if d.is_dir()) == ["parents_packing0", "parents_packing1"]
    run = json.loads((out / "run.json").read_text())
    assert run["files"]["mechanics"] == str(mech)


def test_mechanics_section_rows_from_summarize_runs():
    # two runs per population: mean 31, sd sqrt(2); Student-t 95 % half-width t(0.975, 1)*sd/sqrt(2) = 12.706
    from grains.report.mechanics import triaxial_report_fields
    from shapeclone.interfaces import SimulationResult
    from shapeclone.mechanics import summarize_runs
    from shapeclone.report.mechanics import is_mechanics_result, mechanics_section

    runs = {
        "parents": [
            SimulationResult(scalars={"peak_friction_angle_deg": 30.0, "sigma1_at_peak_Pa": 4e5}),
            SimulationResult(scalars={"peak_friction_angle_deg": 32.0, "sigma1_at_peak_Pa": 4e5}),
        ],
        "clones": [
            SimulationResult(scalars={"peak_friction_angle_deg": 31.0, "sigma1_at_peak_Pa": 4.2e5}),
            SimulationResult(scalars={"peak_friction_angle_deg": 33.0, "sigma1_at_peak_Pa": 4.4e5}),
        ],
    }
    summary = summarize_runs(runs)
    assert is_mechanics_result(summary) and not is_mechanics_result({"text": "x"})
    sec = mechanics_section({**summary, **triaxial_report_fields(summary, "")})
    rows = sec["tables"]["mechanics_means_ci"]
    assert [r["population"] for r in rows] == ["parents", "clones", "clones − parents"]
    assert rows[0]["peak friction angle [deg]"] == "31 [18.3, 43.7]"
    assert rows[0]["σ1 at peak [kPa]"] == "400 [400, 400]"  # zero spread
    assert rows[1]["σ1 at peak [kPa]"] == "430 [303, 557]"
    # difference 1 deg; Welch: se = sqrt(2/2 + 2/2) = 1.414, dof 2, t = 4.303 -> +-6.09
    assert rows[2]["peak friction angle [deg]"].startswith("1 [-5.08, 7.08] (+3.2 %)")
    assert "+1.00° (95 % CI [-5.08, +7.08]°)" in sec["text"] and "equivalent" not in sec["text"]  # no margin given
    with_margin = summarize_runs(runs, margins={"peak_friction_angle_deg": 1.0})
    text = mechanics_section({**with_margin, **triaxial_report_fields(with_margin, "")})["text"]
    both = summarize_runs(runs, margins={"peak_friction_angle_deg": 1.0, "sigma1_at_peak_Pa": 2e4})
    assert "σ1 at peak clones − parents: +30 kPa" in triaxial_report_fields(both, "")["text"]  # σ kept lower case
    # TOST at ±1°: t(0.95, 2) = 2.920 -> 90 % CI 1 ± 4.13; p = max(P(T > 2/1.414), P(T < 0)) = 0.5
    assert "not shown equivalent within ±1° (90 % CI [-3.13, +5.13]°, TOST p = 0.5 reaches beyond" in text
    assert "σ1 at peak +7.5 %" in sec["text"]


def test_equivalence_test_is_two_one_sided_welch_tests():
    from scipy import stats

    from shapeclone.mechanics import equivalence_test

    a = np.array([30.0, 30.2, 29.8, 30.1, 29.9])
    b = a + 0.1
    eq = equivalence_test(a, b, margin=1.0)
    # se = sqrt(2 * 0.025 / 5) = 0.1, dof 8, t(0.95, 8) = 1.8595
    assert eq["ci_low"] == pytest.approx(0.1 - 0.18595, abs=1e-4) and eq["ci_high"] == pytest.approx(0.1 + 0.18595, abs=1e-4)
    p_low = stats.ttest_ind(b + 1.0, a, equal_var=False, alternative="greater").pvalue
    p_high = stats.ttest_ind(b - 1.0, a, equal_var=False, alternative="less").pvalue
    assert eq["p"] == pytest.approx(max(p_low, p_high), rel=1e-9) and eq["equivalent"]
    wide = equivalence_test(a, a + np.array([2.0, -2.0, 1.5, -1.5, 0.4]), margin=1.0)  # mean +0.08 but noisy
    assert not wide["equivalent"] and wide["ci_low"] < -1.0
    assert not equivalence_test([1.0], [1.0, 2.0], 1.0)["equivalent"]  # undecided with one run


def test_paired_equivalence_test_is_two_one_sided_paired_t_tests():
    from scipy import stats

    from shapeclone.mechanics import paired_equivalence_test

    a = np.array([30.0, 27.0, 33.0, 31.0])  # packings scatter by seed ...
    b = a + np.array([0.3, 0.1, 0.2, 0.2])  # ... and the rung moves each by ~0.2: the pairing removes the scatter
    eq = paired_equivalence_test(a, b, margin=1.0)
    d = b - a  # mean 0.2, sd 0.0816, se 0.0408, t(0.95, 3) = 2.3534
    assert eq["difference"] == pytest.approx(0.2) and eq["ci_high"] - 0.2 == pytest.approx(
        2.3534 * np.std(d, ddof=1) / 2, rel=1e-4
    )
    p_low = stats.ttest_1samp(d, -1.0, alternative="greater").pvalue
    p_high = stats.ttest_1samp(d, 1.0, alternative="less").pvalue
    assert eq["p"] == pytest.approx(max(p_low, p_high), rel=1e-9) and eq["equivalent"]
    assert not paired_equivalence_test(a, a + np.array([3.0, -2.0, 2.5, -3.1]), 1.0)["equivalent"]
    one = paired_equivalence_test([30.0], [30.1], 1.0)
    assert one["difference"] == pytest.approx(0.1) and not one["equivalent"]  # one pair decides nothing
