"""Seeded synthetic CT scans of packed grains, for testing the segmentation and its checks.

`packed_scan` places balls by random sequential addition inside a cylinder along array axis 0
(the scan axis), neighbours overlapping slightly so that they touch as real grains do, and
writes grey levels: grains bright, pores dark, air outside the cylinder darker still. A
``rim_drop`` lowers every grey level towards the cylinder's rim (a radial intensity trend, as
beam hardening or a falling flux leave); ``binder`` fills most of the pore space with a phase of
middle grey (a cement paste), which a two-class threshold joins to the grains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAIN, PORE, BINDER, AIR = 1.0, 0.2, 0.55, 0.08


@dataclass(frozen=True)
class SyntheticScan:
    """A grey-level volume (uint16), its balls (centres, radii in voxels) and the count of whole ones."""

    grey: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    whole: int


def place_balls(n: int, radius: tuple[float, float], overlap: float, rng: np.random.Generator, tries: int = 4000):
    """Centres and radii of balls inside the cylinder of radius n/2 about axis 0, each pair at least
    ``(1 - overlap) * (r_i + r_j)`` apart (random sequential addition, ``tries`` candidates)."""
    R = n / 2.0
    centres: list[np.ndarray] = []
    radii: list[float] = []
    for _ in range(tries):
        r = rng.uniform(*radius)
        rho = (R - r - 0.5) * np.sqrt(rng.uniform())
        phi = rng.uniform(0, 2 * np.pi)
        c = np.array([rng.uniform(0, n - 1), R - 0.5 + rho * np.cos(phi), R - 0.5 + rho * np.sin(phi)])
        if centres:
            d = np.linalg.norm(np.asarray(centres) - c, axis=1)
            if np.any(d < (1.0 - overlap) * (np.asarray(radii) + r)):
                continue
        centres.append(c)
        radii.append(r)
    return np.asarray(centres).reshape(-1, 3), np.asarray(radii)


def packed_scan(
    n: int = 48,
    radius: tuple[float, float] = (4.0, 6.5),
    overlap: float = 0.08,
    rim_drop: float = 0.0,
    noise: float = 0.05,
    binder: bool = False,
    seed: int = 0,
) -> SyntheticScan:
    """An n³ scan of balls packed in a cylinder about axis 0 (see the module docstring).

    Grey level = phase value (grain 1, pore 0.2, binder 0.55, air 0.08) × (1 − rim_drop·(r/R)²)
    + Gaussian noise of sd ``noise``, scaled to uint16 (1 ↦ 40000). ``whole`` counts the balls
    clear of every face of the volume (those a source keeps)."""
    rng = np.random.default_rng(seed)
    centres, radii = place_balls(n, radius, overlap, rng)
    idx = np.indices((n, n, n), dtype=np.float32)
    solid = np.zeros((n, n, n), bool)
    for c, r in zip(centres, radii):
        lo, hi = np.maximum(np.floor(c - r).astype(int), 0), np.minimum(np.ceil(c + r).astype(int) + 1, n)
        box = tuple(slice(a, b) for a, b in zip(lo, hi))
        solid[box] |= sum((idx[d][box] - c[d]) ** 2 for d in range(3)) <= r * r
    R = n / 2.0
    rr = np.hypot(idx[1] - (R - 0.5), idx[2] - (R - 0.5)) / R
    phase = np.where(solid, GRAIN, PORE).astype(np.float32)
    if binder:
        from scipy import ndimage

        pores = ndimage.gaussian_filter(rng.normal(size=(n, n, n)).astype(np.float32), 2.0)
        phase = np.where(~solid & (pores > np.quantile(pores, 0.1)), BINDER, phase)
    phase = np.where(rr <= 1.0, phase, AIR)
    grey = phase * (1.0 - rim_drop * np.minimum(rr, 1.0) ** 2) + rng.normal(0.0, noise, phase.shape)
    whole = int(np.sum(np.all((centres - radii[:, None] > 0) & (centres + radii[:, None] < n - 1), axis=1)))
    return SyntheticScan(np.clip(grey * 40000, 0, 65535).astype(np.uint16), centres, radii, whole)
