"""Tables of per-shape measurements made by other tools, read by the registered table readers."""

from __future__ import annotations

import logging
from pathlib import Path

from .. import registry
from ..errors import ConfigError
from ..interfaces import TableReader

log = logging.getLogger(__name__)


def find_table_reader(path: str | Path) -> TableReader | None:
    """The first registered table reader (by name) whose ``sniff`` accepts ``path``, or None.

    A reader that cannot be loaded or whose ``sniff`` fails is skipped with a warning, so one
    broken plugin does not stop the others from reading."""
    for name in sorted(registry.available("tables")):
        try:
            reader = registry.create("tables", name)
            if reader.sniff(path):
                return reader
        except ConfigError as exc:
            log.warning("table reader %r skipped: %s", name, exc)
        except Exception as exc:  # a plugin's own bug in sniff disables that plugin, not compare
            log.warning("table reader %r skipped: its sniff(%s) raised %s: %s", name, path, type(exc).__name__, exc)
    return None
