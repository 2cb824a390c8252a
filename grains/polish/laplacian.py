"""Polishing a clone to its target roundness by volume-preserving Laplacian smoothing."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from pydantic import Field

from grains.embryo.spherical import match_principal_lengths, principal_axes_of, target_match_cost
from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.geometry.inertia import extents_along
from shapeclone.interfaces import Params, Polisher, PolishResult
from shapeclone.shape import Shape

from .roots import Illinois
from .smoothing import (
    batch_volume_area,
    batch_volumes,
    detail_gain_for_volume_surface,
    diffuse,
    diffuse_batch,
    rescale_batch,
    rescale_volume,
    split_detail,
    stretch_batch,
    volume_surface_after_diffusion,
    window_intervals,
)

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
        measure_on: Literal["levelset", "mesh"] = Field(
            "levelset", description="measure roundness on the clone's level set (as its DNA will be) or on its mesh"
        )
        reselect: bool = Field(
            True, description="smooth every sibling by the found time and keep the one nearest the V/A and diameter targets"
        )
        target_column: str = Field("roundness", min_length=1, description="the target column to reach")
        keep_lengths: bool = Field(True, description="stretch each smoothed surface back to the raw clone's principal lengths")
        length_iterations: int = Field(2, ge=1, le=10, description="fixed-point passes of that length matching")
        length_prune_margin: float = Field(
            0.0, ge=0.0, le=0.5, description="with keep_lengths: relative V/A margin added to the pruning window"
        )
        sharper_siblings: int = Field(
            4, ge=0, le=64, description="siblings tried when the raw clone is rounder than its target (smoothing only rounds)"
        )
        sharpen_above: float | None = Field(
            None,
            ge=0.0,
            le=0.5,
            description="roundness above the target beyond which sharper siblings are tried (None: the tolerance)",
        )
        prune: bool = Field(
            False,
            description="stop early once V/A cannot pass the check (off: it costs more than it saves; docs/cloning.md#polish)",
        )
        match_volume_surface: bool = Field(
            True, description="scale the surface's detail by the gain that gives the target V/A (docs/cloning.md#polish)"
        )
        detail_modes: int = Field(
            9, ge=1, le=100, description="lowest Laplacian modes that make the unscaled base (9: an ellipsoid on a sphere)"
        )
        max_detail_gain: float = Field(
            3.0, gt=1.0, le=10.0, description="the detail gain is bounded to [1/max, max]; beyond, the V/A check decides"
        )
        min_radius_fraction: float = Field(
            0.25,
            ge=0.0,
            lt=1.0,
            description="the detail gain keeps every radius above this fraction of the base's (deeper pits fold)",
        )
        cap_time_at_volume_surface: bool = Field(
            True, description="never smooth past the time at which no admissible gain restores the target V/A"
        )
        volume_surface_slack: float = Field(
            0.005, ge=0.0, le=0.5, description="relative V/A excess that counts as not restored, for cap_time_at_volume_surface"
        )
        volume_surface_tolerance: float | None = Field(
            None, gt=0.0, le=1.0, description="V/A tolerance at which pruning gives up (the volume_surface check's; None: never)"
        )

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

    @classmethod
    def _conformance_inputs(cls, workdir) -> dict:
        """The conformance kit polishes raw clones of the spherical-mesh embryo (they carry sibling surfaces)."""
        return {"embryo": "spherical_mesh"}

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
        run = _PolishRun(self, shape, targets)
        done = run.start()
        if done is None:
            done = run.bracket()
        if done is None:
            done = run.refine()
        return done if isinstance(done, PolishResult) else run.finish_search(*done)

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


class _PolishRun:
    """One polish of one clone (LaplacianPolisher's docstring): the raw surface and its state,
    the surfaces made and measured so far, and the search's steps, each returning the finished
    :class:`PolishResult` when it settles the polish, else None (or what the next step needs).

    Steps: :meth:`start` (pruning bounds, the raw clone, a sharper sibling), :meth:`bracket`
    (from ``initial_time``, x4 per step), :meth:`refine` (Illinois regula falsi in the diffusion
    time), :meth:`finish_search` (the nearest surface, sibling re-selection)."""

    def __init__(self, polisher: LaplacianPolisher, shape: Shape, targets: Mapping[str, float]) -> None:
        p = self.params = polisher.params
        self.polisher, self.targets = polisher, targets
        self.col, self.target = p.target_column, float(targets[p.target_column])
        # take the embryo's sibling surfaces off the clone (they would otherwise travel with it
        # to the store and between workers: 32 x 506 x 3 floats each)
        self.alts = getattr(shape, "alternatives", None)
        if self.alts is not None:
            shape = shape.with_alternatives(None)
        self.faces = np.asarray(shape.mesh.faces)
        self.match_va = p.match_volume_surface and "volume_surface_ratio" in targets
        self.target_va = float(targets.get("volume_surface_ratio", np.nan))
        self.gains: dict[float, float] = {}  # diffusion time -> detail gain of the surface made there
        self.too_smooth: dict[float, bool] = {}  # diffusion time -> no admissible gain gives back the V/A target there
        self.capped_at: list[float] = []  # the diffusion time smoothing was capped at (cap_time_at_volume_surface)
        self.set_raw(shape, np.asarray(shape.mesh.vertices, float))
        self.va_tolerance = polisher.va_tolerance
        self.prune = self.va_tolerance is not None and "volume_surface_ratio" in targets and not self.match_va
        if self.prune:
            self.grid, self.open_interval = polisher._feasibility(shape, self.alts, targets)
        self.evals = 0
        self.known: dict[float, tuple[Shape, float]] = {}  # surfaces made and measured before the bracket
        self.tried: list[tuple[float, Shape, float]] = []  # every measured surface: (time, surface, roundness)

    def set_raw(self, shape: Shape, v0: np.ndarray) -> None:
        """The raw surface smoothing starts from, its volume and its principal frame."""
        self.shape, self.v0, self.vol0 = shape, v0, float(shape.volume)
        self.axes0, self.lengths0 = self.polisher._length_frame(v0, self.faces) or (None, None)

    # -- surfaces --------------------------------------------------------------------------------
    def finish(self, x: np.ndarray, approximate: bool = False) -> np.ndarray:
        """The volume rescale and length matching of one surface (exact) or a batch (the
        lengths matched along the raw clone's axes, for bracketing)."""
        faces = self.faces
        if approximate:
            x = rescale_batch(x, faces, np.full(len(x), self.vol0))
            return x if self.lengths0 is None else stretch_batch(x, self.axes0, self.lengths0)
        x = rescale_volume(x, faces, self.vol0)
        return x if self.lengths0 is None else match_principal_lengths(x, faces, self.lengths0, self.params.length_iterations)

    def make(self, t: float) -> Shape:
        """The raw surface smoothed for diffusion time ``t`` and finished (with V/A matching: at
        the detail gain that meets the V/A target)."""
        p, faces, shape = self.params, self.faces, self.shape
        if t == 0.0 and not self.match_va:
            return shape
        v = diffuse(self.v0, faces, t) if t > 0.0 else self.v0
        if self.match_va:
            base, _ = split_detail(v, faces, p.detail_modes)
            self.gains[t], v, va = detail_gain_for_volume_surface(
                v, base, faces, self.target_va, self.finish, p.max_detail_gain, min_radius_fraction=p.min_radius_fraction
            )
            self.too_smooth[t] = va > self.target_va * (1.0 + p.volume_surface_slack)
        else:
            v = self.finish(v)
        if hasattr(shape, "with_vertices"):
            return shape.with_vertices(v)
        return Shape(
            mesh=trimesh.Trimesh(v, faces, process=False),
            meta=dict(shape.meta),
            levelset_resolution=shape.levelset_resolution,
            levelset_padding=shape.levelset_padding,
            validate=False,
        )

    def measure(self, s: Shape, t: float | None = None) -> float:
        """The roundness of ``s`` (one evaluation), recorded as tried at time ``t`` when given."""
        r = measured_roundness(s, self.params.measure_on)
        self.evals += 1
        if t is not None:
            self.tried.append((t, s, r))
        return r

    def info(self, t: float, r: float) -> dict[str, float]:
        out = {self.col: r, "diffusion_time": t}
        if t in self.gains:
            out["detail_gain"] = self.gains[t]
        if self.capped_at:
            out["volume_surface_time_cap"] = self.capped_at[0]
        return out

    def least_smoothed_nearest(self) -> tuple[float, Shape, float]:
        """The least smoothed of the measured surfaces whose roundness is within the tolerance of
        the nearest. Why: roundness(t) is not monotone on flat clones. Measured on 400 synthetic attempts,
        12 of 102 with flatness < 0.65 were smoothed to the V/A cap (t 2.9-4.8, detail gain at its
        bound 3) for a target they still missed, often by more than the raw clone did, and left
        fully convex (0.998-1.000 against the parents' 0.977)."""
        target = self.target
        gap = min(abs(r - target) for _t, _s, r in self.tried)
        return min((x for x in self.tried if abs(x[2] - target) <= gap + self.params.tolerance), key=lambda x: x[0])

    def unreached_nearest(self, why: str) -> PolishResult:
        kept_t, kept_s, kept_r = self.least_smoothed_nearest()
        return PolishResult(
            kept_s,
            False,
            self.evals,
            self.info(kept_t, kept_r),
            f"{why}; kept diffusion time {kept_t:.4g}, {self.col} {kept_r:.4f}",
        )

    # -- pruning by V/A (see the LaplacianPolisher docstring) ----------------------------------------
    def va_misses(self, s: Shape) -> bool:
        return abs(float(s.volume / s.area) - self.target_va) > self.va_tolerance * self.target_va

    def hopeless(self, lo: float, hi: float) -> bool:
        """No sibling can meet the V/A tolerance at any time in [lo, hi]."""
        if not self.prune:
            return False
        meets = (self.grid[1:] >= lo) & (self.grid[:-1] <= hi)
        return not np.any(self.open_interval & meets)

    def abandon(self, t: float, s: Shape | None, r: float) -> PolishResult | None:
        s = self.make(t) if s is None else s
        if not self.va_misses(s):  # never hand back an unfinished surface that would pass
            return None
        return PolishResult(
            s,
            False,
            self.evals,
            {self.col: r, "diffusion_time": t},
            f"stopped after {self.evals} evaluations: no diffusion time that can give {self.col} {self.target:.4f} "
            f"gives a V/A within {self.va_tolerance:.2%} of {self.target_va:.5g}",
        )

    # -- the steps -------------------------------------------------------------------------------
    def start(self) -> PolishResult | None:
        """Pruning's first bound, the raw clone measured (or a sharper sibling instead), and the
        ends that settle the polish before any bracket: within the tolerance, below the raw clone, hopeless."""
        p, target = self.params, self.target
        self.lo_t = 0.0
        self.first_hi = min(p.initial_time, p.max_time)
        if self.prune and self.va_misses(self.shape):
            res = self.pruned_first_bound()
            if res is not None:
                return res
        self.start_s = self.make(0.0)  # the raw clone (with match_va: at the detail gain that meets the V/A target)
        self.lo_r = self.measure(self.start_s)
        margin = p.tolerance if p.sharpen_above is None else p.sharpen_above
        if self.lo_r > target + margin and self.alts is not None and p.sharper_siblings > 0:
            self.sharper_sibling(target + margin)
        lo_r, start = self.lo_r, self.start_s
        self.tried.append((0.0, start, lo_r))
        if abs(lo_r - target) <= p.tolerance:
            return PolishResult(start, True, 0, self.info(0.0, lo_r))
        if lo_r > target:
            return PolishResult(
                start,
                False,
                0,
                self.info(0.0, lo_r),
                f"target {self.col} {target:.4f} is below the raw clone's {lo_r:.4f} (gap {lo_r - target:+.4f}); "
                f"smoothing only rounds",
            )
        if self.hopeless(0.0, p.max_time):
            return self.abandon(p.max_time, None, lo_r)
        return None

    def pruned_first_bound(self) -> PolishResult | None:
        """The raw clone fails V/A, so only a final time inside the open intervals can pass: when
        they all end before the first bracket time, try their end first (one evaluation settles
        "too little smoothing there" and otherwise is the bracket's upper end)."""
        p = self.params
        if self.hopeless(0.0, p.max_time):
            return self.abandon(0.0, self.shape, float("nan"))
        end = float(self.grid[np.nonzero(self.open_interval)[0][-1] + 1])
        if end < self.first_hi:
            end_s = self.make(end)
            end_r = self.measure(end_s)
            if end_r < self.target - p.tolerance:
                res = self.abandon(end, end_s, end_r)
                if res is not None:
                    return res
            self.known[end] = (end_s, end_r)
            self.first_hi = end
        return None

    def sharper_sibling(self, above: float) -> None:
        """The raw clone is already rounder than the target: on snow and synthetic parents a
        quarter of the attempts, and in every one measured (40 each) some of the 64 siblings
        were not (43 % / 60 % of them); polish the first such one instead (ranked as the
        embryo ranks them, so the V/A and diameter targets stay as near as they can).
        Measured (500 synthetic clones / 200 snow clones): unreached targets 180 -> 110 /
        95 -> 66, roundness mean error 0.89 -> 0.35 % (band 0.57) / 0.13 -> 1.03 % (1.64),
        roundness KS p 0.002 -> 0.08 / 0.88 -> 0.34, acceptance about the same, +17 % time.
        When every sibling tried is rounder too, the sharpest is kept if nearer the target."""
        p, alts = self.params, self.alts
        primary = (self.shape, self.v0, self.gains.get(0.0))
        sharpest = None  # the sharpest sibling measured: (roundness, index, raw shape, made surface, gain)
        for k in self.polisher._sibling_order(alts, self.faces, self.targets)[: p.sharper_siblings]:
            if not hasattr(self.shape, "with_vertices"):
                return
            shape = primary[0].with_vertices(alts[k])
            self.set_raw(shape, np.asarray(alts[k], float))
            cand = self.make(0.0)
            r_k = self.measure(cand)
            if r_k <= above:
                self.start_s, self.lo_r = cand, r_k
                self.promote(k)
                self.first_hi = min(p.initial_time, p.max_time)
                if self.prune:
                    self.grid, self.open_interval = self.polisher._feasibility(shape, self.alts, self.targets)
                return
            if sharpest is None or r_k < sharpest[0]:
                sharpest = (r_k, k, shape, cand, self.gains.get(0.0))
        if sharpest is not None and sharpest[0] < self.lo_r:  # keep the sharpest sibling: nearer the target than the raw clone
            self.lo_r, k, shape, self.start_s, gain = sharpest
            self.set_raw(shape, np.asarray(alts[k], float))
            self.promote(k)
        else:  # keep the primary
            gain = primary[2]
            self.set_raw(primary[0], primary[1])
        if gain is not None:
            self.gains[0.0] = gain

    def promote(self, k: int) -> None:
        """Sibling ``k`` becomes the primary (row 0); smoothed versions of the previous one are dropped."""
        self.alts = self.alts[np.r_[k, np.delete(np.arange(len(self.alts)), k)]]
        self.known.clear()

    def bracket(self) -> PolishResult | None:
        """Bracket the target: from initial_time, growing 4x per step up to max_time (most targets
        bracket at the first step, which saves the max_time evaluation); sets lo/hi ends."""
        p, target = self.params, self.target
        lo_t, lo_r, hi_t = self.lo_t, self.lo_r, self.first_hi
        while True:
            if hi_t in self.known:
                hi_s, hi_r = self.known.pop(hi_t)
            else:
                hi_s = self.make(hi_t)
                if (
                    self.match_va
                    and p.cap_time_at_volume_surface
                    and self.too_smooth.get(hi_t, False)
                    and self.too_smooth.get(lo_t) is False
                ):  # (when even lo_t misses V/A, the check decides)
                    res = self.capped(lo_t, hi_t)
                    if isinstance(res, PolishResult):
                        return res
                    hi_t, hi_s, hi_r = res
                    break
                hi_r = self.measure(hi_s, hi_t)
            if hi_r >= target - p.tolerance or hi_t >= p.max_time or self.evals >= p.max_evaluations:
                break
            lo_t, lo_r = hi_t, hi_r
            if self.hopeless(hi_t, p.max_time):  # the final time lies beyond hi_t
                res = self.abandon(hi_t, hi_s, hi_r)
                if res is not None:
                    return res
            hi_t = min(4.0 * hi_t, p.max_time)
        self.lo_t, self.lo_r, self.hi = lo_t, lo_r, (hi_t, hi_s, hi_r)
        if hi_r < target - p.tolerance and hi_t >= p.max_time:
            return self.unreached_nearest(
                f"target {self.col} {target:.4f} is above {hi_r:.4f} reached at diffusion time {hi_t} (gap {target - hi_r:+.4f})"
            )
        return None

    def capped(self, lo_t: float, hi_t: float) -> PolishResult | tuple[float, Shape, float]:
        """Smoothing to ``hi_t`` leaves too little area for any admissible gain to restore the V/A
        target, and the V/A check would reject the clone: smooth only as far as V/A can still be
        met (bisection on the cheap gain solve, no level set); (time, surface, roundness) there."""
        hi_t, hi_s = self.polisher._largest_time_meeting_volume_surface(self.make, self.too_smooth, lo_t, hi_t)
        self.capped_at.append(hi_t)
        hi_r = self.measure(hi_s, hi_t)
        if hi_r < self.target - self.params.tolerance:
            return self.unreached_nearest(
                f"target {self.col} {self.target:.4f} is above {hi_r:.4f}, reached at diffusion time "
                f"{hi_t:.4g}, beyond which the V/A target {self.target_va:.5g} cannot be met "
                f"(gap {self.target - hi_r:+.4f})"
            )
        return hi_t, hi_s, hi_r

    def refine(self) -> PolishResult | tuple:
        """Illinois regula falsi on roundness(t) - target in the bracket, until the tolerance or
        the evaluation budget; the best (gap, time, surface, roundness)."""
        p, target = self.params, self.target
        hi_t, hi_s, hi_r = self.hi
        best = (abs(hi_r - target), hi_t, hi_s, hi_r)
        search = Illinois(self.lo_t, self.lo_r, hi_t, hi_r, level=target)
        while self.evals < p.max_evaluations and best[0] > p.tolerance:
            if self.hopeless(search.lo, search.hi):  # the final time lies in [lo, hi] (roundness is monotone in t)
                res = self.abandon(best[1], best[2], best[3])
                if res is not None:
                    return res
                self.prune = False  # a grid artefact: finish as without pruning
            t = search.next_x()
            s = self.make(t)
            r = self.measure(s, t)
            if abs(r - target) < best[0]:
                best = (abs(r - target), t, s, r)
            search.update(t, r)
        return best

    def finish_search(self, gap: float, t: float, s: Shape, r: float) -> PolishResult:
        """The nearest surface found (the least smoothed near one when the target was missed),
        re-selected among the siblings for V/A and diameter when that is on."""
        p, target, targets = self.params, self.target, self.targets
        if gap > p.tolerance:
            t, s, r = self.least_smoothed_nearest()
            gap = abs(r - target)
        # with match_va the V/A is met on the surface itself: no re-selection among siblings for it
        if (
            self.alts is not None
            and p.reselect
            and not self.match_va
            and ("volume_surface_ratio" in targets or "equivalent_diameter" in targets)
        ):
            skip_if = self.va_misses if self.va_tolerance is not None and "volume_surface_ratio" in targets else None
            s, r, t, self.evals = self.polisher._reselect(
                self.alts, self.faces, t, s, r, targets, target, self.evals, skip_if=skip_if
            )
            gap = abs(r - target)
        reached = bool(gap <= p.tolerance)
        msg = "" if reached else f"{self.col} {r:.4f} after {self.evals} evaluations, target {target:.4f} (gap {target - r:+.4f})"
        return PolishResult(s, reached, self.evals, self.info(t, r), msg)
