"""The Illinois variant of regula falsi: the one root finder of the polish (diffusion time, detail gain)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class Illinois:
    """Regula falsi on g(x) = y(x) - ``level`` over a bracket [lo, hi] whose ends straddle the
    level, with the Illinois rule: when the same end is replaced twice in a row, the other end's
    distance to the level is halved (so the bracket shrinks from both sides, superlinearly).

    The caller evaluates: ``x = search.next_x()``, then ``search.update(x, y(x))``; stopping
    rules and bookkeeping (best point, evaluation budgets) stay with the caller.
    """

    def __init__(self, lo: float, y_lo: float, hi: float, y_hi: float, level: float = 0.0) -> None:
        self.lo, self.y_lo, self.hi, self.y_hi, self.level = lo, y_lo, hi, y_hi, level
        self.rising = y_lo < y_hi  # y below the level on lo's side
        self.side = 0  # -1: lo was replaced last, 1: hi was

    @property
    def straddles(self) -> bool:
        """False when both ends lie on the same side of the level (or both on it)."""
        return bool(np.sign(self.y_lo - self.level) != np.sign(self.y_hi - self.level))

    def next_x(self) -> float:
        """The secant's crossing of the level, or the midpoint when that leaves the open bracket."""
        lo, hi = self.lo, self.hi
        flo, fhi = self.y_lo - self.level, self.y_hi - self.level
        x = hi - fhi * (hi - lo) / (fhi - flo) if fhi != flo else 0.5 * (lo + hi)
        if not (min(lo, hi) < x < max(lo, hi)):
            x = 0.5 * (lo + hi)
        return x

    def update(self, x: float, y: float) -> None:
        """Replace the end on the same side of the level as ``y`` (hi's when ``y`` is on the level)."""
        level = self.level
        if (y < level) if self.rising else (y > level):
            self.lo, self.y_lo = x, y
            if self.side == -1:
                self.y_hi = level + 0.5 * (self.y_hi - level)
            self.side = -1
        else:
            self.hi, self.y_hi = x, y
            if self.side == 1:
                self.y_lo = level + 0.5 * (self.y_lo - level)
            self.side = 1


def illinois_root(func: Callable[[float], float], lo: float, hi: float, xtol: float = 1e-12, max_evaluations: int = 100) -> float:
    """A root of ``func`` in [lo, hi] (``func(lo)`` and ``func(hi)`` of opposite signs): the
    point of the smallest |func| found once the bracket is narrower than ``xtol`` or the budget
    is spent."""
    f_lo, f_hi = func(lo), func(hi)
    if np.sign(f_lo) * np.sign(f_hi) > 0:
        raise ValueError(f"func({lo}) = {f_lo} and func({hi}) = {f_hi} do not bracket a root")
    best = min((abs(f_lo), lo), (abs(f_hi), hi))
    search = Illinois(lo, f_lo, hi, f_hi)
    for _ in range(max_evaluations - 2):
        if best[0] == 0.0 or abs(search.hi - search.lo) <= xtol:
            break
        x = search.next_x()
        fx = func(x)
        best = min(best, (abs(fx), x))
        search.update(x, fx)
    return best[1]
