"""The synthetic spherical-harmonic parents as a registered source: a benchmark chain is then all YAML."""

from __future__ import annotations

import numpy as np

import shapeclone as sc


def test_synthetic_source_gives_the_generators_population_for_its_seed():
    from grains.synthetic import SphericalHarmonicParticles

    pop = sc.create("sources", "synthetic_harmonics", count=3, seed=2018).load()
    ref = SphericalHarmonicParticles().population(3, np.random.default_rng(2018))
    assert [s.meta["id"] for s in pop.shapes] == ["sh-00000", "sh-00001", "sh-00002"]
    for a, b in zip(pop.shapes, ref.shapes):
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    other = sc.create("sources", "synthetic_harmonics", count=1, seed=2019).load()
    assert not np.array_equal(other.shapes[0].mesh.vertices, pop.shapes[0].mesh.vertices)
    d = np.array([s.volume for s in pop.shapes]) ** (1 / 3) * (6 / np.pi) ** (1 / 3)  # equivalent diameters
    assert np.all((d > 10) & (d < 40))  # log-normal about the median of 20 with log sd 0.15
