"""A polisher for clones of any topology: Gaussian smoothing of the clone's level set.

Smoothing the signed distance with a Gaussian of width sigma (grid spacings) and taking its zero
level again rounds corners and fills dents of radius below ~sigma, on any surface (concave, with
handles): roundness rises with sigma. The volume is restored by scaling about the centroid.
The search is the polish's root finder (``roots.Illinois``) in sigma on [0, ``max_sigma``] for the
roundness target. A raw clone already rounder than its target cannot be sharpened: it is returned
as it is, unreached (the embryo's draw decides how sharp a clone starts).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from pydantic import Field

from shapeclone._lazy import module
from shapeclone.errors import ShapeError
from shapeclone.interfaces import Params, Polisher, PolishResult
from shapeclone.shape import Shape

from .laplacian import measured_roundness
from .roots import Illinois

ndimage = module("scipy.ndimage")
measure = module("skimage.measure")
trimesh = module("trimesh")


def smoothed_surface(values: np.ndarray, origin: np.ndarray, spacing: float, sigma: float, volume: float) -> trimesh.Trimesh:
    """The zero level of ``values`` smoothed by a Gaussian of ``sigma`` grid spacings (its largest
    closed part), scaled about its centroid to ``volume``."""
    phi = ndimage.gaussian_filter(values, sigma, mode="nearest") if sigma > 0 else values
    if phi.min() >= 0:
        raise ShapeError(f"smoothing by sigma = {sigma:g} spacings leaves no inside")
    verts, faces, _, _ = measure.marching_cubes(np.asarray(phi, np.float64), 0.0, spacing=(spacing,) * 3)
    mesh = trimesh.Trimesh(verts + origin, faces, process=True)
    parts = mesh.split(only_watertight=True)
    if len(parts) == 0:
        raise ShapeError(f"the level set smoothed by sigma = {sigma:g} spacings has no closed surface")
    mesh = max(parts, key=lambda m: abs(m.volume))
    c = mesh.center_mass
    factor = (volume / abs(mesh.volume)) ** (1.0 / 3.0)
    return trimesh.Trimesh((mesh.vertices - c) * factor + c, mesh.faces, process=False)


class LevelSetSmoothingPolisher(Polisher):
    """Moves a clone's roundness up to its target by smoothing its level set (module docstring)."""

    class Params(Params):
        target_column: str = Field("roundness", description="the target the smoothing is searched for")
        tolerance: float = Field(0.005, gt=0.0, description="absolute roundness error accepted as reached")
        max_sigma: float = Field(3.0, gt=0.0, le=10.0, description="the widest Gaussian tried, in grid spacings")
        max_evaluations: int = Field(8, ge=1, le=50, description="roundness evaluations of the search (beyond the raw clone's)")

    def polish(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> PolishResult:
        col, p = self.params.target_column, self.params
        if col not in targets:
            return PolishResult(shape, True, 0, {}, f"no {col!r} target: not polished")
        target = float(targets[col])
        r0 = measured_roundness(shape)
        if r0 >= target - p.tolerance:
            reached = r0 <= target + p.tolerance
            why = "raw clone within tolerance" if reached else "raw clone rounder than its target (smoothing cannot sharpen)"
            return PolishResult(shape, reached, 1, {col: r0}, why, gap=abs(r0 - target))
        ls, volume = shape.levelset, float(shape.volume)

        def make(sigma: float) -> tuple[Shape, float]:
            mesh = smoothed_surface(ls.values, ls.origin, ls.spacing, sigma, volume)
            s = type(shape)(  # the clone's class: its level-set rule (banded for sdf_modes clones)
                mesh=mesh,
                meta=dict(shape.meta),
                levelset_resolution=shape.levelset_resolution,
                levelset_padding=shape.levelset_padding,
                validate=False,
            )
            return s, measured_roundness(s)

        return self._search(shape, r0, target, make)

    def _search(self, shape: Shape, r0: float, target: float, make) -> PolishResult:
        """Illinois regula falsi in sigma between the raw clone (sigma 0) and ``max_sigma``."""
        col, p = self.params.target_column, self.params
        hi_shape, r_hi = make(p.max_sigma)
        evals, best = 2, (abs(r0 - target), shape, r0)
        best = min(best, (abs(r_hi - target), hi_shape, r_hi), key=lambda b: b[0])
        search = Illinois(0.0, r0, p.max_sigma, r_hi, level=target)
        while search.straddles and best[0] > p.tolerance and evals - 1 < p.max_evaluations:
            sigma = search.next_x()
            s, r = make(sigma)
            evals += 1
            search.update(sigma, r)
            best = min(best, (abs(r - target), s, r), key=lambda b: b[0])
        gap, s, r = best
        reached = gap <= p.tolerance
        why = (
            "reached"
            if reached
            else ("max_sigma too small for the target" if not search.straddles else "evaluation budget spent")
        )
        return PolishResult(s, reached, evals, {col: r}, why, gap=gap)
