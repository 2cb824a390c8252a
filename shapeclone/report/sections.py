"""The ``report_sections`` plugins of a comparison: found through their entry points, each asked
whether it ``applies`` and what it contributes. A broken plugin found by discovery is left out
with a note (the report is still written); one passed explicitly raises."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..interfaces import ReportContribution, ReportSection

log = logging.getLogger(__name__)
KIND = "report_sections"


def discovered_sections(notes: list[str]) -> list[ReportSection]:
    """One default instance of every registered ``report_sections`` plugin, by name."""
    from .. import registry

    out = []
    for name, info in sorted(registry.available(KIND).items()):
        try:
            out.append(info.load()())
        except Exception as exc:  # a broken plugin disables itself, not the report
            log.warning("report section %s left out: %s", name, exc)
            notes.append(f"report section {name!r} ({info.package}) left out: {type(exc).__name__}: {exc}")
    return out


def _instances(sections: Sequence[Any]) -> list[ReportSection]:
    from .. import registry

    out = []
    for s in sections:
        s = registry.create(KIND, s) if isinstance(s, str) else s
        if not isinstance(s, ReportSection):
            raise TypeError(f"compare: sections must be ReportSection plugins or registered names, got {s!r}")
        out.append(s)
    return out


def _label(section: ReportSection) -> str:
    return section.name or type(section).__name__


def contribute_all(comparison: Any, sections: Sequence[Any] | None, rng: np.random.Generator) -> dict[str, ReportContribution]:
    """plugin name -> its contribution, for every section that applies to ``comparison``."""
    explicit = sections is not None
    plugins = _instances(sections) if explicit else discovered_sections(comparison.notes)
    out: dict[str, ReportContribution] = {}
    for section in plugins:
        name = _label(section)
        try:
            if not section.applies(comparison):
                continue
            log.info("report section %s: computing", name)
            contribution = section.contribute(comparison, rng)
        except Exception as exc:
            if explicit:
                raise
            log.warning("report section %s failed and is left out: %s", name, exc)
            comparison.notes.append(f"report section {name!r} failed and is left out: {type(exc).__name__}: {exc}")
            continue
        comparison.notes.extend(contribution.notes)
        out[name] = contribution
    return out
