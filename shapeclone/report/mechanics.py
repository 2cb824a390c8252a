"""The report's simulation section: a Simulator's ``run_many`` result as a table of means with
95 % confidence intervals per population and the difference row(s).

It reads the core's :func:`shapeclone.mechanics.summarize_runs` shape ("populations": name ->
scalar -> {n, mean, std, ci_low, ci_high}; "differences": "B - A" -> scalar -> {difference,
ci_low, ci_high, relative_percent}), so any simulator's result works. A result may also carry
"title", "metrics" (scalar -> [label, unit, factor to that unit], shown in that order; without
it every scalar is shown under its own name), "text" and "figures" (title -> image path).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

DEFAULT_TITLE = "Simulation"


def is_mechanics_result(obj: Any) -> bool:
    """True for a ``summarize_runs``-shaped result (what ``Simulator.run_many`` returns)."""
    if not isinstance(obj, Mapping):
        return False
    pops = obj.get("populations")
    return isinstance(pops, Mapping) and bool(pops) and all(isinstance(v, Mapping) for v in pops.values())


def is_finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(float(x))


def format_interval(mean: float, low: float, high: float, factor: float = 1.0, digits: int = 3) -> str:
    """'m [lo, hi]' in significant digits; the interval is left out when it is not finite (one run)."""
    if not is_finite(mean):
        return "–"
    m = f"{mean * factor:.{digits}g}"
    if is_finite(low) and is_finite(high):
        return f"{m} [{low * factor:.{digits}g}, {high * factor:.{digits}g}]"
    return m


def metric_labels(result: Mapping[str, Any]) -> dict[str, tuple[str, str, float]]:
    """scalar -> (label, unit, factor) of the scalars shown: the result's "metrics" present in it,
    else every scalar of every population under its own name."""
    present = set().union(*(set(v) for v in result["populations"].values()))
    given = result.get("metrics")
    if isinstance(given, Mapping) and given:
        return {m: (str(v[0]), str(v[1]), float(v[2])) for m, v in given.items() if m in present}
    return {m: (m, "", 1.0) for m in sorted(present)}


def _header(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def differences(result: Mapping[str, Any]) -> dict[str, dict[str, dict[str, float]]]:
    """'B − A' -> metric -> {difference, ci_low, ci_high, relative_percent} (the core's "differences")."""
    diffs = result.get("differences")
    if not isinstance(diffs, Mapping):
        return {}
    return {
        str(of).replace(" - ", " − "): {m: d for m, d in table.items() if isinstance(d, Mapping)}
        for of, table in diffs.items()
        if isinstance(table, Mapping)
    }


def mechanics_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per population (mean [95 % CI] of each metric, number of runs) and one row per
    difference (B − A [Welch 95 % CI] (relative to A))."""
    labels = metric_labels(result)
    rows = []
    for name, table in result["populations"].items():
        n = max((int(table[m]["n"]) for m in labels if m in table), default=0)
        row: dict[str, Any] = {"population": name, "runs": n}
        for m, (label, unit, factor) in labels.items():
            t = table.get(m)
            row[_header(label, unit)] = format_interval(t["mean"], t["ci_low"], t["ci_high"], factor) if t else "–"
        rows.append(row)
    for of, diff in differences(result).items():
        row = {"population": of, "runs": ""}
        for m, (label, unit, factor) in labels.items():
            d = diff.get(m)
            text = format_interval(d["difference"], d["ci_low"], d["ci_high"], factor) if d else "–"
            if d and is_finite(d.get("relative_percent")):
                text += f" ({d['relative_percent']:+.1f} %)"
            row[_header(label, unit)] = text
        rows.append(row)
    return rows


def interval_sentence(result: Mapping[str, Any]) -> str:
    """Which differences have a 95 % interval that excludes zero (a detectable difference)."""
    labels = metric_labels(result)
    parts = []
    for of, diff in differences(result).items():
        out = [
            labels[m][0]
            for m, d in diff.items()
            if m in labels
            and is_finite(d.get("ci_low"))
            and is_finite(d.get("ci_high"))
            and not d["ci_low"] <= 0.0 <= d["ci_high"]
        ]
        parts.append(
            f"{of}: "
            + (
                f"zero is outside the 95 % interval of {', '.join(out)}."
                if out
                else "zero is inside every 95 % interval (no difference detected; that alone does not show equivalence)."
            )
        )
    return " ".join(parts)


def mechanics_section(result: Mapping[str, Any], title: str | None = None) -> dict[str, Any]:
    """The report section (the dict ``write_report``'s ``extra_sections`` takes) for a
    ``run_many`` result; ``title`` defaults to the result's "title"."""
    text = " ".join(
        t
        for t in (
            str(result.get("text") or "Means over runs with Student-t 95 % intervals; differences with Welch's 95 % interval."),
            interval_sentence(result),
        )
        if t
    )
    figures = {str(name): str(path) for name, path in (result.get("figures") or {}).items() if Path(path).exists()}
    return {
        "title": title or str(result.get("title") or DEFAULT_TITLE),
        "text": text,
        "tables": {"mechanics_means_ci": mechanics_rows(result)},
        "figures": figures,
    }
