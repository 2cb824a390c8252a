"""Real `shapeclone run` processes on a tiny synthetic chain, for the kill, interrupt and lock tests."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml


def tiny_chain(tolerance: float, count: int, resolution: int) -> dict[str, Any]:
    """A run config of 12 synthetic parents and ``count`` clones at ``resolution``³ with a V/A check of ``tolerance``."""
    return {
        "seed": 3,
        "steps": ["extract", "clone"],
        "parents": {"name": "synthetic_harmonics", "count": 12, "seed": 1},
        "descriptors": ["principal_lengths", "volume_surface", "diameters", "roundness", "node_radii"],
        "sampler": {"name": "gaussian_copula", "bandwidth": 0.5},
        "embryo": {"name": "spherical_mesh"},
        "polisher": {"name": "laplacian"},
        "quality_control": [{"name": "volume_surface", "tolerance": tolerance}],
        "clone": {"count": count, "workers": 1, "levelset_resolution": resolution},
        "report": {"gallery": 0},
    }


# tight QC (0.002 %): some clones need several attempts, so targets.csv has rejected rows to restore
TINY = {**tiny_chain(0.00002, 16, 20), "report": {"gallery": 2, "bootstrap": 100}}
_cache: dict[str, Path] = {}


def write_config(folder: Path, **clone: Any) -> Path:
    cfg = json.loads(json.dumps(TINY))
    cfg["clone"].update(clone)
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def command(cfg: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "shapeclone.cli", "run", str(cfg), "--no-progress", "--set", f"output={out}", *extra]


def run(cfg: Path, out: Path, *extra: str, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run(command(cfg, out, *extra), capture_output=True, text=True, timeout=600, **kw)


def start(cfg: Path, out: Path, *extra: str, **kw: Any) -> subprocess.Popen:
    return subprocess.Popen(command(cfg, out, *extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def shards(out: Path) -> int:
    parts = out / "clones.h5.parts"
    return len(list(parts.glob("*.h5"))) if parts.is_dir() else 0


def wait_for_shards(proc: subprocess.Popen, out: Path, k: int, timeout: float = 300) -> int:
    """Poll the store's shard folder until ``k`` clones are committed; the number seen."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        n = shards(out)
        if n >= k:
            return n
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (rc {proc.returncode}) before {k} clones: {proc.stderr.read()[-3000:]}")
        time.sleep(0.05)
    raise AssertionError(f"no {k} committed clones after {timeout} s")


def baseline(tmp_root: Path) -> Path:
    """One uninterrupted run of the tiny chain (made once per session)."""
    if "base" not in _cache:
        folder = tmp_root / "baseline"
        folder.mkdir(parents=True, exist_ok=True)
        proc = run(write_config(folder), folder / "run")
        assert proc.returncode == 0, proc.stderr[-3000:]
        _cache["base"] = folder / "run"
    return _cache["base"]


def store_contents(path: Path) -> dict[str, Any]:
    """Every shape group's datasets and attributes (not the file's bytes: HDF5 records times)."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        out["attrs"] = {k: str(v) for k, v in f.attrs.items() if k not in ("created", "config")}
        config = yaml.safe_load(f.attrs["config"])  # the runs compared differ by folder and worker count
        config.pop("output", None)
        config.get("clone", {}).pop("workers", None)
        out["config"] = config

        def visit(name: str, obj: Any) -> None:
            attrs = {k: np.asarray(v).tolist() for k, v in obj.attrs.items()}
            data = obj[...].tobytes() if isinstance(obj, h5py.Dataset) else None
            out[name] = (attrs, data)

        f["shapes"].visititems(visit)
    return out


def assert_same_run(a: Path, b: Path) -> None:
    """Byte-identical DNA and targets tables and the same store contents."""
    for name in ("clones_dna.csv", "targets.csv", "parents_dna.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert not (b / "clones.h5.parts").exists()
    assert store_contents(a / "clones.h5") == store_contents(b / "clones.h5")
    assert json.loads((b / "run.json").read_text())["complete"] is True
