"""`GenusCheck`: a clone keeps the number of handles its sampled target asks for."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from pydantic import Field

from shapeclone import Shape
from shapeclone.errors import InputError
from shapeclone.interfaces import Params, QualityControl, Verdict

from .descriptors import genus


class GenusCheck(QualityControl):
    """Accept a clone whose genus is its sampled ``genus`` target (rounded) within ``tolerance``.

    The reference is the clone's own target, not the genus of a parent the embryo drew: the
    targets' joint distribution is the parents', so clones kept at their targets' genus have the
    parents' genus shares. Regrow a rejected clone for the same targets
    (``clone.attempts_per_target`` = ``clone.max_attempts_per_clone``), else the check prefers
    the genera that are easy to reach."""

    class Params(Params):
        tolerance: int = Field(0, ge=0, description="handles a clone may differ from its target by")

    def fit(self, parents, sampler) -> GenusCheck:
        sampled = list(sampler.sample(1, np.random.default_rng(0))) if sampler is not None else None
        if sampled is not None and "genus" not in sampled:
            raise InputError(
                f"{self.name or 'genus'} check: the sampler does not draw 'genus' (it draws {sampled}); add the genus "
                "descriptor and 'genus' to the sampler's columns"
            )
        self._fitted = True
        return self

    def check(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> Verdict:
        self._require_fitted()
        if "genus" not in targets:
            raise InputError(f"{self.name or 'genus'} check: no 'genus' target; add 'genus' to the sampler's columns")
        value, target = genus(shape.mesh), int(round(float(targets["genus"])))
        miss = abs(value - target)
        ok = miss <= self.params.tolerance
        reason = "" if ok else f"genus {value} differs from its target {target} by {miss} (tolerance {self.params.tolerance})"
        # one handle beyond the tolerance is an excess of 1 (accepted clones stay below 1)
        excess = miss / (self.params.tolerance + 1)
        return Verdict(ok, self.name or "genus", {"genus": float(value)}, {"genus": float(target)}, reason, excess=excess)
