"""The ellipsoid of a grain's principal lengths, and the size-free fractions by which the grain
departs from it, as plain functions on arrays."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np


def ellipsoid_volume_surface(lengths: np.ndarray) -> np.ndarray:
    """V/A of the solid ellipsoids with full axes ``lengths`` (..., 3): V = pi abc / 6 and the exact
    area A = 4 pi p q r R_G(1/p², 1/q², 1/r²) (p, q, r the semi-axes; Carlson's symmetric
    elliptic integral, scipy.special.elliprg)."""
    from scipy.special import elliprg

    semi = 0.5 * np.asarray(lengths, float)
    p, q, r = semi[..., 0], semi[..., 1], semi[..., 2]
    volume = 4.0 / 3.0 * np.pi * p * q * r
    area = 4.0 * np.pi * p * q * r * elliprg(1.0 / p**2, 1.0 / q**2, 1.0 / r**2)
    return volume / area


# the columns :func:`shape_fractions` makes size-free (the others it passes through as they are)
SIZED_COLUMNS = ("volume_surface_ratio", "equivalent_diameter")


def shape_fractions(
    lengths: np.ndarray, values: Mapping[str, np.ndarray], length_ratios: Iterable[str] = ()
) -> dict[str, np.ndarray]:
    """Size-free measures of how a grain departs from the ellipsoid of its principal lengths
    (lengths (..., 3)): ``volume_surface_ratio`` -> V/A over the ellipsoid's V/A (roughness: lower
    for rougher, less compact grains), ``equivalent_diameter`` -> V over the ellipsoid's volume,
    (D / (abc)^(1/3))³; ``roundness`` and ``convexity`` (already size-free) as they are. Only the
    columns present in ``values`` are returned, and the ``length_ratios`` named ("elongation"
    b/a, "flatness" c/b), read from the lengths themselves."""
    L = np.asarray(lengths, float)
    out = {}
    if "volume_surface_ratio" in values:
        out["volume_surface_ratio"] = np.asarray(values["volume_surface_ratio"], float) / ellipsoid_volume_surface(L)
    if "equivalent_diameter" in values:
        out["equivalent_diameter"] = np.asarray(values["equivalent_diameter"], float) ** 3 / np.prod(L, axis=-1)
    for col in ("roundness", "convexity"):
        if col in values:
            out[col] = np.asarray(values[col], float)
    ratios = {"elongation": (1, 0), "flatness": (2, 1)}
    for col in length_ratios:
        num, den = ratios[col]
        out[col] = L[..., num] / L[..., den]
    return out


def from_shape_fractions(lengths: np.ndarray, fractions: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The inverse of :func:`shape_fractions` for the same lengths: V/A = fraction x the
    ellipsoid's V/A, D = (fraction x abc)^(1/3); other columns as they are."""
    L = np.asarray(lengths, float)
    out = {k: np.asarray(v, float) for k, v in fractions.items()}
    if "volume_surface_ratio" in fractions:
        out["volume_surface_ratio"] = out["volume_surface_ratio"] * ellipsoid_volume_surface(L)
    if "equivalent_diameter" in fractions:
        out["equivalent_diameter"] = np.cbrt(out["equivalent_diameter"] * np.prod(L, axis=-1))
    return out
