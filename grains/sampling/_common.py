"""Helpers shared by the samplers: column checks and derived ratio columns."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

import numpy as np

from shapeclone.errors import InputError
from shapeclone.population import constant_columns

log = logging.getLogger(__name__)


def require_columns(dna, columns: Sequence[str], who: str, min_rows: int = 1) -> np.ndarray:
    """The (n, k) matrix of ``columns`` from ``dna``, or InputError naming the missing columns, the
    rows holding NaN or infinity, or too few rows (fewer than ``min_rows`` parents)."""
    missing = [c for c in columns if c not in dna.columns]
    if missing:
        raise InputError(
            f"{who}: the parents' DNA has no column(s) {', '.join(map(repr, missing))}; it has "
            f"{', '.join(dna.columns) or 'none'}. Add the descriptor that measures them or pass "
            f"{who}.columns without them"
        )
    if len(dna) == 0:
        raise InputError(f"{who}: the parents' DNA table is empty")
    if len(dna) < min_rows:
        raise InputError(
            f"{who}: needs at least {min_rows} parents to learn their joint distribution, got {len(dna)}; "
            "clones of so few would be copies of them. Pass more parents"
        )
    X = dna.matrix(list(columns))
    bad = ~np.all(np.isfinite(X), axis=0)
    if bad.any():
        rows = np.flatnonzero(~np.all(np.isfinite(X), axis=1))
        ids = [dna.ids[i] for i in rows[:5]]
        raise InputError(
            f"{who}: column(s) {', '.join(c for c, b in zip(columns, bad) if b)} contain NaN or infinity in "
            f"{len(rows)} of {len(dna)} parents ({', '.join(ids)}{', ...' if len(rows) > 5 else ''}); "
            "remove those parents or the descriptor that fails on them"
        )
    return X


def constant_drawn_columns(X: np.ndarray, columns: Sequence[str], who: str) -> list[str]:
    """The drawn columns constant over the parents (spread below shapeclone.population.CONSTANT_RTOL):
    each is drawn as its constant, independent of the rest, and logged; all constant is refused."""
    const = constant_columns(X)
    names = [c for c, k in zip(columns, const) if k]
    if names and len(names) == len(columns):
        raise InputError(
            f"{who}: the parents do not vary in any drawn column ({', '.join(columns)}): they are identical "
            "up to rounding, so every clone would be the same; pass parents that differ"
        )
    if names:
        log.warning(
            "%s: column(s) %s are constant over the %d parents: drawn as that value, uncorrelated with the rest",
            who,
            ", ".join(names),
            len(X),
        )
    return names


def add_derived_ratios(out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Complete and order the length targets of a draw.

    - c, elongation (b/a) and flatness (c/b) drawn (the default copula columns): b = c / flatness,
      a = b / elongation; ratios within (0, 1] give a >= b >= c by construction, so no draw is
      altered;
    - a, b, c drawn: each row is sorted so a >= b >= c (a joint draw of three overlapping
      marginals gives b > a or c > b in ~12 % of rows; the embryo sorts its axes, so unsorted
      targets would disagree with the clone). Sorting moves the marginals (measured on 2000
      synthetic parents: clones' a +1.4 %, c -1.5 %, against a noise band of ±0.9 %), which is
      why the ratio parametrisation is the default;
    then aspect_ratio = c/a, elongation = b/a, flatness = c/b, so the targets agree."""
    if "c" in out and "elongation" in out and "flatness" in out and "a" not in out and "b" not in out:
        out["b"] = out["c"] / out["flatness"]
        out["a"] = out["b"] / out["elongation"]
        out["aspect_ratio"] = out["c"] / out["a"]
        return out
    if all(k in out for k in ("a", "b", "c")):
        abc = np.sort(np.column_stack([out["a"], out["b"], out["c"]]), axis=1)[:, ::-1]
        out["a"], out["b"], out["c"] = abc[:, 0], abc[:, 1], abc[:, 2]
        out["aspect_ratio"] = out["c"] / out["a"]
        out["elongation"] = out["b"] / out["a"]
        out["flatness"] = out["c"] / out["b"]
    return out


def validated_given(given: Mapping[str, np.ndarray], columns: list[str], sampler: str) -> dict[str, np.ndarray]:
    """The conditioning values of ``sample_given`` as 1-D float arrays; an error names any column
    the sampler was not fitted on."""
    given = {k: np.atleast_1d(np.asarray(v, float)) for k, v in given.items()}
    unknown = [k for k in given if k not in columns]
    if unknown:
        raise InputError(
            f"{sampler}.sample_given: {', '.join(map(repr, unknown))} not among the fitted columns {', '.join(columns)}"
        )
    return given
