"""Exact signed distances of the shapes whose Wadell roundness is known, on the grids the roundness
checks use (tests/test_roundness_exact.py, benchmarks/roundness_exact.py)."""

from __future__ import annotations

import numpy as np

from shapeclone.shape import Shape


def sphere(radius: float = 1.0):
    return lambda P: np.linalg.norm(P, axis=-1) - radius


def rounded_box(half_widths, r: float = 0.0):
    """The box of ``half_widths`` with every edge and corner rounded to radius ``r`` (sharp at 0)."""
    b = np.asarray(half_widths, float)

    def f(P):
        q = np.abs(P) - (b - r)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0) - r

    return f


def capped_cylinder(radius: float, half_height: float, r: float = 0.0):
    """The cylinder of ``radius`` along z, |z| <= ``half_height``, its two rims rounded to ``r``."""

    def f(P):
        q = np.stack([np.linalg.norm(P[..., :2], axis=-1) - (radius - r), np.abs(P[..., 2]) - (half_height - r)], axis=-1)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0) - r

    return f


def on_grid(sdf, n: int, half_width: float, span: float = 2.6) -> tuple[Shape, float]:
    """(level-set Shape, spacing): ``sdf`` at ``n``³ points across ``span`` x ``half_width``, centred."""
    x = np.linspace(-0.5 * span * half_width, 0.5 * span * half_width, n)
    P = np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1)
    h = float(x[1] - x[0])
    return Shape.from_levelset(sdf(P), origin=(x[0],) * 3, spacing=h), h
