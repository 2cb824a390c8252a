"""Tables of per-shape measurements made by other tools, read by the registered table readers."""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .. import registry
from ..errors import ConfigError, InputError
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


def sidecar_metadata(path: str | Path) -> dict[str, Any]:
    """The JSON object in ``NAME.json`` beside a table ``NAME.csv`` ({} when there is none): what the
    table says about itself, e.g. ``{"length_unit": "mm"}`` for a DNA table whose header has no unit."""
    side = Path(path).with_suffix(".json")
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{side}: not a JSON file ({exc}); fix it or remove it from beside {Path(path).name}") from None
    if not isinstance(data, dict):
        raise InputError(f'{side}: expected a JSON object such as {{"length_unit": "mm"}}, got {type(data).__name__}')
    return data


_POWER = re.compile(r"^(?P<base>[^\^/\s]+)(\^-?\d+)?$")


def units_length_unit(units: Mapping[str, str]) -> str:
    """The length unit a DNA table's column units are written in ("mm" for mm, mm^2, mm^3); "" when
    they name none (only "-" or the placeholder L) or several."""
    bases = set()
    for unit in units.values():
        if unit in ("", "-"):
            continue
        m = _POWER.match(unit)
        bases.add(m.group("base") if m else unit)
    if len(bases) != 1 or bases == {"L"}:
        return ""
    return bases.pop()
