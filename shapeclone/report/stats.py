"""`compare`: the statistics that show (or refute) that population b is like population a.

Everything here is numbers; figures and HTML are in ``figures``, ``render`` and ``html``.
Errors are signed percentages of a's value: ``100 * (b - a) / |a|``. Sections that know a family
of shapes (e.g. the grains' gradation) come from ``report_sections`` plugins (``sections``).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._lazy import module
from ..errors import InputError
from ..population import DNA, constant_columns

log = logging.getLogger(__name__)
stats = module("scipy.stats")  # imported on first use: `shapeclone plugins` starts at once

CORRELATION_METHODS = ("pearson", "spearman")
#: how many resampled values the noise-band resampler holds in memory at once
_RESAMPLE_CHUNK_VALUES = 4_000_000


# -- plain functions -------------------------------------------------------------------------
def error_pct(value: float, reference: float) -> float:
    """Signed error of ``value`` relative to ``reference`` in percent (nan when reference is 0)."""
    if not np.isfinite(reference) or reference == 0 or not np.isfinite(value):
        return float("nan")
    return 100.0 * (value - reference) / abs(reference)


def sample_std(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Sample standard deviation (ddof=1), as MATLAB's ``std``."""
    return np.std(x, ddof=1, axis=axis)


def bootstrap_interval(
    x: np.ndarray, statistic, n_resamples: int, rng: np.random.Generator, confidence: float = 0.95
) -> tuple[float, float]:
    """scipy.stats.bootstrap BCa interval of ``statistic(x, axis)``."""
    if x.size < 3 or constant_columns(x)[0]:  # rounding noise too: BCa is undefined on it
        v = float(statistic(x, axis=-1)) if x.size >= 2 else float("nan")
        return v, v
    res = stats.bootstrap(
        (x,), statistic, n_resamples=n_resamples, confidence_level=confidence, method="BCa", vectorized=True, rng=rng
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _resample_index_batches(n_from: int, size: int, n_resamples: int, rng: np.random.Generator):
    batch = max(1, _RESAMPLE_CHUNK_VALUES // max(size, 1))
    done = 0
    while done < n_resamples:
        k = min(batch, n_resamples - done)
        yield rng.integers(0, n_from, (k, size))
        done += k


def bound_pile(x: np.ndarray, min_share: float = 0.1) -> float | None:
    """The bound (the sample's min or max) that at least ``min_share`` of ``x`` sits on, else None:
    e.g. star-shapedness 1 for every star-shaped shape."""
    if x.size < 10:
        return None
    for v in (float(np.max(x)), float(np.min(x))):
        if np.mean(at_value(x, v)) >= min_share and np.ptp(x) > 0:
            return v
    return None


def at_value(x: np.ndarray, v: float) -> np.ndarray:
    """Which values of ``x`` equal ``v`` up to rounding (relative 1e-9)."""
    return np.abs(x - v) <= 1e-9 * max(1.0, abs(v))


def noise_errors(
    x: np.ndarray, n_ref: int, n_new: int, n_resamples: int, rng: np.random.Generator, bound: float | None = None
) -> dict[str, np.ndarray]:
    """Mean and std errors (%) between two samples of sizes ``n_ref`` and ``n_new`` both drawn with
    replacement from ``x``: the spread that sampling noise alone gives when b is exactly like a.
    Each difference is relative to x's own mean / std, as the measured error is relative to a's:
    relative to the resampled reference, a std that collapses in some resamples (values piled up at
    a bound) would give the band a heavy tail. With ``bound``: also "bound_share", the difference
    in percentage points of the share of values at it."""
    ref_mean, ref_std = abs(float(np.mean(x))), float(sample_std(x)) if x.size > 1 else float("nan")
    errs: dict[str, list[np.ndarray]] = {"mean": [], "std": [], "bound_share": []}
    ref_batches = _resample_index_batches(x.size, n_ref, n_resamples, rng)
    new_batches = _resample_index_batches(x.size, n_new, n_resamples, rng)
    for ia, ib in zip(ref_batches, new_batches):
        k = min(len(ia), len(ib))
        xa, xb = x[ia[:k]], x[ib[:k]]
        with np.errstate(divide="ignore", invalid="ignore"):
            errs["mean"].append(100.0 * (xb.mean(axis=1) - xa.mean(axis=1)) / ref_mean)
            errs["std"].append(100.0 * (sample_std(xb, axis=1) - sample_std(xa, axis=1)) / abs(ref_std))
        if bound is not None:
            errs["bound_share"].append(100.0 * (at_value(xb, bound).mean(axis=1) - at_value(xa, bound).mean(axis=1)))
    return {key: np.concatenate(v) for key, v in errs.items() if v}


def noise_band(errors: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """(low, high) central ``confidence`` band of signed errors and the ``confidence`` quantile of
    their magnitude (an |error| below it is within sampling noise)."""
    e = errors[np.isfinite(errors)]
    if e.size == 0:
        return float("nan"), float("nan"), float("nan")
    tail = 100.0 * (1 - confidence) / 2
    lo, hi = np.percentile(e, [tail, 100 - tail])
    return float(lo), float(hi), float(np.percentile(np.abs(e), 100 * confidence))


def descriptor_statistics(
    x: np.ndarray, y: np.ndarray, n_boot: int, rng: np.random.Generator, confidence: float = 0.95
) -> dict[str, float]:
    """Every univariate statistic of one descriptor: x is population a's values, y is b's."""
    row: dict[str, float] = {"n_a": int(x.size), "n_b": int(y.size)}
    row["mean_a"], row["mean_b"] = float(np.mean(x)), float(np.mean(y))
    row["std_a"], row["std_b"] = float(sample_std(x)), float(sample_std(y))
    row["median_a"], row["median_b"] = float(np.median(x)), float(np.median(y))
    row["mean_error_pct"] = error_pct(row["mean_b"], row["mean_a"])
    row["std_error_pct"] = error_pct(row["std_b"], row["std_a"])
    ks = stats.ks_2samp(y, x)
    row["ks_statistic"], row["ks_pvalue"] = float(ks.statistic), float(ks.pvalue)
    row["ad_statistic"], row["ad_pvalue"] = anderson_darling(x, y)
    row["wasserstein"] = float(stats.wasserstein_distance(x, y))
    row["mean_a_ci_low"], row["mean_a_ci_high"] = bootstrap_interval(x, np.mean, n_boot, rng, confidence)
    row["std_a_ci_low"], row["std_a_ci_high"] = bootstrap_interval(x, sample_std, n_boot, rng, confidence)
    bound = bound_pile(x)
    noise = noise_errors(x, x.size, y.size, n_boot, rng, bound=bound)
    for key in ("mean", "std"):
        lo, hi, mag = noise_band(noise[key], confidence)
        row[f"{key}_error_noise_low_pct"], row[f"{key}_error_noise_high_pct"] = lo, hi
        row[f"{key}_error_noise_abs_pct"] = mag
        err = row[f"{key}_error_pct"]
        row[f"{key}_within_noise"] = bool(np.isfinite(err) and np.isfinite(mag) and abs(err) <= mag)
    if bound is not None:
        row.update(_bound_share_row(x, y, bound, noise["bound_share"], confidence))
    return row


def _bound_share_row(x: np.ndarray, y: np.ndarray, bound: float, noise: np.ndarray, confidence: float) -> dict[str, Any]:
    """The share of values at a's bound in a and b, their difference (percentage points) and its band."""
    share_a, share_b = 100.0 * float(at_value(x, bound).mean()), 100.0 * float(at_value(y, bound).mean())
    mag = noise_band(noise, confidence)[2]
    diff = share_b - share_a
    return {
        "bound": bound,
        "bound_share_a_pct": share_a,
        "bound_share_b_pct": share_b,
        "bound_share_difference_pp": diff,
        "bound_share_noise_abs_pp": mag,
        "bound_share_within_noise": bool(np.isfinite(mag) and abs(diff) <= mag),
    }


def anderson_darling(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """k-sample Anderson-Darling statistic and p-value of x against y (scipy, midrank: ties at a
    bound are handled); scipy caps p to [0.001, 0.25]."""
    if x.size < 2 or y.size < 2 or np.ptp(np.concatenate([x, y])) == 0:
        return float("nan"), float("nan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "p-value capped": the cap is documented in the verdict
        res = stats.anderson_ksamp([y, x])
    return float(res.statistic), float(res.pvalue)


def correlation_matrix(X: np.ndarray, method: str) -> np.ndarray:
    """(k, k) Pearson or Spearman matrix of the columns of X. Spearman is Pearson of the ranks
    (scipy.stats.rankdata, ties averaged): scipy.stats.spearmanr returns a scalar, not a matrix,
    for two columns."""
    if method == "spearman":
        X = stats.rankdata(X, axis=0)
    return np.corrcoef(X, rowvar=False)


def _batch_correlation(X: np.ndarray, method: str) -> np.ndarray:
    """(B, k, k) correlation matrices of a (B, n, k) stack of samples (for Spearman: of their ranks)."""
    if method == "spearman":
        X = stats.rankdata(X, axis=1)
    return _batch_pearson(X)


def _batch_pearson(X: np.ndarray) -> np.ndarray:
    Z = X - X.mean(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        Z = Z / np.sqrt((Z * Z).sum(axis=1, keepdims=True))
    return np.matmul(Z.transpose(0, 2, 1), Z)


def resampled_ranks(dense: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(B, m, k) average ranks (1-based, ties averaged: ``scipy.stats.rankdata(X[idx], axis=1)``)
    of the resamples ``X[idx]`` (``idx``: (B, m) row indices) of a sample whose dense ranks per
    column are ``dense`` ((n, k) integers 0..n-1). By counting: a resample's values are the
    sample's, so each takes its dense rank's count and the counts below it, with no sort."""
    n, k = dense.shape
    B, m = idx.shape
    # one segment of n counters per (resample, column)
    keys = dense[idx] + (np.arange(B)[:, None, None] * k + np.arange(k)[None, None, :]) * n
    counts = np.bincount(keys.ravel(), minlength=B * k * n).reshape(B * k, n)
    below = np.cumsum(counts, axis=1) - counts
    average = (below + 0.5 * (counts + 1)).ravel()
    return average[keys]


def _dense_ranks(X: np.ndarray) -> np.ndarray:
    """(n, k) dense ranks 0.. of each column (equal values equal ranks)."""
    return np.column_stack([np.unique(X[:, j], return_inverse=True)[1].ravel() for j in range(X.shape[1])])


def correlation_noise(
    X: np.ndarray, n_new: int, method: str, n_resamples: int, rng: np.random.Generator, confidence: float = 0.95
) -> np.ndarray:
    """(k, k) ``confidence`` quantile of |r_b − r_a| between two samples of sizes len(X) and ``n_new``
    both drawn (rows, with replacement) from X: each pair's two-sample sampling-noise band."""
    n, k = X.shape
    batch = max(1, _RESAMPLE_CHUNK_VALUES // max(max(n, n_new) * k, 1))
    # Spearman: the resamples' ranks by counting on the sample's dense ranks (NaN has no rank: scipy's way then)
    dense = _dense_ranks(X) if method == "spearman" and np.isfinite(X).all() else None

    def corr(idx: np.ndarray) -> np.ndarray:
        if dense is not None:
            return _batch_pearson(resampled_ranks(dense, idx))
        return _batch_correlation(X[idx], method)

    diffs, done = [], 0
    while done < n_resamples:
        m = min(batch, n_resamples - done)
        ra = corr(rng.integers(0, n, (m, n)))
        rb = corr(rng.integers(0, n, (m, n_new)))
        diffs.append(np.abs(rb - ra))
        done += m
    d = np.concatenate(diffs)
    with np.errstate(invalid="ignore"):
        return np.nanpercentile(np.where(np.isfinite(d), d, np.nan), 100 * confidence, axis=0)


_LENGTH = re.compile(r"(?<![A-Za-z])L(?![A-Za-z])")


def physical_unit(unit: str, length_unit: str | None) -> str:
    """A DNA unit with its length placeholder ``L`` written as ``length_unit`` ("L^2" -> "mm^2")."""
    if not length_unit or unit in ("-", ""):
        return unit
    return _LENGTH.sub(length_unit, unit)


# -- the comparison --------------------------------------------------------------------------
@dataclass
class Comparison:
    """The statistics of population b (e.g. clones) against population a (e.g. parents).

    ``descriptors``: column -> statistics row (see ``descriptor_statistics``); ``correlation``:
    method -> {"a", "b", "difference" (b - a), "noise_abs" (each pair's two-sample band)} over
    ``correlation_columns``; ``units`` in the run's ``length_unit``; ``contributions``: plugin
    name -> :class:`shapeclone.interfaces.ReportContribution` of each ``report_sections`` plugin
    that applied; ``verdict()``: what falls outside its noise band or is rejected by KS.
    """

    labels: tuple[str, str]
    sizes: dict[str, int]
    columns: list[str]
    units: dict[str, str]
    descriptors: dict[str, dict[str, Any]]
    correlation_columns: list[str]
    correlation: dict[str, dict[str, np.ndarray]]
    settings: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    length_unit: str = ""
    contributions: dict[str, Any] = field(default_factory=dict)
    values: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)
    correlated_values: tuple[np.ndarray, np.ndarray] = field(default=(np.zeros((0, 0)), np.zeros((0, 0))), repr=False)
    dna_a: DNA | None = field(default=None, repr=False)
    dna_b: DNA | None = field(default=None, repr=False)

    # -- tables -----------------------------------------------------------------------------
    @property
    def tables(self) -> dict[str, list[dict[str, Any]]]:
        """Every table (the core's, then each section plugin's) as plain-dict rows (nan stays nan)."""
        out = {"summary": self.summary_table(), "descriptors": self.descriptor_table(), "correlations": self.correlation_table()}
        for contribution in self.contributions.values():
            for section in contribution.sections:
                out.update(section.tables)
        return out

    def descriptor_table(self) -> list[dict[str, Any]]:
        return [{"descriptor": c, "unit": self.units.get(c, "-"), **self.descriptors[c]} for c in self.columns]

    def summary_table(self) -> list[dict[str, Any]]:
        """Mean and std of every descriptor (then the plugins' summary rows): both values, the
        error and its noise band."""
        la, lb = self.labels
        rows = []
        for c in self.columns:
            r = self.descriptors[c]
            for key in ("mean", "std"):
                rows.append(
                    {
                        "figure": f"{c} {key}",
                        "unit": self.units.get(c, "-"),
                        la: r[f"{key}_a"],
                        lb: r[f"{key}_b"],
                        "error_pct": r[f"{key}_error_pct"],
                        "noise_band_pct": r[f"{key}_error_noise_abs_pct"],
                        "within_noise": r[f"{key}_within_noise"],
                    }
                )
            if "bound" in r:  # piled up at a bound: the share there is the figure that means something
                rows.append(
                    {
                        "figure": f"{c} share at {r['bound']:.6g} (pp)",
                        "unit": "%",
                        la: r["bound_share_a_pct"],
                        lb: r["bound_share_b_pct"],
                        "error_pct": r["bound_share_difference_pp"],
                        "noise_band_pct": r["bound_share_noise_abs_pp"],
                        "within_noise": r["bound_share_within_noise"],
                    }
                )
        for contribution in self.contributions.values():
            rows += contribution.summary_rows
        return rows

    def correlation_table(self) -> list[dict[str, Any]]:
        cols = self.correlation_columns
        rows = []
        for i in range(len(cols)):
            for j in range(i + 1, len(cols)):
                row: dict[str, Any] = {"descriptor_1": cols[i], "descriptor_2": cols[j]}
                for m, mats in self.correlation.items():
                    row[f"{m}_a"], row[f"{m}_b"] = float(mats["a"][i, j]), float(mats["b"][i, j])
                    row[f"{m}_difference"] = float(mats["difference"][i, j])
                    row[f"{m}_noise_abs"] = float(mats["noise_abs"][i, j])
                rows.append(row)
        return rows

    def correlated_pairs(self, threshold: float = 0.3, method: str = "pearson") -> list[tuple[str, str, float]]:
        """Pairs whose correlation in a exceeds ``threshold`` in magnitude, strongest first."""
        mat = self.correlation[method]["a"]
        cols = self.correlation_columns
        pairs = [
            (cols[i], cols[j], float(mat[i, j]))
            for i in range(len(cols))
            for j in range(i + 1, len(cols))
            if np.isfinite(mat[i, j]) and abs(mat[i, j]) > threshold
        ]
        return sorted(pairs, key=lambda p: -abs(p[2]))

    def verdict(self) -> dict[str, Any]:
        """{"matched", "outside", "rejected", ...}: see :func:`shapeclone.report.verdict.verdict`."""
        from .verdict import verdict

        return verdict(self)

    # -- output -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _jsonable(
            {
                "labels": list(self.labels),
                "sizes": self.sizes,
                "units": self.units,
                "length_unit": self.length_unit,
                "verdict": self.verdict(),
                "settings": self.settings,
                "notes": self.notes,
                "tables": self.tables,
                "correlation_columns": self.correlation_columns,
                "correlation_matrices": {m: {k: v.tolist() for k, v in mats.items()} for m, mats in self.correlation.items()},
                "sections": {name: c.data for name, c in self.contributions.items() if c.data},
            }
        )

    def to_json(self, path: str | Path) -> Path:
        """All tables, matrices and the verdict as JSON (nan written as null)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
        return path

    def to_csv(self, directory: str | Path) -> dict[str, Path]:
        """One CSV per table in ``directory``; returns table name -> path."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        out = {}
        for name, rows in self.tables.items():
            out[name] = write_rows_csv(directory / f"{name}.csv", rows)
        return out


def write_rows_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return path


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def shared_numeric_columns(a: DNA, b: DNA, columns: Sequence[str] | None) -> list[str]:
    """The columns to compare: ``columns`` (each must be in both), else every column in both, in a's order."""
    if columns is None:
        return [c for c in a.names if c in b.columns]
    missing = [(c, side) for c in columns for side, d in (("a", a), ("b", b)) if c not in d.columns]
    if missing:
        c, side = missing[0]
        have = a.names if side == "a" else b.names
        raise InputError(f"compare: column {c!r} is not in table {side}; pass columns from {', '.join(have)}")
    return list(columns)


def _rows(dna: DNA, column: str, most: int = 5) -> str:
    """`` (rows ID, ...)`` naming the first rows where ``column`` is not finite, '' when none."""
    bad = np.flatnonzero(~np.isfinite(dna.columns[column]))
    if bad.size == 0:
        return ""
    return f" (rows {', '.join(dna.ids[i] for i in bad[:most])}{', ...' if bad.size > most else ''})"


def _descriptor_step(
    a: DNA,
    b: DNA,
    columns: Sequence[str] | None,
    labels: tuple[str, str],
    n_boot: int,
    rng: np.random.Generator,
    confidence: float,
    notes: list[str],
):
    """Univariate statistics of every shared column with >= 2 finite values in each table."""
    descriptors, values, kept = {}, {}, []
    for c in shared_numeric_columns(a, b, columns):
        x, y = a.columns[c], b.columns[c]
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        dropped = (len(a) - x.size, len(b) - y.size)
        if x.size < 2 or y.size < 2:
            notes.append(f"{c}: skipped, fewer than 2 finite values ({x.size} in {labels[0]}, {y.size} in {labels[1]})")
            continue
        if any(dropped):
            notes.append(
                f"{c}: dropped {dropped[0]} non-finite values in {labels[0]}{_rows(a, c)}, {dropped[1]} in {labels[1]}{_rows(b, c)}"
            )
        descriptors[c] = descriptor_statistics(x, y, n_boot, rng, confidence)
        values[c] = (x, y)
        kept.append(c)
    if not kept:
        raise InputError(
            f"compare: tables share no numeric column with >= 2 finite values "
            f"(a has {', '.join(a.names) or 'none'}; b has {', '.join(b.names) or 'none'})"
        )
    return descriptors, values, kept


def _correlation_step(
    a: DNA,
    b: DNA,
    kept: list[str],
    n_boot: int,
    rng: np.random.Generator,
    confidence: float,
    notes: list[str],
    labels: tuple[str, str] = ("a", "b"),
):
    """Correlation matrices over the varying columns, rows finite in every one of them, with
    each pair's two-sample noise band from resampling a."""
    Xa, Xb = (d.matrix(kept)[np.all(np.isfinite(d.matrix(kept)), axis=1)] for d in (a, b))
    const_a, const_b = constant_columns(Xa), constant_columns(Xb)
    enough = len(Xa) > 2 and len(Xb) > 2
    corr_cols = [c for i, c in enumerate(kept) if enough and not const_a[i] and not const_b[i]]
    for i, c in enumerate(kept):
        if c in corr_cols:
            continue
        where = " and ".join(lab for lab, k in zip(labels, (const_a[i], const_b[i])) if k)
        why = (
            f"constant in {where}"
            if enough and where
            else f"too few complete rows ({len(Xa)} in {labels[0]}, {len(Xb)} in {labels[1]})"
        )
        notes.append(f"{c}: left out of the correlation matrices ({why}): no correlation")
    idx = [kept.index(c) for c in corr_cols]
    Xa, Xb = Xa[:, idx], Xb[:, idx]
    correlation = {}
    if len(corr_cols) < 2:
        return [], correlation, (Xa, Xb)
    for m in CORRELATION_METHODS:
        ca, cb = correlation_matrix(Xa, m), correlation_matrix(Xb, m)
        correlation[m] = {
            "a": ca,
            "b": cb,
            "difference": cb - ca,
            "noise_abs": correlation_noise(Xa, len(Xb), m, n_boot, rng, confidence),
        }
    return corr_cols, correlation, (Xa, Xb)


def _units(a: DNA, b: DNA, kept: list[str], length_unit: str | None, notes: list[str]) -> dict[str, str]:
    units = {c: physical_unit(a.units.get(c, "-"), length_unit) for c in kept}
    for c in kept:
        ub = physical_unit(b.units.get(c, "-"), length_unit)
        if ub != units[c] and ub != "-" and units[c] != "-":
            notes.append(f"{c}: units differ ({units[c]} in a, {ub} in b); values are compared as they are")
    if not length_unit and any(_LENGTH.search(u) for u in units.values()):
        notes.append("lengths are in L: the tables carry no length unit (pass length_unit)")
    return units


def compare(
    a: DNA,
    b: DNA,
    labels: tuple[str, str] = ("parents", "clones"),
    columns: Sequence[str] | None = None,
    n_boot: int = 2000,
    rng: np.random.Generator | int | None = None,
    confidence: float = 0.95,
    length_unit: str | None = None,
    sections: Sequence[Any] | None = None,
) -> Comparison:
    """Compare DNA table ``b`` against reference ``a`` (see ``Comparison``).

    Non-finite entries (dirty rows) are dropped per column for the univariate statistics and per
    row (all compared columns finite) for correlations. ``n_boot`` resamples are used both for a's
    bootstrap intervals and for the sampling-noise bands. ``rng``: a Generator, or a seed; the
    default seed 0 makes a report reproducible. ``length_unit`` replaces the units' ``L`` (e.g.
    "mm"). ``sections``: ``report_sections`` plugins (instances or registered names); default every
    registered one, each used where it ``applies``.
    """
    if n_boot < 10:
        raise InputError(f"compare: n_boot must be >= 10, got {n_boot}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)
    labels = (str(labels[0]), str(labels[1]))
    if labels[0] == labels[1]:
        raise InputError(f"compare: the two labels must differ, got {labels!r}")
    notes: list[str] = []
    descriptors, values, kept = _descriptor_step(a, b, columns, labels, n_boot, rng, confidence, notes)
    corr_cols, correlation, correlated = _correlation_step(a, b, kept, n_boot, rng, confidence, notes, labels)
    comp = Comparison(
        labels=labels,
        sizes={labels[0]: len(a), labels[1]: len(b)},
        columns=kept,
        units=_units(a, b, kept, length_unit, notes),
        descriptors=descriptors,
        correlation_columns=corr_cols,
        correlation=correlation,
        length_unit=length_unit or "",
        settings={
            "n_boot": n_boot,
            "confidence": confidence,
            "bootstrap_method": "BCa",
            "error_definition": "100 * (b - a) / |a|",
            "std": "sample (ddof=1)",
        },
        notes=notes,
        values=values,
        correlated_values=correlated,
        dna_a=a,
        dna_b=b,
    )
    from .sections import contribute_all

    comp.contributions = contribute_all(comp, sections, rng)
    return comp
