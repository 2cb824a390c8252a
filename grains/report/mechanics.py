"""The report's mechanics section: a Simulator's ``run_many`` result as a table of means with 95 %
confidence intervals per population, the difference row(s), and the friction-mobilisation figure
(thesis §5: Tables 8-10 and Fig. 15).

It reads the core's :func:`shapeclone.mechanics.summarize_runs` shape ("populations": name ->
scalar -> {n, mean, std, ci_low, ci_high}; "differences": "B - A" -> scalar -> {difference,
ci_low, ci_high, relative_percent}), so any simulator's result works; a result that also carries
"figures" (title -> image path) or "text" shows those too.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

#: scalar -> (label, unit, factor to that unit); shown in this order when present
MECHANICS_METRICS: dict[str, tuple[str, str, float]] = {
    "peak_friction_angle_deg": ("peak friction angle", "deg", 1.0),
    "axial_strain_at_peak": ("axial strain at peak", "%", 100.0),
    "sigma1_at_peak_Pa": ("σ1 at peak", "kPa", 1e-3),
    "hydro_porosity": ("porosity after hydrostatic", "", 1.0),
    "hydro_coordination": ("coordination after hydrostatic", "", 1.0),
    "hydro_p_Pa": ("p after hydrostatic", "kPa", 1e-3),
    "hydro_J2_Pa2": ("J2 after hydrostatic", "kPa²", 1e-6),
}


def is_mechanics_result(obj: Any) -> bool:
    """True for a ``summarize_runs``-shaped result (what ``Simulator.run_many`` returns)."""
    if not isinstance(obj, Mapping):
        return False
    pops = obj.get("populations")
    return isinstance(pops, Mapping) and bool(pops) and all(isinstance(v, Mapping) for v in pops.values())


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(float(x))


def format_interval(mean: float, low: float, high: float, factor: float = 1.0, digits: int = 3) -> str:
    """'m [lo, hi]' in significant digits; the interval is left out when it is not finite (one run)."""
    if not _finite(mean):
        return "–"
    m = f"{mean * factor:.{digits}g}"
    if _finite(low) and _finite(high):
        return f"{m} [{low * factor:.{digits}g}, {high * factor:.{digits}g}]"
    return m


def _metrics(result: Mapping[str, Any]) -> list[str]:
    present = set().union(*(set(v) for v in result["populations"].values()))
    return [m for m in MECHANICS_METRICS if m in present]


def _header(metric: str) -> str:
    label, unit, _ = MECHANICS_METRICS[metric]
    return f"{label} [{unit}]" if unit else label


def mechanics_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per population (mean [95 % CI] of each metric, number of runs) and one row per
    difference (B − A [Welch 95 % CI] (relative to A))."""
    metrics = _metrics(result)
    rows = []
    for name, table in result["populations"].items():
        n = max((int(table[m]["n"]) for m in metrics if m in table), default=0)
        row: dict[str, Any] = {"population": name, "runs": n}
        for m in metrics:
            t = table.get(m)
            row[_header(m)] = format_interval(t["mean"], t["ci_low"], t["ci_high"], MECHANICS_METRICS[m][2]) if t else "–"
        rows.append(row)
    for of, diff in _differences(result).items():
        row = {"population": of, "runs": ""}
        for m in metrics:
            d = diff.get(m)
            if not d:
                row[_header(m)] = "–"
                continue
            text = format_interval(d["difference"], d["ci_low"], d["ci_high"], MECHANICS_METRICS[m][2])
            if _finite(d.get("relative_percent")):
                text += f" ({d['relative_percent']:+.1f} %)"
            row[_header(m)] = text
        rows.append(row)
    return rows


def _differences(result: Mapping[str, Any]) -> dict[str, dict[str, dict[str, float]]]:
    """'B − A' -> metric -> {difference, ci_low, ci_high, relative_percent} (the core's "differences")."""
    diffs = result.get("differences")
    if not isinstance(diffs, Mapping):
        return {}
    return {str(of).replace(" - ", " − "): {m: d for m, d in table.items() if isinstance(d, Mapping)}
            for of, table in diffs.items() if isinstance(table, Mapping)}


def peak_difference_sentence(result: Mapping[str, Any]) -> str:
    """The headline: the difference of the peak friction angle with its interval, and whether
    the interval contains zero."""
    parts = []
    for of, diff in _differences(result).items():
        d = diff.get("peak_friction_angle_deg")
        if not d or not _finite(d["difference"]):
            continue
        s = f"Peak friction angle {of}: {d['difference']:+.2f}°"
        if _finite(d["ci_low"]) and _finite(d["ci_high"]):
            inside = d["ci_low"] <= 0.0 <= d["ci_high"]
            s += (f" (95 % CI [{d['ci_low']:+.2f}, {d['ci_high']:+.2f}]°: "
                  + ("zero is inside the interval, no detectable difference" if inside else "zero is outside the interval") + ")")
        s1 = diff.get("sigma1_at_peak_Pa")
        if s1 and _finite(s1.get("relative_percent")):
            s += f"; σ1 at peak {s1['relative_percent']:+.1f} %"
        parts.append(s + ".")
    return " ".join(parts)


def mechanics_section(result: Mapping[str, Any], title: str = "Mechanics: triaxial test (thesis §5, Tables 8–10, Fig. 15)") -> dict[str, Any]:
    """The report section (the dict ``write_report``'s ``extra_sections`` takes) for a
    ``run_many`` result."""
    text = " ".join(t for t in (str(result.get("text") or "Means over runs with Student-t 95 % intervals; "
                                                         "differences with Welch's 95 % interval."),
                                peak_difference_sentence(result)) if t)
    figures = {}
    for name, path in (result.get("figures") or {}).items():
        if Path(path).exists():
            figures[str(name)] = str(path)
    return {"title": title, "text": text, "tables": {"mechanics_means_ci": mechanics_rows(result)}, "figures": figures}
