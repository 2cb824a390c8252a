"""Run configurations the grain package ships, registered under the entry-point group
``shapeclone.runs``: ``default`` clones the grains of the bundled snow scan."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from shapeclone.interfaces import NamedRun

HERE = Path(__file__).resolve().parent


class DefaultRun(NamedRun):
    """Clone the grains of the bundled snow micro-CT scan into 300 clones and report the match.

    The run ``shapeclone run`` makes with no config; the scan is grains/data/snow/snow.tif."""

    def path(self) -> Path:
        return HERE / "default.yaml"

    def calibration(self) -> list[dict[str, Any]]:
        """The chains of the bundled scan's measured speed-accuracy front, cheapest first (calibration.yaml,
        written by benchmarks/speed_accuracy.py --write-front)."""
        return yaml.safe_load((HERE / "calibration.yaml").read_text())["candidates"]
