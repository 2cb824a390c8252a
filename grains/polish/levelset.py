"""A polisher for clones of any topology: Gaussian smoothing of the clone's level set, with the
V/A kept by a detail gain.

Smoothing the signed distance with a Gaussian of width sigma (grid spacings) and taking its zero
level again rounds corners and fills dents of radius below ~sigma, on any surface (concave, with
handles): roundness rises with sigma. Every surface is scaled about its centroid to the raw
volume and stretched back to the raw extents (smoothing pulls the extremes in).

Smoothing also raises V/A (less area for the volume). With a V/A target the smoothed field phi is
split into a base (phi smoothed once more by ``detail_sigma``) and its fine detail phi - base, and
the detail is scaled by the gain g at which the finished surface has the target V/A: more detail,
more area, lower V/A (an unsharp mask; measured monotone on snow clones and a bumpy ellipsoid).
A coarser base would not do: smoothing a signed distance also offsets it by ~sigma² times the mean
curvature, which a gain on a coarse difference turns into a dilation. The roundness search (``roots.Illinois`` in sigma on [0, ``max_sigma``]) thus runs
on surfaces that already meet V/A, as the ``laplacian`` polisher does on its node meshes.

Smoothing cannot sharpen, and much smoothing costs V/A that no gain restores: a raw clone rounder
than its target, or sharper by more than ``sibling_window``, is replaced by the first of up to
``sharper_siblings`` of the embryo's other candidates (``siblings``, best V/A first) inside that
window, else by the one nearest the target.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from pydantic import Field

from shapeclone._lazy import module
from shapeclone.errors import ShapeError
from shapeclone.interfaces import Params, Polisher, PolishResult
from shapeclone.shape import Shape

from ..embryo.sdf_modes import closed_zero_level, largest_closed_part, volume_and_area
from .laplacian import measured_roundness
from .roots import Illinois

ndimage = module("scipy.ndimage")
measure = module("skimage.measure")
trimesh = module("trimesh")


def zero_level(phi: np.ndarray, origin: np.ndarray, spacing: float, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the zero level of ``phi`` (every part, closed at the grid's border)."""
    try:
        verts, faces = closed_zero_level(phi, spacing)
    except ShapeError:
        raise ShapeError(f"{what} leaves no inside") from None
    return verts + origin, faces


def fitted(vertices: np.ndarray, faces: np.ndarray, volume: float, extents: np.ndarray | None) -> np.ndarray:
    """Vertices scaled about their centroid to ``volume``, then stretched per axis to ``extents``
    (None: not stretched)."""
    v, _ = volume_and_area(vertices, faces)
    c = vertices.mean(axis=0)
    out = (vertices - c) * (volume / v) ** (1.0 / 3.0) + c
    if extents is not None:
        out = (out - c) * (extents / np.ptp(out, axis=0)) + c
    return out


def largest_part(vertices: np.ndarray, faces: np.ndarray, what: str) -> trimesh.Trimesh:
    return largest_closed_part(trimesh.Trimesh(vertices, faces, process=True), what)


def smoothed_surface(values: np.ndarray, origin: np.ndarray, spacing: float, sigma: float, volume: float) -> trimesh.Trimesh:
    """The zero level of ``values`` smoothed by a Gaussian of ``sigma`` grid spacings (its largest
    closed part), scaled about its centroid to ``volume``."""
    phi = ndimage.gaussian_filter(values, sigma, mode="nearest") if sigma > 0 else values
    what = f"smoothing by sigma = {sigma:g} spacings"
    mesh = largest_part(*zero_level(phi, origin, spacing, what), what)
    c = mesh.center_mass
    factor = (volume / abs(mesh.volume)) ** (1.0 / 3.0)
    return trimesh.Trimesh((mesh.vertices - c) * factor + c, mesh.faces, process=False)


class LevelSetSmoothingPolisher(Polisher):
    """Moves a clone's roundness up to its target by smoothing its level set, its V/A held by a
    detail gain (module docstring)."""

    class Params(Params):
        target_column: str = Field("roundness", description="the target the smoothing is searched for")
        tolerance: float = Field(0.005, gt=0.0, description="absolute roundness error accepted as reached")
        max_sigma: float = Field(3.0, gt=0.0, le=10.0, description="the widest Gaussian tried, in grid spacings")
        max_evaluations: int = Field(8, ge=1, le=50, description="roundness evaluations of the search (beyond the raw clone's)")
        sharper_siblings: int = Field(
            4,
            ge=0,
            le=64,
            description="embryo siblings tried when the raw clone is rounder than its target (smoothing only rounds)",
        )
        sibling_window: float = Field(
            0.03, ge=0.0, description="a start sharper than its target by more than this tries the siblings too"
        )
        match_volume_surface: bool = Field(True, description="scale the detail so that every surface has the target V/A")
        detail_sigma: float = Field(
            1.5, gt=0.0, le=5.0, description="the detail is the smoothed field less itself smoothed by this many spacings"
        )
        max_detail_gain: float = Field(4.0, gt=1.0, le=10.0, description="detail gains tried lie in [1/max, max]")
        volume_surface_tolerance: float = Field(
            0.002,
            gt=0.0,
            description="relative V/A error at which the gain search stops (and below which a raw clone is kept as it is)",
        )
        keep_lengths: bool = Field(True, description="stretch every surface back to the raw clone's extents")

    def polish(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> PolishResult:
        col, p = self.params.target_column, self.params
        if col not in targets:
            return PolishResult(_without_siblings(shape), True, 0, {}, f"no {col!r} target: not polished")
        target = float(targets[col])
        shape, r0, tried = self._sharpest_start(shape, target)
        va_target = (
            float(targets["volume_surface_ratio"]) if p.match_volume_surface and "volume_surface_ratio" in targets else None
        )
        ls, volume = shape.levelset, float(shape.volume)
        extents = np.ptp(np.asarray(shape.mesh.vertices), axis=0) if p.keep_lengths else None
        smoothed: dict[float, tuple[np.ndarray, np.ndarray | None]] = {}  # sigma -> (field, its base)

        def vertices(sigma: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
            if sigma not in smoothed:
                phi = ndimage.gaussian_filter(ls.values, sigma, mode="nearest") if sigma > 0 else ls.values
                smoothed.clear()  # one sigma at a time: its gains are solved before the next
                smoothed[sigma] = (
                    phi,
                    None if va_target is None else ndimage.gaussian_filter(phi, p.detail_sigma, mode="nearest"),
                )
            phi, base = smoothed[sigma]
            if gain != 1.0:
                phi = base + gain * (phi - base)
            verts, faces = zero_level(
                phi, ls.origin, ls.spacing, f"smoothing by sigma = {sigma:g} spacings at detail gain {gain:g}"
            )
            return fitted(verts, faces, volume, extents), faces

        def va_error(verts_faces) -> float:
            v, a = volume_and_area(*verts_faces)
            return v / a / va_target - 1.0

        def matched(sigma: float) -> tuple[np.ndarray, np.ndarray]:
            """The surface at sigma whose detail gain meets the V/A target (the nearest end where none does)."""
            vf = vertices(sigma, 1.0)
            if va_target is None:
                return vf
            e1 = va_error(vf)
            if abs(e1) <= p.volume_surface_tolerance:
                return vf
            # V/A falls as the gain grows: too high a V/A wants more detail
            far = p.max_detail_gain if e1 > 0 else 1.0 / p.max_detail_gain
            vf_far = vertices(sigma, far)
            e_far = va_error(vf_far)
            best = min((abs(e1), 1.0, vf), (abs(e_far), far, vf_far), key=lambda b: b[0])
            if np.sign(e_far) == np.sign(e1):
                return best[2]
            search = Illinois(np.log(far), e_far, 0.0, e1) if far < 1 else Illinois(0.0, e1, np.log(far), e_far)
            for _ in range(8):
                if best[0] <= p.volume_surface_tolerance:
                    break
                x = search.next_x()
                vf_x = vertices(sigma, float(np.exp(x)))
                e = va_error(vf_x)
                search.update(x, e)
                best = min(best, (abs(e), float(np.exp(x)), vf_x), key=lambda b: b[0])
            return best[2]

        def make(sigma: float) -> tuple[Shape, float]:
            mesh = largest_part(*matched(sigma), f"the surface smoothed by sigma = {sigma:g} spacings")
            s = type(shape)(  # the clone's class: its level-set rule (banded for sdf_modes clones)
                mesh=mesh,
                meta=dict(shape.meta),
                levelset_resolution=shape.levelset_resolution,
                levelset_padding=shape.levelset_padding,
                validate=False,
            )
            return s, measured_roundness(s)

        if r0 >= target - p.tolerance:
            reached = r0 <= target + p.tolerance
            if va_target is not None and abs(shape.volume / shape.area / va_target - 1.0) > p.volume_surface_tolerance:
                shape, r0 = make(0.0)  # no smoothing: the detail alone brought to the V/A target
                tried += 1
                reached = abs(r0 - target) <= p.tolerance
            why = "raw clone within tolerance" if reached else "raw clone rounder than its target (smoothing cannot sharpen)"
            return PolishResult(shape, reached, tried, {col: r0}, why, gap=abs(r0 - target))
        if va_target is not None:
            shape, r0 = make(0.0)
            tried += 1
            if abs(r0 - target) <= p.tolerance:
                return PolishResult(shape, True, tried, {col: r0}, "reached by the V/A match alone", gap=abs(r0 - target))
        result = self._search(shape, r0, target, make)
        result.iterations += tried - 1  # the siblings and the V/A match measured before the search
        return result

    def _sharpest_start(self, shape: Shape, target: float) -> tuple[Shape, float, int]:
        """(start, its roundness, roundness evaluations): the raw clone, or where its roundness is
        outside [target - ``sibling_window``, target + tolerance] (rounder: smoothing cannot
        sharpen; much sharper: heavy smoothing costs the V/A), the first sibling inside it, else
        the one measured nearest the target; returned without siblings."""
        p = self.params
        siblings = getattr(shape, "siblings", ())
        shape = _without_siblings(shape)
        lo, hi = target - p.sibling_window, target + p.tolerance
        r = measured_roundness(shape)
        best, tried = (abs(r - target), shape, r), 1
        for make in siblings[: p.sharper_siblings]:
            if lo <= best[2] <= hi:
                break
            s = make()
            r, tried = measured_roundness(s), tried + 1
            if lo <= r <= hi or abs(r - target) < best[0]:
                best = (abs(r - target), s, r)
        return best[1], best[2], tried

    def _search(self, shape: Shape, r0: float, target: float, make) -> PolishResult:
        """Illinois regula falsi in sigma between the start (sigma 0) and ``max_sigma``."""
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


def _without_siblings(shape: Shape) -> Shape:
    return shape.with_siblings(()) if getattr(shape, "siblings", ()) else shape
