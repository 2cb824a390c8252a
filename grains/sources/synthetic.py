"""`SyntheticHarmonicsSource`: random spherical-harmonic parents (not grown by the embryo, so a benchmark on them is not circular)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from shapeclone.interfaces import Params, Source
from shapeclone.population import Population


class SyntheticHarmonicsSource(Source):
    """Synthetic parents: star-shaped smooth spherical-harmonic grains, drawn reproducibly from a seed.

    ``count`` grains of ``grains.synthetic.SphericalHarmonicParticles`` drawn from
    ``numpy.random.default_rng(seed)`` (see docs/cloning.md, "Synthetic parents")."""

    class Params(Params):
        count: int = Field(2000, ge=1, description="number of parents")
        seed: int = Field(2018, ge=0, description="seed of their generator")
        l_max: int = Field(12, ge=2, le=40, description="highest spherical-harmonic degree")
        amplitude: float = Field(0.12, gt=0, description="relative amplitude of degree 2")
        beta: float = Field(2.0, gt=0, description="power-law decay of the amplitude with the degree")
        diameter_median: float = Field(20.0, gt=0, description="median equivalent diameter (model units)")
        diameter_log_sd: float = Field(0.15, ge=0, description="standard deviation of the log equivalent diameter")

    @classmethod
    def _conformance_inputs(cls, workdir) -> dict:
        """The conformance kit's input: three small parents."""
        return {"params": {"count": 3, "l_max": 6}}

    def load(self) -> Population:
        from grains.synthetic import SphericalHarmonicParticles

        p = self.params
        gen = SphericalHarmonicParticles(
            l_max=p.l_max,
            amplitude=p.amplitude,
            beta=p.beta,
            diameter_median=p.diameter_median,
            diameter_log_sd=p.diameter_log_sd,
        )
        pop = gen.population(p.count, np.random.default_rng(p.seed))
        pop.report.update({"generator": "spherical harmonics", "count": p.count, "seed": p.seed})
        return pop
