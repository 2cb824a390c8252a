"""The whole loop on the bundled real scan, in Python and from YAML; reproducibility across workers."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import warnings

import dask
import numpy as np
import pytest

from shapeclone import config
from shapeclone.cloning import Cloner, CloneSettings
from shapeclone.errors import InputError
from shapeclone.io.store import read_shapes
from shapeclone.pipeline import Pipeline

pytestmark = pytest.mark.slow  # whole runs on the bundled scan

# Small runs with a looser (3 %) QC keep this module to a few minutes; accuracy is benchmarked.
FAST = ["clone.count=6", "clone.workers=1", "report.gallery=3", "report.bootstrap=200", "quality_control.0.tolerance=0.03"]


@pytest.fixture(scope="module")
def parents():
    """The bundled scan's parents, measured once for this module."""
    run = config.load(None, FAST)
    pop = run.stages["source"].load()
    pop.measure(run.stages["descriptors"])
    return run, pop


def _chain(s: dict, settings: CloneSettings, quality_controls=None) -> Cloner:
    """A Cloner of the validated stages ``s`` (its own quality controls unless others are given)."""
    qcs = s["quality_controls"] if quality_controls is None else quality_controls
    return Cloner(s["sampler"], s["embryo"], s["polisher"], qcs, s["descriptors"], settings)


def _cloner(run) -> Cloner:
    s = config.validate(run.raw).stages  # fresh, unfitted stage instances
    return _chain(s, CloneSettings(count=3, levelset_resolution=45))


def test_same_seed_same_clones_whatever_the_workers(parents):
    run, pop = parents
    one = _cloner(run).fit(pop).clone(3, seed=99, workers=1, progress=False)
    chain = _cloner(run).fit(pop)
    threshold = len(pickle.dumps(chain)) // 2  # the chain is over it, each batch of clone indices far under
    with (
        dask.config.set({"distributed.admin.large-graph-warning-threshold": threshold}),
        warnings.catch_warnings(record=True) as seen,
    ):
        warnings.simplefilter("always")
        two = chain.clone(3, seed=99, workers=2, progress=False)
    assert not [w for w in seen if "large graph" in str(w.message)]  # the chain goes once, on purpose: no advice printed
    for a, b in zip(one.population.shapes, two.population.shapes):
        assert a.meta["id"] == b.meta["id"]
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
        assert np.array_equal(a.levelset.values, b.levelset.values)
        assert a.meta["descriptors"] == b.meta["descriptors"]
        assert a.meta["checks"] == b.meta["checks"]  # named as registered in the worker processes too
    other = _cloner(run).fit(pop).clone(1, seed=100, workers=1, progress=False)
    assert not np.array_equal(other.population.shapes[0].mesh.vertices, one.population.shapes[0].mesh.vertices)


def test_a_range_of_clones_is_the_same_as_those_of_the_whole_run(parents):
    """clone(n, start=k) makes clones k .. k+n-1 exactly as a run of k+n clones does (child i of
    the seed for clone i), so a population can be grown or split over machines in ranges; the
    same SeedSequence object gives the same clones twice."""
    run, pop = parents
    cl = _cloner(run).fit(pop)
    whole = cl.clone(3, seed=99, progress=False)
    tail = cl.clone(2, seed=99, progress=False, start=1, keep_shapes=1)
    assert [c.meta["id"] for c in tail.population.shapes] == ["clone-000001"]
    assert tail.population.dna.ids == whole.population.dna.ids[1:]
    for a, b in zip(whole.population.shapes[1:], tail.population.shapes):
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
        assert a.meta["descriptors"] == b.meta["descriptors"]
    root = np.random.SeedSequence(99)
    first, again = (cl.clone(1, seed=root, progress=False).population.shapes[0] for _ in range(2))
    assert np.array_equal(first.mesh.vertices, again.mesh.vertices)
    assert np.array_equal(first.mesh.vertices, whole.population.shapes[0].mesh.vertices)
    with pytest.raises(InputError, match="start = -1"):
        next(cl.iter_clones(1, seed=99, start=-1))


def test_yaml_run_writes_store_tables_and_report(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapeclone",
            "run",
            "--no-progress",
            "--set",
            f"output={out}",
            *sum((["--set", f] for f in FAST), []),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "results:" in proc.stdout and str(out / "report" / "index.html") in proc.stdout
    clones = read_shapes(out / "clones.h5")
    assert len(clones) == 6
    # clone.levelset_resolution: parents, resolved once the parents are read: the bundled scan's median
    # grain spans 23.9 voxels, so 24 cells + 1 node + 2 x 2 padding
    grid = json.loads((out / "run.json").read_text())["config"]["clone"]["levelset_resolution"]
    assert grid == 29 and "clone grid: 29 points per axis" in proc.stdout
    matched = 0
    for c in clones:
        assert c.levelset.shape == (grid,) * 3
        assert np.median(c.levelset.gradient_norm_near_surface()) == pytest.approx(1.0, abs=0.05)
        assert {"aspect_ratio", "roundness", "volume_surface_ratio"} <= set(c.meta["descriptors"])
        # the volume-surface QC (3 % here) held for every stored clone
        chk = c.meta["checks"]["volume_surface"]
        assert abs(chk["volume_surface_ratio"] / chk["ref_volume_surface_ratio"] - 1) <= 0.03 + 1e-12
        # the polisher's record travels with the clone: its detail gain met the V/A target
        # exactly unless the gain sat at a bound (its range, or the radius bound) or the
        # smoothing stopped where V/A could last be met (there V/A is within 0.5 %)
        pol = c.meta["polish"]
        assert {"roundness", "diffusion_time", "detail_gain"} <= set(pol)
        assert 1 / 3 - 1e-9 <= pol["detail_gain"] <= 3 + 1e-9
        if 1 / 3 + 1e-6 < pol["detail_gain"] < 3 - 1e-6 and "volume_surface_time_cap" not in pol:
            assert chk["volume_surface_ratio"] == pytest.approx(c.meta["targets"]["volume_surface_ratio"], rel=1e-3)
            matched += 1
    assert matched >= 3  # the exact-V/A check above ran on most clones, not on none
    parents = read_shapes(out / "parents.h5")
    assert len(parents) > 50
    header = (out / "parents_dna.csv").read_text().splitlines()[0]
    assert "volume_surface_ratio [voxel]" in header and "aspect_ratio [-]" in header
    summary = json.loads((out / "parents_summary.json").read_text())
    assert summary["count"] == len(parents)
    assert summary["source_report"]["measured_on_grid"] == grid  # parents measured like the clones
    assert (out / "parents_correlation_spearman.csv").exists()
    run = json.loads((out / "run.json").read_text())
    assert set(run["steps"]) == {"extract", "clone", "compare"}
    # every sampled target set is on record, with its outcome
    import csv

    with open(out / "targets.csv") as fh:
        targets = list(csv.DictReader(fh))
    clone_run = json.loads((out / "clone_run.json").read_text())
    assert len(targets) == clone_run["attempts"]
    assert sum(t["outcome"] == "accepted" for t in targets) == 6
    assert {r["target"] for r in clone_run["selection"]} >= {"a", "c", "roundness", "volume_surface_ratio"}
    if clone_run["attempts"] > 6:
        assert "Quality-control selection of targets" in (out / "report" / "index.html").read_text()
    # a second run into the same folder is refused rather than overwriting results
    again = subprocess.run(
        [sys.executable, "-m", "shapeclone", "run", "--no-progress", "--set", f"output={out}"], capture_output=True, text=True
    )
    assert again.returncode == 2 and "already holds a run" in again.stderr


def test_python_pipeline_equals_yaml_pipeline(parents, tmp_path):
    run, pop = parents
    s = config.validate(run.raw).stages
    pipe = Pipeline(
        source=s["source"],
        descriptors=s["descriptors"],
        sampler=s["sampler"],
        embryo=s["embryo"],
        polisher=s["polisher"],
        quality_controls=s["quality_controls"],
        clone=CloneSettings(count=2, levelset_resolution="parents"),  # as the default run
        seed=5,
        output=tmp_path / "py",
        progress=False,
    )
    ctx = pipe.run(["extract", "clone"], log=lambda m: None)
    assert len(ctx.clones) == 2
    assert len(ctx.parents) == len(pop)
    yaml_pipe = Pipeline.from_config(
        config.validate(config.apply_overrides(run.raw, ["clone.count=2", "seed=5", f"output={tmp_path / 'y'}"])), progress=False
    )
    ctx2 = yaml_pipe.run(["extract", "clone"], log=lambda m: None)
    for a, b in zip(ctx.clones.shapes, ctx2.clones.shapes):
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)


def test_attempt_bound_is_a_clear_error_with_the_acceptance_rate(parents):
    from shapeclone.errors import SamplingError

    run, pop = parents
    s = config.validate(config.apply_overrides(run.raw, ["quality_control.0.tolerance=1e-9"])).stages
    cloner = _chain(s, CloneSettings(count=1, max_attempts_per_clone=2)).fit(pop)
    with pytest.raises(SamplingError, match=r"rejected 2 times .*acceptance rate so far 0\.00%.*volume_surface"):
        cloner.clone(1, seed=1, progress=False)


def test_every_sampled_target_is_recorded_and_kept_targets_are_not_reselected(parents):
    """Each attempt leaves a row in the targets table (accepted or the check that rejected it).
    With attempts_per_target = K a rejection replaces only the shape for K - 1 tries: every block
    of K rows of a clone carries one target set, so the checks cannot select targets within it."""
    run, pop = parents
    s = config.validate(run.raw).stages
    K = 40
    keep = _chain(s, CloneSettings(count=4, attempts_per_target=K)).fit(pop).clone(4, seed=5, progress=False)
    table = keep.targets_table()
    assert len(table) == keep.attempts
    assert sum(r["outcome"] == "accepted" for r in table) == 4
    assert {r["outcome"] for r in table} <= {"accepted", "volume_surface"}
    for i in range(4):
        rows = [r for r in table if r["clone"] == i]
        assert [r["attempt"] for r in rows] == list(range(1, len(rows) + 1))
        blocks = {}
        for r in rows:
            blocks.setdefault((r["attempt"] - 1) // K, set()).add((r["a"], r["roundness"]))
        assert all(len(v) == 1 for v in blocks.values())
        assert len({next(iter(v)) for v in blocks.values()}) == len(blocks)  # a new set per block
    if keep.attempts > 4:  # the thesis behaviour draws new targets after each rejection
        s = config.validate(run.raw).stages
        redraw = _chain(s, CloneSettings(count=4, attempts_per_target=1)).fit(pop).clone(4, seed=5, progress=False)
        rows = [r for r in redraw.targets_table() if r["clone"] == 0]
        assert len({r["a"] for r in rows}) == len(rows)


def test_selection_bias_of_a_check_that_rejects_large_targets():
    from shapeclone.cloning import selection_bias

    # targets c = 1..8, a check that accepts only c <= 4: sampled mean 4.5, accepted mean 2.5
    rows = [
        {"clone": i, "attempt": 1, "outcome": "accepted" if c <= 4 else "volume_surface", "c": float(c)}
        for i, c in enumerate(range(1, 9))
    ]
    (row,) = selection_bias(rows)
    assert row["target"] == "c" and row["n_sampled"] == 8 and row["n_accepted"] == 4
    assert row["mean_shift_pct"] == pytest.approx(100 * (2.5 - 4.5) / 4.5)
    assert row["std_ratio"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / np.std(range(1, 9), ddof=1))
    assert row["ks_accepted_vs_rejected"] == 1.0
    assert [row[f"acceptance_q{q}"] for q in range(1, 5)] == [1.0, 1.0, 0.0, 0.0]


def test_require_polish_target_keeps_only_clones_that_reached_it(parents):
    run, pop = parents
    s = config.validate(run.raw).stages
    res = _chain(s, CloneSettings(count=3, require_polish_target=True)).fit(pop).clone(3, seed=8, progress=False)
    assert all(c.meta["polish_reached"] for c in res.population.shapes)
    assert res.polish_unreached == 0
    outcomes = {r["outcome"] for r in res.targets_table()}
    assert outcomes <= {"accepted", "volume_surface", "polish target unreached"}
    tol = s["polisher"].params.tolerance
    for c in res.population.shapes:
        assert abs(c.meta["descriptors"]["roundness"] - c.meta["targets"]["roundness"]) <= tol + 1e-9


def test_unreached_patience_keeps_the_nearest_miss_that_passed_every_check(parents):
    """With require_polish_target and unreached_patience = 3 on the bundled scan (a quarter of its
    raw clones are rounder than their roundness targets): no target set is given up; a clone
    kept unreached passed every check, missed its target by more than the polisher's tolerance
    (its recorded gap is exactly |roundness - target|), and its target set had at least 3
    misses; the others reached their targets; the counts stay attempts - 1 rejections per clone."""
    run, pop = parents
    s = config.validate(run.raw).stages
    settings = CloneSettings(
        count=8, require_polish_target=True, unreached_patience=3, attempts_per_target=40, max_attempts_per_clone=40
    )
    res = _chain(s, settings).fit(pop).clone(8, seed=8, progress=False)
    tol = s["polisher"].params.tolerance
    table = res.targets_table()
    kept = [c for c in res.population.shapes if not c.meta["polish_reached"]]
    assert kept, "this seed is chosen so that some targets cannot be reached"
    assert res.polish_unreached == len(kept)
    for c in res.population.shapes:
        index = int(c.meta["id"].split("-")[1])
        rows = [r for r in table if r["clone"] == index]
        # one target set per clone: nothing was redrawn
        assert len({r["roundness"] for r in rows}) == 1
        assert [r["outcome"] for r in rows].count("accepted") == 1 and len(rows) == c.meta["attempts"]
        gap = abs(c.meta["descriptors"]["roundness"] - c.meta["targets"]["roundness"])
        assert c.meta["polish_gap"] == pytest.approx(gap, abs=1e-12)
        misses = [r for r in rows if r["outcome"] == "polish target unreached"]
        if c.meta["polish_reached"]:
            assert gap <= tol + 1e-9
        else:
            # three misses or more, the last of them the accepted attempt (its record replaced)
            assert gap > tol and len(misses) >= 2
            assert all(q.check(c, c.meta["targets"], np.random.default_rng(0)).accepted for q in s["quality_controls"])
    assert sum(res.rejections.values()) == res.attempts - len(res.population)
    with pytest.raises(InputError, match="unreached_patience = 5 must be between 0"):
        CloneSettings(attempts_per_target=4, unreached_patience=5)


def test_keep_nearest_accepts_the_attempt_that_missed_its_checks_by_the_least(parents):
    """clone.exhausted_targets = 'keep_nearest' on the bundled scan, with a convexity check too
    tight to pass often (0.02 %) and 5 attempts per target set: every clone is made from its
    first target set; a clone kept at its nearest miss took all 5 attempts and is the one whose
    worst check error over its tolerance (recorded by the real checks, wrapped to log each
    verdict) was the smallest of its attempts; the counts of rejections are those of the other
    4 attempts, check by check."""
    from grains.quality.checks import DescriptorCheck, VolumeSurfaceCheck

    run, pop = parents
    log: list = []

    class Logged:  # the real check, with each verdict logged
        def check(self, shape, targets, rng):
            verdict = super().check(shape, targets, rng)
            log.append(verdict)
            return verdict

    class LoggedVolumeSurface(Logged, VolumeSurfaceCheck):
        pass

    class LoggedDescriptor(Logged, DescriptorCheck):
        pass

    raw = json.loads(json.dumps(run.raw))
    raw["sampler"]["columns"] = [
        "c",
        "elongation",
        "flatness",
        "roundness",
        "volume_surface_ratio",
        "equivalent_diameter",
        "convexity",
    ]
    s = config.validate(raw).stages
    checks = [LoggedVolumeSurface(tolerance=0.03), LoggedDescriptor(descriptor="convexity", tolerance=0.0002)]
    settings = CloneSettings(count=6, attempts_per_target=5, max_attempts_per_clone=5, exhausted_targets="keep_nearest")
    cl = _chain(s, settings, checks).fit(pop)
    seeds = np.random.SeedSequence(5).spawn(6)
    kept = 0
    for i, seed in enumerate(seeds):
        log.clear()
        out = cl.clone_one(i, seed)
        assert out.shape is not None, "keep_nearest never gives a target set up while a rejected attempt is at hand"
        meta = out.shape.meta
        attempts = [log[k : k + 2] for k in range(0, len(log), 2)]  # each attempt: the V/A check, then convexity
        assert len(attempts) == meta["attempts"] == len(out.rejected) + 1
        assert len({r["convexity"] for r in out.rejected} | {meta["targets"]["convexity"]}) == 1
        worst = [max(v.excess for v in a if not v.accepted) if not all(v.accepted for v in a) else 0.0 for a in attempts]
        if not meta["kept_nearest"]:
            assert worst[-1] == 0.0 and all(w > 0 for w in worst[:-1])
            continue
        kept += 1
        assert meta["attempts"] == 5 and min(worst) > 1.0
        best = int(np.argmin(worst))
        got = meta["checks"]["descriptor:convexity"]
        assert got["error"] == attempts[best][1].measured["error"]
        assert got["error"] / 0.0002 == pytest.approx(attempts[best][1].excess, rel=1e-12)
        counted = {}
        for a in attempts[:-1]:  # the last attempt's rejection is replaced by the kept clone
            for v in a:
                counted[v.check] = counted.get(v.check, 0) + (not v.accepted)
        assert out.rejections == {k: n for k, n in counted.items() if n}
    assert kept >= 3, "at 0.02 % most target sets miss 5 times"
    with pytest.raises(InputError, match="keep_nearest' needs attempts_per_target >= 2"):
        CloneSettings(exhausted_targets="keep_nearest")


def test_a_descriptor_check_from_the_config_keeps_every_target_it_draws(parents):
    """A convexity check on each clone's own sampled convexity, with every rejection regrowing
    the shape for the same targets: each accepted clone is within the tolerance of its target,
    and each clone's attempts all carry the one target set its generator drew first."""
    run, pop = parents
    raw = json.loads(json.dumps(run.raw))
    raw["sampler"]["columns"] = [
        "c",
        "elongation",
        "flatness",
        "roundness",
        "volume_surface_ratio",
        "equivalent_diameter",
        "convexity",
    ]
    # 5 %: this tests the check's mechanism, not the chain's accuracy (benchmarks/clone_accuracy.py): the
    # polished clones of clone 1's target set (convexity 0.827) miss 1 % in every one of 300 attempts
    raw["quality_control"].append({"name": "descriptor", "descriptor": "convexity", "tolerance": 0.05})
    s = config.validate(raw).stages
    assert [type(q).__name__ for q in s["quality_controls"]] == ["VolumeSurfaceCheck", "DescriptorCheck"]
    res = (
        _chain(s, CloneSettings(count=3, attempts_per_target=300, max_attempts_per_clone=300))
        .fit(pop)
        .clone(3, seed=8, progress=False)
    )
    for clone in res.population.shapes:
        target, measured = clone.meta["targets"]["convexity"], clone.meta["descriptors"]["convexity"]
        assert abs(measured - target) <= 0.05 * target
        assert clone.meta["checks"]["descriptor:convexity"]["convexity"] == pytest.approx(measured, rel=1e-12)
    table = res.targets_table()
    for i in range(3):
        assert len({r["convexity"] for r in table if r["clone"] == i}) == 1
