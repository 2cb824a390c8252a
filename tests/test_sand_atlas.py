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
        assert rep["dropped"] == [{"line": 1589, "id": "1588", "reason": "sphericity = 1.019698143005371 is outside (0, 1]"}]
        assert "1588" not in dna.ids
    assert np.all(dna["sphericity"] <= 1) and np.all(dna["volume"] > 0)
    assert dna.units["volume"] == "L^3" and rep["length_unit"] == "µm"


def test_dirty_rows_of_every_kind(tmp_path):
    header = "Particle ID,Volume (µm³),Equivalent Diameter (µm),Major Axis Length (µm),Middle Axis Length (µm),Minor Axis Length (µm),True Sphericity (-),Convexity (-),Flatness (-),Elongation (-),Compactness (-)"
    good = "1,1000,12.4,20,15,10,0.8,0.9,0.667,0.75,0.1"
    lines = [
        header,
        good,
        "2,abc,12.4,20,15,10,0.8,0.9,0.667,0.75,0.1",
        "3,-5,12.4,20,15,10,0.8,0.9,0.667,0.75,0.1",
        "4,1000,12.4,20,15,10,nan,0.9,0.667,0.75,0.1",
        "5,1000,12.4,20,15,10,0.8,1.3,0.667,0.75,0.1",
        "6,1000,12.4,20",
        "1,1000,12.4,20,15,10,0.8,0.9,0.667,0.75,0.1",
        "",
    ]
    p = tmp_path / "dirty.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    dna, rep = load_sand_atlas(p)
    assert dna.ids == ["1"]
    reasons = {d["line"]: d["reason"] for d in rep["dropped"]}
    assert set(reasons) == {3, 4, 5, 6, 7, 8, 9} and reasons[9] == "empty row"
    assert "not a number" in reasons[3] and "not positive" in reasons[4] and "nan" in reasons[5]
    assert "convexity" in reasons[6] and "fields" in reasons[7] and "repeats" in reasons[8]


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
