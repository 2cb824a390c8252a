"""shapeclone.report: statistics against scipy/numpy and analytic results; the report's files."""
from __future__ import annotations

import base64
import csv
import json
import struct
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy import stats

from shapeclone.errors import InputError
from shapeclone.population import DNA
from shapeclone.report import compare, gradation, write_report
from shapeclone.report.figures import DPI, GRADATION_SIZE, HISTOGRAM_SIZE
from shapeclone.report.gradation import curvature_coefficient, uniformity_coefficient
from shapeclone.report.thesis import THESIS_ERRORS
from shapeclone.shape import Shape


def synthetic_dna(rng: np.random.Generator, n: int, shift: float = 0.0) -> DNA:
    """Correlated grain-like columns: flatness follows aspect ratio, volume follows diameter."""
    d = np.exp(rng.uniform(np.log(1.0), np.log(4.0), n))
    ar = rng.normal(1.5 + shift, 0.2, n)
    return DNA({"equivalent_diameter": d, "aspect_ratio": ar, "flatness": 0.8 - 0.3 * ar + rng.normal(0, 0.05, n),
                "volume": np.pi / 6 * d ** 3, "roundness": rng.uniform(0.2, 0.8, n)},
               {"equivalent_diameter": "L", "volume": "L^3"})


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
    assert all(v == 0 for v in c.gradation["equivalent_diameter"]["errors_pct"].values())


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
    c = compare(DNA({"v": x, "w": rng.normal(size=50)}), DNA({"v": rng.normal(1.0, 0.1, 40), "w": rng.normal(size=40)}),
                n_boot=100, rng=rng)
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
    with pytest.raises(InputError, match="gradation_weighting"):
        compare(a, a, gradation_weighting="volume")


# -- gradation -------------------------------------------------------------------------------
def test_gradation_of_log_uniform_diameters_matches_the_analytic_curve(rng):
    d0, d1, n = 1.0, 8.0, 20000
    d = np.exp(rng.uniform(np.log(d0), np.log(d1), n))
    g = gradation(d)
    # log-uniform: P(D <= x) = ln(x/d0)/ln(d1/d0)  ->  D_p = d0 (d1/d0)^(p/100)
    for p in (10, 30, 60):
        assert g.d[f"D{p}"] == pytest.approx(d0 * (d1 / d0) ** (p / 100), rel=0.02)
    assert g.cu == pytest.approx(8 ** 0.5, rel=0.03)  # (d1/d0)^(0.6-0.1)
    assert g.cc == pytest.approx(8 ** -0.1, rel=0.03)  # (d1/d0)^(0.6-0.6-0.1)
    # by mass: pdf ~ 1/x times mass ~ x^3 -> passing (x^3 - d0^3)/(d1^3 - d0^3)
    gm = gradation(d, weighting="mass")
    for p in (10, 30, 60):
        assert gm.d[f"D{p}"] == pytest.approx((d0 ** 3 + p / 100 * (d1 ** 3 - d0 ** 3)) ** (1 / 3), rel=0.02)
    # an explicit volume column gives the same curve as d^3 when volume ~ d^3
    assert gradation(d, weighting="mass", volumes=np.pi / 6 * d ** 3).d == pytest.approx(gm.d)
    assert np.all(np.diff(g.percent_passing) > 0) and 0 < g.percent_passing[0] < g.percent_passing[-1] < 100


def test_gradation_coefficients_definitions():
    assert uniformity_coefficient(1.0, 3.0) == 3.0
    assert curvature_coefficient(1.0, 2.0, 4.0) == 1.0  # D30^2/(D60 D10), not the thesis's D30/(D60 D10)
    assert curvature_coefficient(2.0, 3.0, 6.0) == pytest.approx(0.75)
    with pytest.raises(InputError, match="weighting"):
        gradation([1.0, 2.0], weighting="sieve")


def test_thesis_tables_carry_the_published_figures(rng):
    c = compare(synthetic_dna(rng, 200), synthetic_dna(rng, 150, 0.1), n_boot=100, rng=rng)
    t4 = {r["descriptor"]: r for r in c.tables["thesis_table4_mean_errors"]}
    t5 = {r["descriptor"]: r for r in c.tables["thesis_table5_std_errors"]}
    assert t4["aspect_ratio"]["thesis_gsc2_pct"] == 5.64 and t5["aspect_ratio"]["thesis_gsc2_pct"] == 10.17
    assert t4["roundness"]["thesis_gsc2_pct"] == 5.16 and t5["equivalent_diameter"]["thesis_gsc2_pct"] == 38.69
    assert np.isnan(t4["flatness"]["thesis_gsc2_pct"])
    assert t4["aspect_ratio"]["abs_mean_error_pct"] == pytest.approx(abs(c.descriptors["aspect_ratio"]["mean_error_pct"]))
    grad = {r["quantity"]: r for r in c.tables["gradation"]}
    assert grad["Cu"]["thesis_parents"] == 1.26 and grad["Cc"]["thesis_error_pct"] == 4.28
    assert set(THESIS_ERRORS) <= {"aspect_ratio", "roundness", "equivalent_diameter", "volume_surface_ratio"}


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
    comp = compare(synthetic_dna(rng, 150), synthetic_dna(rng, 120, 0.1), n_boot=100, rng=rng)
    shapes_a = [Shape(mesh=trimesh.creation.icosphere(2, radius=1.0)), Shape(mesh=trimesh.creation.box((2.0, 1.0, 0.5)))]
    shapes_b = [Shape(mesh=trimesh.creation.icosphere(1, radius=0.9).apply_scale((1.4, 1.0, 0.8)))]
    out = tmp_path_factory.mktemp("report")
    index = write_report(comp, out, shapes_a, shapes_b, config={"sampler": {"name": "gaussian_copula", "bins": 50}},
                         seed=42, timings={"clone": 1.25},
                         extra_sections=[{"title": "Mechanical test", "text": "peak friction angle",
                                          "tables": {"triaxial": [{"phi_peak_deg": 38.2}]}}])
    return comp, index


def test_report_lists_and_contains_every_figure_and_table(report):
    comp, index = report
    out = index.parent
    p = ReportParser()
    p.feed(index.read_text())
    manifest = json.loads(p.manifest)
    assert manifest == json.loads((out / "manifest.json").read_text())
    expected_figures = ({f"histogram_{c}" for c in comp.columns} | {"gradation_equivalent_diameter", "correlation_pearson",
                        "correlation_spearman", "scatter_pairs", "gallery"})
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
    assert {"summary", "gradation", "correlation", "gallery", "provenance", "config", "image-check"} <= p.ids
    text = index.read_text()
    assert "gaussian_copula" in text and ">42<" in text and "peak friction angle" in text
    assert (out / "config.yaml").read_text().startswith("sampler:")


def test_report_figures_are_images_of_the_expected_size(report):
    import matplotlib.image

    _, index = report
    figs = index.parent / "figures"
    assert png_size(figs / "histogram_aspect_ratio.png") == (round(HISTOGRAM_SIZE[0] * DPI), round(HISTOGRAM_SIZE[1] * DPI))
    assert png_size(figs / "gradation_equivalent_diameter.png") == (round(GRADATION_SIZE[0] * DPI), round(GRADATION_SIZE[1] * DPI))
    for png in figs.glob("*.png"):
        pixels = matplotlib.image.imread(png)
        assert pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert pixels[..., :3].std() > 0.05, f"{png.name} is blank"
    gallery = matplotlib.image.imread(figs / "gallery.png")[..., :3]
    # the parents row is drawn in blue, the clones row in red: both rows hold shaded pixels
    top, bottom = gallery[: gallery.shape[0] // 2], gallery[gallery.shape[0] // 2:]
    assert ((top[..., 2] > top[..., 0] + 0.2)).sum() > 1000
    assert ((bottom[..., 0] > bottom[..., 2] + 0.2)).sum() > 500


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
SAND_ATLAS_COLUMNS = {"Volume (µm³)": ("volume", "L^3"), "Equivalent Diameter (µm)": ("equivalent_diameter", "L"),
                      "True Sphericity (-)": ("sphericity", "-"), "Convexity (-)": ("convexity", "-"),
                      "Flatness (-)": ("flatness", "-"), "Elongation (-)": ("elongation", "-")}


def load_sand_atlas(path: Path) -> DNA:
    """A sand-atlas per-grain table as DNA (unparsable cells become nan, which compare drops)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))

    def number(text):
        try:
            return float(text)
        except (TypeError, ValueError):
            return np.nan

    return DNA({name: [number(r.get(head)) for r in rows] for head, (name, _) in SAND_ATLAS_COLUMNS.items()},
               {name: unit for name, unit in SAND_ATLAS_COLUMNS.values()}, ids=[r["Particle ID"] for r in rows])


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
    assert abs(halves.gradation["equivalent_diameter"]["errors_pct"]["Cu"]) < 2.0  # measured 0.40 %
    # rounded Ottawa against angular Hostun: the sphericity and convexity distributions barely overlap
    # (measured KS 0.945 and 0.955, p ~ 1e-65); hostun grains are also ~31 % smaller in equivalent diameter
    two = compare(ottawa, hostun, labels=("ottawa", "hostun"), n_boot=100, rng=np.random.default_rng(1))
    for c in ("sphericity", "convexity"):
        assert two.descriptors[c]["ks_statistic"] > 0.9 and two.descriptors[c]["ks_pvalue"] < 1e-50
    assert two.descriptors["equivalent_diameter"]["mean_error_pct"] == pytest.approx(-31.4, abs=0.5)
    assert not two.descriptors["equivalent_diameter"]["mean_within_noise"]


def test_svg_only_report_embeds_svg_and_bad_formats_are_refused(tmp_path, rng):
    comp = compare(DNA({"x": rng.normal(size=60), "y": rng.normal(size=60)}),
                   DNA({"x": rng.normal(size=50), "y": rng.normal(size=50)}), n_boot=50, rng=rng)
    with pytest.raises(InputError, match="formats must be"):
        write_report(comp, tmp_path / "bad", formats=("jpg",))
    index = write_report(comp, tmp_path / "svg", formats=("svg",))
    p = ReportParser()
    p.feed(index.read_text())
    assert set(p.images) == {"histogram_x", "histogram_y", "correlation_pearson", "correlation_spearman"}
    assert all(src.startswith("data:image/svg+xml;base64,") for src in p.images.values())
    assert not list((tmp_path / "svg" / "figures").glob("*.png"))
    assert "gradation" not in p.ids and "gallery" not in p.ids  # no diameter column, no shapes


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
