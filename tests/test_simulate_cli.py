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
        "name": "tiny-simulate", "seed": 7, "output": str(out), "steps": ["extract", "simulate"],
        "parents": {"name": "mesh_folder", "path": str(meshes), "length_unit": "mm"},
        "descriptors": ["principal_lengths"],
        "simulate": {"packings": 2, "workers": 2, "populations": ["parents"],
                     "simulator": {"name": "yade_triaxial", "fidelity": "spheres", "n_grains": 27, "packing_gap": 0.2,
                                   "max_axial_strain": 0.03, "inertial_number": 5e-3}},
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
