"""The shapeclone-parts plugin package (plugins/shapeclone-parts): genus and shape diameter on analytic
shapes, the genus check, the generator's parts, the topology section, its conformance, and its example run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from shapeclone import Shape, registry
from shapeclone.testing import parametrize_with_checks

parts = pytest.importorskip("shapeclone_parts")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "plugins" / "shapeclone-parts" / "examples" / "parts.yaml"


def _torus(major: float = 2.0, minor: float = 0.5) -> trimesh.Trimesh:
    return trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=64, minor_sections=32)


def _plate_with_holes(n: int) -> trimesh.Trimesh:
    """A 6 x 2 x 0.5 plate with ``n`` through holes of radius 0.4 (a manifold3d boolean)."""
    plate = trimesh.creation.box((6.0, 2.0, 0.5))
    for x in np.linspace(-2.0, 2.0, n) if n > 1 else [0.0] * n:
        hole = trimesh.creation.cylinder(radius=0.4, height=1.0, sections=48)
        plate = plate.difference(hole.apply_translation([x, 0.0, 0.0]), engine="manifold")
    return plate


def _hollow_sphere(outer: float, inner: float) -> trimesh.Trimesh:
    cavity = trimesh.creation.icosphere(4, radius=inner)
    cavity.invert()
    return trimesh.util.concatenate([trimesh.creation.icosphere(4, radius=outer), cavity])


def test_genus_of_analytic_shapes():
    assert parts.genus(trimesh.creation.icosphere(3)) == 0
    assert parts.genus(_torus()) == 1
    assert [parts.genus(_plate_with_holes(n)) for n in (0, 1, 2, 3)] == [0, 1, 2, 3]
    assert parts.genus(_hollow_sphere(2.0, 1.5)) == 0  # two spheres: chi = 4 over 2 surfaces
    two = trimesh.util.concatenate([_torus(), _torus().apply_translation([10.0, 0, 0])])
    assert parts.genus(two) == 2  # the handles of every part count


def test_shape_diameter_of_analytic_shapes():
    d = parts.ShapeDiameter()
    slab = d.compute(Shape(mesh=trimesh.creation.box((10.0, 10.0, 1.0))))
    assert slab["shape_diameter"] == pytest.approx(1.0, rel=1e-5)  # top and bottom hold 5/6 of the area
    assert slab["shape_diameter_ratio"] == pytest.approx(1.0 / np.cbrt(6 * 100 / np.pi), rel=1e-5)
    shell = d.compute(Shape(mesh=_hollow_sphere(2.0, 1.5), validate=False))
    assert shell["shape_diameter"] == pytest.approx(0.5, rel=2e-3)  # R - r from either wall
    torus = d.compute(Shape(mesh=_torus(2.0, 0.5)))
    # every ray crosses the tube's centre: 2r, across the flats of its 32-gon section
    assert torus["shape_diameter"] == pytest.approx(1.0 * np.cos(np.pi / 32), rel=2e-3)


def test_genus_check_keeps_the_target_genus():
    from shapeclone.errors import InputError

    qc = parts.GenusCheck().fit(None, None)
    torus = Shape(mesh=_torus())
    rng = np.random.default_rng(0)
    assert qc.check(torus, {"genus": 1.2}, rng).accepted  # the target is rounded
    miss = qc.check(torus, {"genus": 2.0}, rng)
    assert not miss.accepted and miss.excess == 1.0 and "differs from its target 2" in miss.reason
    assert parts.GenusCheck(tolerance=1).fit(None, None).check(torus, {"genus": 2.0}, rng).accepted
    with pytest.raises(InputError, match="no 'genus' target"):
        qc.check(torus, {"c": 1.0}, rng)


def test_generator_parts_have_the_genus_they_were_drawn_with():
    pop = parts.PartsSource(count=6, seed=3, resolution=40).load()
    for shape in pop.shapes:
        assert shape.mesh.is_watertight
        assert parts.genus(shape.mesh) == shape.meta["genus"]
    assert len({s.meta["kind"] for s in pop.shapes}) >= 2


def test_topology_section_counts_shares():
    from types import SimpleNamespace

    def comparison(b):
        dna = [SimpleNamespace(columns={"genus": np.array(x * 10, float)}) for x in ([0, 1, 1, 2], b)]
        return SimpleNamespace(dna_a=dna[0], dna_b=dna[1], labels=("parents", "clones"), settings={"confidence": 0.95})

    section = parts.TopologySection(draws=500)
    out = section.contribute(comparison([1, 1, 1, 3]), np.random.default_rng(0))
    assert out.data["levels"] == [0, 1, 2, 3]
    assert out.data["shares_a"] == [0.25, 0.5, 0.25, 0.0] and out.data["shares_b"] == [0.0, 0.75, 0.0, 0.25]
    # two samples of 40 from shares (1/4, 1/2, 1/4): a share differs by ~1.96 x 9.7 points, the largest of three a little more
    assert 15.0 < out.data["noise_pp"] < 30.0
    assert out.verdict[0].value == pytest.approx(25.0) and out.verdict[0].inside == (25.0 <= out.data["noise_pp"])
    same = section.contribute(comparison([0, 1, 1, 2]), np.random.default_rng(0)).verdict[0]
    assert same.value == 0.0 and same.inside
    far = section.contribute(comparison([1, 1, 1, 1]), np.random.default_rng(0)).verdict[0]
    assert far.value == pytest.approx(50.0) and not far.inside


def test_registered_through_entry_points():
    for kind, name in [
        ("sources", "parts"),
        ("descriptors", "genus"),
        ("descriptors", "shape_diameter"),
        ("quality_controls", "genus"),
        ("report_sections", "parts_topology"),
    ]:
        assert registry.available(kind)[name].package == "shapeclone-parts"


# tests/test_conformance.py runs the kit on every registered plugin in the quick loop; here, for the package alone
@pytest.mark.slow
@parametrize_with_checks([parts.PartsSource, parts.Genus, parts.ShapeDiameter, parts.GenusCheck, parts.TopologySection])
def test_conformance(plugin, check):
    check(plugin)


def test_report_sections_option_is_checked_before_the_run():
    from shapeclone import config
    from shapeclone.errors import ConfigError

    data = config.read_yaml(EXAMPLE)
    run = config.validate(data)
    assert [type(s).__name__ for s in config.report_section_plugins(run.config.report.sections)] == ["TopologySection"]
    assert config.report_section_plugins(None) is None
    with pytest.raises(ConfigError, match="report.sections.0"):
        config.validate(config.apply_overrides(data, ["report.sections.0=gradatoin"]))


@pytest.mark.slow
def test_example_run_has_no_grain_section(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "shapeclone", "run", str(EXAMPLE), "--no-progress"]
    cmd += ["--set", "clone.count=12", "--set", "parents.count=30", "--set", f"output={out}", "--set", "report.formats=[png]"]
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tmp_path)
    comparison = json.loads((out / "report" / "comparison.json").read_text())
    assert set(comparison.get("sections", {})) == {"parts_topology"}
    html = (out / "report" / "index.html").read_text()
    assert "Topology (genus)" in html and "Gradation" not in html and "thesis" not in html.lower()
    listed = subprocess.run([sys.executable, "-m", "shapeclone", "plugins"], check=True, capture_output=True, text=True).stdout
    assert listed.count("shapeclone-parts 0.1.0") == 5


def test_refusals_name_the_value_and_the_fix():
    from types import SimpleNamespace

    from shapeclone.errors import ConfigError, InputError, ShapeError

    open_mesh = trimesh.creation.box()
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) > 0)
    with pytest.raises(ShapeError, match="not closed"):
        parts.genus(open_mesh)
    no_genus = SimpleNamespace(sample=lambda n, rng: {"c": np.ones(n)})
    with pytest.raises(InputError, match="does not draw 'genus'.*add the genus descriptor"):
        parts.GenusCheck().fit(None, no_genus)
    with pytest.raises(ConfigError, match="hole_weights"):
        parts.PartsSource(hole_weights=[1.0, 1.0])
