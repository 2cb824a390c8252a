"""Run configurations the grain package ships, registered under the entry-point group
``shapeclone.runs``: ``default`` clones the grains of the bundled snow scan."""
from __future__ import annotations

from pathlib import Path

from shapeclone.interfaces import NamedRun


class DefaultRun(NamedRun):
    """Clone the grains of the bundled real micro-CT scan (grains/data/snow/snow.tif) into 300
    clones and report the match: the run ``shapeclone run`` makes with no config."""

    def path(self) -> Path:
        return Path(__file__).resolve().parent / "default.yaml"
