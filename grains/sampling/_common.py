"""Helpers shared by the samplers: column checks and derived ratio columns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from shapeclone.errors import InputError


def require_columns(dna, columns: Sequence[str], who: str) -> np.ndarray:
    """The (n, k) matrix of ``columns`` from ``dna``, or InputError naming the missing ones."""
    missing = [c for c in columns if c not in dna.columns]
    if missing:
        raise InputError(
            f"{who}: the parents' DNA has no column(s) {', '.join(map(repr, missing))}; it has "
            f"{', '.join(dna.columns) or 'none'}. Add the descriptor that measures them or pass "
            f"{who}.columns without them"
        )
    if len(dna) == 0:
        raise InputError(f"{who}: the parents' DNA table is empty")
    X = dna.matrix(list(columns))
    bad = ~np.all(np.isfinite(X), axis=0)
    if bad.any():
        raise InputError(f"{who}: column(s) {', '.join(c for c, b in zip(columns, bad) if b)} contain NaN or infinity")
    return X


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
