"""Polishing a clone to its target roundness by volume-preserving Laplacian smoothing."""
from __future__ import annotations

from typing import Literal, Mapping

import numpy as np
from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from pydantic import Field

from grains.embryo.spherical import match_principal_lengths, principal_axes_of, target_match_cost
from shapeclone.geometry.inertia import extents_along
from shapeclone.interfaces import Params, PolishResult, Polisher
from shapeclone.shape import Shape

from .smoothing import (batch_volume_area, batch_volumes, detail_gain_for_volume_surface, diffuse, diffuse_batch, rescale_batch,
                        rescale_volume, split_detail, stretch_batch, volume_surface_after_diffusion, window_intervals)

trimesh = module("trimesh")


def measured_roundness(shape: Shape, on: str = "levelset") -> float:
    """Wadell roundness (grains.descriptors.roundness) measured as the clone loop will measure
    the finished clone: on its level set at ``shape.levelset_resolution`` (``on='levelset'``),
    or on the bare mesh (``on='mesh'``, faster, a different curvature estimator)."""
    from grains.descriptors.roundness import wadell_roundness

    if on == "levelset":
        shape.levelset  # noqa: B018 - computed (fast kernel for clones) and cached on the shape
    return float(wadell_roundness(shape))


class LaplacianPolisher(Polisher):
    """Laplacian polisher (the thesis's roundness step, made exact).

    Smoothing is heat diffusion on the clone's fixed mesh topology, x(t) = exp(-t L) x(0) with L
    the graph Laplacian (the continuous limit of repeated umbrella steps; computed in the cached
    eigenbasis of L, two matrix products per evaluation), followed by a rescale to the raw clone's
    volume. Roundness (grains.descriptors.roundness.wadell_roundness, on the clone's level set by
    default so it is the value the finished clone's DNA will show) grows with the diffusion time
    t, so t is found by bracketing the target (from ``initial_time``, x4 per step, up to ``max_time``)
    and refining with the Illinois
    variant of regula falsi (a safeguarded bisection) until |roundness - target| <= ``tolerance``
    or ``max_evaluations`` roundness evaluations. A target below the raw clone's roundness cannot
    be reached by smoothing: with sibling surfaces, when the raw clone is rounder than the target
    by more than ``sharpen_above`` (default: the tolerance), up to ``sharper_siblings`` of them are
    measured (nearest the V/A and diameter targets first) and the first one within that margin is
    polished instead; when all are rounder, the sharpest is kept if it is nearer the target than
    the raw clone. A target still below, or above the roundness at ``max_time``, is not reached:
    the nearest end is returned with ``reached=False`` and the gap in the message (and in
    ``PolishResult.gap``, |roundness - target|, for every result). No target roundness: returned
    unchanged.
    When the embryo left sibling surfaces (``shape.alternatives``) and ``reselect`` is on, all of
    them are smoothed by the found time (one matrix product) and the one nearest the V/A and
    equivalent-diameter targets is returned, its roundness re-measured (one more evaluation).

    V/A matching (``match_volume_surface``, on by default, when the targets hold a V/A): every
    surface the search makes (the raw one included) is split into its projection on the
    ``detail_modes`` lowest eigenmodes of L (the base) and the rest, its detail; the detail is
    scaled by the gain in [1/``max_detail_gain``, ``max_detail_gain``] at which the finished
    surface (volume rescale, length matching) has the target V/A to 1e-4 (grains.polish.
    smoothing.detail_gain_for_volume_surface: a batched grid of gains, then regula falsi on the
    exact finish). A rougher detail has more area for its volume, so V/A falls as the gain grows,
    while roundness, set by the smoothing time, moves little (snow: a few hundredths). The gain
    acts along each vertex's ray from the vertex mean (radius rb + g (r - rb), rb the base's), so
    a star-shaped surface stays star-shaped (a triangle's triple product about the vertex mean
    only scales by r1 r2 r3; a gain on the vertex positions folded 34 % of accepted snow
    clones), and only at gains where no radius falls below ``min_radius_fraction`` of the base's
    (200 snow attempts: 143 accepted, none self-intersecting by open3d, star-shapedness >= 0.988). The roundness
    search then runs on surfaces that already meet the V/A check, so the re-selection among
    siblings (for V/A) and pruning are skipped. Why: after polishing to the target roundness, V/A
    missed its target by a median +1.5 % and three snow attempts in four were rejected; with the
    gain 72 % pass (synthetic parents: 97 %), and the V/A check's selection, which narrowed the
    lengths' spread, is mostly gone. A target no admissible gain reaches keeps the nearest end,
    misses V/A, and the quality control rejects it; but smoothing never goes past the time
    beyond which no admissible gain gives the V/A back (``cap_time_at_volume_surface``: that time
    by bisection on the gain solve, the roundness then reported unreached), since those
    rejections selected flat targets and concave clones.

    Pruning (``prune``, off by default, and not used with V/A matching; tolerance ``volume_surface_tolerance``, or when None that
    of the V/A quality control the clone loop binds to the polisher, if that check uses the
    clone's own target; never for a conditional reference): V/A after any diffusion time is cheap
    (one product in the eigenbasis for all siblings), roundness is not (a 45³ level set). So the
    V/A of every sibling is computed on a grid of times (0, 1/16, 1/8, ... ``max_time``) and the
    intervals where some sibling can lie within the tolerance of the target V/A are kept; as
    roundness is monotone in t, each evaluation narrows the interval that can hold the final time,
    and when no kept interval meets it the polish stops: the surface returned is smoothed to a
    time in that interval and its V/A misses the target by more than the tolerance (checked), so
    a volume_surface check in mode='target' with that tolerance rejects it, exactly as it would
    have rejected the fully polished clone. Set it to that check's tolerance; with
    mode='conditional' (reference V/A not the target) leave it None. The chosen sibling's final
    roundness is not re-measured when its V/A already misses (it is rejected anyway).

    Lengths (``keep_lengths``): diffusion pulls the extremes in (on snow clones a and b shrank by
    a median 1 %, up to 10 % at long diffusion times), so every smoothed surface is stretched
    along its own principal axes back to the raw clone's principal lengths
    (grains.embryo.spherical.match_principal_lengths, ``length_iterations`` passes) after the
    volume rescale; the lengths then win over the exact raw volume. The pruning grid of V/A does
    not include this step (it moves V/A by ~1 %), so pruning stays a heuristic bound there: a
    surface is abandoned only when its own V/A misses (checked), never handed back if it would pass.
    """

    class Params(Params):
        tolerance: float = Field(0.02, gt=0.0, le=0.5, description="accepted |roundness - target| (absolute)")
        max_time: float = Field(8.0, gt=0.0, le=1000.0, description="largest diffusion time (in umbrella-step units)")
        initial_time: float = Field(0.5, gt=0.0, le=1000.0, description="first diffusion time tried when bracketing the target")
        max_evaluations: int = Field(6, ge=2, le=100, description="bound on roundness evaluations per clone")
        measure_on: Literal["levelset", "mesh"] = Field("levelset", description="measure roundness on the clone's level set "
                                                         "(as the finished clone is measured) or on its mesh")
        reselect: bool = Field(True, description="when the embryo grew sibling surfaces, smooth them all by the found time "
                                                 "and keep the one nearest the V/A and diameter targets")
        target_column: str = Field("roundness", min_length=1, description="the target column to reach")
        keep_lengths: bool = Field(True, description="after smoothing and the volume rescale, stretch along the principal "
                                   "axes back to the raw clone's principal lengths a, b, c (the embryo's targets), which "
                                   "smoothing shrinks")
        length_iterations: int = Field(2, ge=1, le=10, description="fixed-point passes of that length matching")
        length_prune_margin: float = Field(0.0, ge=0.0, le=0.5, description="with keep_lengths, relative V/A margin added to "
                                           "the pruning window (its V/A grid holds the stretch axes fixed, an approximation)")
        sharper_siblings: int = Field(4, ge=0, le=64, description="when the target roundness is below the raw clone's "
                                      "(smoothing only rounds), measure up to this many sibling surfaces, nearest the V/A "
                                      "and diameter targets first, and polish the first one not rounder than the target by more "
                                      "than sharpen_above (0: keep the raw clone, unreached)")
        sharpen_above: float | None = Field(None, ge=0.0, le=0.5, description="try sharper siblings when the raw clone's "
                                            "roundness exceeds the target by more than this (absolute; None: the "
                                            "tolerance); when every sibling tried is rounder too, the sharpest of them is "
                                            "kept if it is nearer the target than the raw clone")
        prune: bool = Field(False, description="stop polishing a clone as soon as its V/A cannot pass the V/A check (see "
                            "volume_surface_tolerance); off by default since the level set became cheap (6 ms): the V/A "
                            "grid then costs more than the evaluations it saves (measured: 130 vs 172 ms per accepted "
                            "snow clone with 64 candidates)")
        match_volume_surface: bool = Field(True, description="after each smoothing, scale the surface's departures from its "
                                           "base (its Laplacian modes beyond detail_modes), along each vertex's ray, by the gain "
                                           "that gives the target V/A exactly, so the roundness search runs on surfaces that "
                                           "already meet the V/A target (needs a volume_surface_ratio target)")
        detail_modes: int = Field(9, ge=1, le=100, description="lowest Laplacian eigenmodes that make the base, left unscaled "
                                  "(9: on a sphere the constant, linear and quadratic modes, an ellipsoid)")
        max_detail_gain: float = Field(3.0, gt=1.0, le=10.0, description="that gain is bounded to [1/max, max] (and by "
                                       "min_radius_fraction); beyond, the nearest end is kept and the V/A check decides")
        min_radius_fraction: float = Field(0.25, ge=0.0, lt=1.0, description="that gain never takes a node's radius "
                                           "below this fraction of the ellipsoid base's along its ray (deeper pits; "
                                           "measured on snow: 0.5 cut acceptance to 52 %, 0.1 let a pit reach 0.2 voxels "
                                           "from the centre)")
        cap_time_at_volume_surface: bool = Field(True, description="with V/A matching: never smooth beyond the "
                                                 "diffusion time at which no admissible detail gain restores the V/A "
                                                 "target (the V/A check would reject the clone); a roundness target "
                                                 "beyond it is reported unreached instead")
        volume_surface_slack: float = Field(0.005, ge=0.0, le=0.5, description="relative V/A above the target that "
                                            "counts as not restored, for cap_time_at_volume_surface")
        volume_surface_tolerance: float | None = Field(None, gt=0.0, le=1.0, description="relative V/A tolerance of the "
                                                       "volume_surface check (mode='target'); stop polishing a clone as soon "
                                                       "as no reachable diffusion time can give any sibling a V/A within it. "
                                                       "None: never stop early")

    def _feasibility(self, shape: Shape, alts: np.ndarray | None, targets: Mapping[str, float]):
        """(grid times, per-interval flag: can the surface the polish would return have a V/A within
        the tolerance there). With siblings that is the one the re-selection picks (V/A and
        diameter cost; the diameter is fixed since volume is); the primary alone at ``max_time``
        (an unreachable target returns it unselected) is added to the last interval."""
        p = self.params
        times = np.unique(np.r_[0.0, 1.0 / 32, 1.0 / 16, 0.125, 0.25, 0.5, 1.0, 2.0, p.initial_time, p.max_time])
        times = times[times <= p.max_time]
        faces = np.asarray(shape.mesh.faces)
        target_va = float(targets["volume_surface_ratio"])
        # with keep_lengths the grid stretches along the raw clone's axes, not each surface's own
        # (and its volume is no longer fixed): widen the window by that approximation's bound
        tol = (self.va_tolerance + (p.length_prune_margin if p.keep_lengths else 0.0)) * target_va
        low, high = target_va - tol, target_va + tol
        frame = self._length_frame(np.asarray(shape.mesh.vertices, float), faces)
        kw = {} if frame is None else {"axes": frame[0], "lengths": frame[1]}
        if alts is not None and p.reselect:
            va = volume_surface_after_diffusion(alts, faces, times, **kw)
            fixed = np.zeros(len(alts))
            if "equivalent_diameter" in targets:
                d = np.cbrt(6.0 * batch_volumes(alts, faces) / np.pi)
                fixed = np.log(d / float(targets["equivalent_diameter"])) ** 2
            ok = window_intervals(times, va, low, high, fixed, target_va)
            ok[-1] |= low <= va[-1, 0] <= high
        else:
            va = volume_surface_after_diffusion(np.asarray(shape.mesh.vertices, float)[None], faces, times, **kw)
            ok = window_intervals(times, va, low, high)
        return times, ok

    def _length_frame(self, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(principal axes, principal lengths a >= b >= c) of the raw clone when ``keep_lengths``."""
        if not self.params.keep_lengths:
            return None
        centroid, axes = principal_axes_of(vertices, faces)
        return axes, np.sort(extents_along(vertices, axes, centroid))[::-1]

    @property
    def va_tolerance(self) -> float | None:
        """The V/A tolerance used for pruning: ``volume_surface_tolerance`` when set, else that of
        a bound quality control checking V/A against the clone's own target (``mode='target'``);
        None (no pruning) for a conditional reference, which is not the target V/A, or with ``prune`` off."""
        if not self.params.prune:
            return None
        if self.params.volume_surface_tolerance is not None:
            return self.params.volume_surface_tolerance
        for qc in getattr(self, "quality_controls", ()):
            prm = getattr(qc, "params", None)
            if getattr(qc, "column", None) == "volume_surface_ratio" and getattr(prm, "mode", None) == "target":
                return float(prm.tolerance)
        return None

    def polish(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> PolishResult:
        res = self._polish(shape, targets)
        col = self.params.target_column
        if col in targets and col in res.measured:
            res.gap = abs(float(res.measured[col]) - float(targets[col]))
        return res

    def _polish(self, shape: Shape, targets: Mapping[str, float]) -> PolishResult:
        col = self.params.target_column
        if col not in targets:
            return PolishResult(shape, True, 0, {}, f"no {col!r} target: not polished")
        target = float(targets[col])
        # take the embryo's sibling surfaces off the clone (they would otherwise travel with it
        # to the store and between workers: 32 x 506 x 3 floats each)
        alts = getattr(shape, "alternatives", None)
        if alts is not None:
            shape.alternatives = None
        v0 = np.asarray(shape.mesh.vertices, float)
        faces = np.asarray(shape.mesh.faces)
        vol0 = float(shape.volume)

        match_va = self.params.match_volume_surface and "volume_surface_ratio" in targets
        target_va = float(targets.get("volume_surface_ratio", np.nan))
        gains: dict[float, float] = {}  # diffusion time -> detail gain of the surface made there
        too_smooth: dict[float, bool] = {}  # diffusion time -> no admissible gain gives back the V/A target there

        def finish(x: np.ndarray, approximate: bool = False) -> np.ndarray:
            """The volume rescale and length matching of one surface (exact) or a batch (the
            lengths matched along the raw clone's axes, for bracketing)."""
            if approximate:
                x = rescale_batch(x, faces, np.full(len(x), vol0))
                return x if lengths0 is None else stretch_batch(x, axes0, lengths0)
            x = rescale_volume(x, faces, vol0)
            return x if lengths0 is None else match_principal_lengths(x, faces, lengths0, self.params.length_iterations)

        def make(t: float) -> Shape:
            if t == 0.0 and not match_va:
                return shape
            v = diffuse(v0, faces, t) if t > 0.0 else v0
            if match_va:
                base, _ = split_detail(v, faces, self.params.detail_modes)
                gains[t], v, va = detail_gain_for_volume_surface(v, base, faces, target_va, finish,
                                                                 self.params.max_detail_gain,
                                                                 min_radius_fraction=self.params.min_radius_fraction)
                too_smooth[t] = va > target_va * (1.0 + self.params.volume_surface_slack)
            else:
                v = finish(v)
            if hasattr(shape, "with_vertices"):
                return shape.with_vertices(v)
            return Shape(mesh=trimesh.Trimesh(v, faces, process=False), meta=dict(shape.meta),
                         levelset_resolution=shape.levelset_resolution, levelset_padding=shape.levelset_padding, validate=False)

        def frame_of(v: np.ndarray):
            return self._length_frame(v, faces) or (None, None)

        axes0, lengths0 = frame_of(v0)

        capped_at: list[float] = []  # the diffusion time smoothing was capped at (cap_time_at_volume_surface)

        def info(t: float, r: float) -> dict[str, float]:
            out = {col: r, "diffusion_time": t}
            if t in gains:
                out["detail_gain"] = gains[t]
            if capped_at:
                out["volume_surface_time_cap"] = capped_at[0]
            return out

        # -- pruning by V/A (see the class docstring) -------------------------------------------
        prune = self.va_tolerance is not None and "volume_surface_ratio" in targets and not match_va
        if prune:
            grid, open_interval = self._feasibility(shape, alts, targets)

        def va_misses(s: Shape) -> bool:
            return abs(float(s.volume / s.area) - target_va) > self.va_tolerance * target_va

        def hopeless(lo: float, hi: float) -> bool:
            """No sibling can meet the V/A tolerance at any time in [lo, hi]."""
            if not prune:
                return False
            meets = (grid[1:] >= lo) & (grid[:-1] <= hi)
            return not np.any(open_interval & meets)

        def abandon(t: float, s: Shape | None, r: float, evals: int) -> PolishResult | None:
            s = make(t) if s is None else s
            if not va_misses(s):  # never hand back an unfinished surface that would pass
                return None
            return PolishResult(s, False, evals, {col: r, "diffusion_time": t},
                                f"stopped after {evals} evaluations: no diffusion time that can give {col} {target:.4f} gives "
                                f"a V/A within {self.va_tolerance:.2%} of {target_va:.5g}")

        evals = 0
        lo_t = 0.0
        first_hi = min(self.params.initial_time, self.params.max_time)
        known: dict[float, tuple[Shape, float]] = {}
        if prune and va_misses(shape):
            if hopeless(0.0, self.params.max_time):
                return abandon(0.0, shape, float("nan"), 0)
            # the raw clone fails, so only a final time inside the open intervals can pass: when
            # they all end before the first bracket time, try their end first (one evaluation
            # settles "too little smoothing there" and otherwise is the bracket's upper end)
            end = float(grid[np.nonzero(open_interval)[0][-1] + 1])
            if end < first_hi:
                end_s = make(end)
                end_r = measured_roundness(end_s, self.params.measure_on)
                evals += 1
                if end_r < target - self.params.tolerance:
                    res = abandon(end, end_s, end_r, evals)
                    if res is not None:
                        return res
                known[end] = (end_s, end_r)
                first_hi = end
        start = make(0.0)  # the raw clone (with match_va: at the detail gain that meets the V/A target)
        lo_r = measured_roundness(start, self.params.measure_on)
        evals += 1
        margin = self.params.tolerance if self.params.sharpen_above is None else self.params.sharpen_above
        above = target + margin
        if lo_r > above and alts is not None and self.params.sharper_siblings > 0:
            # the raw clone is already rounder than the target: on snow and synthetic parents a
            # quarter of the attempts, and in every one measured (40 each) some of the 64 siblings
            # were not (43 % / 60 % of them); polish the first such one instead (ranked as the
            # embryo ranks them, so the V/A and diameter targets stay as near as they can).
            # Measured (500 synthetic clones / 200 snow clones): unreached targets 180 -> 110 /
            # 95 -> 66, roundness mean error 0.89 -> 0.35 % (band 0.57) / 0.13 -> 1.03 % (1.64),
            # roundness KS p 0.002 -> 0.08 / 0.88 -> 0.34, acceptance about the same, +17 % time
            primary = (shape, v0, vol0, axes0, lengths0, gains.get(0.0))
            sharpest = None  # the sharpest sibling measured: (roundness, index, raw shape, made surface, state, gain)
            for k in self._sibling_order(alts, faces, targets)[: self.params.sharper_siblings]:
                if not hasattr(shape, "with_vertices"):
                    break
                shape = primary[0].with_vertices(alts[k])
                v0, vol0 = np.asarray(alts[k], float), float(shape.volume)
                axes0, lengths0 = frame_of(v0)
                cand = make(0.0)
                r_k = measured_roundness(cand, self.params.measure_on)
                evals += 1
                if r_k <= above:
                    start, lo_r = cand, r_k
                    alts = alts[np.r_[k, np.delete(np.arange(len(alts)), k)]]  # row 0: the new primary
                    known.clear()  # smoothed versions of the previous primary
                    first_hi = min(self.params.initial_time, self.params.max_time)
                    if prune:
                        grid, open_interval = self._feasibility(shape, alts, targets)
                    break
                if sharpest is None or r_k < sharpest[0]:
                    sharpest = (r_k, k, shape, cand, v0, vol0, axes0, lengths0, gains.get(0.0))
            else:  # every sibling tried is rounder too
                if sharpest is not None and sharpest[0] < lo_r:
                    # keep the sharpest sibling: nearer the target than the raw clone
                    lo_r, k, shape, start, v0, vol0, axes0, lengths0, g = sharpest
                    alts = alts[np.r_[k, np.delete(np.arange(len(alts)), k)]]
                    known.clear()
                    if g is not None:
                        gains[0.0] = g
                else:  # keep the primary
                    shape, v0, vol0, axes0, lengths0 = primary[:5]
                    if primary[5] is not None:
                        gains[0.0] = primary[5]
        # every measured surface: an unreached target keeps the least smoothed one of those whose
        # roundness is within the tolerance of the nearest (below), not the most smoothed
        tried = [(0.0, start, lo_r)]

        def least_smoothed_nearest() -> tuple[float, Shape, float]:
            """Why: roundness(t) is not monotone on flat clones. Measured on 400 synthetic attempts,
            12 of 102 with flatness < 0.65 were smoothed to the V/A cap (t 2.9-4.8, detail gain at its
            bound 3) for a target they still missed, often by more than the raw clone did, and left
            fully convex (0.998-1.000 against the parents' 0.977)."""
            gap = min(abs(r - target) for _t, _s, r in tried)
            return min((x for x in tried if abs(x[2] - target) <= gap + self.params.tolerance), key=lambda x: x[0])

        if abs(lo_r - target) <= self.params.tolerance:
            return PolishResult(start, True, 0, info(0.0, lo_r))
        if lo_r > target:
            return PolishResult(start, False, 0, info(0.0, lo_r),
                                f"target {col} {target:.4f} is below the raw clone's {lo_r:.4f} (gap {lo_r - target:+.4f}); smoothing only rounds")
        if hopeless(0.0, self.params.max_time):
            res = abandon(self.params.max_time, None, lo_r, evals)
            if res is not None:
                return res
        # bracket: from initial_time, growing 4x per step up to max_time (most targets bracket at
        # the first step, which saves the max_time evaluation)
        hi_t = first_hi
        while True:
            if hi_t in known:
                hi_s, hi_r = known.pop(hi_t)
            else:
                hi_s = make(hi_t)
                if match_va and self.params.cap_time_at_volume_surface and too_smooth.get(hi_t, False) \
                        and too_smooth.get(lo_t) is False:  # (when even lo_t misses V/A, the check decides)
                    # smoothing that far leaves too little area for any admissible gain to restore
                    # the V/A target, and the V/A check would reject the clone: smooth only as far
                    # as V/A can still be met (bisection on the cheap gain solve, no level set)
                    hi_t, hi_s = self._largest_time_meeting_volume_surface(make, too_smooth, lo_t, hi_t)
                    capped_at.append(hi_t)
                    hi_r = measured_roundness(hi_s, self.params.measure_on)
                    evals += 1
                    tried.append((hi_t, hi_s, hi_r))
                    if hi_r < target - self.params.tolerance:
                        kept_t, kept_s, kept_r = least_smoothed_nearest()
                        return PolishResult(kept_s, False, evals, info(kept_t, kept_r),
                                            f"target {col} {target:.4f} is above {hi_r:.4f}, reached at diffusion time "
                                            f"{hi_t:.4g}, beyond which the V/A target {target_va:.5g} cannot be met "
                                            f"(gap {target - hi_r:+.4f}); kept diffusion time {kept_t:.4g}, {col} {kept_r:.4f}")
                    break
                hi_r = measured_roundness(hi_s, self.params.measure_on)
                evals += 1
                tried.append((hi_t, hi_s, hi_r))
            if hi_r >= target - self.params.tolerance or hi_t >= self.params.max_time or evals >= self.params.max_evaluations:
                break
            lo_t, lo_r = hi_t, hi_r
            if hopeless(hi_t, self.params.max_time):  # the final time lies beyond hi_t
                res = abandon(hi_t, hi_s, hi_r, evals)
                if res is not None:
                    return res
            hi_t = min(4.0 * hi_t, self.params.max_time)
        if hi_r < target - self.params.tolerance and hi_t >= self.params.max_time:
            kept_t, kept_s, kept_r = least_smoothed_nearest()
            return PolishResult(kept_s, False, evals, info(kept_t, kept_r),
                                f"target {col} {target:.4f} is above {hi_r:.4f} reached at diffusion time {hi_t} (gap "
                                f"{target - hi_r:+.4f}); kept diffusion time {kept_t:.4g}, {col} {kept_r:.4f}")
        best = (abs(hi_r - target), hi_t, hi_s, hi_r)
        side = 0
        while evals < self.params.max_evaluations and best[0] > self.params.tolerance:
            if hopeless(lo_t, hi_t):  # the final time lies in [lo_t, hi_t] (roundness is monotone in t)
                res = abandon(best[1], best[2], best[3], evals)
                if res is not None:
                    return res
                prune = False  # a grid artefact: finish as without pruning
            # Illinois regula falsi on f(t) = roundness(t) - target, bracketed in [lo_t, hi_t]
            flo, fhi = lo_r - target, hi_r - target
            t = hi_t - fhi * (hi_t - lo_t) / (fhi - flo) if fhi != flo else 0.5 * (lo_t + hi_t)
            if not (lo_t < t < hi_t):
                t = 0.5 * (lo_t + hi_t)
            s = make(t)
            r = measured_roundness(s, self.params.measure_on)
            evals += 1
            tried.append((t, s, r))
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
        if gap > self.params.tolerance:
            t, s, r = least_smoothed_nearest()
            gap = abs(r - target)
        # with match_va the V/A is met on the surface itself: no re-selection among siblings for it
        if alts is not None and self.params.reselect and not match_va and (
                "volume_surface_ratio" in targets or "equivalent_diameter" in targets):
            s, r, t, evals = self._reselect(alts, faces, t, s, r, targets, target, evals,
                                            skip_if=va_misses if self.va_tolerance is not None and
                                            "volume_surface_ratio" in targets else None)
            gap = abs(r - target)
        reached = bool(gap <= self.params.tolerance)
        msg = "" if reached else f"{col} {r:.4f} after {evals} evaluations, target {target:.4f} (gap {target - r:+.4f})"
        return PolishResult(s, reached, evals, info(t, r), msg)

    @staticmethod
    def _largest_time_meeting_volume_surface(make, too_smooth: dict, lo: float, hi: float, iterations: int = 8):
        """(t, surface): the largest diffusion time in [lo, hi] (lo meets the V/A target, hi does
        not) whose surface still meets it, by bisection (each step one gain solve, ~1 ms)."""
        best = None
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            s = make(mid)
            if too_smooth[mid]:
                hi = mid
            else:
                lo, best = mid, s
        return lo, (best if best is not None else make(lo))

    @staticmethod
    def _sibling_order(alts: np.ndarray, faces: np.ndarray, targets: Mapping[str, float]) -> np.ndarray:
        """Indices of the siblings but the primary (row 0), nearest the V/A and diameter targets
        first (sum of squared log ratios, as the embryo ranks its candidates)."""
        cost = target_match_cost(*batch_volume_area(alts, faces), targets)
        order = np.argsort(np.zeros(len(alts)) if cost is None else cost, kind="stable")
        return order[order != 0]

    def _reselect(self, alts, faces, t, s, r, targets, target, evals, skip_if=None):
        """Smooth every sibling surface by the found diffusion time (cheap: one product in the
        eigenbasis), keep the one whose V/A and equivalent diameter are nearest the targets, and
        re-measure (and, if needed, re-tune t once by the secant through the primary's slope)."""
        vols = batch_volumes(alts, faces)
        smooth = diffuse_batch(alts, faces, t)
        smooth = rescale_batch(smooth, faces, vols)
        frame = self._length_frame(alts[0], faces)  # every sibling was grown for the primary's (row 0) lengths
        if frame is not None:
            smooth = stretch_batch(smooth, *frame)
        cost = target_match_cost(*batch_volume_area(smooth, faces), targets)  # the caller checked a target is present
        k = int(np.argmin(cost))
        if k == 0:
            return s, r, t, evals
        vk = smooth[k]
        if frame is not None:
            vk = match_principal_lengths(vk, faces, frame[1], self.params.length_iterations)
        cand = s.with_vertices(vk) if hasattr(s, "with_vertices") else s
        if skip_if is not None and skip_if(cand):  # its V/A fails the check: its roundness is not needed
            return cand, float("nan"), t, evals
        rk = measured_roundness(cand, self.params.measure_on)
        evals += 1
        return cand, rk, t, evals
