"""Run configurations the grain package ships, registered under the entry-point group
``shapeclone.runs``: ``default`` clones the grains of the bundled snow scan."""

from __future__ import annotations

from pathlib import Path

from shapeclone.interfaces import NamedRun


class DefaultRun(NamedRun):
    """Clone the grains of the bundled snow micro-CT scan into 300 clones and report the match.

    The run ``shapeclone run`` makes with no config; the scan is grains/data/snow/snow.tif."""

    def path(self) -> Path:
        return Path(__file__).resolve().parent / "default.yaml"
