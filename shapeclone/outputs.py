"""A run's output folder: what an earlier run left there, and whether this run may replace or resume it."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import ConfigError

if TYPE_CHECKING:
    from .pipeline import Pipeline

#: the files and folders a run writes (the stores' shard folders and temporary files too)
OUTPUT_NAMES = (
    "run.json",
    "clone_run.json",
    "parents.h5",
    "parents_dna.csv",
    "parents_summary.json",
    "parents_correlation_pearson.csv",
    "parents_correlation_spearman.csv",
    "clones.h5",
    "clones_dna.csv",
    "targets.csv",
    "report",
    "mechanics",
)
#: config keys a resumed run may change: they do not change which clones are made
RESUME_FREE = ("name", "output", "overwrite", "steps", "report", "simulate", "clone.workers", "clone.scheduler")


def run_outputs(folder: Path) -> list[str]:
    """The names of ``folder``'s entries an earlier run wrote."""
    if not folder.is_dir():
        return []
    names = set(OUTPUT_NAMES)
    return sorted(
        p.name
        for p in folder.iterdir()
        if p.name in names or p.name.endswith((".h5.parts", ".h5.tmp", ".json.tmp", ".h5.sha256"))
    )


def _flat(config: dict[str, Any]) -> dict[str, Any]:
    """The config as dotted keys two levels deep (``clone.count``), without :data:`RESUME_FREE`."""
    flat: dict[str, Any] = {}
    for k, v in config.items():
        for key, val in ({f"{k}.{kk}": vv for kk, vv in v.items()} if isinstance(v, dict) else {k: v}).items():
            if not any(key == f or key.startswith(f + ".") for f in RESUME_FREE):
                flat[key] = val
    return flat


def resume_differences(before: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The settings by which ``now`` would make other clones than the stopped run of config ``before``."""
    a, b = _flat(before), _flat(now)
    return [f"{k} = {b.get(k)!r} (the stopped run: {a.get(k)!r})" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def _resume_state(folder: Path, pipe: Pipeline, found: list[str]) -> dict[str, Any]:
    try:
        prior = json.loads((folder / "run.json").read_text())
        config = prior["config"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(
            f"output: {folder} holds results ({', '.join(found)}) but no readable run.json, so which run made them is "
            f"unknown: nothing to resume; pass --set overwrite=true to replace them or choose another output"
        ) from None
    if prior.get("complete", True):
        raise ConfigError(
            f"output: {folder} holds a complete run: nothing to resume; pass --set overwrite=true to make it again "
            f"or choose another output"
        )
    diff = resume_differences(config, pipe.config.model_dump(mode="json"))
    if diff:
        raise ConfigError(
            f"output: {folder} holds a stopped run of another chain, so --resume would mix two runs; differing: "
            + "; ".join(diff)
        )
    return prior


def _stopped_before_results(folder: Path) -> bool:
    try:
        prior = json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(prior, dict) and prior.get("complete") is False and not prior.get("clones_done")


def prepare_output(pipe: Pipeline, resume: bool, log: Callable[[str], None] = print) -> dict[str, Any] | None:
    """Check the output folder before anything is written: the stopped run's run.json when
    resuming it, None for a fresh run (an earlier run's results removed with ``overwrite``, else refused)."""
    folder = pipe.output
    found = run_outputs(folder)
    if not resume and found == ["run.json"] and _stopped_before_results(folder):
        (folder / "run.json").unlink()  # a run that failed before writing any result: nothing to keep or resume
        found = []
    if not found:
        if resume:
            log(f"resume: {folder} holds no stopped run; starting it")
        return None
    if resume:
        return _resume_state(folder, pipe, found)
    if not pipe.config.overwrite:
        raise ConfigError(
            f"output: {folder} already holds a run's results ({', '.join(found)}); pass --resume to continue a stopped run, "
            f"--set overwrite=true to replace them, or choose another output"
        )
    for name in found:
        path = folder / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    return None
