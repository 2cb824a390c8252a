"""`shapeclone compare` between any two stores or tables (DNA CSV, Sand Atlas CSV, HDF5 store)."""
from __future__ import annotations

import json

import numpy as np
import trimesh

from shapeclone import DNA, Shape
from shapeclone.cli import main
from shapeclone.io.store import StoreWriter


def test_compare_two_dna_tables(tmp_path):
    rng = np.random.default_rng(3)
    a = DNA({"roundness": rng.normal(0.7, 0.05, 300), "aspect_ratio": rng.normal(0.6, 0.1, 300)}, {"roundness": "-", "aspect_ratio": "-"})
    b = DNA({"roundness": a["roundness"] * 1.10, "aspect_ratio": a["aspect_ratio"]}, {"roundness": "-", "aspect_ratio": "-"})
    a.to_csv(tmp_path / "a.csv")
    b.to_csv(tmp_path / "b.csv")
    assert main(["compare", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "-o", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "comparison.json").read_text())
    rows = {r["descriptor"]: r for r in data["tables"]["descriptors"]}
    text = (tmp_path / "out" / "index.html").read_text()
    assert "roundness" in text and "aspect_ratio" in text
    # b's roundness is a's scaled by 1.10: mean and std errors are exactly +10 %
    assert abs(rows["roundness"]["mean_error_pct"] - 10.0) < 1e-6
    assert abs(rows["roundness"]["std_error_pct"] - 10.0) < 1e-6
    assert abs(rows["aspect_ratio"]["mean_error_pct"]) < 1e-9


def test_compare_store_with_sand_atlas_table(tmp_path, shared_data):
    path = tmp_path / "s.h5"
    with StoreWriter(path) as w:
        for i in range(5):
            s = Shape(mesh=trimesh.creation.icosphere(3, 1.0 + 0.1 * i), levelset_resolution=16,
                      meta={"id": f"s{i}", "descriptors": {"sphericity": 0.99 - 0.01 * i, "convexity": 0.98}})
            w.append(s)
    out = tmp_path / "cmp"
    assert main(["compare", str(shared_data / "sand-atlas" / "hostun-0000005.csv"), str(path), "-o", str(out)]) == 0
    text = (out / "index.html").read_text()
    assert "sphericity" in text and "convexity" in text


def test_compare_missing_file_is_exit_2(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nope.csv"), str(tmp_path / "nope2.csv")]) == 2
    assert "nope.csv: no such file" in capsys.readouterr().err
