"""Samplers: a known bivariate distribution is reproduced (KS, correlation), conditional draws
match the analytic conditional, and the edges where the methods break are handled."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from grains.sampling.copula import GaussianCopulaSampler
from grains.sampling.histogram import HistogramPDFSampler
from grains.sampling.pdf import histogram_pdf, rejection_sample
from shapeclone.errors import ConfigError, InputError, NotFittedError
from shapeclone.population import DNA

RHO = 0.7


def bivariate(n: int, rng: np.random.Generator) -> DNA:
    """x log-normal (skewed), y normal, Gaussian dependence rho = 0.7 between log x and y, and an
    independent uniform w."""
    z = rng.multivariate_normal([0.0, 0.0], [[1.0, RHO], [RHO, 1.0]], n)
    return DNA({"x": np.exp(0.2 * z[:, 0]), "y": 5.0 + z[:, 1], "w": rng.random(n)})


@pytest.fixture(scope="module")
def parents() -> DNA:
    return bivariate(3000, np.random.default_rng(7))


@pytest.mark.parametrize("method,bins", [("linear", 50), ("cubic", 50), ("biharmonic", 20), ("thin_plate_spline", 20)])
def test_histogram_sampler_reproduces_a_known_bivariate(parents, method, bins):
    rng = np.random.default_rng(1)
    s = HistogramPDFSampler(columns=["x", "y", "w"], method=method, bins=bins, pairs=[]).fit(parents)
    assert s.joint_pairs_ == [("x", "y")]  # the only pair above the 0.3 threshold
    d = s.sample(4000, rng)
    # the two-sample KS test must not tell clones from parents (p > 0.01) ...
    for c in ("x", "y", "w"):
        assert stats.ks_2samp(d[c], parents[c]).pvalue > 0.01, c
    # ... and the correlation is kept: sd of a correlation estimate at n = 3000 is ~0.01
    assert abs(np.corrcoef(d["x"], d["y"])[0, 1] - np.corrcoef(parents["x"], parents["y"])[0, 1]) < 0.05
    rates = s.acceptance_rates
    assert set(rates) == {"x|y", "w"} and all(0.0 < r <= 1.0 for r in rates.values())
    # a uniform's PDF fills most of its box; the correlated pair's much less
    assert rates["w"] > 0.5 and rates["x|y"] < 0.5


def test_histogram_conditional_draw_matches_the_analytic_conditional():
    # 20000 parents, 30 bins: ~700 parents in the slice around x0, so the slice's mean is known
    # to ~0.03 (sd 0.71 / sqrt(700)) and the cubic interpolation over neighbouring columns halves it
    big = bivariate(20000, np.random.default_rng(8))
    s = HistogramPDFSampler(columns=["x", "y"], pairs=[], bins=30).fit(big)
    x0 = 1.2
    y = s.sample_given({"x": np.full(3000, x0)}, np.random.default_rng(2))["y"]
    # y | log x = u ~ N(5 + rho u / 0.2, 1 - rho²): mean 5.638, sd 0.714; bin width and the
    # spline widen it a little
    assert y.mean() == pytest.approx(5.0 + RHO * np.log(x0) / 0.2, abs=0.06)
    assert y.std() == pytest.approx(np.sqrt(1 - RHO**2), rel=0.12)


def test_copula_keeps_marginals_and_every_correlation(parents):
    rng = np.random.default_rng(3)
    s = GaussianCopulaSampler(columns=["x", "y", "w"]).fit(parents)
    d = s.sample(4000, rng)
    for c in ("x", "y", "w"):
        assert stats.ks_2samp(d[c], parents[c]).pvalue > 0.01
    sim = stats.spearmanr(np.column_stack([d["x"], d["y"], d["w"]])).statistic
    ref = stats.spearmanr(np.column_stack([parents["x"], parents["y"], parents["w"]])).statistic
    assert np.max(np.abs(sim - ref)) < 0.05
    g = s.sample_given({"x": np.full(3000, 1.2)}, rng)
    assert g["y"].mean() == pytest.approx(5.0 + RHO * np.log(1.2) / 0.2, abs=0.06)
    assert g["y"].std() == pytest.approx(np.sqrt(1 - RHO**2), rel=0.08)
    assert s.acceptance_rates == {"copula": 1.0}


def test_copula_derives_ratios_from_lengths():
    rng = np.random.default_rng(4)
    a = 10 + rng.random(200)
    dna = DNA({"a": a, "b": 0.8 * a, "c": 0.5 * a})
    d = GaussianCopulaSampler(columns=["a", "b", "c"]).fit(dna).sample(50, rng)
    np.testing.assert_allclose(d["aspect_ratio"], d["c"] / d["a"])
    np.testing.assert_allclose(d["flatness"], d["c"] / d["b"])


def test_edges_one_parent_constant_column_and_more_bins_than_samples():
    rng = np.random.default_rng(5)
    one = DNA({"x": [2.0], "y": [3.0]})
    for s in (HistogramPDFSampler(columns=["x", "y"]), GaussianCopulaSampler(columns=["x", "y"])):
        with pytest.raises(InputError, match="needs at least 3 parents"):  # every clone would be that parent
            s.fit(one)
    const = DNA({"x": rng.normal(size=100), "k": np.full(100, 7.0)})
    for s in (HistogramPDFSampler(columns=["x", "k"]), GaussianCopulaSampler(columns=["x", "k"])):
        d = s.fit(const).sample(100, rng)
        np.testing.assert_allclose(d["k"], 7.0)
        assert d["x"].std() > 0.5
    few = DNA({"x": rng.normal(size=12)})
    d = HistogramPDFSampler(columns=["x"], bins=200).fit(few).sample(500, rng)
    assert d["x"].min() >= few["x"].min() - 0.02 * np.ptp(few["x"]) and d["x"].max() <= few["x"].max() + 0.02 * np.ptp(few["x"])


def test_errors_name_the_column_and_the_fix(parents):
    with pytest.raises(InputError, match="'roundness'"):
        HistogramPDFSampler(columns=["x", "roundness"]).fit(parents)
    with pytest.raises(InputError, match="'volume'"):
        GaussianCopulaSampler(columns=["volume"]).fit(parents)
    with pytest.raises(NotFittedError):
        GaussianCopulaSampler().sample(1, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="bins"):
        HistogramPDFSampler(bins=1)
    with pytest.raises(ConfigError, match="method"):
        HistogramPDFSampler(method="nearest")


def test_pdf_of_a_uniform_is_flat_and_normalised():
    x = np.random.default_rng(6).random((20000, 1))
    t = histogram_pdf(x, bins=20, method="linear")
    assert np.trapezoid(t.values, t.axes[0]) == pytest.approx(1.0, abs=1e-9)
    inner = (t.axes[0] > 0.1) & (t.axes[0] < 0.9)
    assert np.all(np.abs(t.values[inner] - 1.0) < 0.15)
    d = rejection_sample(t, 5000, np.random.default_rng(7))
    # the histogram PDF ramps to zero over half a bin (0.025) past each edge: that moves the CDF by
    # about w/8 = 0.006; KS sampling noise at n = 5000 is ~0.019 (95 %)
    assert stats.kstest(d[:, 0], "uniform").statistic < 0.03
    assert d.min() > -0.05 and d.max() < 1.05


def test_copula_length_targets_are_ordered_and_ratios_consistent():
    from grains.sampling.copula import GaussianCopulaSampler
    from shapeclone import DNA

    rng = np.random.default_rng(4)
    # overlapping marginals: independent draws would give b > a or c > b often
    a = rng.normal(20, 4, 400)
    b = a * rng.uniform(0.75, 1.0, 400)
    c = b * rng.uniform(0.75, 1.0, 400)
    dna = DNA({"a": a, "b": b, "c": c, "aspect_ratio": c / a, "elongation": b / a, "flatness": c / b})
    t = GaussianCopulaSampler(columns=["a", "b", "c"]).fit(dna).sample(2000, rng)
    assert np.all(t["a"] >= t["b"]) and np.all(t["b"] >= t["c"])
    assert np.allclose(t["aspect_ratio"], t["c"] / t["a"]) and np.allclose(t["flatness"], t["c"] / t["b"])


def test_conditional_draw_from_a_narrow_spike_falls_back_to_the_exact_inverse_cdf():
    """A slice whose mass is one grid node (a triangle two cells wide) accepts ~1 % of
    acceptance-rejection proposals; after max_rounds the rest are drawn by the slice's inverse
    CDF, exactly: the draws follow the triangular density (KS against its CDF)."""
    from grains.sampling.pdf import PDFTable, conditional_sample

    x = np.linspace(0.0, 1.0, 11)
    y = np.linspace(0.0, 10.0, 101)  # cells of 0.1
    vals = np.zeros((11, 101))
    vals[:, 40] = 1.0  # every slice: a triangle on [3.9, 4.1] peaking at 4.0
    vals[:, 70] = 0.5  # and a lower one at 7.0 holding a third of the mass
    table = PDFTable((x, y), vals, "linear")
    rng = np.random.default_rng(4)
    draws = conditional_sample(table, 0, np.full(3000, 0.35), rng, max_rounds=2)
    assert table.fallback_draws > 2500  # nearly all: two rounds accept ~2 % of the proposals
    near4 = np.abs(draws - 4.0) <= 0.1
    near7 = np.abs(draws - 7.0) <= 0.1
    assert np.all(near4 | near7)
    assert near7.mean() == pytest.approx(1 / 3, abs=0.03)

    def triangle_cdf(v, c):  # symmetric triangle on [c - 0.1, c + 0.1]
        z = np.clip((v - (c - 0.1)) / 0.2, 0.0, 1.0)
        return np.where(z < 0.5, 2 * z * z, 1 - 2 * (1 - z) ** 2)

    assert stats.kstest(draws[near4], lambda v: triangle_cdf(v, 4.0)).pvalue > 0.01
    assert stats.kstest(draws[near7], lambda v: triangle_cdf(v, 7.0)).pvalue > 0.01
    # a slope inside a segment: the density rising linearly over the last cell, drawn exactly
    ramp = np.zeros((11, 101))
    ramp[:, 100] = 1.0
    t2 = PDFTable((x, y), ramp, "linear")
    d2 = conditional_sample(t2, 0, np.full(2000, 0.5), np.random.default_rng(5), max_rounds=1)
    assert np.all((d2 >= 9.9 - 1e-12) & (d2 <= 10.0 + 1e-12))
    assert stats.kstest((d2 - 9.9) / 0.1, lambda z: np.clip(z, 0, 1) ** 2).pvalue > 0.01  # CDF z² of density 2z


def test_rejection_draws_do_not_depend_on_earlier_draws_from_the_table():
    """Reproducibility across workers: a worker's table has served other clones before, so the
    draws for one seed must not depend on the table's running counts (they sized the proposal
    batches, and so the random stream, until the thesis chain gave other clones with 2 workers)."""
    from grains.sampling.pdf import rejection_sample

    rng = np.random.default_rng(0)
    data = rng.multivariate_normal([0.0, 0.0], [[1.0, 0.8], [0.8, 1.0]], size=400)
    fresh = histogram_pdf(data, bins=20, method="linear")
    used = histogram_pdf(data, bins=20, method="linear")
    rejection_sample(used, 37, np.random.default_rng(99))  # other draws first: its counts differ
    a = rejection_sample(fresh, 5, np.random.default_rng(7))
    b = rejection_sample(used, 5, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert used.proposals > fresh.proposals


def _ellipsoid_dna(n: int, seed: int, roughness: float = 0.0):
    """DNA of solid ellipsoids with random axes (exactly: V/A the ellipsoid's, D³ = abc), their V/A
    and volume optionally scaled per grain by independent log-normal factors of sd ``roughness``."""
    from grains.geometry.ellipsoid import ellipsoid_volume_surface

    rng = np.random.default_rng(seed)
    a = 20.0 * np.exp(0.2 * rng.standard_normal(n))
    b = a * rng.uniform(0.5, 1.0, n)
    c = b * rng.uniform(0.5, 1.0, n)
    L = np.column_stack([a, b, c])
    va = ellipsoid_volume_surface(L) * np.exp(roughness * rng.standard_normal(n))
    d = np.cbrt(a * b * c * np.exp(roughness * rng.standard_normal(n)))
    return DNA(
        {
            "a": a,
            "b": b,
            "c": c,
            "elongation": b / a,
            "flatness": c / b,
            "volume_surface_ratio": va,
            "equivalent_diameter": d,
            "roundness": rng.uniform(0.5, 0.8, n),
        }
    )


def test_size_free_copula_keeps_the_geometric_tie_between_lengths_volume_and_area():
    """V/A and the volume of an ellipsoid follow from its axes; a copula of rank scores does not hold
    that tie, the size-free copula (the default) draws their fractions of the ellipsoid's and
    keeps it exactly (fractions of 1 here)."""
    from grains.geometry.ellipsoid import ellipsoid_volume_surface

    dna = _ellipsoid_dna(400, 5)
    cols = ["c", "elongation", "flatness", "roundness", "volume_surface_ratio", "equivalent_diameter"]
    t = GaussianCopulaSampler(columns=cols).fit(dna).sample(3000, np.random.default_rng(6))
    L = np.column_stack([t["a"], t["b"], t["c"]])
    np.testing.assert_allclose(t["volume_surface_ratio"], ellipsoid_volume_surface(L), rtol=1e-9)
    np.testing.assert_allclose(t["equivalent_diameter"] ** 3, np.prod(L, axis=1), rtol=1e-9)
    raw = GaussianCopulaSampler(columns=cols, size_free=False).fit(dna).sample(3000, np.random.default_rng(6))
    L = np.column_stack([raw["a"], raw["b"], raw["c"]])
    frac = raw["volume_surface_ratio"] / ellipsoid_volume_surface(L)
    assert np.std(frac) > 0.02  # measured 0.044 (the volume fraction 0.17): target sets no ellipsoid has
    # with rough grains the fractions' spread is the parents' (here 0.05 in log), not wider
    rough = _ellipsoid_dna(2000, 7, roughness=0.05)
    t = GaussianCopulaSampler(columns=cols).fit(rough).sample(4000, np.random.default_rng(8))
    L = np.column_stack([t["a"], t["b"], t["c"]])
    assert np.std(np.log(t["volume_surface_ratio"] / ellipsoid_volume_surface(L))) == pytest.approx(0.05, rel=0.08)
    assert np.mean(t["volume_surface_ratio"]) == pytest.approx(np.mean(rough["volume_surface_ratio"]), rel=0.02)


def test_size_free_copula_conditions_on_c_and_refuses_a_given_size():
    from grains.geometry.ellipsoid import ellipsoid_volume_surface

    with pytest.raises(InputError, match="size_from: c"):  # by default c follows from D
        GaussianCopulaSampler().fit(_ellipsoid_dna(300, 9)).sample_given({"c": np.array([8.0])}, np.random.default_rng(1))
    s = GaussianCopulaSampler(size_from="c").fit(_ellipsoid_dna(300, 9))
    g = s.sample_given({"c": np.full(500, 8.0)}, np.random.default_rng(1))
    assert np.all(g["c"] == 8.0)  # the given value is kept, not reordered
    b = g["c"] / g["flatness"]
    L = np.column_stack([b / g["elongation"], b, g["c"]])
    np.testing.assert_allclose(g["volume_surface_ratio"], ellipsoid_volume_surface(L), rtol=1e-9)
    with pytest.raises(InputError, match="'volume_surface_ratio'.*size_free: false"):
        s.sample_given({"volume_surface_ratio": np.array([2.0])}, np.random.default_rng(1))
    plain = GaussianCopulaSampler(size_free=False).fit(_ellipsoid_dna(300, 9))
    assert (
        plain.sample_given({"volume_surface_ratio": np.array([2.0])}, np.random.default_rng(1))["volume_surface_ratio"][0] == 2.0
    )
    # no lengths among the columns: V/A is drawn as it is
    only = GaussianCopulaSampler(columns=["roundness", "volume_surface_ratio"]).fit(_ellipsoid_dna(300, 9))
    assert only.size_free_columns_ == []


def test_shape_fractions_round_trip():
    from grains.geometry.ellipsoid import from_shape_fractions, shape_fractions

    rng = np.random.default_rng(3)
    L = rng.uniform(5, 20, (50, 3))
    vals = {
        "volume_surface_ratio": rng.uniform(1, 3, 50),
        "equivalent_diameter": rng.uniform(5, 15, 50),
        "roundness": rng.uniform(0.4, 0.9, 50),
    }
    back = from_shape_fractions(L, shape_fractions(L, vals))
    for k, v in vals.items():
        np.testing.assert_allclose(back[k], v, rtol=1e-12)


def test_smoothed_bootstrap_keeps_marginals_and_correlation_and_a_nonlinear_tie():
    """bandwidth < 1: z = sqrt(1 - h²) z_i + h e around the parents' scores. It keeps the
    marginals and the score correlation (as the Gaussian copula, bandwidth 1, does) and, unlike
    it, a dependence no correlation describes: y = x² (rank correlation ~0 on a symmetric x)."""
    rng = np.random.default_rng(11)
    x = rng.normal(size=1500)
    y = x**2 + 0.05 * rng.normal(size=1500)
    dna = DNA({"x": x, "y": y})
    for h in (1.0, 0.3):
        t = GaussianCopulaSampler(columns=["x", "y"], bandwidth=h).fit(dna).sample(6000, np.random.default_rng(12))
        assert stats.ks_2samp(t["x"], x).pvalue > 0.01 and stats.ks_2samp(t["y"], y).pvalue > 0.01
        resid = np.median(np.abs(t["y"] - t["x"] ** 2))
        if h == 1.0:
            assert resid > 0.5  # the Gaussian copula loses the tie (measured 0.78)
        else:
            assert resid < 0.35  # measured 0.26 (0.10 at h = 0.1)
    s = GaussianCopulaSampler(columns=["x", "y"], bandwidth=0.3).fit(dna)
    g = s.sample_given({"x": np.full(3000, 1.5)}, np.random.default_rng(13))
    assert np.all(g["x"] == 1.5)
    assert np.median(g["y"]) == pytest.approx(2.25, abs=0.35)  # measured 2.00; the Gaussian copula's 0.46


def test_smoothed_bootstrap_keeps_the_score_correlation(parents):
    s = GaussianCopulaSampler(columns=["x", "y", "w"], bandwidth=0.5).fit(parents)
    t = s.sample(20000, np.random.default_rng(3))
    from grains.sampling.pdf import normal_scores

    Z = normal_scores(np.column_stack([t["x"], t["y"], t["w"]]))
    np.testing.assert_allclose(np.corrcoef(Z, rowvar=False), s.correlation_, atol=0.03)


def test_lengths_follow_from_the_drawn_diameter():
    """Grains whose size D is independent of their shape ratios (as the synthetic parents'): with
    the size drawn as D (the default) the lengths' spreads are the parents'; drawn as c, the
    copula's loose hold on the product c = size x ratios widens b's spread."""
    rng = np.random.default_rng(21)
    n = 4000
    D = 20.0 * np.exp(0.15 * rng.standard_normal(n))
    e, f = rng.beta(8.0, 2.5, n), rng.beta(8.0, 2.5, n)
    vf = rng.uniform(0.85, 1.0, n)
    a = np.cbrt(D**3 / (vf * e * e * f))
    b, c = e * a, f * e * a
    from grains.geometry.ellipsoid import ellipsoid_volume_surface

    va = ellipsoid_volume_surface(np.column_stack([a, b, c])) * rng.uniform(0.9, 1.0, n)
    dna = DNA(
        {
            "a": a,
            "b": b,
            "c": c,
            "elongation": e,
            "flatness": f,
            "equivalent_diameter": D,
            "volume_surface_ratio": va,
            "roundness": rng.uniform(0.5, 0.8, n),
        }
    )
    spread = {}
    for size_from in ("equivalent_diameter", "c"):
        t = GaussianCopulaSampler(size_from=size_from).fit(dna).sample(40000, np.random.default_rng(22))
        spread[size_from] = {k: np.std(t[k]) / np.std(dna[k]) - 1 for k in ("a", "b", "c", "equivalent_diameter")}
        assert np.all(t["a"] >= t["b"]) and np.all(t["b"] >= t["c"])
        np.testing.assert_allclose(t["equivalent_diameter"] ** 3 / (t["a"] * t["b"] * t["c"]) >= 0.85 - 1e-9, True)
    assert max(abs(v) for v in spread["equivalent_diameter"].values()) < 0.02
    assert spread["c"]["b"] > 0.03  # measured +0.082 (a +0.11, D +0.06), from D all within 0.01
