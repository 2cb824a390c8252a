"""The grain sections of the report (grains.report): gradation maths against analytic curves, the
gradation and thesis-table plugins as registered through ``shapeclone.report_sections``."""

from __future__ import annotations

import numpy as np
import pytest
from test_report import synthetic_dna  # the same correlated grain-like columns (tests/ is on sys.path)

from grains.report.gradation import curvature_coefficient, gradation, gradation_noise, uniformity_coefficient
from grains.report.sections import GradationSection, ThesisTables
from grains.report.thesis import THESIS_ERRORS
from shapeclone import registry
from shapeclone.errors import ConfigError, InputError
from shapeclone.population import DNA
from shapeclone.report import compare


def test_gradation_of_log_uniform_diameters_matches_the_analytic_curve(rng):
    d0, d1, n = 1.0, 8.0, 20000
    d = np.exp(rng.uniform(np.log(d0), np.log(d1), n))
    g = gradation(d)
    # log-uniform: P(D <= x) = ln(x/d0)/ln(d1/d0)  ->  D_p = d0 (d1/d0)^(p/100)
    for p in (10, 30, 60):
        assert g.d[f"D{p}"] == pytest.approx(d0 * (d1 / d0) ** (p / 100), rel=0.02)
    assert g.cu == pytest.approx(8**0.5, rel=0.03)  # (d1/d0)^(0.6-0.1)
    assert g.cc == pytest.approx(8**-0.1, rel=0.03)  # (d1/d0)^(0.6-0.6-0.1)
    # by mass: pdf ~ 1/x times mass ~ x^3 -> passing (x^3 - d0^3)/(d1^3 - d0^3)
    gm = gradation(d, weighting="mass")
    for p in (10, 30, 60):
        assert gm.d[f"D{p}"] == pytest.approx((d0**3 + p / 100 * (d1**3 - d0**3)) ** (1 / 3), rel=0.02)
    # an explicit volume column gives the same curve as d^3 when volume ~ d^3
    assert gradation(d, weighting="mass", volumes=np.pi / 6 * d**3).d == pytest.approx(gm.d)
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
    assert set(THESIS_ERRORS) <= {"aspect_ratio", "roundness", "equivalent_diameter", "volume_surface_ratio"}

    grad = {r["quantity"]: r for r in c.tables["thesis_gradation"]}
    assert grad["Cu"]["thesis_parents"] == 1.26 and grad["Cc"]["thesis_error_pct"] == 4.28
    assert grad["Cu"]["parents"] == pytest.approx(gradation(c.dna_a["equivalent_diameter"]).cu)


def test_grain_sections_are_registered_plugins_that_apply_only_to_their_columns(rng):
    found = registry.available("report_sections")
    assert {"gradation", "thesis_tables"} <= set(found) and found["gradation"].package == "shapeclone"
    assert registry.get("report_sections", "gradation") is GradationSection
    grains = compare(synthetic_dna(rng, 80), synthetic_dna(rng, 60), n_boot=20, rng=rng)
    assert {"gradation", "thesis_tables"} <= set(grains.contributions)
    other = compare(DNA({"flatness": rng.normal(size=50)}), DNA({"flatness": rng.normal(size=40)}), n_boot=20, rng=rng)
    assert other.contributions == {}
    assert not GradationSection().applies(other) and not ThesisTables().applies(other)
    with pytest.raises(ConfigError, match="weighting"):
        GradationSection(weighting="volume")


def test_gradation_section_gives_summary_rows_verdict_items_and_its_noise_band(rng):
    a, b = synthetic_dna(rng, 300), synthetic_dna(rng, 200)
    b.columns["equivalent_diameter"] = 1.3 * b.columns["equivalent_diameter"]  # every D_p +30 %, Cu and Cc unchanged
    c = compare(a, b, n_boot=200, rng=rng, sections=[GradationSection(columns=["equivalent_diameter"])])
    (g,) = c.contributions.values()  # keyed by the plugin's registered name, or its class name
    col = g.data["columns"]["equivalent_diameter"]
    ga, gb = gradation(a["equivalent_diameter"]), gradation(b["equivalent_diameter"])
    assert col["errors_pct"]["D30"] == pytest.approx(100 * (gb.d["D30"] - ga.d["D30"]) / ga.d["D30"])
    assert col["a"]["Cu"] == pytest.approx(ga.cu) and col["b"]["Cc"] == pytest.approx(gb.cc)
    band = gradation_noise(a["equivalent_diameter"], None, 200, "equivalent_diameter", "count", 200, np.random.default_rng(5))
    assert col["noise_abs_pct"]["D60"] == pytest.approx(band["D60"], rel=0.3)  # two runs of one resampler
    items = {i.figure: i for i in g.verdict}
    d60 = items["gradation D60 of equivalent_diameter (count)"]
    assert d60.band == (-col["noise_abs_pct"]["D60"], col["noise_abs_pct"]["D60"]) and d60.inside == (
        abs(d60.value) <= d60.band[1]
    )
    outside = {e["figure"] for e in c.verdict()["outside"]}
    assert {f"gradation D{p} of equivalent_diameter (count)" for p in (10, 30, 60)} <= outside  # +30 % is far outside
    rows = {r["figure"]: r for r in c.summary_table()}
    assert rows["equivalent_diameter D10"]["unit"] == "L" and rows["equivalent_diameter Cu"]["unit"] == "-"
    mass = compare(a, b, n_boot=20, rng=rng, sections=[GradationSection(weighting="mass")])
    assert next(iter(mass.contributions.values())).data["weighting"] == "mass"
    assert mass.tables["gradation"][0]["weighting"] == "mass"
