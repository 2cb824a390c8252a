"""Grain diameters (equivalent and sieve) and the population's gradation figures."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from shapeclone.errors import InputError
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


def gradation_curve(diameters: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(sorted d, percent passing). Percent passing at d_i = 100 * (weight of grains with
    d <= d_i) / total weight. ``weights=None`` means BY MASS with equal density: weights d³
    (the geotechnical convention; pass the grains' volumes for true mass, ones for by count)."""
    d = np.asarray(diameters, float).ravel()
    if d.size == 0 or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise InputError(f"gradation needs positive finite diameters, got {d.size} values (min {d.min() if d.size else 'n/a'})")
    w = d**3 if weights is None else np.asarray(weights, float).ravel()
    if w.shape != d.shape or np.any(w < 0) or w.sum() <= 0:
        raise InputError(f"gradation weights must be {d.size} non-negative values with a positive sum")
    order = np.argsort(d, kind="stable")
    d, w = d[order], w[order]
    return d, 100.0 * np.cumsum(w) / w.sum()


def percentile_diameter(d_sorted: np.ndarray, passing: np.ndarray, percent: float) -> float:
    """D_x: the diameter at which ``percent`` passes, linear interpolation of the curve (np.interp)."""
    return float(np.interp(percent, passing, d_sorted))


def gradation_figures(diameters: np.ndarray, weights: np.ndarray | None = None) -> dict[str, float]:
    """D10, D30, D60, D50, Cu = D60/D10 and Cc = D30²/(D60 D10) of the gradation curve (by mass
    unless ``weights`` say otherwise, see ``gradation_curve``)."""
    d, p = gradation_curve(diameters, weights)
    D10, D30, D50, D60 = (percentile_diameter(d, p, x) for x in (10, 30, 50, 60))
    return {"D10": D10, "D30": D30, "D50": D50, "D60": D60, "Cu": D60 / D10, "Cc": D30**2 / (D60 * D10)}


class Diameters(Descriptor):
    """equivalent_diameter = (6V/pi)^(1/3) [L]; sieve_diameter = sqrt((b² + c²)/2) [L], the side of
    the smallest square opening the grain (as an ellipsoid of its principal lengths b, c) passes
    through turned diagonally. ``summarize`` gives D10, D30, D50, D60, Cu = D60/D10,
    Cc = D30²/(D60 D10) of both, percent passing BY MASS (weights = the grains' volumes)."""

    columns = {"equivalent_diameter": "L", "sieve_diameter": "L"}

    def compute(self, shape: Shape) -> dict[str, Any]:
        _a, b, c = principal_lengths(shape)
        return {"equivalent_diameter": float(equivalent_diameter(shape.volume)), "sieve_diameter": float(sieve_diameter_from(b, c))}

    def summarize(self, dna: "DNA") -> dict[str, float]:
        out: dict[str, float] = {}
        weights = dna["volume"] if "volume" in dna else None
        for col in self.columns:
            if col in dna:
                for k, v in gradation_figures(dna[col], weights).items():
                    out[f"{col}_{k}"] = v
        return out
