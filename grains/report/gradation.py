"""Gradation (particle-size distribution) curves and their coefficients, as plain functions.

A gradation curve is the percentage of the population "passing" (finer than) each diameter,
plotted against log diameter (thesis Fig. 12). ``weighting="count"`` counts grains (what the
thesis plots: "percentage of grains passing"); ``weighting="mass"`` weights each grain by its
volume (the geotechnical sieve convention, assuming one density for all grains).

D_p is the diameter with p % passing. It is read off the empirical curve by linear
interpolation in log diameter (numpy.interp), the usual way to read a sieve curve.
Cu = D60 / D10 (uniformity) and Cc = D30² / (D60 · D10) (curvature; the thesis printed
D30 / (D60 · D10), a slip: that ratio is not dimensionless).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shapeclone.errors import InputError

WEIGHTINGS = ("count", "mass")
PERCENTS = (10.0, 30.0, 60.0)


@dataclass
class Gradation:
    """One population's gradation curve and its characteristic diameters."""

    column: str
    weighting: str
    diameters: np.ndarray  # sorted, finite, > 0
    percent_passing: np.ndarray  # same length, increasing to 100
    d: dict[str, float] = field(default_factory=dict)  # "D10", "D30", "D60"
    cu: float = float("nan")
    cc: float = float("nan")

    def summary(self) -> dict[str, float]:
        return {**self.d, "Cu": self.cu, "Cc": self.cc}


def percent_passing_curve(diameters: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sorted diameters and the percentage (by weight, default by count) finer than or equal to each.

    The cumulative percentage is taken at the mid-point of each grain's own weight (a Hazen
    plotting position), so the curve of n equal grains runs from 50/n % to 100 - 50/n % and a
    quantile read off it is unbiased for a continuous distribution instead of shifted by 1/n.
    """
    d = np.asarray(diameters, float)
    w = np.ones_like(d) if weights is None else np.asarray(weights, float)
    if d.shape != w.shape:
        raise InputError(f"gradation: {d.size} diameters but {w.size} weights")
    keep = np.isfinite(d) & np.isfinite(w) & (d > 0) & (w >= 0)
    d, w = d[keep], w[keep]
    if d.size == 0 or w.sum() <= 0:
        raise InputError("gradation: no finite positive diameters with positive weight")
    order = np.argsort(d, kind="stable")
    d, w = d[order], w[order]
    cum = np.cumsum(w)
    passing = 100.0 * (cum - 0.5 * w) / cum[-1]
    return d, passing


def diameter_at_percent(diameters: np.ndarray, percent_passing: np.ndarray, percent: float) -> float:
    """D_p: the diameter with ``percent`` % passing, interpolated linearly in log diameter."""
    return float(np.exp(np.interp(percent, percent_passing, np.log(diameters))))


def uniformity_coefficient(d10: float, d60: float) -> float:
    """Cu = D60 / D10."""
    return d60 / d10 if d10 > 0 else float("nan")


def curvature_coefficient(d10: float, d30: float, d60: float) -> float:
    """Cc = D30² / (D60 · D10)."""
    return d30**2 / (d60 * d10) if d10 > 0 and d60 > 0 else float("nan")


def gradation(
    diameters: np.ndarray, column: str = "equivalent_diameter", weighting: str = "count", volumes: np.ndarray | None = None
) -> Gradation:
    """The gradation curve of ``diameters`` with D10, D30, D60, Cu, Cc.

    ``weighting="mass"`` weights by ``volumes`` when given (e.g. the DNA's ``volume`` column), else
    by diameter³ (the volume of a grain of that equivalent diameter, up to a constant).
    """
    if weighting not in WEIGHTINGS:
        raise InputError(f"gradation weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
    d = np.asarray(diameters, float)
    if weighting == "count":
        w = None
    elif volumes is not None:
        w = np.asarray(volumes, float)
    else:
        w = d**3
    ds, passing = percent_passing_curve(d, w)
    dp = {f"D{int(p)}": diameter_at_percent(ds, passing, p) for p in PERCENTS}
    return Gradation(
        column,
        weighting,
        ds,
        passing,
        dp,
        uniformity_coefficient(dp["D10"], dp["D60"]),
        curvature_coefficient(dp["D10"], dp["D30"], dp["D60"]),
    )


def gradation_noise(
    d: np.ndarray,
    volumes: np.ndarray | None,
    n_new: int,
    column: str,
    weighting: str,
    n_resamples: int,
    rng: np.random.Generator,
    confidence: float = 0.95,
) -> dict[str, float]:
    """|error| (%) of D10/D30/D60/Cu/Cc below which two samples drawn from ``d`` (sizes len(d) and
    ``n_new``) fall in ``confidence`` of draws: the gradation's sampling-noise threshold."""
    from shapeclone.report.stats import error_pct, noise_band

    keys = ("D10", "D30", "D60", "Cu", "Cc")
    errs = {k: np.empty(n_resamples) for k in keys}
    for r in range(n_resamples):
        ia = rng.integers(0, d.size, d.size)
        ib = rng.integers(0, d.size, n_new)
        ga = gradation(d[ia], column, weighting, None if volumes is None else volumes[ia]).summary()
        gb = gradation(d[ib], column, weighting, None if volumes is None else volumes[ib]).summary()
        for k in keys:
            errs[k][r] = error_pct(gb[k], ga[k])
    return {k: noise_band(v, confidence)[2] for k, v in errs.items()}
