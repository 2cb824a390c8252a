"""Where a figure came from: package versions, the machine and its load (run.json, benchmarks)."""

from __future__ import annotations

import os
import platform
import sys
from typing import Any

PACKAGES = (
    "shapeclone",
    "numpy",
    "scipy",
    "trimesh",
    "manifold3d",
    "h5py",
    "scikit-image",
    "pydantic",
    "dask",
    "matplotlib",
    "numba",
    "open3d",
)


def versions(packages: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    """Python's and each installed package's version (packages not installed are left out)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for pkg in packages:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def machine() -> dict[str, Any]:
    return {"platform": platform.platform(), "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}


def load() -> dict[str, float]:
    """The machine's load average now (1, 5, 15 min): a busy machine slows every timing."""
    one, five, fifteen = os.getloadavg()
    return {"load_1min": one, "load_5min": five, "load_15min": fifteen}


def peak_rss_mib() -> float:
    """The largest resident memory of this process or any of its finished children (MiB)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0
