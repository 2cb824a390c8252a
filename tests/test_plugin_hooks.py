"""The hooks through which grains (or any family) reach the core: table readers for `compare`, the
registered default run, and the descriptors' own summary columns and notes."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from grains.descriptors.principal import PrincipalLengths
from grains.descriptors.star import StarShapedness
from grains.descriptors.volume_surface import VolumeSurface
from grains.tables.sand_atlas import SandAtlasTable
from shapeclone import DNA, Population, config, registry
from shapeclone.errors import ConfigError
from shapeclone.interfaces import Descriptor
from shapeclone.io.tables import find_table_reader
from shapeclone.pipeline import dna_summary, format_summary
from shapeclone.registry import PluginInfo

SAND_ATLAS_HEADER = (
    "Particle ID,Volume (µm³),Equivalent Diameter (µm),Major Axis Length (µm),Middle Axis Length (µm),"
    "Minor Axis Length (µm),True Sphericity (-),Convexity (-),Flatness (-),Elongation (-),Compactness (-)"
)


def _sand_atlas_csv(path, bom: bool = False):
    path.write_text(
        ("\ufeff" if bom else "") + SAND_ATLAS_HEADER + "\n1,1000,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1\n", encoding="utf-8"
    )
    return path


@pytest.mark.parametrize("bom", [False, True])
def test_the_registry_finds_the_sand_atlas_reader_by_its_header(tmp_path, bom):
    reader = find_table_reader(_sand_atlas_csv(tmp_path / "ottawa.csv", bom))
    assert isinstance(reader, SandAtlasTable) and reader.name == "sand_atlas"
    dna, report = reader.read(tmp_path / "ottawa.csv")
    assert dna.ids == ["1"] and dna["volume"][0] == 1000.0 and dna.units["ellipsoid_a"] == "L"
    assert report["length_unit"] == "µm" and report["metadata"]["sample"] == "ottawa"
    assert {"file", "rows_read", "rows_kept", "dropped", "metadata"} <= set(report)


def test_a_shapeclone_dna_table_and_a_folder_find_no_reader(tmp_path):
    DNA({"roundness": [0.5, 0.6]}, {"roundness": "-"}).to_csv(tmp_path / "dna.csv")
    assert find_table_reader(tmp_path / "dna.csv") is None
    assert find_table_reader(tmp_path) is None  # a folder: no header to sniff, not an error
    assert SandAtlasTable().sniff(tmp_path / "missing.csv") is False


def test_a_broken_table_reader_is_skipped_not_fatal(tmp_path, monkeypatch, caplog):
    real = registry.available

    def with_broken(kind):
        found = real(kind)
        if kind == "tables":
            found = {"aaa_broken": PluginInfo("tables", "aaa_broken", "no_such_module_xyz:Reader", "broken-pkg", "0"), **found}
        return found

    monkeypatch.setattr(registry, "available", with_broken)
    with caplog.at_level(logging.WARNING, logger="shapeclone.io.tables"):
        reader = find_table_reader(_sand_atlas_csv(tmp_path / "t.csv"))
    assert isinstance(reader, SandAtlasTable)
    assert "aaa_broken" in caplog.text


def test_default_run_resolves_through_the_registry():
    path = config.default_config_path()
    assert path.is_file() and path.parent.name == "runs" and path.parts[-3] == "grains"
    assert config.load(None).config.name == "snow-default"  # `shapeclone run` with no config


def test_no_registered_default_run_is_a_clear_config_error(monkeypatch):
    monkeypatch.setattr(registry, "available", lambda kind: {})
    with pytest.raises(ConfigError, match=r"no run configuration named 'default' is registered .*shapeclone run my.yaml"):
        config.default_config_path()


def _dna(n: int = 30, seed: int = 0) -> DNA:
    rng = np.random.default_rng(seed)
    a = rng.uniform(10, 20, n)
    c = a * rng.uniform(0.3, 0.6, n)
    cols = {
        "a": a,
        "b": 0.5 * (a + c),
        "c": c,
        "aspect_ratio": c / a,
        "volume": a * c * c,
        "volume_surface_ratio": c / 6,
        "sphericity": rng.uniform(0.7, 0.9, n),
        "star_shapedness": np.r_[np.ones(n - 3), 0.9, 0.8, 0.7],
    }
    return DNA(cols)


def test_summary_correlates_the_columns_the_descriptors_name_and_prints_their_notes():
    dna = _dna()
    summary = dna_summary(dna, Population(shapes=[]), [PrincipalLengths(), VolumeSurface(), StarShapedness()])
    assert summary["correlation_columns"] == ["aspect_ratio", "c", "volume_surface_ratio", "sphericity"]
    assert summary["population"]["not_star_shaped"] == 3
    text = format_summary(summary, dna)
    assert "3 of 30 shapes are not star-shaped" in text
    # volume_surface_ratio is c / 6 exactly: a correlation of 1.00 in the table
    table = text.split("Pearson correlation:")[1].splitlines()
    row = next(line for line in table if line.strip().startswith("volume_surface_ratio"))
    assert row.split()[2] == "1.00"


def test_summary_of_non_grain_descriptors_carries_no_grain_wording():
    class Size(Descriptor):
        columns = {"size": "L", "mass": "-"}

        def compute(self, shape):
            return {}

    rng = np.random.default_rng(1)
    dna = DNA({"size": rng.uniform(1, 2, 20), "mass": rng.uniform(1, 2, 20), "star_shapedness": np.full(20, 0.5)})
    summary = dna_summary(dna, Population(shapes=[]), [Size()])
    text = format_summary(summary, dna).lower()
    assert summary["correlation_columns"] == [] and summary["notes"] == []
    assert not any(word in text for word in ("thesis", "star-shaped", "grain", "correlation"))


def test_a_simulate_section_names_its_simulator():
    import yaml

    data = config.apply_overrides(
        yaml.safe_load(config.default_config_path().read_text()), ["steps=[extract, simulate]", "simulate.packings=2"]
    )
    with pytest.raises(ConfigError, match="simulate.simulator: required"):
        config.validate(data)
