"""`compare`: the statistics that show (or refute) that population b is like population a.

Everything here is numbers; figures and HTML are in ``figures``, ``render`` and ``html``.
Errors are signed percentages of a's value: ``100 * (b - a) / |a|``; the thesis tables quote
their magnitudes.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy import stats

from ..errors import InputError
from ..population import DNA
from .gradation import WEIGHTINGS, Gradation, gradation
from .thesis import THESIS_ERRORS, THESIS_GRADATION

GRADATION_COLUMNS = ("equivalent_diameter", "sieve_diameter")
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
    """Sample standard deviation (ddof=1), the thesis's and MATLAB's ``std``."""
    return np.std(x, ddof=1, axis=axis)


def bootstrap_interval(x: np.ndarray, statistic, n_resamples: int, rng: np.random.Generator,
                       confidence: float = 0.95) -> tuple[float, float]:
    """scipy.stats.bootstrap BCa interval of ``statistic(x, axis)``."""
    if x.size < 3 or np.ptp(x) == 0:
        v = float(statistic(x, axis=-1)) if x.size >= 2 else float("nan")
        return v, v
    res = stats.bootstrap((x,), statistic, n_resamples=n_resamples, confidence_level=confidence,
                          method="BCa", vectorized=True, rng=rng)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _resample_index_batches(n_from: int, size: int, n_resamples: int, rng: np.random.Generator):
    batch = max(1, _RESAMPLE_CHUNK_VALUES // max(size, 1))
    done = 0
    while done < n_resamples:
        k = min(batch, n_resamples - done)
        yield rng.integers(0, n_from, (k, size))
        done += k


def noise_errors(x: np.ndarray, n_ref: int, n_new: int, n_resamples: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Mean and std errors (%) between two samples of sizes ``n_ref`` and ``n_new`` both drawn with
    replacement from ``x``: the spread that sampling noise alone gives when b is exactly like a."""
    mean_err, std_err = [], []
    ref_batches = _resample_index_batches(x.size, n_ref, n_resamples, rng)
    new_batches = _resample_index_batches(x.size, n_new, n_resamples, rng)
    for ia, ib in zip(ref_batches, new_batches):
        k = min(len(ia), len(ib))
        xa, xb = x[ia[:k]], x[ib[:k]]
        ma, mb = xa.mean(axis=1), xb.mean(axis=1)
        sa, sb = sample_std(xa, axis=1), sample_std(xb, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            mean_err.append(100.0 * (mb - ma) / np.abs(ma))
            std_err.append(100.0 * (sb - sa) / np.abs(sa))
    return {"mean": np.concatenate(mean_err), "std": np.concatenate(std_err)}


def noise_band(errors: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """(low, high) central ``confidence`` band of signed errors and the ``confidence`` quantile of
    their magnitude (an |error| below it is within sampling noise)."""
    e = errors[np.isfinite(errors)]
    if e.size == 0:
        return float("nan"), float("nan"), float("nan")
    tail = 100.0 * (1 - confidence) / 2
    lo, hi = np.percentile(e, [tail, 100 - tail])
    return float(lo), float(hi), float(np.percentile(np.abs(e), 100 * confidence))


def descriptor_statistics(x: np.ndarray, y: np.ndarray, n_boot: int, rng: np.random.Generator,
                          confidence: float = 0.95) -> dict[str, float]:
    """Every univariate statistic of one descriptor: x is population a's values, y is b's."""
    row: dict[str, float] = {"n_a": int(x.size), "n_b": int(y.size)}
    row["mean_a"], row["mean_b"] = float(np.mean(x)), float(np.mean(y))
    row["std_a"], row["std_b"] = float(sample_std(x)), float(sample_std(y))
    row["median_a"], row["median_b"] = float(np.median(x)), float(np.median(y))
    row["mean_error_pct"] = error_pct(row["mean_b"], row["mean_a"])
    row["std_error_pct"] = error_pct(row["std_b"], row["std_a"])
    ks = stats.ks_2samp(y, x)
    row["ks_statistic"], row["ks_pvalue"] = float(ks.statistic), float(ks.pvalue)
    row["wasserstein"] = float(stats.wasserstein_distance(x, y))
    row["mean_a_ci_low"], row["mean_a_ci_high"] = bootstrap_interval(x, np.mean, n_boot, rng, confidence)
    row["std_a_ci_low"], row["std_a_ci_high"] = bootstrap_interval(x, sample_std, n_boot, rng, confidence)
    noise = noise_errors(x, x.size, y.size, n_boot, rng)
    for key in ("mean", "std"):
        lo, hi, mag = noise_band(noise[key], confidence)
        row[f"{key}_error_noise_low_pct"], row[f"{key}_error_noise_high_pct"] = lo, hi
        row[f"{key}_error_noise_abs_pct"] = mag
        err = row[f"{key}_error_pct"]
        row[f"{key}_within_noise"] = bool(np.isfinite(err) and np.isfinite(mag) and abs(err) <= mag)
    return row


def gradation_noise(d: np.ndarray, volumes: np.ndarray | None, n_new: int, column: str, weighting: str,
                    n_resamples: int, rng: np.random.Generator, confidence: float = 0.95) -> dict[str, float]:
    """|error| (%) of D10/D30/D60/Cu/Cc below which two samples drawn from ``d`` (sizes len(d) and
    ``n_new``) fall in ``confidence`` of draws: the gradation's sampling-noise threshold."""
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


def correlation_matrix(X: np.ndarray, method: str) -> np.ndarray:
    """(k, k) Pearson or Spearman matrix of the columns of X. Spearman is Pearson of the ranks
    (scipy.stats.rankdata, ties averaged): scipy.stats.spearmanr returns a scalar, not a matrix,
    for two columns."""
    if method == "spearman":
        X = stats.rankdata(X, axis=0)
    return np.corrcoef(X, rowvar=False)


# -- the comparison --------------------------------------------------------------------------
@dataclass
class Comparison:
    """The statistics of population b (e.g. clones) against population a (e.g. parents).

    ``descriptors``: column -> statistics row (see ``descriptor_statistics``); ``correlation``:
    method -> {"a", "b", "difference" (b - a)} matrices over ``correlation_columns``;
    ``gradation``: column -> {"a": Gradation, "b": Gradation, "errors_pct", "noise_abs_pct"}.
    """

    labels: tuple[str, str]
    sizes: dict[str, int]
    columns: list[str]
    units: dict[str, str]
    descriptors: dict[str, dict[str, Any]]
    correlation_columns: list[str]
    correlation: dict[str, dict[str, np.ndarray]]
    gradation: dict[str, dict[str, Any]]
    gradation_weighting: str
    settings: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    values: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)
    correlated_values: tuple[np.ndarray, np.ndarray] = field(default=(np.zeros((0, 0)), np.zeros((0, 0))), repr=False)

    # -- tables -----------------------------------------------------------------------------
    @property
    def tables(self) -> dict[str, list[dict[str, Any]]]:
        """Every table as a list of plain-dict rows (JSON/CSV ready; nan stays float nan)."""
        return {
            "descriptors": self.descriptor_table(),
            "thesis_table4_mean_errors": self.thesis_table("mean"),
            "thesis_table5_std_errors": self.thesis_table("std"),
            "gradation": self.gradation_table(),
            "correlations": self.correlation_table(),
        }

    def descriptor_table(self) -> list[dict[str, Any]]:
        return [{"descriptor": c, "unit": self.units.get(c, "-"), **self.descriptors[c]} for c in self.columns]

    def thesis_table(self, which: str) -> list[dict[str, Any]]:
        """Thesis Table 4 (``which="mean"``) or Table 5 (``"std"``): our |error| beside GSC 2.0's."""
        rows = []
        for c in self.columns:
            r = self.descriptors[c]
            thesis = THESIS_ERRORS.get(c)
            err = r[f"{which}_error_pct"]
            rows.append({
                "descriptor": c,
                "thesis_name": thesis[0] if thesis else "",
                f"{which}_error_pct": err,
                f"abs_{which}_error_pct": abs(err) if np.isfinite(err) else float("nan"),
                "noise_abs_pct": r[f"{which}_error_noise_abs_pct"],
                "within_noise": r[f"{which}_within_noise"],
                "thesis_gsc2_pct": (thesis[1] if which == "mean" else thesis[2]) if thesis else float("nan"),
            })
        return rows

    def gradation_table(self) -> list[dict[str, Any]]:
        rows = []
        la, lb = self.labels
        for col, g in self.gradation.items():
            sa, sb = g["a"].summary(), g["b"].summary()
            for key in ("D10", "D30", "D60", "Cu", "Cc"):
                thesis_ok = col == "equivalent_diameter" and key in ("Cu", "Cc") and self.gradation_weighting == "count"
                rows.append({
                    "column": col, "weighting": self.gradation_weighting, "quantity": key,
                    la: sa[key], lb: sb[key], "error_pct": g["errors_pct"][key],
                    "noise_abs_pct": g["noise_abs_pct"].get(key, float("nan")),
                    "thesis_parents": THESIS_GRADATION["parents"][key] if thesis_ok else float("nan"),
                    "thesis_clones": THESIS_GRADATION["clones"][key] if thesis_ok else float("nan"),
                    "thesis_error_pct": THESIS_GRADATION["error_pct"][key] if thesis_ok else float("nan"),
                })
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
                rows.append(row)
        return rows

    def correlated_pairs(self, threshold: float = 0.3, method: str = "pearson") -> list[tuple[str, str, float]]:
        """Pairs whose correlation in a exceeds ``threshold`` in magnitude, strongest first."""
        mat = self.correlation[method]["a"]
        cols = self.correlation_columns
        pairs = [(cols[i], cols[j], float(mat[i, j])) for i in range(len(cols)) for j in range(i + 1, len(cols))
                 if np.isfinite(mat[i, j]) and abs(mat[i, j]) > threshold]
        return sorted(pairs, key=lambda p: -abs(p[2]))

    # -- output -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _jsonable({
            "labels": list(self.labels), "sizes": self.sizes, "units": self.units,
            "settings": self.settings, "notes": self.notes, "tables": self.tables,
            "correlation_columns": self.correlation_columns,
            "correlation_matrices": {m: {k: v.tolist() for k, v in mats.items()} for m, mats in self.correlation.items()},
            "gradation_curves": {col: {side: {"diameters": g[side].diameters.tolist(),
                                              "percent_passing": g[side].percent_passing.tolist()}
                                       for side in ("a", "b")} for col, g in self.gradation.items()},
        })

    def to_json(self, path: str | Path) -> Path:
        """All tables, matrices and curves as JSON (nan written as null)."""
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


def compare(a: DNA, b: DNA, labels: tuple[str, str] = ("parents", "clones"), columns: Sequence[str] | None = None,
            n_boot: int = 2000, rng: np.random.Generator | int | None = None, gradation_weighting: str = "count",
            gradation_columns: Sequence[str] | None = None, confidence: float = 0.95) -> Comparison:
    """Compare DNA table ``b`` against reference ``a`` (see ``Comparison``).

    Non-finite entries (dirty rows) are dropped per column for the univariate statistics and per
    row (all compared columns finite) for correlations. ``n_boot`` resamples are used both for a's
    bootstrap intervals and for the sampling-noise bands. ``rng``: a Generator, or a seed; the
    default seed 0 makes a report reproducible. ``gradation_weighting``: "count" (default, as the
    thesis's Fig. 12) or "mass" (by the ``volume`` column when both tables have it, else by d³).
    """
    if gradation_weighting not in WEIGHTINGS:
        raise InputError(f"compare: gradation_weighting must be one of {', '.join(WEIGHTINGS)}, got {gradation_weighting!r}")
    if n_boot < 10:
        raise InputError(f"compare: n_boot must be >= 10, got {n_boot}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)
    labels = (str(labels[0]), str(labels[1]))
    if labels[0] == labels[1]:
        raise InputError(f"compare: the two labels must differ, got {labels!r}")
    notes: list[str] = []
    descriptors, values, kept = {}, {}, []
    for c in shared_numeric_columns(a, b, columns):
        x, y = a.columns[c], b.columns[c]
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        dropped = (len(a) - x.size, len(b) - y.size)
        if x.size < 2 or y.size < 2:
            notes.append(f"{c}: skipped, fewer than 2 finite values ({x.size} in {labels[0]}, {y.size} in {labels[1]})")
            continue
        if any(dropped):
            notes.append(f"{c}: dropped {dropped[0]} non-finite values in {labels[0]}, {dropped[1]} in {labels[1]}")
        descriptors[c] = descriptor_statistics(x, y, n_boot, rng, confidence)
        values[c] = (x, y)
        kept.append(c)
    if not kept:
        raise InputError(f"compare: tables share no numeric column with >= 2 finite values "
                         f"(a has {', '.join(a.names) or 'none'}; b has {', '.join(b.names) or 'none'})")

    # correlations: varying columns only, rows finite in every one of them
    def finite_rows(d: DNA) -> np.ndarray:
        return np.all(np.isfinite(d.matrix(kept)), axis=1)

    Xa, Xb = a.matrix(kept)[finite_rows(a)], b.matrix(kept)[finite_rows(b)]
    corr_cols = [c for i, c in enumerate(kept) if len(Xa) > 2 and len(Xb) > 2 and np.ptp(Xa[:, i]) > 0 and np.ptp(Xb[:, i]) > 0]
    for c in kept:
        if c not in corr_cols:
            notes.append(f"{c}: left out of the correlation matrices (constant, or too few complete rows)")
    idx = [kept.index(c) for c in corr_cols]
    Xa, Xb = Xa[:, idx], Xb[:, idx]
    correlation = {}
    if len(corr_cols) >= 2:
        for m in CORRELATION_METHODS:
            ca, cb = correlation_matrix(Xa, m), correlation_matrix(Xb, m)
            correlation[m] = {"a": ca, "b": cb, "difference": cb - ca}
    else:
        corr_cols = []

    grad: dict[str, dict[str, Any]] = {}
    gcols = [c for c in (gradation_columns or GRADATION_COLUMNS) if c in descriptors]
    for col in gcols:
        use_volume = gradation_weighting == "mass" and "volume" in a.columns and "volume" in b.columns
        da, db = a.columns[col], b.columns[col]
        va = a.columns["volume"] if use_volume else None
        vb = b.columns["volume"] if use_volume else None
        ok_a = np.isfinite(da) & (da > 0) & (np.isfinite(va) if va is not None else True)
        ok_b = np.isfinite(db) & (db > 0) & (np.isfinite(vb) if vb is not None else True)
        if ok_a.sum() < 2 or ok_b.sum() < 2:
            notes.append(f"gradation of {col}: skipped, fewer than 2 positive diameters")
            continue
        va = va[ok_a] if va is not None else None
        vb = vb[ok_b] if vb is not None else None
        ga = gradation(da[ok_a], col, gradation_weighting, va)
        gb = gradation(db[ok_b], col, gradation_weighting, vb)
        sa, sb = ga.summary(), gb.summary()
        grad[col] = {"a": ga, "b": gb, "errors_pct": {k: error_pct(sb[k], sa[k]) for k in sa},
                     "noise_abs_pct": gradation_noise(da[ok_a], va, int(ok_b.sum()), col, gradation_weighting,
                                                      n_boot, rng, confidence)}
        if gradation_weighting == "mass" and not use_volume:
            notes.append(f"gradation of {col}: mass weighted by {col}³ (no volume column in both tables)")

    return Comparison(
        labels=labels, sizes={labels[0]: len(a), labels[1]: len(b)}, columns=kept,
        units={c: a.units.get(c, "-") for c in kept}, descriptors=descriptors,
        correlation_columns=corr_cols, correlation=correlation, gradation=grad,
        gradation_weighting=gradation_weighting,
        settings={"n_boot": n_boot, "confidence": confidence, "bootstrap_method": "BCa",
                  "error_definition": "100 * (b - a) / |a|", "std": "sample (ddof=1)",
                  "gradation_weighting": gradation_weighting,
                  "gradation_interpolation": "linear in log diameter, Hazen plotting position"},
        notes=notes, values=values, correlated_values=(Xa, Xb),
    )
