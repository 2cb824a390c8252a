"""The triaxial test's report labels (thesis §5: Tables 8-10 and Fig. 15) for the core's generic
simulation section: its title, the metrics shown with their labels and units, and the headline
on the peak friction angle. ``grains.dem.triaxial.compare_mechanics`` puts them in its result."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from shapeclone.report.mechanics import differences, is_finite

TRIAXIAL_TITLE = "Mechanics: triaxial test (thesis §5, Tables 8–10, Fig. 15)"

#: scalar -> (label, unit, factor to that unit); shown in this order when present
TRIAXIAL_METRICS: dict[str, tuple[str, str, float]] = {
    "peak_friction_angle_deg": ("peak friction angle", "deg", 1.0),
    "critical_friction_angle_deg": ("critical-state friction angle", "deg", 1.0),
    "dilatancy_angle_deg": ("dilatancy angle at peak", "deg", 1.0),
    "axial_strain_at_peak": ("axial strain at peak", "%", 100.0),
    "sigma1_at_peak_Pa": ("σ1 at peak", "kPa", 1e-3),
    "hydro_porosity": ("porosity after hydrostatic", "", 1.0),
    "hydro_coordination": ("coordination after hydrostatic", "", 1.0),
    "hydro_mechanical_coordination": ("mechanical coordination after hydrostatic (rattlers excluded)", "", 1.0),
    "critical_mechanical_coordination": ("mechanical coordination at critical state", "", 1.0),
    "e50_Pa": ("E50 (secant modulus to half the peak deviator)", "MPa", 1e-6),
    "hydro_p_Pa": ("p after hydrostatic", "kPa", 1e-3),
    "hydro_J2_Pa2": ("J2 after hydrostatic", "kPa²", 1e-6),
}


def peak_difference_sentence(result: Mapping[str, Any]) -> str:
    """The headline: the peak friction angle's difference, its 95 % interval, and what the data
    support: "equivalent within ±m°" only when the TOST (its 90 % interval inside ±m) says so."""
    parts = []
    for of, diff in differences(result).items():
        d = diff.get("peak_friction_angle_deg")
        if not d or not is_finite(d["difference"]):
            continue
        s = f"Peak friction angle {of}: {d['difference']:+.2f}°"
        if is_finite(d["ci_low"]) and is_finite(d["ci_high"]):
            detected = not d["ci_low"] <= 0.0 <= d["ci_high"]
            s += f" (95 % CI [{d['ci_low']:+.2f}, {d['ci_high']:+.2f}]°" + (", a detectable difference)" if detected else ")")
        s += equivalence_clause(d.get("equivalence"))
        s1 = diff.get("sigma1_at_peak_Pa")
        if s1 and is_finite(s1.get("relative_percent")):
            s += f"; σ1 at peak {s1['relative_percent']:+.1f} %"
        parts.append(s + ".")
    return " ".join(parts)


def equivalence_clause(eq: Mapping[str, Any] | None, unit: str = "°", factor: float = 1.0) -> str:
    """'; equivalent within ±1° (TOST ...)' or what the interval shows instead ('' without a test)."""
    if not eq or not is_finite(eq.get("ci_low")):
        return ""
    m, level = eq["margin"] * factor, 100 * (1 - 2 * eq["alpha"])
    lo, hi = eq["ci_low"] * factor, eq["ci_high"] * factor
    f = "+.2f" if unit == "°" else "+.3g"
    ci = f"{level:.0f} % CI [{lo:{f}}, {hi:{f}}]{unit}, TOST p = {eq['p']:.3g}"
    if eq["equivalent"]:
        return f"; equivalent within ±{m:.3g}{unit} ({ci})"
    if lo > m or hi < -m:
        return f"; different by more than ±{m:.3g}{unit} ({ci})"
    return f"; not shown equivalent within ±{m:.3g}{unit} ({ci} reaches beyond the margin: more packings or a real difference)"


def equivalence_sentence(result: Mapping[str, Any]) -> str:
    """The TOST verdict on every other metric with a margin (critical-state and dilatancy angles,
    porosity, σ1 at peak), in the metrics' units."""
    parts = []
    for of, diff in differences(result).items():
        for key, (label, unit, factor) in TRIAXIAL_METRICS.items():
            d = diff.get(key)
            if key == "peak_friction_angle_deg" or not d or "equivalence" not in d:
                continue
            u = "°" if unit == "deg" else (f" {unit}" if unit else "")
            parts.append(
                f"{label[0].upper() + label[1:] if label[0].isascii() else label} {of}: {d['difference'] * factor:+.3g}{u}"
                + equivalence_clause(d["equivalence"], u, factor)
                + "."
            )
    return " ".join(parts)


def thesis_sentence() -> str:
    """The thesis's triaxial figures, for a reader to set beside ours."""
    from .thesis import THESIS_TRIAXIAL as T

    p, c = T["parents"], T["clones"]
    return (
        f"Thesis (GSC 2.0 §5, LS-DEM, 1000 grains, one packing each, 20 % strain): peak friction angle parents "
        f"{p['peak_friction_angle_deg']:.2f}°, clones {c['peak_friction_angle_deg']:.2f}° ({T['error_pct']['peak_friction_angle_deg']:.1f} % apart); "
        f"axial strain at peak {100 * p['axial_strain_at_peak']:.2f} / {100 * c['axial_strain_at_peak']:.2f} %; porosity after "
        f"isotropic compression {p['hydro_porosity']:.3f} / {c['hydro_porosity']:.3f}."
    )


def triaxial_report_fields(summary: Mapping[str, Any], text: str) -> dict[str, Any]:
    """ "title", "metrics" and "text" (``text``, the headline and the thesis's figures) for a triaxial run_many result."""
    return {
        "title": TRIAXIAL_TITLE,
        "metrics": TRIAXIAL_METRICS,
        "text": " ".join(
            t for t in (text, peak_difference_sentence(summary), equivalence_sentence(summary), thesis_sentence()) if t
        ),
    }
