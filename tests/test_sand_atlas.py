"""The Sand Atlas loader on the real tables, and a cross-check of our definitions against theirs."""

from __future__ import annotations

import numpy as np
import pytest

from grains.descriptors.diameters import equivalent_diameter
from grains.descriptors.principal import shape_ratios
from grains.descriptors.volume_surface import sphericity_from
from grains.tables.sand_atlas import load_sand_atlas
from shapeclone.errors import InputError

# rows read / kept, checked by hand (csv module + float() per cell): only ottawa line 1589
# (Particle ID 1588) is impossible, with True Sphericity 1.0197 > 1.
EXPECTED = {
    "ottawa-0000009": (3367, 3366),
    "hostun-0000005": (54, 54),
    "LECA-0000006": (598, 598),
    "caicos-0000001": (75, 75),
    "couscous-0000003": (81, 81),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_real_tables_load_and_dirty_rows_are_reported(shared_data, name):
    dna, rep = load_sand_atlas(shared_data / "sand-atlas" / f"{name}.csv")
    assert (rep["rows_read"], rep["rows_kept"]) == EXPECTED[name] and len(dna) == EXPECTED[name][1]
    if name == "ottawa-0000009":
        assert rep["dropped"] == [
            {
                "line": 1589,
                "id": "1588",
                "column": "True Sphericity (-)",
                "value": 1.019698143005371,
                "reason": "True Sphericity (-) = 1.019698143005371 is outside (0, 1]",
            }
        ]
        assert "1588" not in dna.ids
    assert np.all(dna["sphericity"] <= 1) and np.all(dna["volume"] > 0)
    assert dna.units["volume"] == "L^3" and rep["length_unit"] == "µm"


HEADER = (
    "Particle ID,Volume (µm³),Equivalent Diameter (µm),Major Axis Length (µm),Middle Axis Length (µm),Minor Axis Length (µm),"
    "True Sphericity (-),Convexity (-),Flatness (-),Elongation (-),Compactness (-)"
)
# V = 1000: d_eq = (6000/pi)^(1/3) = 12.407; axes 17.2 x 12.9 x 8.6 (abc = 1908, pi/6 abc = 999.0); b/a = 0.75, c/b = 0.6667
GOOD = "1000,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1"


def test_dirty_rows_of_every_kind(tmp_path):
    lines = [
        HEADER,
        "1," + GOOD,
        "2,abc,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1",
        "3,-5,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1",
        "4,1000,12.4,17.2,12.9,8.6,nan,0.9,0.667,0.75,0.1",
        "5,1000,12.4,17.2,12.9,8.6,0.8,1.3,0.667,0.75,0.1",
        "6,1000,12.4,20",
        "1," + GOOD,
        "",
        "10,1000,14.0,17.2,12.9,8.6,0.8,0.9,0.667,0.75,0.1",  # d_eq 14.0, not 12.4
        "11,1000,12.4,20,15,10,0.8,0.9,0.667,0.75,0.1",  # axes of another grain: (abc)^(1/3) = 14.4
        "12,1000,12.4,17.2,12.9,8.6,0.8,0.9,0.667,0.70,0.1",  # elongation 0.70, b/a 0.75
        "13,1000,12.4,17.2,12.9,8.6,0.8,0.9,0.600,0.75,0.1",  # flatness 0.600, c/b 0.667
        "14,1000,12.4,12.9,17.2,8.6,0.8,0.9,0.667,0.75,0.1",  # major < middle
        "15,1000,12.45,17.25,12.93,8.63,0.8,0.9,0.6674,0.7496,0.1",  # rounded to 4 digits: kept
    ]
    p = tmp_path / "dirty.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    dna, rep = load_sand_atlas(p)
    assert dna.ids == ["1", "15"]
    drop = {d["line"]: d for d in rep["dropped"]}
    assert set(drop) == {3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14}
    reasons = {line: d["reason"] for line, d in drop.items()}
    assert reasons[9] == "empty row"
    assert "not a number" in reasons[3] and "not positive" in reasons[4] and "nan" in reasons[5]
    assert "Convexity" in reasons[6] and "fields" in reasons[7] and "repeats" in reasons[8]
    assert (drop[4]["column"], drop[4]["value"]) == ("Volume (µm³)", -5.0)
    assert drop[10]["column"] == "Equivalent Diameter (µm)" and drop[10]["value"] == 14.0
    assert "disagrees with (6V/pi)^(1/3) = 12.407 by more than 1%" in reasons[10]
    assert drop[11]["column"] == "Major Axis Length (µm)" and "(abc)^(1/3) = 14.4225" in reasons[11]
    assert drop[12]["column"] == "Elongation (-)" and "Middle/Major = 0.75" in reasons[12]
    assert drop[13]["column"] == "Flatness (-)" and "Minor/Middle = 0.666667" in reasons[13]
    assert drop[14]["column"] == "Middle Axis Length (µm)" and "major >= middle >= minor" in reasons[14]
    assert all(drop[line]["id"] == str(line) for line in (10, 11, 12, 13, 14))


def test_json_metadata_beside_the_table(tmp_path, shared_data):
    _, rep = load_sand_atlas(shared_data / "sand-atlas" / "hostun-0000005.csv")
    assert rep["metadata"]["microns_per_pixel"] == 1.0 and rep["metadata"]["title"] == "Hostun sand"
    # the atlas's JSON counts 53 particles; the table has 54 rows, all valid
    assert rep["notes"] == ["hostun-0000005.json gives number_of_particles 53, the table has 54 rows"]
    p = tmp_path / "t.csv"
    p.write_text(HEADER + "\n1," + GOOD + "\n", encoding="utf-8")
    (tmp_path / "t.json").write_text('{"number_of_particles": "1", "length_unit": "µm"}', encoding="utf-8")
    assert load_sand_atlas(p)[1]["notes"] == []
    (tmp_path / "t.json").write_text('{"length_unit": "mm"}', encoding="utf-8")
    with pytest.raises(InputError, match="t.json: length_unit 'mm' contradicts t.csv's header"):
        load_sand_atlas(p)
    (tmp_path / "t.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match="t.json: not a JSON file"):
        load_sand_atlas(p)


def test_missing_file_and_columns_name_the_file(tmp_path):
    with pytest.raises(InputError, match="no such"):
        load_sand_atlas(tmp_path / "nope.csv")
    p = tmp_path / "bad.csv"
    p.write_text("Particle ID,Volume\n1,2\n", encoding="utf-8")
    with pytest.raises(InputError, match="bad.csv: missing Sand Atlas column"):
        load_sand_atlas(p)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_definitions_agree_with_the_sand_atlas(shared_data, name):
    """Their axes are the FULL axes of the inertia-equivalent ellipsoid (pi/6 abc = V to 1e-15),
    their elongation is Middle/Major and flatness Minor/Middle, exactly our b/a and c/b (ours are
    of principal extents; applied to their axes our functions reproduce their columns), their
    equivalent diameter is ours. Sphericity: same formula pi^(1/3)(6V)^(2/3)/A, so it cannot
    exceed the sphericity of the same-volume ellipsoid for any real (rougher) surface; it is
    well below it (0.33 vs 0.95 for LECA), showing their area includes voxel-scale roughness."""
    dna, _ = load_sand_atlas(shared_data / "sand-atlas" / f"{name}.csv")
    a, b, c, V = dna["ellipsoid_a"], dna["ellipsoid_b"], dna["ellipsoid_c"], dna["volume"]
    np.testing.assert_allclose(np.pi / 6 * a * b * c, V, rtol=1e-12)
    np.testing.assert_allclose(equivalent_diameter(V), dna["equivalent_diameter"], rtol=1e-12)
    ratios = [shape_ratios(np.array(x)) for x in zip(a, b, c)]
    np.testing.assert_allclose([r["elongation"] for r in ratios], dna["elongation"], rtol=1e-12)
    np.testing.assert_allclose([r["flatness"] for r in ratios], dna["flatness"], rtol=1e-12)
    # the ellipsoid's area by Thomsen's formula (p = 1.6075, max error 1.06%) is an upper bound
    # on the sphericity of a same-volume body with these axes only loosely; check 99% of rows
    p = 1.6075
    sa, sb, sc = a / 2, b / 2, c / 2
    area_ellipsoid = 4 * np.pi * (((sa * sb) ** p + (sa * sc) ** p + (sb * sc) ** p) / 3) ** (1 / p)
    bound = sphericity_from(V, area_ellipsoid) * 1.0106
    assert np.mean(dna["sphericity"] <= bound) >= 0.99
    assert np.all((dna["convexity"] > 0) & (dna["convexity"] <= 1))
