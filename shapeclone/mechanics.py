"""Aggregation of repeated simulations: means with confidence intervals and differences."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats


def mean_ci(values: Sequence[float], level: float = 0.95) -> dict[str, float]:
    """Mean, sample std and the Student-t confidence interval of the mean."""
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": float("nan"), "std": float("nan"), "ci_low": float("nan"), "ci_high": float("nan")}
    m = float(v.mean())
    sd = float(v.std(ddof=1)) if n > 1 else float("nan")
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / np.sqrt(n)) if n > 1 else float("nan")
    return {"n": n, "mean": m, "std": sd, "ci_low": m - half, "ci_high": m + half}


def difference_ci(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> dict[str, float]:
    """b - a with Welch's confidence interval (unequal variances)."""
    a = np.asarray([x for x in a if np.isfinite(x)], float)
    b = np.asarray([x for x in b if np.isfinite(x)], float)
    if len(a) < 2 or len(b) < 2:
        d = float(np.mean(b) - np.mean(a)) if len(a) and len(b) else float("nan")
        return {"difference": d, "ci_low": float("nan"), "ci_high": float("nan"), "relative_percent": float("nan")}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = np.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if se > 0 else len(a) + len(b) - 2
    d = float(b.mean() - a.mean())
    half = float(stats.t.ppf(0.5 + level / 2, dof) * se)
    return {
        "difference": d,
        "ci_low": d - half,
        "ci_high": d + half,
        "relative_percent": 100.0 * d / abs(a.mean()) if a.mean() != 0 else float("nan"),
    }


def equivalence_test(a: Sequence[float], b: Sequence[float], margin: float, alpha: float = 0.05) -> dict[str, Any]:
    """Two one-sided Welch t-tests (TOST) of |b - a| < ``margin``: the (1 - 2 alpha) interval of
    b - a (90 % for alpha 0.05), the TOST p-value (the larger one-sided p) and ``equivalent`` when
    that interval lies inside ±margin (p < alpha). Fewer than two finite values each: undecided."""
    a = np.asarray([x for x in a if np.isfinite(x)], float)
    b = np.asarray([x for x in b if np.isfinite(x)], float)
    out: dict[str, Any] = {"margin": float(margin), "alpha": alpha, "equivalent": False}
    if len(a) < 2 or len(b) < 2:
        return {**out, "ci_low": float("nan"), "ci_high": float("nan"), "p": float("nan")}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    d = float(b.mean() - a.mean())
    if se == 0:
        inside = abs(d) < margin
        return {**out, "ci_low": d, "ci_high": d, "p": 0.0 if inside else 1.0, "equivalent": inside}
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    half = float(stats.t.ppf(1 - alpha, dof) * se)
    p = max(float(stats.t.sf((d + margin) / se, dof)), float(stats.t.cdf((d - margin) / se, dof)))
    return {**out, "ci_low": d - half, "ci_high": d + half, "p": p, "equivalent": bool(p < alpha)}


def paired_equivalence_test(a: Sequence[float], b: Sequence[float], margin: float, alpha: float = 0.05) -> dict[str, Any]:
    """TOST of |b - a| < ``margin`` on paired values (b[i] and a[i] of one seed): a one-sample t
    interval (1 - 2 alpha) of the differences; ``equivalent`` when it lies inside ±margin. One pair:
    the difference itself with no interval (undecided, ``equivalent`` False)."""
    d = np.asarray(b, float) - np.asarray(a, float)
    d = d[np.isfinite(d)]
    out: dict[str, Any] = {"margin": float(margin), "alpha": alpha, "pairs": len(d), "equivalent": False}
    if len(d) == 0:
        return {**out, "difference": float("nan"), "ci_low": float("nan"), "ci_high": float("nan"), "p": float("nan")}
    m = float(d.mean())
    if len(d) < 2:
        return {**out, "difference": m, "ci_low": float("nan"), "ci_high": float("nan"), "p": float("nan")}
    se = float(d.std(ddof=1) / np.sqrt(len(d)))
    if se == 0:
        inside = abs(m) < margin
        return {**out, "difference": m, "ci_low": m, "ci_high": m, "p": 0.0 if inside else 1.0, "equivalent": inside}
    dof = len(d) - 1
    half = float(stats.t.ppf(1 - alpha, dof) * se)
    p = max(float(stats.t.sf((m + margin) / se, dof)), float(stats.t.cdf((m - margin) / se, dof)))
    return {**out, "difference": m, "ci_low": m - half, "ci_high": m + half, "p": p, "equivalent": bool(p < alpha)}


def summarize_runs(
    results: Mapping[str, Sequence[Any]], out_dir: str | None = None, margins: Mapping[str, float] | None = None
) -> dict[str, Any]:
    """``results``: population name -> list of SimulationResult. Scalars are aggregated:
    "populations": name -> scalar -> :func:`mean_ci`; "differences": "B - A" -> scalar ->
    :func:`difference_ci`, for every population B after the first, A, with "equivalence"
    (:func:`equivalence_test`) for every scalar ``margins`` names."""
    table: dict[str, dict[str, Any]] = {}
    for name, runs in results.items():
        keys = sorted({k for r in runs for k in r.scalars})
        table[name] = {k: mean_ci([r.scalars.get(k, np.nan) for r in runs]) for k in keys}
    out: dict[str, Any] = {"populations": table, "differences": {}}
    names = list(results)
    for b in names[1:]:
        a = names[0]
        keys = sorted(set(table[a]) & set(table[b]))
        diffs = {}
        for k in keys:
            va, vb = [r.scalars.get(k, np.nan) for r in results[a]], [r.scalars.get(k, np.nan) for r in results[b]]
            diffs[k] = difference_ci(va, vb)
            if margins and k in margins:
                diffs[k]["equivalence"] = equivalence_test(va, vb, margins[k])
        out["differences"][f"{b} - {a}"] = diffs
    out["runs"] = {name: [r.scalars for r in runs] for name, runs in results.items()}
    if out_dir:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "mechanics_summary.json").write_text(json.dumps(out, indent=2, default=float))
    return out
