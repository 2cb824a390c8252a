"""Synthetic parent populations that do not come from the cloning embryo (for non-circular benchmarks)."""

from .harmonics import SphericalHarmonicParticles, harmonic_radius, random_harmonic_shape

__all__ = ["SphericalHarmonicParticles", "harmonic_radius", "random_harmonic_shape"]
