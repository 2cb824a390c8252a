"""`PartsSource`: machine parts of the seeded generator (shapeclone_parts.generator) as parents."""

from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator

from shapeclone.interfaces import Params, Source
from shapeclone.population import Population


class PartsSource(Source):
    """Machine parts: plates, washers and L-brackets with 0-3 through holes, drawn from a seed.

    ``count`` parts of ``shapeclone_parts.generator.MachineParts`` drawn from
    ``numpy.random.default_rng(seed)``; each meshed from its signed-distance function on a grid of
    ``resolution`` points along its longest side. ``hole_weights``: relative frequency of 0, 1, 2
    and 3 holes (brackets take at most 2)."""

    class Params(Params):
        count: int = Field(120, ge=1, description="number of parents")
        seed: int = Field(7, ge=0, description="seed of their generator")
        resolution: int = Field(72, ge=24, le=256, description="grid points along a part's longest side")
        size_median: float = Field(20.0, gt=0, description="median length of a part (model units)")
        size_log_sd: float = Field(0.15, ge=0, description="standard deviation of the log length")
        hole_weights: list[float] = Field(
            default_factory=lambda: [0.25, 0.35, 0.25, 0.15], description="relative frequency of 0, 1, 2, 3 through holes"
        )

        @field_validator("hole_weights")
        @classmethod
        def _weights(cls, v: list[float]) -> list[float]:
            if len(v) != 4 or min(v) < 0 or sum(v) <= 0:
                raise ValueError(f"needs 4 non-negative weights (0, 1, 2, 3 holes) with a positive sum, got {v}")
            return v

    @classmethod
    def _conformance_inputs(cls, workdir) -> dict:
        """The conformance kit's input: three coarse parts."""
        return {"params": {"count": 3, "resolution": 32}}

    def load(self) -> Population:
        from .generator import MachineParts

        p = self.params
        gen = MachineParts(p.resolution, p.size_median, p.size_log_sd, tuple(p.hole_weights))
        pop = gen.population(p.count, np.random.default_rng(p.seed))
        pop.report.update({"generator": "machine parts", "count": p.count, "seed": p.seed})
        return pop
