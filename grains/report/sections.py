"""The grain sections of the likeness report (entry-point group ``shapeclone.report_sections``).

Each applies only when the compared tables carry its columns, so a report on other objects has
no gradation and no thesis tables.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from shapeclone.interfaces import Params, ReportContribution, ReportSection, SectionContent, VerdictItem
from shapeclone.report.stats import error_pct

from .gradation import Gradation, gradation, gradation_noise
from .thesis import THESIS_ERRORS, THESIS_GRADATION, THESIS_SAMPLE_SIZES

QUANTITIES = ("D10", "D30", "D60", "Cu", "Cc")


def _positive(dna: Any, column: str, volumes: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Finite positive diameters of ``column`` (and the matching finite volumes when asked)."""
    d = dna.columns[column]
    v = dna.columns["volume"] if volumes else None
    ok = np.isfinite(d) & (d > 0) & (np.isfinite(v) if v is not None else True)
    return d[ok], (v[ok] if v is not None else None)


class GradationSection(ReportSection):
    """Gradation curves (percentage passing against log diameter) with D10, D30, D60, Cu, Cc and
    their two-sample sampling-noise bands; verdict items for each. By count by default (as the
    thesis's Fig. 12); by mass weights by the ``volume`` column when both tables have it, else by d³."""

    class Params(Params):
        weighting: Literal["count", "mass"] = Field("count", description="percentage passing by grain count or by mass")
        columns: list[str] = Field(
            default_factory=lambda: ["equivalent_diameter", "sieve_diameter"],
            description="diameter columns whose gradation is shown, when present",
        )

    def _columns(self, comparison: Any) -> list[str]:
        return [c for c in self.params.columns if c in comparison.descriptors]

    def applies(self, comparison: Any) -> bool:
        return bool(self._columns(comparison))

    def contribute(self, comparison: Any, rng: np.random.Generator) -> ReportContribution:
        out = ReportContribution(data={"weighting": self.params.weighting, "columns": {}})
        rows: list[dict[str, Any]] = []
        figures, captions = {}, {}
        for col in self._columns(comparison):
            result = self._one_column(comparison, col, rng, out.notes)
            if result is None:
                continue
            curves, errors, noise = result
            out.data["columns"][col] = {
                side: {**g.summary(), "diameters": g.diameters, "percent_passing": g.percent_passing}
                for side, g in zip("ab", curves)
            } | {"errors_pct": errors, "noise_abs_pct": noise}
            rows += self._rows(comparison, col, curves, errors, noise, out)
            figures[f"gradation_{col}"] = _figure_factory(curves, comparison.labels, comparison.units.get(col, "-"), errors)
            captions[f"gradation_{col}"] = f"Gradation curve of {col}"
        if rows:
            captions["gradation"] = "Characteristic diameters and coefficients"
            out.sections.append(
                SectionContent(
                    title="Gradation (thesis Fig. 12)",
                    tables={"gradation": rows},
                    figures=figures,
                    captions=captions,
                    text=f"Percentage passing by {self.params.weighting}; Cu = D60/D10, Cc = D30²/(D60·D10) (the thesis printed "
                    f"D30/(D60·D10), a slip). The noise column is the |error| two samples of these sizes drawn from "
                    f"{comparison.labels[0]} exceed in {100 * (1 - comparison.settings['confidence']):.0f} % of draws.",
                )
            )
        return out

    def _one_column(self, comparison: Any, col: str, rng: np.random.Generator, notes: list[str]):
        w = self.params.weighting
        use_volume = w == "mass" and "volume" in comparison.dna_a.columns and "volume" in comparison.dna_b.columns
        (da, va), (db, vb) = _positive(comparison.dna_a, col, use_volume), _positive(comparison.dna_b, col, use_volume)
        if da.size < 2 or db.size < 2:
            notes.append(f"gradation of {col}: skipped, fewer than 2 positive diameters")
            return None
        if w == "mass" and not use_volume:
            notes.append(f"gradation of {col}: mass weighted by {col}³ (no volume column in both tables)")
        curves = (gradation(da, col, w, va), gradation(db, col, w, vb))
        sa, sb = curves[0].summary(), curves[1].summary()
        errors = {k: error_pct(sb[k], sa[k]) for k in QUANTITIES}
        noise = gradation_noise(da, va, db.size, col, w, comparison.settings["n_boot"], rng, comparison.settings["confidence"])
        return curves, errors, noise

    def _rows(
        self,
        comparison: Any,
        col: str,
        curves: tuple[Gradation, Gradation],
        errors: dict[str, float],
        noise: dict[str, float],
        out: ReportContribution,
    ) -> list[dict[str, Any]]:
        la, lb = comparison.labels
        sa, sb = curves[0].summary(), curves[1].summary()
        rows = []
        for k in QUANTITIES:
            inside = bool(np.isfinite(errors[k]) and np.isfinite(noise[k]) and abs(errors[k]) <= noise[k])
            unit = comparison.units.get(col, "-") if k.startswith("D") else "-"
            rows.append(
                {
                    "column": col,
                    "weighting": self.params.weighting,
                    "quantity": k,
                    la: sa[k],
                    lb: sb[k],
                    "error_pct": errors[k],
                    "noise_abs_pct": noise[k],
                    "within_noise": inside,
                }
            )
            out.summary_rows.append(
                {
                    "figure": f"{col} {k}",
                    "unit": unit,
                    la: sa[k],
                    lb: sb[k],
                    "error_pct": errors[k],
                    "noise_band_pct": noise[k],
                    "within_noise": inside,
                }
            )
            out.verdict.append(
                VerdictItem(f"gradation {k} of {col} ({self.params.weighting})", errors[k], (-noise[k], noise[k]), inside)
            )
        return rows


def _figure_factory(curves, labels, unit, errors):
    def build():
        from .figures import gradation_figure

        return gradation_figure(curves, labels, unit, errors)

    return build


def thesis_table(comparison: Any, which: str) -> list[dict[str, Any]]:
    """Thesis Table 4 (``which="mean"``) or Table 5 (``"std"``): our |error| beside GSC 2.0's."""
    rows = []
    for c in comparison.columns:
        r = comparison.descriptors[c]
        thesis = THESIS_ERRORS.get(c)
        err = r[f"{which}_error_pct"]
        rows.append(
            {
                "descriptor": c,
                "thesis_name": thesis[0] if thesis else "",
                f"{which}_error_pct": err,
                f"abs_{which}_error_pct": abs(err) if np.isfinite(err) else float("nan"),
                "noise_abs_pct": r[f"{which}_error_noise_abs_pct"],
                "within_noise": r[f"{which}_within_noise"],
                "thesis_gsc2_pct": (thesis[1] if which == "mean" else thesis[2]) if thesis else float("nan"),
            }
        )
    return rows


def thesis_gradation_table(comparison: Any) -> list[dict[str, Any]]:
    """Cu and Cc of the count-weighted equivalent_diameter curves beside the thesis's (Fig. 12)."""
    (da, _), (db, _) = (
        _positive(comparison.dna_a, "equivalent_diameter", False),
        _positive(comparison.dna_b, "equivalent_diameter", False),
    )
    if da.size < 2 or db.size < 2:
        return []
    la, lb = comparison.labels
    sa, sb = gradation(da).summary(), gradation(db).summary()
    return [
        {
            "quantity": k,
            la: sa[k],
            lb: sb[k],
            "error_pct": error_pct(sb[k], sa[k]),
            "thesis_parents": THESIS_GRADATION["parents"][k],
            "thesis_clones": THESIS_GRADATION["clones"][k],
            "thesis_error_pct": THESIS_GRADATION["error_pct"][k],
        }
        for k in ("Cu", "Cc")
    ]


class ThesisTables(ReportSection):
    """Our mean and std errors beside the published GSC 2.0 figures (thesis Tables 4 and 5) and,
    with an ``equivalent_diameter`` column, Cu and Cc by count beside the thesis's Fig. 12."""

    def applies(self, comparison: Any) -> bool:
        return any(c in comparison.descriptors for c in THESIS_ERRORS)

    def contribute(self, comparison: Any, rng: np.random.Generator) -> ReportContribution:
        tables = {
            "thesis_table4_mean_errors": thesis_table(comparison, "mean"),
            "thesis_table5_std_errors": thesis_table(comparison, "std"),
        }
        if "equivalent_diameter" in comparison.descriptors:
            grad = thesis_gradation_table(comparison)
            if grad:
                tables["thesis_gradation"] = grad
        text = (
            f"GSC 2.0 (thesis section 4): {THESIS_SAMPLE_SIZES['clones']} clones against "
            f"{THESIS_SAMPLE_SIZES['parents']} parents; the thesis quotes |error| in % of the parents' value."
        )
        captions = {
            "thesis_table4_mean_errors": "Mean errors (thesis Table 4 alongside)",
            "thesis_table5_std_errors": "Standard-deviation errors (thesis Table 5 alongside)",
            "thesis_gradation": "Cu and Cc of equivalent_diameter by count (thesis Fig. 12 alongside)",
        }
        return ReportContribution(
            sections=[
                SectionContent(
                    "Thesis figures alongside (GSC 2.0 Tables 4, 5 and Fig. 12)",
                    text,
                    tables,
                    captions=captions,
                    placement="summary",
                )
            ]
        )
