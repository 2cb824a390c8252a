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

A row is dropped, and reported by its line number (header = line 1), column, value and reason,
when it has the wrong number of fields, a non-numeric/NaN/infinite value, a non-positive volume or
length, a ratio (sphericity, convexity, flatness, elongation) outside (0, 1], a negative
compactness, axes out of order, a repeated Particle ID, or columns that disagree with each other
by more than ``RTOL`` (1 %, so values rounded to 3 significant digits pass): the equivalent
diameter against (6V/pi)^(1/3), the axes' (abc)^(1/3) against it (pi/6 abc = V), elongation
against Middle/Major and flatness against Minor/Middle.

The atlas ships a ``NAME.json`` beside each ``NAME.csv`` (title, contributor, licence,
microns_per_pixel, number_of_particles): it is read into the report's metadata, and a particle
count that differs from the table's rows is reported as a note.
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
#: relative tolerance of the per-row consistency checks between columns
RTOL = 0.01
THEIRS = {ours: theirs for theirs, (ours, _u) in COLUMNS.items()}


def _disagrees(value: float, expected: float) -> bool:
    return abs(value - expected) > RTOL * abs(expected)


def row_problem(values: dict[str, float]) -> tuple[str, float, str] | None:
    """(column, value, reason) of the first reason a parsed row is impossible or inconsistent, or None."""
    for name, v in values.items():
        if not math.isfinite(v):
            return name, v, "is not finite"
    for name in POSITIVE:
        if values[name] <= 0:
            return name, values[name], "is not positive"
    for name in UNIT_RATIOS:
        if not 0 < values[name] <= 1:
            return name, values[name], "is outside (0, 1]"
    if values["compactness"] < 0:
        return "compactness", values["compactness"], "is negative"
    a, b, c = values["ellipsoid_a"], values["ellipsoid_b"], values["ellipsoid_c"]
    if not a >= b >= c:
        return "ellipsoid_b", b, f"breaks major >= middle >= minor (axes {a:g}, {b:g}, {c:g})"
    d_eq = (6.0 * values["volume"] / math.pi) ** (1 / 3)
    checks = [
        ("equivalent_diameter", d_eq, f"(6V/pi)^(1/3) = {d_eq:.6g}"),
        ("ellipsoid_a", d_eq, f"(abc)^(1/3) = {(a * b * c) ** (1 / 3):.6g} but (6V/pi)^(1/3) = {d_eq:.6g}"),
        ("elongation", b / a, f"Middle/Major = {b / a:.6g}"),
        ("flatness", c / b, f"Minor/Middle = {c / b:.6g}"),
    ]
    for name, expected, text in checks:
        value = (a * b * c) ** (1 / 3) if name == "ellipsoid_a" else values[name]
        if _disagrees(value, expected):
            return name, values[name], f"disagrees with {text} by more than {RTOL:.0%}"
    return None


def _parse(row: list[str], where: dict[str, int], n_fields: int) -> tuple[dict[str, float], dict[str, Any] | None]:
    """(values, None) of a data row, or ({}, the drop record without its line) when it is unusable."""
    pid = row[where[ID_COLUMN]].strip() if len(row) > where[ID_COLUMN] else ""
    if not any(cell.strip() for cell in row):
        return {}, {"id": "", "column": "", "value": "", "reason": "empty row"}
    if len(row) != n_fields:
        return {}, {"id": pid, "column": "", "value": "", "reason": f"{len(row)} fields, header has {n_fields}"}
    values: dict[str, float] = {}
    for theirs, (ours, _unit) in COLUMNS.items():
        cell = row[where[theirs]].strip()
        try:
            values[ours] = float(cell)
        except ValueError:
            return {}, {"id": pid, "column": theirs, "value": cell, "reason": f"{theirs}: not a number: {cell!r}"}
    problem = row_problem(values)
    if problem:
        name, value, why = problem
        return {}, {"id": pid, "column": THEIRS[name], "value": value, "reason": f"{THEIRS[name]} = {value!r} {why}"}
    return values, None


def _header(path: Path, rows: list[list[str]]) -> dict[str, int]:
    if not rows:
        raise InputError(f"{path}: empty file; expected a header with {ID_COLUMN!r} and {', '.join(COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [h for h in [ID_COLUMN, *COLUMNS] if h not in header]
    if missing:
        raise InputError(f"{path}: missing Sand Atlas column(s) {missing}; the header has {header}")
    return {h: header.index(h) for h in [ID_COLUMN, *COLUMNS]}


def _metadata(path: Path, rows: int) -> tuple[dict[str, Any], list[str]]:
    """The table's metadata (source, sample, its NAME.json) and notes where the JSON disagrees with the table."""
    from shapeclone.io.tables import sidecar_metadata

    meta = {"source": SOURCE, "sample": path.stem, **sidecar_metadata(path)}
    if meta.get("length_unit", LENGTH_UNIT) != LENGTH_UNIT:
        raise InputError(
            f"{path.with_suffix('.json')}: length_unit {meta['length_unit']!r} contradicts {path.name}'s header (µm); "
            "remove it from the JSON or convert the table"
        )
    count = str(meta.get("number_of_particles", "")).strip()
    notes = []
    if count.isdigit() and int(count) != rows:
        notes.append(f"{path.with_suffix('.json').name} gives number_of_particles {count}, the table has {rows} rows")
    return meta, notes


def load_sand_atlas(path: str | Path) -> tuple[DNA, dict[str, Any]]:
    """(DNA, report) of a Sand Atlas CSV. ``report``: file, rows_read, rows_kept, dropped (list of
    {"line", "id", "column", "value", "reason"}), length_unit ("µm"), column_map (Sand Atlas ->
    ours), metadata (source, sample: the file's name, and the fields of its NAME.json) and notes."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such Sand Atlas table")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 CSV file ({exc})") from None
    where = _header(path, rows)
    cols: dict[str, list[float]] = {ours: [] for ours, _u in COLUMNS.values()}
    ids: list[str] = []
    seen: set[str] = set()
    dropped: list[dict[str, Any]] = []
    for line, row in enumerate(rows[1:], start=2):
        values, drop = _parse(row, where, len(rows[0]))
        pid = row[where[ID_COLUMN]].strip() if values else ""
        if values and pid in seen:
            drop = {"id": pid, "column": ID_COLUMN, "value": pid, "reason": f"Particle ID {pid!r} repeats an earlier row"}
        if drop:
            dropped.append({"line": line, **drop})
            continue
        ids.append(pid)
        seen.add(pid)
        for k, v in values.items():
            cols[k].append(v)
    meta, notes = _metadata(path, len(rows) - 1)
    report = {
        "file": str(path),
        "rows_read": len(rows) - 1,
        "rows_kept": len(ids),
        "dropped": dropped,
        "length_unit": LENGTH_UNIT,
        "column_map": {k: v[0] for k, v in COLUMNS.items()},
        "metadata": meta,
        "notes": notes,
    }
    return DNA(cols, {ours: u for ours, u in COLUMNS.values()}, ids=ids), report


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
