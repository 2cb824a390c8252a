"""Grain diameters (equivalent and sieve) and the population's gradation figures."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from shapeclone.interfaces import Descriptor
from shapeclone.shape import Shape

from .principal import principal_lengths

if TYPE_CHECKING:  # pragma: no cover
    from shapeclone.population import DNA


def equivalent_diameter(volume: float | np.ndarray) -> float | np.ndarray:
    """Diameter of the sphere of equal volume, (6V/pi)^(1/3)."""
    return np.cbrt(6.0 * np.asarray(volume, float) / np.pi)


def sieve_diameter_from(b: float | np.ndarray, c: float | np.ndarray) -> float | np.ndarray:
    """Smallest square opening an ellipsoidal grain of intermediate and short axes b, c passes
    through: long axis normal to the mesh, cross-section (an ellipse of diameters b, c) turned
    45 degrees in the opening, whose bounding square then has side sqrt((b² + c²) / 2) (smaller
    than b whenever c < b). Fernlund (1998), Eng. Geol. 50:111 discusses sieve size vs b and c."""
    b = np.asarray(b, float)
    c = np.asarray(c, float)
    return np.sqrt(0.5 * (b * b + c * c))


class Diameters(Descriptor):
    """Equivalent and sieve diameters of a grain, and the gradation of a population.

    equivalent_diameter = (6V/pi)^(1/3) [L]; sieve_diameter = sqrt((b² + c²)/2) [L], the side of
    the smallest square opening the grain (as an ellipsoid of its principal lengths b, c) passes
    through turned diagonally. ``summarize`` gives D10, D30, D50, D60, Cu = D60/D10,
    Cc = D30²/(D60 D10) of both, percent passing BY MASS (weights = the grains' volumes), computed
    by the grain gradation (grains.report.gradation), the same curve the report draws."""

    columns = {"equivalent_diameter": "L", "sieve_diameter": "L"}
    summary_columns = ("equivalent_diameter",)

    def compute(self, shape: Shape) -> dict[str, Any]:
        _a, b, c = principal_lengths(shape)
        return {
            "equivalent_diameter": float(equivalent_diameter(shape.volume)),
            "sieve_diameter": float(sieve_diameter_from(b, c)),
        }

    def summarize(self, dna: DNA) -> dict[str, float]:
        from grains.report.gradation import gradation

        out: dict[str, float] = {}
        volumes = dna["volume"] if "volume" in dna else None
        for col in self.columns:
            if col in dna:
                for k, v in gradation(dna[col], col, weighting="mass", volumes=volumes).summary().items():
                    out[f"{col}_{k}"] = v
        return out
