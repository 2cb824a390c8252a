"""Polishing a clone to its target roundness by volume-preserving Laplacian smoothing."""
from __future__ import annotations

from typing import Mapping

import numpy as np
import trimesh
from pydantic import Field

from shapeclone.interfaces import Params, PolishResult, Polisher
from shapeclone.shape import Shape

from .smoothing import diffuse, rescale_volume


def _roundness(shape: Shape) -> float:
    from grains.descriptors.roundness import wadell_roundness

    return float(wadell_roundness(shape))


class LaplacianPolisher(Polisher):
    """Laplacian polisher (the thesis's roundness step, made exact).

    Smoothing is heat diffusion on the clone's fixed mesh topology, x(t) = exp(-t L) x(0) with L
    the graph Laplacian (the continuous limit of repeated umbrella steps; computed in the cached
    eigenbasis of L, two matrix products per evaluation), followed by a rescale to the raw clone's
    volume. Roundness (grains.descriptors.roundness.wadell_roundness) grows with the diffusion time
    t, so t is found by bracketing the target in [0, ``max_time``] and refining with the Illinois
    variant of regula falsi (a safeguarded bisection) until |roundness - target| <= ``tolerance``
    or ``max_evaluations`` roundness evaluations. A target below the raw clone's roundness or
    above the roundness at ``max_time`` cannot be reached: the nearest end is returned with
    ``reached=False`` and the gap in the message. No target roundness: returned unchanged.
    """

    class Params(Params):
        tolerance: float = Field(0.02, gt=0.0, le=0.5, description="accepted |roundness - target| (absolute)")
        max_time: float = Field(8.0, gt=0.0, le=1000.0, description="largest diffusion time (in umbrella-step units)")
        max_evaluations: int = Field(8, ge=2, le=100, description="bound on roundness evaluations per clone")
        target_column: str = Field("roundness", min_length=1, description="the target column to reach")

    def polish(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> PolishResult:
        col = self.params.target_column
        if col not in targets:
            return PolishResult(shape, True, 0, {}, f"no {col!r} target: not polished")
        target = float(targets[col])
        v0 = np.asarray(shape.mesh.vertices, float)
        faces = np.asarray(shape.mesh.faces)
        vol0 = float(shape.volume)

        def make(t: float) -> Shape:
            if t == 0.0:
                return shape
            v = rescale_volume(diffuse(v0, faces, t), faces, vol0)
            mesh = trimesh.Trimesh(v, faces, process=False)
            if hasattr(shape, "with_vertices"):
                return shape.with_vertices(v)
            return Shape(mesh=mesh, meta=dict(shape.meta), levelset_resolution=shape.levelset_resolution,
                         levelset_padding=shape.levelset_padding, validate=False)

        evals = 0
        lo_t, lo_s = 0.0, shape
        lo_r = _roundness(shape)
        evals += 1
        if abs(lo_r - target) <= self.params.tolerance:
            return PolishResult(shape, True, 0, {col: lo_r, "diffusion_time": 0.0})
        if lo_r > target:
            return PolishResult(shape, False, 0, {col: lo_r, "diffusion_time": 0.0},
                                f"target {col} {target:.4f} is below the raw clone's {lo_r:.4f} (gap {lo_r - target:+.4f}); smoothing only rounds")
        hi_t = self.params.max_time
        hi_s = make(hi_t)
        hi_r = _roundness(hi_s)
        evals += 1
        if hi_r < target - self.params.tolerance:
            return PolishResult(hi_s, False, evals, {col: hi_r, "diffusion_time": hi_t},
                                f"target {col} {target:.4f} is above {hi_r:.4f} reached at diffusion time {hi_t} (gap {target - hi_r:+.4f})")
        best = (abs(hi_r - target), hi_t, hi_s, hi_r)
        side = 0
        while evals < self.params.max_evaluations and best[0] > self.params.tolerance:
            # Illinois regula falsi on f(t) = roundness(t) - target, bracketed in [lo_t, hi_t]
            flo, fhi = lo_r - target, hi_r - target
            t = hi_t - fhi * (hi_t - lo_t) / (fhi - flo) if fhi != flo else 0.5 * (lo_t + hi_t)
            if not (lo_t < t < hi_t):
                t = 0.5 * (lo_t + hi_t)
            s = make(t)
            r = _roundness(s)
            evals += 1
            if abs(r - target) < best[0]:
                best = (abs(r - target), t, s, r)
            if r < target:
                lo_t, lo_r = t, r
                if side == -1:
                    hi_r = target + 0.5 * (hi_r - target)
                side = -1
            else:
                hi_t, hi_r = t, r
                if side == 1:
                    lo_r = target + 0.5 * (lo_r - target)
                side = 1
        gap, t, s, r = best
        reached = gap <= self.params.tolerance
        msg = "" if reached else f"{col} {r:.4f} after {evals} evaluations, target {target:.4f} (gap {target - r:+.4f})"
        return PolishResult(s, reached, evals, {col: r, "diffusion_time": t}, msg)
