"""Read a Sand Atlas per-grain table (https://sand-atlas.scigem.com) into a DNA table; registered as
the ``sand_atlas`` table reader (`SandAtlasTable`), so ``shapeclone compare`` reads these files.

Column mapping (Sand Atlas -> shapeclone, lengths in µm as in the file):

=============================== ======================= ================================
Sand Atlas                      shapeclone column       note
=============================== ======================= ================================
Particle ID                     DNA id
Volume (µm³)                    volume [L^3]
Equivalent Diameter (µm)        equivalent_diameter [L] (6V/pi)^(1/3), verified per row
Major/Middle/Minor Axis Length  ellipsoid_a/b/c [L]     FULL axes of the inertia-equivalent
                                                        ellipsoid (pi/6 abc = V, verified), not
                                                        our extents a/b/c
True Sphericity (-)             sphericity [-]
Convexity (-)                   convexity [-]           V / V_hull, as ours
Flatness (-)                    flatness [-]            Minor/Middle (c/b, as ours)
Elongation (-)                  elongation [-]          Middle/Major (b/a, as ours)
Compactness (-)                 compactness [-]         kept as is
=============================== ======================= ================================

A row is dropped, and reported by its line number (header = line 1) with the reason, when it has
the wrong number of fields, a non-numeric/NaN/infinite value, a non-positive volume or length,
a ratio (sphericity, convexity, flatness, elongation) outside (0, 1], axes out of order, or a
repeated Particle ID.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from shapeclone.errors import InputError
from shapeclone.interfaces import TableReader
from shapeclone.population import DNA

#: Sand Atlas header -> (shapeclone column, unit)
COLUMNS: dict[str, tuple[str, str]] = {
    "Volume (µm³)": ("volume", "L^3"),
    "Equivalent Diameter (µm)": ("equivalent_diameter", "L"),
    "Major Axis Length (µm)": ("ellipsoid_a", "L"),
    "Middle Axis Length (µm)": ("ellipsoid_b", "L"),
    "Minor Axis Length (µm)": ("ellipsoid_c", "L"),
    "True Sphericity (-)": ("sphericity", "-"),
    "Convexity (-)": ("convexity", "-"),
    "Flatness (-)": ("flatness", "-"),
    "Elongation (-)": ("elongation", "-"),
    "Compactness (-)": ("compactness", "-"),
}
ID_COLUMN = "Particle ID"
POSITIVE = ("volume", "equivalent_diameter", "ellipsoid_a", "ellipsoid_b", "ellipsoid_c")
UNIT_RATIOS = ("sphericity", "convexity", "flatness", "elongation")
LENGTH_UNIT = "µm"
SOURCE = "Sand Atlas (https://sand-atlas.scigem.com)"


def row_problem(values: dict[str, float]) -> str:
    """The reason a parsed row is physically impossible, or '' if it is fine."""
    for name, v in values.items():
        if not math.isfinite(v):
            return f"{name} is {v}"
    for name in POSITIVE:
        if values[name] <= 0:
            return f"{name} = {values[name]!r} is not positive"
    for name in UNIT_RATIOS:
        if not 0 < values[name] <= 1:
            return f"{name} = {values[name]!r} is outside (0, 1]"
    if values["compactness"] < 0:
        return f"compactness = {values['compactness']!r} is negative"
    if not values["ellipsoid_a"] >= values["ellipsoid_b"] >= values["ellipsoid_c"]:
        return "axis lengths are not ordered major >= middle >= minor"
    return ""


def load_sand_atlas(path: str | Path) -> tuple[DNA, dict[str, Any]]:
    """(DNA, report) of a Sand Atlas CSV. ``report``: file, rows_read, rows_kept, dropped (list of
    {"line", "id", "reason"}), length_unit ("µm"), column_map (Sand Atlas -> ours) and metadata
    (source, and the sample: the file's name, as the atlas names its downloads)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such Sand Atlas table")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 CSV file ({exc})") from None
    if not rows:
        raise InputError(f"{path}: empty file; expected a header with {ID_COLUMN!r} and {', '.join(COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [h for h in [ID_COLUMN, *COLUMNS] if h not in header]
    if missing:
        raise InputError(f"{path}: missing Sand Atlas column(s) {missing}; the header has {header}")
    where = {h: header.index(h) for h in [ID_COLUMN, *COLUMNS]}
    cols: dict[str, list[float]] = {ours: [] for ours, _u in COLUMNS.values()}
    ids: list[str] = []
    seen: set[str] = set()
    dropped: list[dict[str, Any]] = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            dropped.append({"line": line, "id": "", "reason": "empty row"})
            continue
        pid = row[where[ID_COLUMN]].strip() if len(row) > where[ID_COLUMN] else ""
        if len(row) != len(header):
            dropped.append({"line": line, "id": pid, "reason": f"{len(row)} fields, header has {len(header)}"})
            continue
        values: dict[str, float] = {}
        reason = ""
        for theirs, (ours, _unit) in COLUMNS.items():
            cell = row[where[theirs]].strip()
            try:
                values[ours] = float(cell)
            except ValueError:
                reason = f"{theirs}: not a number: {cell!r}"
                break
        reason = reason or row_problem(values)
        if not reason and pid in seen:
            reason = f"Particle ID {pid!r} repeats an earlier row"
        if reason:
            dropped.append({"line": line, "id": pid, "reason": reason})
            continue
        seen.add(pid)
        ids.append(pid)
        for k, v in values.items():
            cols[k].append(v)
    units = {ours: u for ours, u in COLUMNS.values()}
    report = {
        "file": str(path),
        "rows_read": len(rows) - 1,
        "rows_kept": len(ids),
        "dropped": dropped,
        "length_unit": LENGTH_UNIT,
        "column_map": {k: v[0] for k, v in COLUMNS.items()},
        "metadata": {"source": SOURCE, "sample": path.stem},
    }
    return DNA(cols, units, ids=ids), report


def has_sand_atlas_header(path: str | Path) -> bool:
    """Whether the first line of ``path`` is a CSV header naming the Sand Atlas's ``Particle ID``."""
    try:
        with open(path, newline="", encoding="utf-8-sig", errors="replace") as fh:
            first = fh.readline(1 << 16)
    except OSError:
        return False
    return ID_COLUMN in [h.strip() for h in next(csv.reader([first]), [])]


class SandAtlasTable(TableReader):
    """Per-grain CSV tables of the Sand Atlas (https://sand-atlas.scigem.com), lengths in µm.

    Volume, equivalent diameter, inertia-ellipsoid axes, sphericity, convexity, flatness,
    elongation and compactness per grain, mapped to DNA columns as the module docstring tabulates."""

    def sniff(self, path: str | Path) -> bool:
        return has_sand_atlas_header(path)

    def read(self, path: str | Path) -> tuple[DNA, dict[str, Any]]:
        return load_sand_atlas(path)
