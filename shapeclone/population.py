"""`Population` (shapes + their DNA) and `DNA` (the descriptor table)."""

from __future__ import annotations

import csv
import logging
import re
import time
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError, ShapeError

if TYPE_CHECKING:  # pragma: no cover
    from .interfaces import Descriptor
    from .shape import Shape

log = logging.getLogger(__name__)

_HEADER = re.compile(r"^\s*(?P<name>[^\[]+?)\s*(\[(?P<unit>[^\]]*)\])?\s*$")


#: a column whose spread (max - min) is at most this fraction of its largest magnitude is constant:
#: identical parents measured at different positions differ by rounding noise only (~1e-15)
CONSTANT_RTOL = 1e-9


def constant_columns(X: np.ndarray, rtol: float = CONSTANT_RTOL) -> np.ndarray:
    """(k,) bool: which columns of the (n, k) matrix ``X`` are constant up to ``rtol`` (finite values
    only; a column without two finite values counts as constant)."""
    X = np.asarray(X, float)
    X = X[:, None] if X.ndim == 1 else X
    if X.shape[0] == 0:
        return np.ones(X.shape[1], bool)
    F = np.where(np.isfinite(X), X, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: nan spread, counted constant below
        spread = np.nanmax(F, axis=0) - np.nanmin(F, axis=0)
        scale = np.nanmax(np.abs(F), axis=0)
    return ~(spread > rtol * scale)


class DNA:
    """The morphological DNA of a population: one row per shape, one column per descriptor.

    ``columns``: name -> float array (n,); ``units``: name -> unit string (``"-"`` dimensionless);
    ``vectors``: name -> (n, k) arrays (e.g. per-node radii); ``ids``: one identifier per row.
    """

    def __init__(
        self,
        columns: Mapping[str, Sequence[float]] | None = None,
        units: Mapping[str, str] | None = None,
        vectors: Mapping[str, np.ndarray] | None = None,
        ids: Sequence[str] | None = None,
    ) -> None:
        self.columns: dict[str, np.ndarray] = {k: np.asarray(v, float) for k, v in (columns or {}).items()}
        lengths = {len(v) for v in self.columns.values()} | {len(v) for v in (vectors or {}).values()}
        if len(lengths) > 1:
            raise InputError(f"DNA columns have different lengths: {sorted(lengths)}")
        n = lengths.pop() if lengths else (len(ids) if ids is not None else 0)
        self.units: dict[str, str] = {k: (units or {}).get(k, "-") for k in self.columns}
        self.vectors: dict[str, np.ndarray] = {k: np.asarray(v, float) for k, v in (vectors or {}).items()}
        self.ids: list[str] = [str(i) for i in ids] if ids is not None else [str(i) for i in range(n)]
        if len(self.ids) != n:
            raise InputError(f"DNA has {n} rows but {len(self.ids)} ids")

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.columns:
            return self.columns[name]
        if name in self.vectors:
            return self.vectors[name]
        from difflib import get_close_matches

        close = get_close_matches(name, list(self.columns) + list(self.vectors), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; columns are {', '.join(self.columns)}"
        raise KeyError(f"no DNA column {name!r}{hint}")

    def __contains__(self, name: str) -> bool:
        return name in self.columns or name in self.vectors

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def matrix(self, names: Sequence[str] | None = None) -> np.ndarray:
        names = list(names or self.names)
        return np.column_stack([self[n] for n in names]) if names else np.zeros((len(self), 0))

    def subset(self, index: np.ndarray | Sequence[int]) -> DNA:
        index = np.asarray(index)
        return DNA(
            {k: v[index] for k, v in self.columns.items()},
            self.units,
            {k: v[index] for k, v in self.vectors.items()},
            [self.ids[i] for i in np.arange(len(self))[index]],
        )

    def correlation(self, names: Sequence[str] | None = None, method: str = "pearson") -> np.ndarray:
        from scipy import stats

        X = self.matrix(names)
        if method not in ("pearson", "spearman"):
            raise ValueError(f"correlation method must be 'pearson' or 'spearman', got {method!r}")
        with np.errstate(invalid="ignore", divide="ignore"):
            R = np.corrcoef(X if method == "pearson" else stats.rankdata(X, axis=0), rowvar=False)
        const = constant_columns(X)
        if const.any():  # a constant column has no correlation (not the ±1 of its rounding noise)
            R = np.array(R, float, ndmin=2)
            R[const, :] = np.nan
            R[:, const] = np.nan
        return R

    # -- I/O --------------------------------------------------------------------------------
    def to_csv(self, path: str | Path, length_unit: str = "") -> Path:
        """One row per shape; header ``name [unit]`` with L replaced by ``length_unit``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")

        def unit(u: str) -> str:
            return u.replace("L", length_unit) if length_unit and u != "-" else u

        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["id"] + [f"{n} [{unit(self.units[n])}]" for n in self.names])
            for i, sid in enumerate(self.ids):
                w.writerow([sid] + [repr(float(self.columns[n][i])) for n in self.names])
        tmp.replace(path)
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> DNA:
        path = Path(path)
        if not path.exists():
            raise InputError(f"{path}: no such DNA table")
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except UnicodeDecodeError as exc:
            raise InputError(
                f"{path}: not a UTF-8 text table (byte {exc.object[exc.start]:#04x} at offset {exc.start})"
            ) from None
        except csv.Error as exc:
            raise InputError(f"{path}: not a CSV table ({exc})") from None
        if not rows:
            raise InputError(f"{path}: empty DNA table")
        header, body = rows[0], rows[1:]
        if not header:
            raise InputError(f"{path}: line 1, the header, is empty; it names the id column and every descriptor")
        names, units = [], {}
        for h in header[1:]:
            m = _HEADER.match(h)
            name = m.group("name") if m else h
            names.append(name)
            units[name] = m.group("unit") if m and m.group("unit") is not None else "-"
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise InputError(f"{path}: column(s) {', '.join(map(repr, twice))} appear twice in the header; keep one of each")
        cols = {n: [] for n in names}
        for r, row in enumerate(body, start=2):
            if len(row) != len(header):
                raise InputError(f"{path}: line {r} has {len(row)} fields, header has {len(header)}")
            for n, val in zip(names, row[1:]):
                try:
                    cols[n].append(float(val))
                except ValueError:
                    raise InputError(f"{path}: line {r}, column {n!r}: not a number: {val!r}") from None
        return cls(cols, units, ids=[row[0] for row in body])

    def __repr__(self) -> str:
        return (
            f"DNA({len(self)} rows x {len(self.columns)} columns{', vectors ' + ', '.join(self.vectors) if self.vectors else ''})"
        )


@dataclass
class Population:
    """Shapes and, once measured, their DNA. This is what flows between the stages.

    A clone run's population may hold the DNA of every clone but only the first few shapes
    (the rest are in the store); ``len`` counts the DNA rows."""

    shapes: list[Shape] = field(default_factory=list)
    dna: DNA | None = None
    name: str = "population"
    length_unit: str = ""
    report: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        # the DNA has every member; ``shapes`` may hold only some (a clone run keeps a few in memory)
        return len(self.dna) if self.dna is not None else len(self.shapes)

    def __iter__(self) -> Iterator[Shape]:
        return iter(self.shapes)

    def on_grid(self, resolution: int = 45, padding: int = 2, method: str = "banded") -> Population:
        """The same shapes with their level sets recomputed on a ``resolution``³ grid (from the
        mesh), e.g. to measure parents exactly as clones are measured: curvature-based
        descriptors depend on the grid (see docs/descriptors.md). The default
        banded kernel is the one the clones' level sets use."""
        from .resources import check_parents_grid

        check_parents_grid(len(self.shapes), resolution)
        shapes = [s.with_levelset(resolution, padding, method=method) for s in self.shapes]
        return Population(shapes=shapes, name=self.name, length_unit=self.length_unit, report=dict(self.report))

    def measure(self, descriptors: Iterable[Descriptor], progress: bool = False) -> DNA:
        """Compute every descriptor for every shape; sets and returns ``self.dna``."""
        descriptors = list(descriptors)
        columns: dict[str, list[float]] = {}
        units: dict[str, str] = {}
        vectors: dict[str, list[np.ndarray]] = {}
        for d in descriptors:
            for c, u in d.columns.items():
                columns[c] = []
                units[c] = u
            for v in d.vectors:
                vectors[v] = []
        it: Iterable = self.shapes
        if progress:
            from tqdm import tqdm

            it = tqdm(self.shapes, desc=f"measuring {self.name}", unit="shape")
        log.info("measuring %d %s shapes with %d descriptors", len(self.shapes), self.name, len(descriptors))
        t0 = time.perf_counter()
        for i, shape in enumerate(it):
            for d in descriptors:
                try:
                    row = d.compute(shape)
                except ShapeError as exc:
                    raise ShapeError(f"{self.name} shape {shape_id(shape, i)}: descriptor {d.name!r}: {exc}") from None
                for c in d.columns:
                    columns[c].append(float(row[c]))
                for v in d.vectors:
                    vectors[v].append(np.asarray(row[v], float))
        log.info("measured %d %s shapes in %.1f s", len(self.shapes), self.name, time.perf_counter() - t0)
        ids = [shape_id(s, i) for i, s in enumerate(self.shapes)]
        self.dna = DNA(columns, units, {k: np.vstack(v) if v else np.zeros((0, 0)) for k, v in vectors.items()}, ids)
        return self.dna


def shape_id(shape: Shape, index: int) -> str:
    return str(shape.meta.get("id", index))
