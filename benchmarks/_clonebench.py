"""Shared set-up of the cloning benchmarks: parents measured like the clones, the thesis chain."""
from __future__ import annotations

import os
import platform
import resource
import sys

import numpy as np

from shapeclone import registry
from shapeclone.cloning import Cloner, CloneSettings
from shapeclone.population import Population

PARENT_DESCRIPTORS = ["principal_lengths", "volume_surface", "diameters", "roundness", "node_radii"]
CLONE_DESCRIPTORS = ["principal_lengths", "volume_surface", "diameters", "roundness"]
COMPARED = ["a", "b", "c", "aspect_ratio", "elongation", "flatness", "roundness", "volume_surface_ratio",
            "equivalent_diameter", "sphericity"]


def at_clone_resolution(parents: Population, resolution: int = 45, padding: int = 2) -> Population:
    """The parents with their level set recomputed on the clones' grid (45³), so parents and clones
    are measured the same way (roundness depends strongly on the grid: on the snow grains at their
    native 1-voxel spacing it reads ~0.1 higher than at 45³)."""
    shapes = []
    for s in parents.shapes:
        t = s.with_levelset(resolution, padding)
        t.meta = dict(s.meta)
        shapes.append(t)
    return Population(shapes=shapes, name=parents.name, length_unit=parents.length_unit, report=dict(parents.report))


def snow_parents() -> Population:
    return registry.create("sources", "xrct", {}).load()


def synthetic_parents(n: int, seed: int) -> Population:
    from grains.synthetic import SphericalHarmonicParticles

    return SphericalHarmonicParticles().population(n, np.random.default_rng(seed))


def measure(parents: Population, names=PARENT_DESCRIPTORS) -> None:
    parents.measure([registry.create("descriptors", n, {}) for n in names])


def chain(sampler: str = "gaussian_copula", qc_mode: str = "target", tolerance: float = 0.01, count: int = 100,
          radii_mode: str = "gaussian", candidates: int = 32) -> Cloner:
    """28 x (18 + 2) embryo, 45³ level sets, V/A QC at ``tolerance`` (thesis: 1 %)."""
    s_params = {} if sampler == "gaussian_copula" else {"columns": ["aspect_ratio", "c", "roundness", "volume_surface_ratio"]}
    return Cloner(
        registry.create("samplers", sampler, s_params),
        registry.create("embryos", "spherical_mesh", {"azimuthal_zones": 28, "polar_zones": 18, "radii_mode": radii_mode,
                                                      "candidates": candidates}),
        registry.create("polishers", "laplacian", {}),
        [registry.create("quality_controls", "volume_surface", {"tolerance": tolerance, "mode": qc_mode})],
        [registry.create("descriptors", n, {}) for n in CLONE_DESCRIPTORS],
        CloneSettings(count=count, max_attempts_per_clone=1000, levelset_resolution=45, levelset_padding=2),
    )


def machine() -> dict:
    return {"machine_python": sys.version.split()[0], "machine_platform": platform.platform(), "machine_cpu_count": os.cpu_count(),
            "machine_processor": platform.processor() or platform.machine(),
            "machine_load_1min": os.getloadavg()[0]}


def peak_rss_mib() -> float:
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(self_kb, child_kb) / 1024.0
