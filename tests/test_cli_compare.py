"""`shapeclone compare` between any two stores or tables (DNA CSV, Sand Atlas CSV, HDF5 store)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shapeclone import DNA, Shape
from shapeclone.cli import main
from shapeclone.errors import InputError
from shapeclone.io.store import StoreWriter


@pytest.mark.slow
def test_compare_two_dna_tables(tmp_path):
    rng = np.random.default_rng(3)
    a = DNA(
        {"roundness": rng.normal(0.7, 0.05, 300), "aspect_ratio": rng.normal(0.6, 0.1, 300)},
        {"roundness": "-", "aspect_ratio": "-"},
    )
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


@pytest.mark.slow
def test_compare_store_with_sand_atlas_table(tmp_path, shared_data, capsys):
    path = tmp_path / "s.h5"
    with StoreWriter(path) as w:
        for i in range(5):
            s = Shape(
                mesh=trimesh.creation.icosphere(3, 1.0 + 0.1 * i),
                levelset_resolution=16,
                meta={"id": f"s{i}", "descriptors": {"sphericity": 0.99 - 0.01 * i, "convexity": 0.98}},
            )
            w.append(s)
    out = tmp_path / "cmp"
    assert main(["compare", str(shared_data / "sand-atlas" / "hostun-0000005.csv"), str(path), "-o", str(out)]) == 0
    text = (out / "index.html").read_text()
    assert "sphericity" in text and "convexity" in text
    printed = capsys.readouterr().out
    assert "hostun-0000005.csv: 54 rows read, 54 kept, 0 dropped" in printed
    assert "note: hostun-0000005.json gives number_of_particles 53, the table has 54 rows" in printed


def test_compare_missing_file_is_exit_2(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "nope.csv"), str(tmp_path / "nope2.csv")]) == 2
    assert "nope.csv: no such file" in capsys.readouterr().err


def _tables(tmp_path, columns=("roundness", "aspect_ratio")):
    rng = np.random.default_rng(4)
    paths = []
    for name in ("a", "b"):
        dna = DNA({c: rng.normal(0.7, 0.05, 80) for c in columns}, {c: "-" for c in columns})
        paths.append(str(dna.to_csv(tmp_path / f"{name}_{len(columns)}.csv")))
    return paths


@pytest.mark.slow
def test_compare_refuses_an_existing_report_without_force_and_replaces_it_whole(tmp_path, capsys):
    out = tmp_path / "out"
    two, one = _tables(tmp_path), _tables(tmp_path, ("sphericity",))
    assert main(["compare", *two, "-o", str(out)]) == 0
    assert capsys.readouterr().out.startswith("verdict: ")
    assert (out / "figures" / "histogram_aspect_ratio.png").exists()
    before = (out / "comparison.json").read_text()
    capsys.readouterr()
    assert main(["compare", *one, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out} already holds a report" in err and "--force" in err and "Traceback" not in err
    assert (out / "comparison.json").read_text() == before  # nothing touched
    assert main(["compare", *one, "-o", str(out), "--force"]) == 0
    assert sorted(p.stem for p in (out / "figures").glob("*.png")) == ["histogram_sphericity"]  # no stale figure
    assert {p.stem for p in (out / "tables").glob("*.csv")} == {"summary", "descriptors", "correlations", "run", "versions"}
    assert list(json.loads((out / "comparison.json").read_text())["units"]) == ["sphericity"]


def test_compare_with_a_missing_input_leaves_no_output_folder(tmp_path, capsys):
    present = _tables(tmp_path)[1]
    for args in ([str(tmp_path / "missing.h5"), present], [present, str(tmp_path / "missing.h5")]):
        assert main(["compare", *args, "-o", str(tmp_path / "out")]) == 2
        assert "missing.h5: no such file" in capsys.readouterr().err
        assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_compare_of_stores_prints_their_length_unit(tmp_path):
    paths = []
    for k, name in enumerate(("a", "b")):
        path = tmp_path / f"{name}.h5"
        with StoreWriter(path, length_unit="mm", attrs={"units": {"equivalent_diameter": "L", "volume": "L^3"}}) as w:
            for i in range(6):
                d = 2.0 + 0.2 * i + 0.1 * k
                meta = {"id": f"s{i}", "descriptors": {"equivalent_diameter": d, "volume": np.pi / 6 * d**3}}
                w.append(Shape(mesh=trimesh.creation.icosphere(2, 1.0 + 0.1 * i + 0.05 * k), levelset_resolution=12, meta=meta))
        paths.append(str(path))
    assert main(["compare", *paths, "-o", str(tmp_path / "cmp")]) == 0
    data = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert data["units"] == {"equivalent_diameter": "mm", "volume": "mm^3"} and data["length_unit"] == "mm"


SAND_ATLAS = (
    "Particle ID,Volume (µm³),Equivalent Diameter (µm),Major Axis Length (µm),Middle Axis Length (µm),Minor Axis Length (µm),"
    "True Sphericity (-),Convexity (-),Flatness (-),Elongation (-),Compactness (-)\n"
    "1,1000,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1\n2,2000,15.6,21.7,16.3,10.8,0.7,0.8,0.663,0.751,0.1\n"
)


def _voxel_table(path, unit="voxel"):
    dna = DNA(
        {"volume": [900.0, 1500.0, 2100.0], "sphericity": [0.8, 0.85, 0.9]}, {"volume": "L^3", "sphericity": "-"}, ids="abc"
    )
    return dna.to_csv(path, unit)


def test_compare_refuses_lengths_in_two_units(tmp_path, capsys):
    atlas = tmp_path / "atlas.csv"
    atlas.write_text(SAND_ATLAS, encoding="utf-8")
    voxels = _voxel_table(tmp_path / "parents_dna.csv")
    assert main(["compare", str(voxels), str(atlas), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"{voxels} has lengths in voxel and {atlas} in µm (volume), which cannot be compared" in err
    assert "parents.length_unit" in err and "NAME.json" in err
    assert not (tmp_path / "out").exists()


def test_the_length_unit_of_each_input(tmp_path):
    from argparse import Namespace

    from grains.tables.sand_atlas import load_sand_atlas
    from shapeclone.cli import _check_length_units, _length_unit

    voxels = _voxel_table(tmp_path / "v.csv")
    bare = _voxel_table(tmp_path / "bare.csv", unit="")  # header units L^3: no unit stated
    assert _length_unit(str(voxels), DNA.from_csv(voxels), None) == "voxel"
    assert _length_unit(str(bare), DNA.from_csv(bare), None) == ""
    (tmp_path / "bare.json").write_text('{"length_unit": "µm"}', encoding="utf-8")
    assert _length_unit(str(bare), DNA.from_csv(bare), None) == "µm"
    atlas = tmp_path / "atlas.csv"
    atlas.write_text(SAND_ATLAS, encoding="utf-8")
    dna_atlas, report = load_sand_atlas(atlas)
    assert _length_unit(str(atlas), dna_atlas, report) == "µm"
    store = tmp_path / "parents.h5"
    with StoreWriter(store, length_unit="voxel", attrs={"units": {"volume": "L^3"}}) as w:
        w.append(
            Shape(
                mesh=trimesh.creation.icosphere(1, 2.0), levelset_resolution=8, meta={"id": "s0", "descriptors": {"volume": 30.0}}
            )
        )
    assert _length_unit(str(store), None, None) == "voxel"
    args = Namespace(a=str(store), b=str(atlas))
    with pytest.raises(InputError, match=r"parents.h5 has lengths in voxel and .*atlas.csv in µm \(volume\)"):
        _check_length_units(args, DNA({"volume": [30.0]}, {"volume": "L^3"}), dna_atlas, "voxel", "µm")  # the "+4960 %" case
    args = Namespace(a=str(voxels), b=str(atlas))
    only_shape = DNA({"sphericity": [0.8, 0.9]}, {"sphericity": "-"})
    _check_length_units(args, only_shape, dna_atlas, "voxel", "µm")  # no length compared: allowed
    _check_length_units(args, DNA.from_csv(bare), dna_atlas, "", "µm")  # one unit unknown: allowed (the report notes L)


def test_compare_prints_the_dropped_rows_of_a_real_table(shared_data, capsys):
    from grains.tables.sand_atlas import load_sand_atlas
    from shapeclone.cli import _print_table_report

    path = shared_data / "sand-atlas" / "ottawa-0000009.csv"
    _print_table_report(str(path), load_sand_atlas(path)[1])
    assert capsys.readouterr().out.splitlines() == [
        f"{path}: 3367 rows read, 3366 kept, 1 dropped",
        "  line 1589 (id 1588): True Sphericity (-) = 1.019698143005371 is outside (0, 1]",
    ]
