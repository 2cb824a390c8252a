"""shapeclone.report: statistics against scipy/numpy and analytic results; the report's files."""

from __future__ import annotations

import base64
import csv
import html
import json
import logging
import re
import struct
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy import stats

from shapeclone.errors import InputError
from shapeclone.interfaces import ReportContribution, ReportSection, SectionContent, VerdictItem
from shapeclone.population import DNA
from shapeclone.report import compare, write_report
from shapeclone.report.figures import DPI, HISTOGRAM_SIZE
from shapeclone.shape import Shape


def synthetic_dna(rng: np.random.Generator, n: int, shift: float = 0.0) -> DNA:
    """Correlated grain-like columns: flatness follows aspect ratio, volume follows diameter."""
    d = np.exp(rng.uniform(np.log(1.0), np.log(4.0), n))
    ar = rng.normal(1.5 + shift, 0.2, n)
    return DNA(
        {
            "equivalent_diameter": d,
            "aspect_ratio": ar,
            "flatness": 0.8 - 0.3 * ar + rng.normal(0, 0.05, n),
            "volume": np.pi / 6 * d**3,
            "roundness": rng.uniform(0.2, 0.8, n),
        },
        {"equivalent_diameter": "L", "volume": "L^3"},
    )


# -- statistics ------------------------------------------------------------------------------
def test_descriptor_statistics_match_numpy_and_scipy(rng):
    x, y = rng.normal(2.0, 0.5, 300), rng.gamma(4.0, 0.55, 250)
    c = compare(DNA({"v": x}), DNA({"v": y}), n_boot=500, rng=rng)
    r = c.descriptors["v"]
    assert r["mean_a"] == pytest.approx(np.mean(x)) and r["mean_b"] == pytest.approx(np.mean(y))
    assert r["std_a"] == pytest.approx(np.std(x, ddof=1)) and r["std_b"] == pytest.approx(np.std(y, ddof=1))
    assert r["median_a"] == pytest.approx(np.median(x)) and r["median_b"] == pytest.approx(np.median(y))
    assert r["mean_error_pct"] == pytest.approx(100 * (np.mean(y) - np.mean(x)) / np.mean(x))
    assert r["std_error_pct"] == pytest.approx(100 * (np.std(y, ddof=1) - np.std(x, ddof=1)) / np.std(x, ddof=1))
    ks = stats.ks_2samp(y, x)
    assert r["ks_statistic"] == pytest.approx(ks.statistic) and r["ks_pvalue"] == pytest.approx(ks.pvalue)
    assert r["wasserstein"] == pytest.approx(stats.wasserstein_distance(x, y))
    # bootstrap 95 % interval of the mean of N(2, 0.5), n=300: contains the mean, half-width ~1.96*0.5/sqrt(300)
    lo, hi = r["mean_a_ci_low"], r["mean_a_ci_high"]
    assert lo < np.mean(x) < hi
    assert (hi - lo) / 2 == pytest.approx(1.96 * 0.5 / np.sqrt(300), rel=0.2)
    # and of the std: half-width ~1.96*sigma/sqrt(2(n-1)) for a normal sample
    lo, hi = r["std_a_ci_low"], r["std_a_ci_high"]
    assert lo < np.std(x, ddof=1) < hi
    assert (hi - lo) / 2 == pytest.approx(1.96 * 0.5 / np.sqrt(2 * 299), rel=0.25)


def test_population_against_itself_is_a_perfect_match(rng):
    a = synthetic_dna(rng, 400)
    c = compare(a, a, n_boot=200, rng=rng)
    assert c.columns == a.names
    for row in c.descriptors.values():
        assert row["mean_error_pct"] == 0 and row["std_error_pct"] == 0
        assert row["ks_statistic"] == 0 and row["ks_pvalue"] == 1
        assert row["wasserstein"] == 0
        assert row["mean_within_noise"] and row["std_within_noise"]
    for mats in c.correlation.values():
        assert np.array_equal(mats["difference"], np.zeros_like(mats["difference"]))
    assert all(v == 0 for v in c.contributions["gradation"].data["columns"]["equivalent_diameter"]["errors_pct"].values())
    v = c.verdict()
    assert v["matched"] and v["outside"] == [] and v["rejected"] == []
    assert v["tested_bands"] == 2 * len(c.columns) + len(c.columns) * (len(c.columns) - 1) // 2 + 5 * 1  # + D10..Cc


def test_one_sigma_shift_gives_the_analytic_ks_and_leaves_the_noise_band(rng):
    n, mu, sigma = 500, 10.0, 1.0
    a, b = DNA({"v": rng.normal(mu, sigma, n)}), DNA({"v": rng.normal(mu + sigma, sigma, n)})
    r = compare(a, b, n_boot=1000, rng=rng).descriptors["v"]
    # sup|Phi(x) - Phi(x-1)| = 2 Phi(0.5) - 1; two samples of 500 scatter the statistic by ~0.03
    assert r["ks_statistic"] == pytest.approx(2 * stats.norm.cdf(0.5) - 1, abs=0.06)
    assert r["ks_pvalue"] < 1e-6
    assert r["wasserstein"] == pytest.approx(sigma, abs=0.15)  # W1 of a pure shift is the shift
    assert r["mean_error_pct"] == pytest.approx(10.0, abs=1.5)
    # noise alone: the mean error of two N(10,1) samples of 500 has sd 100*sqrt(2/500)/10 = 0.632 %,
    # so 95 % of |errors| lie below 1.96*0.632 = 1.24 %; the std error has sd 100/sqrt(n) = 4.47 %
    assert r["mean_error_noise_abs_pct"] == pytest.approx(1.96 * 100 * np.sqrt(2 / n) / mu, rel=0.15)
    assert r["std_error_noise_abs_pct"] == pytest.approx(1.96 * 100 / np.sqrt(n), rel=0.2)
    assert r["mean_error_noise_low_pct"] < 0 < r["mean_error_noise_high_pct"]
    assert not r["mean_within_noise"]


def test_dirty_rows_are_dropped_and_noted(rng):
    x = rng.normal(1.0, 0.1, 50)
    x[[3, 7]] = np.nan
    x[9] = np.inf
    c = compare(
        DNA({"v": x, "w": rng.normal(size=50)}),
        DNA({"v": rng.normal(1.0, 0.1, 40), "w": rng.normal(size=40)}),
        n_boot=100,
        rng=rng,
    )
    assert c.descriptors["v"]["n_a"] == 47
    assert c.descriptors["v"]["mean_a"] == pytest.approx(np.mean(x[np.isfinite(x)]))
    assert any("dropped 3 non-finite" in note for note in c.notes)
    assert c.correlated_values[0].shape == (47, 2)


def test_bad_input_names_the_column():
    a, b = DNA({"v": [1.0, 2.0, 3.0]}), DNA({"w": [1.0, 2.0, 3.0]})
    with pytest.raises(InputError, match="share no numeric column"):
        compare(a, b)
    with pytest.raises(InputError, match=r"column 'v' is not in table b"):
        compare(a, b, columns=["v"])


# -- the written report ----------------------------------------------------------------------
def png_size(path_or_bytes) -> tuple[int, int]:
    data = path_or_bytes if isinstance(path_or_bytes, bytes) else Path(path_or_bytes).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


class ReportParser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.tables, self.ids, self.rows = {}, {}, set(), {}
        self._table, self.manifest, self._in_manifest = None, "", False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "img":
            self.images[a.get("data-figure")] = a["src"]
        if tag == "table":
            self._table = a["id"]
            self.tables[a["id"]] = int(a["data-rows"])
            self.rows[a["id"]] = 0
        if tag == "tr" and self._table:
            self.rows[self._table] += 1
        if tag == "script" and a.get("id") == "report-manifest":
            self._in_manifest = True

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        if tag == "script":
            self._in_manifest = False

    def handle_data(self, data):
        if self._in_manifest:
            self.manifest += data


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    rng = np.random.default_rng(7)
    comp = compare(synthetic_dna(rng, 150), synthetic_dna(rng, 120, 0.1), n_boot=100, rng=rng, length_unit="mm")
    shapes_a = [Shape(mesh=trimesh.creation.icosphere(2, radius=1.0)), Shape(mesh=trimesh.creation.box((2.0, 1.0, 0.5)))]
    shapes_b = [Shape(mesh=trimesh.creation.icosphere(1, radius=0.9).apply_scale((1.4, 1.0, 0.8)))]
    out = tmp_path_factory.mktemp("report")
    index = write_report(
        comp,
        out,
        shapes_a,
        shapes_b,
        config={"sampler": {"name": "gaussian_copula", "bins": 50}},
        seed=42,
        timings={"clone": 1.25},
        extra_sections=[
            {"title": "Mechanical test", "text": "peak friction angle", "tables": {"triaxial": [{"phi_peak_deg": 38.2}]}}
        ],
        formats=("png", "svg"),
    )
    return comp, index


@pytest.mark.slow
def test_report_lists_and_contains_every_figure_and_table(report):
    comp, index = report
    out = index.parent
    p = ReportParser()
    p.feed(index.read_text())
    manifest = json.loads(p.manifest)
    assert manifest == json.loads((out / "manifest.json").read_text())
    expected_figures = {f"histogram_{c}" for c in comp.columns} | {
        "gradation_equivalent_diameter",
        "correlation_pearson",
        "correlation_spearman",
        "scatter_pairs",
        "gallery",
    }
    assert set(manifest["figures"]) == expected_figures == set(p.images)
    for name, src in p.images.items():
        assert src.startswith("data:image/png;base64,")
        embedded = base64.b64decode(src.split(",", 1)[1])
        assert embedded == (out / manifest["figures"][name]["png"]).read_bytes()
        assert (out / manifest["figures"][name]["svg"]).read_text().lstrip().startswith(("<?xml", "<svg"))
    assert {f"table-{t}" for t in manifest["tables"]} == set(p.tables)
    for tid, n in p.tables.items():
        assert p.rows[tid] == n + 1  # header row + data rows
    assert p.tables["table-descriptors"] == len(comp.columns)
    assert p.tables["table-extra0_triaxial"] == 1
    assert {
        "verdict",
        "summary",
        "section-gradation-0",
        "section-thesis_tables-0",
        "correlation",
        "gallery",
        "provenance",
        "config",
        "image-check",
    } <= p.ids
    text = index.read_text()
    assert "gaussian_copula" in text and ">42<" in text and "peak friction angle" in text
    assert (out / "config.yaml").read_text().startswith("sampler:")


@pytest.mark.slow
def test_report_figures_are_images_of_the_expected_size(report):
    import matplotlib.image

    _, index = report
    figs = index.parent / "figures"
    assert png_size(figs / "histogram_aspect_ratio.png") == (round(HISTOGRAM_SIZE[0] * DPI), round(HISTOGRAM_SIZE[1] * DPI))
    from grains.report.figures import GRADATION_SIZE

    assert png_size(figs / "gradation_equivalent_diameter.png") == (
        round(GRADATION_SIZE[0] * DPI),
        round(GRADATION_SIZE[1] * DPI),
    )
    for png in figs.glob("*.png"):
        pixels = matplotlib.image.imread(png)
        assert pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert pixels[..., :3].std() > 0.05, f"{png.name} is blank"
    gallery = matplotlib.image.imread(figs / "gallery.png")[..., :3]
    # the parents row is drawn in blue, the clones row in red: both rows hold shaded pixels
    top, bottom = gallery[: gallery.shape[0] // 2], gallery[gallery.shape[0] // 2 :]
    assert (top[..., 2] > top[..., 0] + 0.2).sum() > 1000
    assert (bottom[..., 0] > bottom[..., 2] + 0.2).sum() > 500


@pytest.mark.slow
def test_report_tables_as_csv_and_json_round_trip(report):
    comp, index = report
    out = index.parent
    data = json.loads((out / "comparison.json").read_text())
    assert data["labels"] == ["parents", "clones"] and data["sizes"] == {"parents": 150, "clones": 120}
    rows = {r["descriptor"]: r for r in data["tables"]["descriptors"]}
    assert rows["aspect_ratio"]["ks_pvalue"] == pytest.approx(comp.descriptors["aspect_ratio"]["ks_pvalue"])
    t4 = {r["descriptor"]: r for r in data["tables"]["thesis_table4_mean_errors"]}
    assert t4["flatness"]["thesis_gsc2_pct"] is None  # nan -> null
    assert np.asarray(data["correlation_matrices"]["pearson"]["a"]).shape == (len(comp.correlation_columns),) * 2
    with open(out / "tables" / "descriptors.csv", newline="") as fh:
        csv_rows = {r["descriptor"]: r for r in csv.DictReader(fh)}
    assert float(csv_rows["volume"]["mean_b"]) == comp.descriptors["volume"]["mean_b"]
    assert {p.stem for p in (out / "tables").glob("*.csv")} >= set(comp.tables)


# -- real data -------------------------------------------------------------------------------
SAND_ATLAS_COLUMNS = {
    "Volume (µm³)": ("volume", "L^3"),
    "Equivalent Diameter (µm)": ("equivalent_diameter", "L"),
    "True Sphericity (-)": ("sphericity", "-"),
    "Convexity (-)": ("convexity", "-"),
    "Flatness (-)": ("flatness", "-"),
    "Elongation (-)": ("elongation", "-"),
}


def load_sand_atlas(path: Path) -> DNA:
    """A sand-atlas per-grain table as DNA (unparsable cells become nan, which compare drops)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))

    def number(text):
        try:
            return float(text)
        except (TypeError, ValueError):
            return np.nan

    return DNA(
        {name: [number(r.get(head)) for r in rows] for head, (name, _) in SAND_ATLAS_COLUMNS.items()},
        {name: unit for name, unit in SAND_ATLAS_COLUMNS.values()},
        ids=[r["Particle ID"] for r in rows],
    )


@pytest.mark.slow
def test_real_sand_halves_are_within_noise_and_two_sands_are_not(shared_data):
    ottawa = load_sand_atlas(shared_data / "sand-atlas" / "ottawa-0000009.csv")
    hostun = load_sand_atlas(shared_data / "sand-atlas" / "hostun-0000005.csv")
    assert len(ottawa) == 3367
    order = np.random.default_rng(0).permutation(len(ottawa))
    halves = compare(ottawa.subset(order[::2]), ottawa.subset(order[1::2]), n_boot=500, rng=np.random.default_rng(1))
    # two random halves of one sand are one population: measured once (seeds 0/1), every mean and std
    # error lies inside its sampling-noise band (largest: volume mean +1.1 % vs a ~1.8 % band)
    for c, row in halves.descriptors.items():
        assert row["mean_within_noise"] and row["std_within_noise"], c
    assert abs(halves.contributions["gradation"].data["columns"]["equivalent_diameter"]["errors_pct"]["Cu"]) < 2.0
    # rounded Ottawa against angular Hostun: the sphericity and convexity distributions barely overlap
    # (measured KS 0.945 and 0.955, p ~ 1e-65); hostun grains are also ~31 % smaller in equivalent diameter
    two = compare(ottawa, hostun, labels=("ottawa", "hostun"), n_boot=100, rng=np.random.default_rng(1))
    for c in ("sphericity", "convexity"):
        assert two.descriptors[c]["ks_statistic"] > 0.9 and two.descriptors[c]["ks_pvalue"] < 1e-50
    assert two.descriptors["equivalent_diameter"]["mean_error_pct"] == pytest.approx(-31.4, abs=0.5)
    assert not two.descriptors["equivalent_diameter"]["mean_within_noise"]


@pytest.mark.slow
def test_svg_only_report_embeds_svg_and_bad_formats_are_refused(tmp_path, rng):
    comp = compare(
        DNA({"x": rng.normal(size=60), "y": rng.normal(size=60)}),
        DNA({"x": rng.normal(size=50), "y": rng.normal(size=50)}),
        n_boot=50,
        rng=rng,
    )
    with pytest.raises(InputError, match="formats must be"):
        write_report(comp, tmp_path / "bad", formats=("jpg",))
    index = write_report(comp, tmp_path / "svg", formats=("svg",))
    p = ReportParser()
    p.feed(index.read_text())
    assert set(p.images) == {"histogram_x", "histogram_y", "correlation_pearson", "correlation_spearman"}
    assert all(src.startswith("data:image/svg+xml;base64,") for src in p.images.values())
    assert not list((tmp_path / "svg" / "figures").glob("*.png"))
    assert not any(i.startswith("section-") for i in p.ids) and "gallery" not in p.ids  # no diameter column, no shapes


def test_correlation_matrices_match_scipy(rng):
    a = synthetic_dna(rng, 300)
    c = compare(a, synthetic_dna(rng, 200, 0.1), n_boot=50, rng=rng)
    X = a.matrix(c.correlation_columns)
    assert np.allclose(c.correlation["pearson"]["a"], np.corrcoef(X, rowvar=False))
    assert np.allclose(c.correlation["spearman"]["a"], stats.spearmanr(X).statistic)
    diff = c.correlation["spearman"]["b"] - c.correlation["spearman"]["a"]
    assert np.array_equal(c.correlation["spearman"]["difference"], diff)
    # the designed pairs: flatness = 0.8 - 0.3 aspect_ratio + noise, volume a monotone function of diameter
    pairs = {(p[0], p[1]): p[2] for p in c.correlated_pairs(0.3)}
    assert pairs[("aspect_ratio", "flatness")] < -0.7
    assert c.correlation["spearman"]["a"][0, c.correlation_columns.index("volume")] == pytest.approx(1.0)
    two = compare(DNA({"x": X[:, 0], "y": X[:, 1]}), DNA({"x": X[:, 0], "y": X[:, 1]}), n_boot=20, rng=rng)
    assert two.correlation["spearman"]["a"].shape == (2, 2)
    assert two.correlation["spearman"]["a"][0, 1] == pytest.approx(stats.spearmanr(X[:, 0], X[:, 1]).statistic)


# -- verdict, units, config, overwrite, plugins ----------------------------------------------
def test_correlation_noise_band_has_the_analytic_width(rng):
    # sample r of a bivariate normal has sd (1 - rho²)/sqrt(n); the change between two samples of
    # n_a and n_b drawn from one population has sd (1 - rho²) sqrt(1/n_a + 1/n_b), 95 % of |change| below 1.96 sd
    from shapeclone.report.stats import correlation_noise

    n_a, n_b = 600, 400
    for rho in (0.0, 0.8):
        X = rng.multivariate_normal([0, 0], [[1, rho], [rho, 1]], n_a)
        band = correlation_noise(X, n_b, "pearson", 2000, rng)
        assert band[0, 1] == band[1, 0]
        assert band[0, 1] == pytest.approx(1.96 * (1 - rho**2) * np.sqrt(1 / n_a + 1 / n_b), rel=0.15)
        assert band[0, 0] == pytest.approx(0.0, abs=1e-9)  # r(x, x) is 1 in every sample


def test_resampled_ranks_equal_scipy_rankdata_with_ties(rng):
    """The Spearman band's ranks by counting equal scipy's average ranks of each resample, ties
    from drawing a row twice and ties in the sample itself (a rounded column) included."""
    from scipy import stats

    from shapeclone.report.stats import _dense_ranks, resampled_ranks

    X = rng.normal(size=(89, 6))
    X[:, 2] = np.round(X[:, 2])  # a handful of distinct values
    idx = rng.integers(0, 89, (40, 300))
    np.testing.assert_array_equal(resampled_ranks(_dense_ranks(X), idx), stats.rankdata(X[idx], axis=1))


@pytest.mark.slow
def test_verdict_names_what_falls_outside_in_the_box_and_the_json(report):
    comp, index = report
    data = json.loads((index.parent / "comparison.json").read_text())
    v = data["verdict"]
    assert set(v) >= {"matched", "outside", "rejected"} and v["matched"] is False
    outside = {e["figure"]: e for e in v["outside"]}
    # b's aspect ratio is shifted by 0.1 (≈ +6.7 % of 1.5) against a noise band of a few %
    row = comp.descriptors["aspect_ratio"]
    assert outside["aspect_ratio mean"]["value"] == pytest.approx(row["mean_error_pct"])
    assert outside["aspect_ratio mean"]["band"] == pytest.approx(
        [-row["mean_error_noise_abs_pct"], row["mean_error_noise_abs_pct"]]
    )
    assert abs(outside["aspect_ratio mean"]["value"]) > outside["aspect_ratio mean"]["band"][1]
    for e in v["outside"] + v["rejected"]:
        assert set(e) == {"figure", "value", "band", "unit", "test"}
    rejected = {e["test"]: e for e in v["rejected"] if e["figure"].startswith("aspect_ratio distribution")}
    assert rejected["ks"]["value"] == pytest.approx(row["ks_pvalue"]) and row["ks_pvalue"] < 0.05
    assert rejected["ad"]["value"] == pytest.approx(row["ad_pvalue"]) and row["ad_pvalue"] < 0.05
    # every figure that is inside its band is not listed
    assert "roundness mean" not in outside and comp.descriptors["roundness"]["mean_within_noise"]
    text = index.read_text()
    assert text.index('id="verdict"') < text.index('id="contents"') < text.index('id="summary"')
    assert 'data-matched="false"' in text and "aspect_ratio mean: +" in text


@pytest.mark.slow
def test_units_print_as_the_length_unit(report):
    from shapeclone.report.figures import histogram_figure

    comp, index = report
    out = index.parent
    data = json.loads((out / "comparison.json").read_text())
    assert data["units"]["equivalent_diameter"] == "mm" and data["units"]["volume"] == "mm^3" and data["length_unit"] == "mm"
    rows = {r["descriptor"]: r for r in data["tables"]["descriptors"]}
    assert rows["volume"]["unit"] == "mm^3" and rows["aspect_ratio"]["unit"] == "-"
    assert histogram_figure(comp, "volume").axes[0].get_xlabel() == "volume [mm^3]"
    text = index.read_text()
    assert "mm^3" in text and ">L<" not in text and "L^3" not in text
    assert not any(e.get("unit") in ("L", "L^3") for e in data["tables"]["summary"])


def test_length_unit_replaces_only_the_placeholder():
    from shapeclone.report.stats import physical_unit

    assert physical_unit("L^2", "mm") == "mm^2" and physical_unit("L", "µm") == "µm"
    assert physical_unit("-", "mm") == "-" and physical_unit("L^3", None) == "L" + "^3"
    assert physical_unit("Lux/L", "mm") == "Lux/mm"


@pytest.mark.slow
def test_a_report_on_objects_that_are_not_grains_has_no_grain_section(tmp_path, rng):
    def table(n):
        return DNA(
            {"length": rng.lognormal(0, 0.3, n), "area": rng.lognormal(1, 0.3, n), "brightness": rng.normal(5, 1, n)},
            {"length": "L", "area": "L^2", "brightness": "-"},
        )

    comp = compare(table(150), table(140), labels=("cells", "simulated"), n_boot=100, rng=rng, length_unit="µm")
    assert comp.contributions == {}
    index = write_report(comp, tmp_path / "r", formats=("png",))
    text = re.sub(r'src="data:[^"]*"', "", index.read_text()).lower()  # the words, not the images' base64
    for word in ("thesis", "gradation", "triaxial", "grain", "gsc"):
        assert word not in text, word
    data = json.loads((tmp_path / "r" / "comparison.json").read_text())
    assert set(data["tables"]) == {"summary", "descriptors", "correlations"} and data["sections"] == {}
    assert data["units"] == {"length": "µm", "area": "µm^2", "brightness": "-"}


def test_config_block_is_yaml_that_loads_back_and_validates(tmp_path, rng):
    from shapeclone import config

    cfg = config.read_yaml(config.default_config_path())
    comp = compare(DNA({"x": rng.normal(size=40)}), DNA({"x": rng.normal(size=30)}), n_boot=20, rng=rng)
    for i, given in enumerate((cfg, yaml.safe_dump(cfg, sort_keys=False))):  # a mapping, or the run's YAML text
        index = write_report(comp, tmp_path / f"r{i}", config=given, formats=("svg",))
        written = (tmp_path / f"r{i}" / "config.yaml").read_text()
        assert yaml.safe_load(written) == cfg
        config.validate(yaml.safe_load(written))
        block = re.search(r'<pre id="config">(.*?)</pre>', index.read_text(), re.S).group(1)
        assert yaml.safe_load(html.unescape(block)) == cfg


@pytest.mark.slow
def test_a_report_is_not_overwritten_without_overwrite_and_then_replaced_whole(tmp_path, rng):
    big = compare(
        DNA({"x": rng.normal(size=40), "y": rng.normal(size=40)}),
        DNA({"x": rng.normal(size=30), "y": rng.normal(size=30)}),
        n_boot=20,
        rng=rng,
    )
    small = compare(DNA({"z": rng.normal(size=40)}), DNA({"z": rng.normal(size=30)}), n_boot=20, rng=rng)
    out = tmp_path / "r"
    write_report(big, out, config={"a": 1}, formats=("png",))
    with pytest.raises(InputError, match=r"already holds a report \(index.html\); pass --force"):
        write_report(small, out, formats=("png",))
    assert (out / "figures" / "histogram_x.png").exists()  # the refused call changed nothing
    write_report(small, out, formats=("png",), overwrite=True)
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["histogram_z.png"]
    assert not (out / "config.yaml").exists() and not (out / "tables" / "correlations.csv").read_text().strip().count("\n")


def test_figure_rendering_logs_a_heartbeat(tmp_path, rng, caplog):
    comp = compare(
        DNA({"x": rng.normal(size=40), "y": rng.normal(size=40)}),
        DNA({"x": rng.normal(size=30), "y": rng.normal(size=30)}),
        n_boot=20,
        rng=rng,
    )
    with caplog.at_level(logging.INFO, logger="shapeclone.report"):
        write_report(comp, tmp_path / "r", formats=("png",))
    msgs = [r.getMessage() for r in caplog.records if r.name == "shapeclone.report.html"]
    assert "report: 2 histograms ..." in msgs and any(m.startswith("report: 2 histograms done in") for m in msgs)
    assert any(m.startswith("report: correlation figures done in") for m in msgs)


class _Sizes(ReportSection):
    """A third-party section: the ratio of the two populations' total of column ``x``."""

    def applies(self, comparison):
        return "x" in comparison.descriptors

    def contribute(self, comparison, rng):
        ta, tb = float(np.sum(comparison.dna_a["x"])), float(np.sum(comparison.dna_b["x"]))
        item = VerdictItem("total x ratio", tb / ta, (0.9, 1.1), 0.9 <= tb / ta <= 1.1, unit="")
        return ReportContribution(
            sections=[SectionContent("Totals", "Sum of x.", {"totals": [{"a": ta, "b": tb}]})],
            summary_rows=[{"figure": "total x", "a": ta, "b": tb}],
            verdict=[item],
            data={"ratio": tb / ta},
        )


class _Broken(ReportSection):
    def contribute(self, comparison, rng):
        raise RuntimeError("boom")


def test_a_section_plugin_adds_sections_summary_rows_and_verdict_items(tmp_path, monkeypatch):
    a, b = DNA({"x": np.arange(1.0, 41.0)}), DNA({"x": 2 * np.arange(1.0, 41.0)})
    comp = compare(a, b, n_boot=20, rng=0, sections=[_Sizes()])
    assert comp.contributions["_Sizes"].data == {"ratio": 2.0}
    v = comp.verdict()
    assert {"figure": "total x ratio", "value": 2.0, "band": [0.9, 1.1], "unit": "", "test": "noise"} in v["outside"]
    assert comp.summary_table()[-1] == {"figure": "total x", "a": 820.0, "b": 1640.0}
    index = write_report(comp, tmp_path / "r", formats=("svg",))
    assert 'id="table-totals"' in index.read_text() and "total x ratio: +2" in index.read_text()
    with pytest.raises(RuntimeError, match="boom"):  # passed explicitly: its error is the caller's
        compare(a, b, n_boot=20, sections=[_Broken()])
    from shapeclone.report import sections

    monkeypatch.setattr(sections, "discovered_sections", lambda notes: [_Broken(), _Sizes()])
    found = compare(a, b, n_boot=20)  # found by discovery: a broken plugin is left out, with a note
    assert list(found.contributions) == ["_Sizes"]
    assert any("'_Broken' failed and is left out: RuntimeError: boom" in n for n in found.notes)


def test_the_core_mechanics_section_is_generic():
    from shapeclone.interfaces import SimulationResult
    from shapeclone.mechanics import summarize_runs
    from shapeclone.report.mechanics import mechanics_section

    runs = {
        "a": [SimulationResult(scalars={"drag": 1.0}), SimulationResult(scalars={"drag": 3.0})],
        "b": [SimulationResult(scalars={"drag": 11.0}), SimulationResult(scalars={"drag": 13.0})],
    }
    sec = mechanics_section(summarize_runs(runs))
    assert sec["title"] == "Simulation" and "triaxial" not in str(sec).lower()
    rows = sec["tables"]["mechanics_means_ci"]
    assert rows[0] == {"population": "a", "runs": 2, "drag": "2 [-10.7, 14.7]"}  # 2 ± t(0.975, 1)·sqrt(2)/sqrt(2)
    assert "b − a: zero is outside the 95 % interval of drag." in sec["text"]


def test_verdict_line_for_the_terminal():
    from shapeclone.report.verdict import verdict_line

    ok = {"matched": True, "outside": [], "rejected": [], "tested_bands": 12, "tested_ks": 4, "tested_ad": 4}
    assert verdict_line(ok) == "verdict: matched (12 figures within their noise bands, no KS or AD rejection)"
    bad = {**ok, "matched": False, "outside": [{"figure": f"f{i}"} for i in range(6)], "rejected": [{"figure": "g"}]}
    assert verdict_line(bad) == (
        "verdict: not matched: 6 of 12 figures outside their noise bands, 1 of 8 distribution tests "
        "(KS, AD) rejected (f0, f1, f2, f3, f4, … (2 more))"
    )


def test_a_pile_up_at_a_bound_gets_a_share_figure_and_a_finite_band():
    """Star-shapedness-like values: 40 % at exactly 1, the rest spread below. A copy drawn from the
    same law is matched; one with every value at the bound fails the share (and KS/AD), not only a
    relative std error whose reference collapses in resamples."""
    rng = np.random.default_rng(3)

    def draw(n, share):
        x = 1 - rng.exponential(0.01, n)
        x[rng.random(n) < share] = 1.0
        return x

    a = DNA({"s": draw(90, 0.4)})
    like = compare(a, DNA({"s": draw(300, 0.4)}), n_boot=400, rng=1)
    row = like.descriptors["s"]
    assert row["bound"] == 1.0 and 30 < row["bound_share_a_pct"] < 50
    # two-sample binomial noise of a share near 40 % with n = 90 and 300: 1.96·sqrt(.24/90 + .24/300) ≈ 11.5 pp
    assert 7 < row["bound_share_noise_abs_pp"] < 17 and row["bound_share_within_noise"]
    assert row["std_error_noise_abs_pct"] < 60
    piled = compare(a, DNA({"s": np.ones(300)}), n_boot=400, rng=1)
    v = piled.verdict()
    assert "s share at 1" in {e["figure"] for e in v["outside"]}
    assert {e["test"] for e in v["rejected"]} == {"ks", "ad"}
