"""`calibrate:`: the config patch, the accuracy figures, the budget's validation, the pilot and the choice recorded in run.json."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from processes import tiny_chain

from shapeclone import config
from shapeclone.calibrate import accuracy, budget_excess, measured_parents, patch_config
from shapeclone.errors import ConfigError
from shapeclone.pipeline import Pipeline
from shapeclone.population import DNA
from shapeclone.report import compare

BASE = {
    "embryo": {"name": "spherical_mesh", "azimuthal_zones": 28, "polar_zones": 18},
    "polisher": {"name": "laplacian"},
    "descriptors": ["roundness", {"name": "node_radii", "azimuthal_zones": 28}],
    "quality_control": [{"name": "volume_surface", "tolerance": 0.01}],
}


def test_patch_merges_sections_replaces_renamed_stages_and_lists():
    out = patch_config(BASE, {"embryo": {"azimuthal_zones": 40}, "polisher": {"name": "levelset_smoothing", "tolerance": 0.01}})
    assert out["embryo"] == {"name": "spherical_mesh", "azimuthal_zones": 40, "polar_zones": 18}
    assert out["polisher"] == {"name": "levelset_smoothing", "tolerance": 0.01}  # another stage: its own parameters only
    out = patch_config(BASE, {"quality_control": [{"name": "volume_surface", "tolerance": 0.03}]})
    assert out["quality_control"] == [{"name": "volume_surface", "tolerance": 0.03}]
    out = patch_config(BASE, {"descriptors": {"node_radii": {"polar_zones": 26}, "roundness": {}, "convexity": None}})
    assert out["descriptors"] == ["roundness", {"name": "node_radii", "azimuthal_zones": 28, "polar_zones": 26}, "convexity"]
    assert BASE["embryo"]["azimuthal_zones"] == 28  # the base is not changed


def _dna(x: np.ndarray, y: np.ndarray) -> DNA:
    return DNA({"x": x, "y": y})


def test_accuracy_of_a_copy_and_of_a_shifted_sample():
    rng = np.random.default_rng(4)
    x = rng.normal(10.0, 1.0, 400)
    y = 0.5 * x + rng.normal(0.0, 0.5, 400)
    same = accuracy(compare(_dna(x, y), _dna(x, y), n_boot=100, rng=np.random.default_rng(0)))
    assert (
        same["worst_band_ratio"] == 0.0
        and same["ks_min_p"] == pytest.approx(1.0)
        and same["max_corr_change"] == pytest.approx(0.0)
    )
    # x shifted by half its spread: a mean error of 5 %, far beyond the band of two samples of 400 (~1.4 %)
    moved = accuracy(compare(_dna(x, y), _dna(x + 0.5, y), n_boot=100, rng=np.random.default_rng(0)))
    assert moved["worst_figure"] == "x mean" and moved["worst_band_ratio"] > 2.5 and moved["ks_min_p"] < 1e-3
    assert moved["figures"] == 4 and moved["figures_outside"] >= 1


def test_budget_excess_per_descriptor_tolerance():
    x = np.random.default_rng(5).normal(10.0, 1.0, 200)
    x = x - x.mean() + 10.0
    shifted = compare(_dna(x, x), _dna(x + 0.5, x), n_boot=100, rng=np.random.default_rng(0))  # mean +5 %, std +0 %
    assert budget_excess(shifted, {"x": 10.0}) == (pytest.approx(0.5), "x mean")
    assert budget_excess(shifted, {"x": {"mean": 2.5, "std": 50.0}}) == (pytest.approx(2.0), "x mean")
    wider = compare(_dna(x, x), _dna(10.0 + 1.2 * (x - 10.0), x), n_boot=100, rng=np.random.default_rng(0))  # std +20 %
    assert budget_excess(wider, {"x": {"mean": 50.0, "std": 4.0}}) == (pytest.approx(5.0), "x std")
    with pytest.raises(ConfigError, match=r"calibrate.budget.z: .*name one of x, y"):
        budget_excess(shifted, {"z": 1.0})


@pytest.mark.parametrize(
    "section, field",
    [
        ({"budget": -1}, "calibrate.budget"),
        ({"budget": "fast"}, "calibrate.budget"),
        ({"budget": {}}, "calibrate.budget"),
        ({"budget": {"roundness": 0}}, "calibrate.budget"),
        ({"budget": {"roundness": {"mean": 1.0}}}, "calibrate.budget"),
        ({"budget": 1.0, "pilot": 2}, "calibrate.pilot: must be >= 5"),
        ({"budget": 1.0, "bandget": 2}, "calibrate.bandget: unknown key"),
    ],
)
def test_bad_calibrate_section_names_the_field(section, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        config.parse({**tiny_chain(0.01, 5, 20), "calibrate": section})


def test_registered_candidates_fit_the_default_run():
    from grains.runs import DefaultRun

    raw = config.read_yaml(config.default_config_path())
    cands = DefaultRun().calibration()
    assert cands and cands[-1]["name"] in {c["name"] for c in cands}
    costs = [c["ms_per_clone"] for c in cands]
    assert costs == sorted(costs)  # cheapest first
    for c in cands:
        config.validate(patch_config(raw, c["patch"]))


def test_tiny_pilot_on_parents_measured_per_descriptor():
    from types import SimpleNamespace

    from shapeclone.calibrate import CalibrateSection, pilot

    run = config.validate(tiny_chain(0.05, 5, 20))
    parents = run.stages["source"].load()
    cache: dict = {}
    got = measured_parents(parents, run, cache)
    want = parents.on_grid(20, 2).measure(config.validate(tiny_chain(0.05, 5, 20)).stages["descriptors"])
    assert got.dna.names == want.names
    np.testing.assert_array_equal(got.dna.matrix(), want.matrix())  # measured per descriptor = measured at once
    np.testing.assert_array_equal(got.dna["node_radii"], want["node_radii"])
    assert measured_parents(parents, run, cache) is got  # once per way of measuring
    ctx = SimpleNamespace(parents=parents, pipeline=SimpleNamespace(progress=False))
    section = CalibrateSection(budget=1e6, pilot=5, candidates=[{"name": "tiny"}], resamples=50)
    rec = pilot(ctx, run, section, cache)
    p = rec["pilot"]
    assert rec["meets"] and p["ms_per_clone"] > 0 and 0 < p["acceptance"] <= 1 and 20 <= p["figures"] <= 2 * len(got.dna.names)
    assert p["worst_band_ratio"] == pytest.approx(1e6 * rec["budget_excess"]) and 0 <= p["ks_min_p"] <= 1


def test_choice_when_no_candidate_meets_the_budget():
    from shapeclone.calibrate import CalibrateSection, _choose, _reason

    records = [
        {"name": "fast", "pilot": {"worst_band_ratio": 3.0}, "budget_excess": 3.0, "meets": False},
        {"name": "broken", "pilot": None, "meets": False, "why": "the pilot failed"},
        {"name": "slow", "pilot": {"worst_band_ratio": 1.5}, "budget_excess": 1.5, "meets": False},
    ]
    assert _choose(records) == ("slow", False)  # the nearest to the budget
    assert _reason(CalibrateSection(budget=1.0), records, "slow", False) == (
        "no candidate meets the budget 1.0 on 40 pilot clones; slow, the nearest to it, is used"
    )
    assert _choose([{**records[0], "meets": True}, records[2]]) == ("fast", True)
    with pytest.raises(ConfigError, match="every candidate's pilot failed"):
        _choose([records[1]])


CANDIDATES = [
    {"name": "loose", "patch": {"quality_control": [{"name": "volume_surface", "tolerance": 0.5}]}},
    {"name": "tight", "patch": {"quality_control": [{"name": "volume_surface", "tolerance": 0.05}]}},
]


def _calibrated(tmp_path, budget, strict=False):
    cfg = {**tiny_chain(0.01, 5, 20), "output": str(tmp_path / "out")}
    cfg["calibrate"] = {"budget": budget, "pilot": 5, "candidates": CANDIDATES, "strict": strict, "resamples": 50}
    return Pipeline.from_config(config.validate(cfg), progress=False)


@pytest.mark.slow
def test_cheapest_candidate_meeting_the_budget_is_run_and_recorded(tmp_path):
    ctx = _calibrated(tmp_path, budget=1e6).run(["extract", "clone"], log=lambda _: None)
    rec = json.loads((tmp_path / "out" / "run.json").read_text())
    cal = rec["calibration"]
    assert cal["chosen"] == "loose" and cal["met"] is True and cal["pilot_clones"] == 5
    first, second = cal["candidates"]
    assert first["meets"] and first["pilot"]["worst_band_ratio"] >= 0 and 0 < first["pilot"]["acceptance"] <= 1
    assert second["pilot"] is None and "cheaper candidate" in second["why"]
    assert rec["config"]["quality_control"][0]["tolerance"] == 0.5  # the chosen chain is the run's
    assert ctx.pipeline.quality_controls[0].params.tolerance == 0.5
    assert "calibrate" not in rec["config"] or rec["config"]["calibrate"] is None


@pytest.mark.slow
def test_budget_none_meets_uses_the_nearest_or_stops_when_strict(tmp_path):
    pipe = _calibrated(tmp_path / "a", budget=1e-9)
    pipe.run(["extract", "clone"], log=lambda _: None)
    cal = json.loads((tmp_path / "a" / "out" / "run.json").read_text())["calibration"]
    assert cal["met"] is False and cal["reason"].startswith("no candidate meets the budget")
    excess = {c["name"]: c["budget_excess"] for c in cal["candidates"]}
    assert cal["chosen"] == min(excess, key=excess.get) and all(c["pilot"] for c in cal["candidates"])
    with pytest.raises(ConfigError, match=r"calibrate\.budget: no candidate meets the budget"):
        _calibrated(tmp_path / "b", budget=1e-9, strict=True).run(["extract", "clone"], log=lambda _: None)
    assert not (tmp_path / "b" / "out" / "clones.h5").exists()


@pytest.mark.slow
def test_default_run_calibrated_from_the_registered_front(tmp_path):
    cfg = yaml.safe_load(config.default_config_path().read_text())
    cfg |= {"output": str(tmp_path / "out"), "steps": ["extract", "clone", "compare"], "calibrate": {"budget": 1.5, "pilot": 10}}
    cfg["clone"] |= {"count": 10, "workers": 1}
    cfg["report"] = {"gallery": 0, "formats": ["png"], "bootstrap": 200}
    path = tmp_path / "calibrated.yaml"
    path.write_text(yaml.safe_dump(cfg))
    res = subprocess.run(
        [sys.executable, "-m", "shapeclone.cli", "run", str(path), "--no-progress"], capture_output=True, text=True, timeout=1200
    )
    assert res.returncode == 0, res.stderr
    assert "calibrate: " in res.stdout
    cal = json.loads((tmp_path / "out" / "run.json").read_text())["calibration"]
    names = [c["name"] for c in cal["candidates"]]
    assert cal["chosen"] in names and cal["reason"]
    piloted = [c for c in cal["candidates"] if c["pilot"] is not None]
    assert piloted[-1]["name"] == cal["chosen"] or not cal["met"]
    assert all(c["pilot"]["ms_per_clone"] > 0 for c in piloted)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**cfg, "calibrate": {"budget": -2}}))
    res = subprocess.run(
        [sys.executable, "-m", "shapeclone.cli", "run", str(bad), "--no-progress"], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 2 and "calibrate.budget" in res.stderr and "Traceback" not in res.stderr


def test_unknown_front_and_a_candidate_that_does_not_fit_are_refused():
    from shapeclone.calibrate import CalibrateSection, _validated, candidates

    with pytest.raises(ConfigError, match=r"calibrate\.front: no run named 'nope' is registered"):
        candidates(CalibrateSection(budget=1.0, front="nope"))
    bad = CalibrateSection(budget=1.0, candidates=[{"name": "odd", "patch": {"embryo": {"azimuthal_zones": 2}}}]).candidates[0]
    with pytest.raises(ConfigError, match=r"candidate 'odd' does not fit this run: embryo\.azimuthal_zones: must be >= 4"):
        _validated(tiny_chain(0.01, 5, 20), bad)
