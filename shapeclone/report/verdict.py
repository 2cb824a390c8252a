"""The verdict: every figure of a comparison that falls outside its sampling-noise band or whose
distribution KS or Anderson-Darling rejects, from the core statistics and the section plugins' verdict items.

Each band is the ``confidence`` (95 %) two-sample band of that figure under resampling of a, so
even an exact copy puts about 5 % of many figures outside by chance: the verdict says how many
were tested beside how many fell outside.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..interfaces import VerdictItem


def descriptor_items(comp: Any) -> list[VerdictItem]:
    """Mean and std error of every descriptor against ±its noise band, the share of values at a
    bound a piles up on (percentage points) against its band; KS and Anderson-Darling p against
    1 − confidence."""
    alpha = 1.0 - comp.settings["confidence"]
    items = []
    for c in comp.columns:
        r = comp.descriptors[c]
        for key in ("mean", "std"):
            mag = r[f"{key}_error_noise_abs_pct"]
            items.append(VerdictItem(f"{c} {key}", r[f"{key}_error_pct"], (-mag, mag), bool(r[f"{key}_within_noise"])))
        if "bound" in r:
            mag = r["bound_share_noise_abs_pp"]
            figure = f"{c} share at {r['bound']:.6g}"
            items.append(
                VerdictItem(figure, r["bound_share_difference_pp"], (-mag, mag), r["bound_share_within_noise"], unit="pp")
            )
        for test, name in (("ks", "KS D"), ("ad", "AD")):
            p, statistic = r.get(f"{test}_pvalue", float("nan")), r.get(f"{test}_statistic", float("nan"))
            if not np.isfinite(p):
                continue
            inside = bool(p >= alpha)
            items.append(
                VerdictItem(f"{c} distribution ({name} = {statistic:.3f})", p, (alpha, 1.0), inside, test=test, unit="p")
            )
    return items


def correlation_items(comp: Any, method: str = "pearson") -> list[VerdictItem]:
    """The change of every pair's correlation b − a against that pair's two-sample noise band."""
    mats = comp.correlation.get(method)
    if not mats:
        return []
    cols = comp.correlation_columns
    items = []
    for i in range(len(cols)):
        for j in range(i + 1, len(cols)):
            d, band = float(mats["difference"][i, j]), float(mats["noise_abs"][i, j])
            inside = bool(np.isfinite(d) and np.isfinite(band) and abs(d) <= band)
            items.append(VerdictItem(f"{method} r({cols[i]}, {cols[j]}) change", d, (-band, band), inside, unit="r"))
    return items


def _entry(item: VerdictItem) -> dict[str, Any]:
    return {
        "figure": item.figure,
        "value": item.value,
        "band": [item.band[0], item.band[1]],
        "unit": item.unit,
        "test": item.test,
    }


TESTS = ("ks", "ad")  # the distribution tests: a failed one is "rejected", any other item "outside"


def verdict(comp: Any) -> dict[str, Any]:
    """{"matched": bool, "outside": [...], "rejected": [...], "tested_bands", "tested_ks", "tested_ad",
    "confidence"}; each entry {"figure", "value", "band": [low, high], "unit", "test"}. Correlations
    are judged on Pearson's r."""
    items = descriptor_items(comp) + correlation_items(comp)
    for contribution in comp.contributions.values():
        items += contribution.verdict
    outside = [_entry(i) for i in items if i.test not in TESTS and not i.inside]
    rejected = [_entry(i) for i in items if i.test in TESTS and not i.inside]
    counts = {t: sum(i.test == t for i in items) for t in TESTS}
    return {
        "matched": not outside and not rejected,
        "outside": outside,
        "rejected": rejected,
        "tested_bands": len(items) - sum(counts.values()),
        "tested_ks": counts["ks"],
        "tested_ad": counts["ad"],
        "confidence": comp.settings["confidence"],
    }


def verdict_line(v: dict[str, Any]) -> str:
    """One line for a terminal: matched, or how many figures are outside / rejected."""
    if v["matched"]:
        return f"verdict: matched ({v['tested_bands']} figures within their noise bands, no KS or AD rejection)"
    names = [e["figure"] for e in v["outside"] + v["rejected"]]
    shown = ", ".join(names[:5]) + (f", … ({len(names) - 5} more)" if len(names) > 5 else "")
    return (
        f"verdict: not matched: {len(v['outside'])} of {v['tested_bands']} figures outside their noise bands, "
        f"{len(v['rejected'])} of {v['tested_ks'] + v.get('tested_ad', 0)} distribution tests (KS, AD) rejected ({shown})"
    )
