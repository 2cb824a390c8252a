"""Before a run writes anything: can this machine hold it? Memory and disk estimates and the output folder's checks.

A run that cannot fit is refused at once with :class:`shapeclone.errors.ResourceError` stating the
estimate, the limit and the fix, instead of failing hours later (docs/failures.md, "Resources").
The per-grid-point figures are measured (the command is beside each); they scale with
``clone.levelset_resolution`` cubed.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError, ResourceError

#: stored bytes per level-set grid point (gzip'd float32): 276 kB per 45³ clone in clones.h5 of
#: `shapeclone run --set clone.count=40` (h5py: dataset.id.get_storage_size())
STORE_BYTES_PER_POINT = 3.1
#: stored bytes of one clone's mesh (default embryo, 506 vertices) and of its group, attributes and shard header
STORE_MESH_BYTES = 15_000
STORE_SHAPE_OVERHEAD_BYTES = 8_000
#: peak working memory of making one clone, per grid point of its level set: tracemalloc peaks of one
#: default-chain Cloner.clone(1) were 17 MB at 45³ and 50 MB at 90³
CLONE_WORK_BYTES_PER_POINT = 50.0
#: resident memory of one worker process before it makes a clone (Python, numpy, scipy, trimesh, numba, dask)
WORKER_BASE_BYTES = 400 * 2**20
#: memory of one parent re-gridded for measuring: its float32 level set and the arrays descriptors derive on it (estimate)
PARENT_BYTES_PER_POINT = 16.0


@dataclass(frozen=True)
class Estimate:
    """What a run needs (bytes) and what the machine offers (None: unknown, not checked)."""

    memory: int
    disk: int
    memory_available: int | None
    disk_free: int | None
    where: Path

    def problems(self) -> list[str]:
        out = []
        if self.memory_available is not None and self.memory > self.memory_available:
            out.append(
                f"memory: the run needs about {human(self.memory)}, this machine has {human(self.memory_available)} available"
            )
        if self.disk_free is not None and self.disk > self.disk_free:
            out.append(
                f"disk: the clones need about {human(self.disk)} in {self.where}, its file system has {human(self.disk_free)} free"
            )
        return out


def human(n: float) -> str:
    """Bytes as a short figure with a binary-prefixed unit (1.5 GiB)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(n) < 1024 or unit == "EiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


def available_memory() -> int | None:
    """MemAvailable of /proc/meminfo (else physical memory), capped by a cgroup memory limit."""
    found = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if found is None:
        try:
            found = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            found = min(found, int(limit) - used)
    except (OSError, ValueError):
        pass
    return found


def existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def free_disk(path: Path) -> int | None:
    try:
        return shutil.disk_usage(existing_ancestor(path)).free
    except OSError:
        return None


def clone_store_bytes(resolution: int, with_mesh: bool = True) -> int:
    """Stored bytes of one clone at ``resolution``³ (level set, mesh if kept, its group and shard header)."""
    return int(STORE_BYTES_PER_POINT * resolution**3 + (STORE_MESH_BYTES if with_mesh else 0) + STORE_SHAPE_OVERHEAD_BYTES)


def clone_memory_bytes(resolution: int, workers: int) -> int:
    """Peak memory of ``workers`` processes each making one clone at ``resolution``³."""
    return int(workers * (WORKER_BASE_BYTES + CLONE_WORK_BYTES_PER_POINT * resolution**3))


def parents_memory_bytes(count: int, resolution: int) -> int:
    """Memory of ``count`` parents re-gridded to ``resolution``³ (all held while they are measured)."""
    return int(count * PARENT_BYTES_PER_POINT * resolution**3)


def bounded_resolution(resolution: int | str) -> int:
    """A clone grid's resolution, or the largest that ``'parents'`` can become (before the parents are read)."""
    from .cloning import PARENTS_RESOLUTION_BOUNDS

    return PARENTS_RESOLUTION_BOUNDS[1] if resolution == "parents" else int(resolution)


def estimate_run(config: Any, steps: Sequence[str]) -> Estimate:
    """The memory and disk a run of ``config`` (a RunConfig) needs for ``steps``. The clone store is
    counted twice: closing it copies the shards into one file before they are removed."""
    c = config.clone
    cloning = "clone" in steps
    res = bounded_resolution(c.levelset_resolution)
    local = c.scheduler is None  # a remote cluster's workers have their own memory
    memory = clone_memory_bytes(res, c.workers if local else 0) + WORKER_BASE_BYTES if cloning else 0
    disk = 2 * c.count * clone_store_bytes(res, c.store_meshes) if cloning else 0
    out = Path(config.output)
    return Estimate(memory, disk, available_memory() if cloning else None, free_disk(out) if cloning else None, out)


def check_output_folder(out: str | Path, field: str = "output") -> None:
    """Refuse an output that is empty, is a file, lies under a file, or lies in a folder this process may not write."""
    if str(out).strip() == "":
        raise ConfigError(f"{field}: empty; name the folder for the results, e.g. --set output=results")
    out = Path(out)
    fix = "choose another output (--set output=DIR)" if field == "output" else f"choose another {field} folder"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{field}: {out} is a file, not a folder; {fix}")
    anc = existing_ancestor(out)
    if not anc.is_dir():
        raise ConfigError(f"{field}: {out} cannot be made, {anc} is a file; {fix}")
    probe = out if out.exists() else anc
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ResourceError(f"{field}: cannot write in {probe} (permission denied or a read-only file system); {fix}")


def check_run(config: Any, steps: Sequence[str]) -> Estimate:
    """Refuse, before anything is written, a run whose output is unusable or that this machine cannot hold."""
    check_output_folder(config.output)
    est = estimate_run(config, steps)
    problems = est.problems()
    if problems:
        c = config.clone
        raise ResourceError(
            "; ".join(problems)
            + f" (clone.count={c.count}, clone.levelset_resolution={c.levelset_resolution}, clone.workers={c.workers}, "
            f"clone.store_meshes={str(c.store_meshes).lower()}); lower clone.count (make the clones in ranges with "
            "--first-clone and `shapeclone merge`), clone.levelset_resolution or clone.workers, or choose an output on a larger disk"
        )
    return est


def check_parents_grid(count: int, resolution: int) -> None:
    """Refuse re-gridding ``count`` parents to ``resolution``³ when they cannot all be held in memory."""
    need, have = parents_memory_bytes(count, resolution), available_memory()
    if have is not None and need > have:
        raise ResourceError(
            f"memory: measuring {count} parents on {resolution}³ grids needs about {human(need)}, this machine has "
            f"{human(have)} available; lower clone.levelset_resolution, use fewer parents "
            "or set clone.measure_parents_on_clone_grid: false"
        )
