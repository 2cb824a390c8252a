"""Runs made in ranges (``clone.first_clone``) joined into one run folder (``shapeclone merge``).

Clone i is made from child i of the run's seed whatever the range, so ranges of one chain add up
to the run that makes them all at once. ``merge_runs`` checks that they are of one chain (the same
config apart from how many clones, which ones, where and on how many workers; the same parents'
DNA; the same clone 0) and that they tile one block of indices, then joins the clones' stores, DNA
and targets tables and copies the parents' files of the first range.
"""

from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py

from .errors import InputError

#: config keys that do not change which clones a chain makes
RANGE_KEYS = (
    "output",
    "overwrite",
    "steps",
    "report",
    "simulate",
    "name",
    "clone.count",
    "clone.first_clone",
    "clone.workers",
    "clone.scheduler",
)
PARENT_FILES = (
    "parents.h5",
    "parents_dna.csv",
    "parents_summary.json",
    "parents_correlation_pearson.csv",
    "parents_correlation_spearman.csv",
)


@dataclass
class RangeRun:
    """One range's run folder: its config, its first clone and clone count, its clone-run record."""

    path: Path
    config: dict[str, Any]
    record: dict[str, Any]

    @property
    def first(self) -> int:
        return int(self.record.get("first_clone", 0))

    @property
    def count(self) -> int:
        return int(self.record["clones"])

    @property
    def label(self) -> str:
        return f"clones {self.first}..{self.first + self.count - 1} ({self.path})"


def read_range(path: str | Path) -> RangeRun:
    path = Path(path)
    for name in ("run.json", "clone_run.json", "clones.h5", "clones_dna.csv", "targets.csv", "parents_dna.csv"):
        if not (path / name).exists():
            raise InputError(f"{path}: not a finished clone run (no {name}); pass folders written by `shapeclone run`")
    run = json.loads((path / "run.json").read_text())
    if run.get("complete") is False:
        raise InputError(
            f"{path}: a run that stopped early ({run.get('clones_done', '?')} clones made); finish it with "
            f"`shapeclone run CONFIG --set output={path} --resume` before merging"
        )
    if "config" not in run:
        raise InputError(f"{path}/run.json: records no config (written by an older shapeclone); re-make this range")
    return RangeRun(path, run["config"], json.loads((path / "clone_run.json").read_text()))


def _chain(config: dict[str, Any]) -> dict[str, Any]:
    """The config as flat dotted keys, without the keys of RANGE_KEYS."""
    flat: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict) and prefix.count(".") < 1:
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else k)
        elif not any(prefix == k or prefix.startswith(k + ".") for k in RANGE_KEYS):
            flat[prefix] = node

    walk(config, "")
    return flat


def check_one_chain(ranges: Sequence[RangeRun]) -> None:
    """Refuse, naming the folder, a range of another chain or ranges that do not tile one block."""
    ref = ranges[0]
    chain = _chain(ref.config)
    parents_dna = (ref.path / "parents_dna.csv").read_bytes()
    for r in ranges[1:]:
        other = _chain(r.config)
        diff = sorted(k for k in set(chain) | set(other) if chain.get(k) != other.get(k))
        if diff:
            raise InputError(
                f"{r.path}: made by another chain than {ref.path}; differing settings: "
                + ", ".join(f"{k} = {other.get(k)!r} (there: {chain.get(k)!r})" for k in diff)
            )
        if (r.path / "parents_dna.csv").read_bytes() != parents_dna:
            raise InputError(f"{r.path}: its parents' DNA differs from that of {ref.path} (other parents or other code)")
        if r.record.get("sentinel_clone_0") != ref.record.get("sentinel_clone_0"):
            raise InputError(
                f"{r.path}: its clone 0 differs from that of {ref.path}: not the same fitted chain "
                f"(other code or package versions), so its clones are not those of one run"
            )
    ordered = sorted(ranges, key=lambda r: r.first)
    for a, b in zip(ordered, ordered[1:]):
        if b.first < a.first + a.count:
            raise InputError(f"{b.path}: {b.label} overlaps {a.label}")
        if b.first > a.first + a.count:
            raise InputError(f"{b.path}: clones {a.first + a.count}..{b.first - 1} are missing between {a.label} and {b.label}")


def merge_runs(paths: Sequence[str | Path], out: str | Path, force: bool = False) -> Path:
    """Join the range runs ``paths`` of one chain into the run folder ``out``; returns ``out``."""
    if not paths:
        raise InputError("merge: name at least one run folder")
    ranges = sorted((read_range(p) for p in paths), key=lambda r: r.first)
    check_one_chain(ranges)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise InputError(f"{out}: already exists and is not empty; pass --force to replace its files or choose another -o")
    from .io.lock import folder_lock

    with folder_lock(out, "shapeclone merge " + " ".join(str(p) for p in paths)):
        return _merge_into(ranges, out)


def _merge_into(ranges: Sequence[RangeRun], out: Path) -> Path:
    for name in PARENT_FILES:
        if (ranges[0].path / name).exists():
            shutil.copyfile(ranges[0].path / name, out / name)
    config = _merged_config(ranges, out)
    merge_stores([r.path / "clones.h5" for r in ranges], out / "clones.h5", config_text=_yaml(config))
    concat_csv([r.path / "clones_dna.csv" for r in ranges], out / "clones_dna.csv")
    concat_csv([r.path / "targets.csv" for r in ranges], out / "targets.csv")
    record = _merged_record(ranges, out / "targets.csv")
    (out / "clone_run.json").write_text(json.dumps(record, indent=2, default=float))
    run = {
        "name": config.get("name"),
        "seed": config.get("seed"),
        "merged_from": [str(r.path) for r in ranges],
        "ranges": [f"{r.first}..{r.first + r.count - 1}" for r in ranges],
        "config": config,
        "complete": True,
        "files": {p.stem: str(p) for p in sorted(out.iterdir()) if p.is_file() and not p.name.startswith(".")},
    }
    (out / "run.json").write_text(json.dumps(run, indent=2, default=str))
    return out


def _merged_config(ranges: Sequence[RangeRun], out: Path) -> dict[str, Any]:
    config = json.loads(json.dumps(ranges[0].config))
    config["output"] = str(out)
    config["clone"]["first_clone"] = ranges[0].first
    config["clone"]["count"] = sum(r.count for r in ranges)
    return config


def _yaml(config: dict[str, Any]) -> str:
    import yaml

    return yaml.safe_dump(config, sort_keys=False)


def _merged_record(ranges: Sequence[RangeRun], targets_csv: Path) -> dict[str, Any]:
    """The clone-run record of all ranges: counts and times summed, the selection of targets recomputed."""
    from .cloning import selection_bias

    recs = [r.record for r in ranges]
    n, attempts, seconds = sum(r["clones"] for r in recs), sum(r["attempts"] for r in recs), sum(r["seconds"] for r in recs)
    rejections: dict[str, int] = {}
    for r in recs:
        for k, v in r.get("rejections", {}).items():
            rejections[k] = rejections.get(k, 0) + v
    with open(targets_csv, newline="") as fh:
        rows = [
            {
                k: (v if k == "outcome" else int(v) if k in ("clone", "attempt") else float(v) if v != "" else float("nan"))
                for k, v in row.items()
            }
            for row in csv.DictReader(fh)
        ]
    return {
        "clones": n,
        "attempts": attempts,
        "acceptance_rate": n / max(attempts, 1),
        "rejections": rejections,
        "seconds": seconds,
        "ms_per_clone": 1000.0 * seconds / max(n, 1),  # the ranges' wall times one after another
        "clones_per_second": n / seconds if seconds > 0 else float("inf"),
        "polish_target_unreached": sum(r.get("polish_target_unreached", 0) for r in recs),
        "kept_nearest": sum(r.get("kept_nearest", 0) for r in recs),
        "selection": selection_bias(rows),
        "first_clone": ranges[0].first,
        "sentinel_clone_0": recs[0].get("sentinel_clone_0"),
        "ranges": [
            {"first_clone": r.first, "clones": r.count, "seconds": r.record["seconds"], "path": str(r.path)} for r in ranges
        ],
    }


def merge_stores(paths: Sequence[Path], out: Path, config_text: str) -> Path:
    """One compacted store of every shape of ``paths`` (groups copied as they are); the first store's attributes, this config."""
    tmp = out.with_name(out.name + ".tmp")
    with h5py.File(tmp, "w") as dst:
        with h5py.File(paths[0], "r") as first:
            for k, v in first.attrs.items():
                dst.attrs[k] = v
        dst.attrs["config"] = config_text
        shapes = dst.create_group("shapes")
        for p in paths:
            with h5py.File(p, "r") as src:
                for sid in src["shapes"]:
                    if sid in shapes:
                        raise InputError(f"{p}: shape {sid} is in an earlier range's store too")
                    src.copy(src["shapes"][sid], shapes, name=sid)
    tmp.replace(out)
    return out


def concat_csv(paths: Sequence[Path], out: Path) -> Path:
    """The rows of CSV tables with one header, one after another (values as written: exact)."""
    header = None
    with open(out, "w", newline="") as dst:
        for p in paths:
            lines = p.read_text().splitlines(keepends=True)
            if header is None:
                header = lines[0]
                dst.write(header)
            elif lines[0] != header:
                raise InputError(f"{p}: its columns differ from those of {paths[0]}")
            dst.writelines(lines[1:])
    return out
