"""`TopologySection`: the genus shares of both tables in the report, with their sampling-noise band."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from shapeclone.interfaces import Params, ReportContribution, ReportSection, SectionContent, VerdictItem


def shares(values: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Fraction of ``values`` equal to each of ``levels``."""
    return (values[:, None] == levels[None, :]).mean(axis=0)


def share_noise(reference: np.ndarray, sizes: tuple[int, int], levels: np.ndarray, draws: int, confidence: float, rng) -> float:
    """The largest share difference (over the levels) two samples of ``sizes`` drawn from
    ``reference`` exceed in 1 - confidence of draws."""
    a = rng.choice(reference, size=(draws, sizes[0]))
    b = rng.choice(reference, size=(draws, sizes[1]))
    diff = np.abs((a[..., None] == levels).mean(axis=1) - (b[..., None] == levels).mean(axis=1)).max(axis=1)
    return float(np.quantile(diff, confidence))


class TopologySection(ReportSection):
    """Genus shares (parents and clones) and the largest difference against its two-sample noise band.

    Applies when both tables have a ``genus`` column. The band: the largest share difference two
    samples of these sizes drawn from the first table exceed in 1 - confidence of draws."""

    class Params(Params):
        draws: int = Field(2000, ge=100, description="resamples of the noise band")

    def applies(self, comparison: Any) -> bool:
        return all("genus" in dna.columns for dna in (comparison.dna_a, comparison.dna_b))

    def contribute(self, comparison: Any, rng: np.random.Generator) -> ReportContribution:
        la, lb = comparison.labels
        a, b = (np.rint(np.asarray(d.columns["genus"], float)) for d in (comparison.dna_a, comparison.dna_b))
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        levels = np.union1d(a, b)
        sa, sb = shares(a, levels), shares(b, levels)
        confidence = float(comparison.settings.get("confidence", 0.95))
        band = 100 * share_noise(a, (len(a), len(b)), levels, self.params.draws, confidence, rng)
        worst = float(100 * np.abs(sb - sa).max())
        rows = [
            {
                "genus": int(g),
                f"{la} %": round(100 * x, 1),
                f"{lb} %": round(100 * y, 1),
                "difference pp": round(100 * (y - x), 1),
            }
            for g, x, y in zip(levels, sa, sb)
        ]
        inside = worst <= band
        text = (
            f"Share of each genus (handle count). Largest difference {worst:.1f} percentage points; two samples of "
            f"these sizes from {la} differ by up to {band:.1f} in {100 * confidence:.0f} % of draws "
            f"({'inside' if inside else 'outside'} the band)."
        )
        return ReportContribution(
            sections=[
                SectionContent(title="Topology (genus)", text=text, tables={"genus": rows}, captions={"genus": "Genus shares"})
            ],
            verdict=[VerdictItem("genus shares: largest difference", worst, (-band, band), inside, "noise", "pp")],
            data={"levels": levels.tolist(), "shares_a": sa.tolist(), "shares_b": sb.tolist(), "noise_pp": band},
        )
