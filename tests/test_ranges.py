"""Clones made in ranges (`shapeclone run --first-clone K`) and joined (`shapeclone merge`) equal one run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from processes import tiny_chain

from shapeclone.cli import main
from shapeclone.io.store import read_shapes

pytestmark = pytest.mark.slow  # whole runs, cloned and merged

TINY = tiny_chain(0.03, 4, 24)


def _run(cfg: Path, out: Path, *extra: str) -> None:
    assert main(["run", str(cfg), "--no-progress", "--set", f"output={out}", *extra]) == 0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One run of clones 0..3 and two ranges of it, 0..1 and 2..3, of a tiny synthetic chain."""
    d = tmp_path_factory.mktemp("ranges")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    _run(cfg, d / "whole")
    _run(cfg, d / "r1", "--set", "clone.count=2", "--first-clone", "2")
    _run(cfg, d / "r0", "--set", "clone.count=2")
    return cfg, d


def test_merged_ranges_equal_one_run(runs):
    cfg, d = runs
    assert main(["merge", str(d / "r1"), str(d / "r0"), "-o", str(d / "merged")]) == 0
    whole, merged = d / "whole", d / "merged"
    assert (merged / "clones_dna.csv").read_text() == (whole / "clones_dna.csv").read_text()
    assert (merged / "targets.csv").read_text() == (whole / "targets.csv").read_text()
    assert (merged / "parents_dna.csv").read_bytes() == (whole / "parents_dna.csv").read_bytes()
    a, b = read_shapes(whole / "clones.h5"), read_shapes(merged / "clones.h5")
    assert [s.meta["id"] for s in b] == [f"clone-{i:06d}" for i in range(4)]
    for x, y in zip(a, b):
        assert np.array_equal(x.levelset.values, y.levelset.values)
        assert np.array_equal(x.mesh.vertices, y.mesh.vertices)
        assert x.meta == y.meta
    rec_w, rec_m = (json.loads((p / "clone_run.json").read_text()) for p in (whole, merged))
    assert (rec_m["clones"], rec_m["attempts"], rec_m["rejections"]) == (4, rec_w["attempts"], rec_w["rejections"])
    assert rec_m["sentinel_clone_0"] == rec_w["sentinel_clone_0"]
    assert json.loads((merged / "run.json").read_text())["config"]["clone"]["count"] == 4


def test_merge_refuses_ranges_of_another_chain_overlaps_and_gaps(runs, tmp_path, capsys):
    cfg, d = runs
    _run(cfg, tmp_path / "seed4", "--set", "clone.count=2", "--first-clone", "2", "--set", "seed=4")
    cases = [
        ([d / "r0", tmp_path / "seed4"], "made by another chain", "seed = 4 (there: 3)"),
        ([d / "r0", d / "whole"], "overlaps", "clones 0..1"),
        ([d / "whole", d / "r1"], "overlaps", "clones 2..3"),
        ([d / "r0", tmp_path / "nowhere"], "not a finished clone run", "nowhere"),
    ]
    for i, (dirs, what, detail) in enumerate(cases):
        out = tmp_path / f"m{i}"
        assert main(["merge", *map(str, dirs), "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert what in err and detail in err, err
        assert not out.exists()


def test_merge_refuses_a_gap_and_an_existing_output(runs, tmp_path, capsys):
    cfg, d = runs
    _run(cfg, tmp_path / "r3", "--set", "clone.count=1", "--first-clone", "3")
    assert main(["merge", str(d / "r0"), str(tmp_path / "r3"), "-o", str(tmp_path / "gap")]) == 2
    assert "clones 2..2 are missing" in capsys.readouterr().err
    assert main(["merge", str(d / "r0"), "-o", str(d / "whole")]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--force" in err
