"""Principal lengths (extents along the inertia axes) and the inertia-equivalent ellipsoid.

Plain functions first (other engineers call them), the registered Descriptor classes after.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shapeclone.errors import ShapeError
from shapeclone.interfaces import Descriptor
from shapeclone.shape import Shape


def principal_lengths(shape: Shape) -> np.ndarray:
    """``[a, b, c]``: extents of the shape's mesh along its three principal inertia axes, sorted
    so a >= b >= c (for every shape we met the order already matches the inertia order: axis 0 of
    the frame is the longest; sorting only guards against odd non-convex shapes)."""
    ext = np.asarray(shape.principal_extents, float)
    if not np.all(np.isfinite(ext)) or ext.min() <= 0:
        raise ShapeError(f"principal extents {ext} are not positive: the shape is flat or empty")
    return np.sort(ext)[::-1].copy()


def shape_ratios(lengths: np.ndarray) -> dict[str, float]:
    """Zingg-style ratios of principal lengths a >= b >= c."""
    a, b, c = (float(x) for x in lengths)
    return {"aspect_ratio": c / a, "elongation": b / a, "flatness": c / b}


def equivalent_ellipsoid_axes(moments: np.ndarray, volume: float) -> np.ndarray:
    """Full axes (diameters) ``[2p, 2q, 2r]``, descending, of the solid ellipsoid with the same
    volume-normalised principal moments of inertia.

    A solid ellipsoid of semi-axes p, q, r and volume V has moments V(q²+r²)/5, V(p²+r²)/5,
    V(p²+q²)/5, so p² = 5 (I_q + I_r - I_p) / (2V) etc. (moments in ascending order: I_1 belongs to
    the longest semi-axis). Note the ellipsoid's own volume need not equal V for non-ellipsoids.
    """
    m = np.sort(np.asarray(moments, float))
    if volume <= 0:
        raise ShapeError(f"volume must be > 0 for an equivalent ellipsoid, got {volume}")
    total = m.sum()
    semi_sq = 5.0 * (total - 2.0 * m) / (2.0 * volume)  # total - 2 I_k = I_j + I_l - I_k
    semi_sq = np.clip(semi_sq, 0.0, None)
    return 2.0 * np.sqrt(semi_sq)  # ascending moments -> descending axes already


class PrincipalLengths(Descriptor):
    """Principal lengths a >= b >= c and the ratios aspect_ratio, elongation and flatness.

    Principal lengths a >= b >= c: the extents (max - min of the surface vertices) of the shape
    along its three principal inertia axes (``shape.principal_frame``), plus the ratios
    aspect_ratio = c/a, elongation = b/a and flatness = c/b. Exact for the mesh given; for a level
    set the marching-cubes mesh is used (error about a tenth of the spacing per side)."""

    columns = {"a": "L", "b": "L", "c": "L", "aspect_ratio": "-", "elongation": "-", "flatness": "-"}
    summary_columns = ("aspect_ratio", "c")

    def compute(self, shape: Shape) -> dict[str, Any]:
        a, b, c = principal_lengths(shape)
        return {"a": a, "b": b, "c": c, **shape_ratios(np.array([a, b, c]))}


class EquivalentEllipsoid(Descriptor):
    """Full axes of the inertia-equivalent ellipsoid (same volume and principal moments).

    Inertia-equivalent ellipsoid: the solid ellipsoid with the shape's volume and principal
    moments of inertia. Columns are its FULL axes (diameters, like a/b/c are full extents):
    ellipsoid_a >= ellipsoid_b >= ellipsoid_c, with (2p)² = 10 (I_2 + I_3 - I_1) / V for the
    longest (I_1 the smallest moment). For an ellipsoid it returns its axes exactly."""

    columns = {"ellipsoid_a": "L", "ellipsoid_b": "L", "ellipsoid_c": "L"}

    def compute(self, shape: Shape) -> dict[str, Any]:
        ax = equivalent_ellipsoid_axes(shape.principal_frame.moments, shape.volume)
        return {"ellipsoid_a": float(ax[0]), "ellipsoid_b": float(ax[1]), "ellipsoid_c": float(ax[2])}
