"""Checks of a CT segmentation: measures that expose nonsense, their limits, and the refusal.

`measure_segmentation` returns a JSON-able record of a label volume (grain count, the largest
grain's share of the solid and its size against the median, the share of grains cut by the
resolution or the field of view, the radial trend of the solid's grey level left by a global
threshold); `refuse_past_limits` raises an InputError naming the first check past its limit,
the measured value, the limit and what to change. Plain functions; `XRCTSource` calls them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import module
from shapeclone.errors import InputError
from shapeclone.interfaces import Params

ndimage = module("scipy.ndimage")

#: radial shells (of equal area) over the disc inscribed in a slice across the scan axis
SHELLS = 8


class SegmentationLimits(Params):
    """Limits past which `XRCTSource` refuses a segmentation (``parents.checks.*``)."""

    refuse: bool = Field(True, description="refuse a segmentation past a limit (InputError); false: report and log only")
    max_largest_fraction: float = Field(
        0.5, gt=0, le=1, description="largest grain's share of all segmented solid voxels (one grain holding most of it)"
    )
    max_largest_to_median: float = Field(
        60.0, gt=1, description="largest grain's voxels over the median grain's (a grain far larger than the rest)"
    )
    resolved_diameter: float = Field(
        6.0, gt=0, description="grains whose equivalent diameter is under this many voxels count as cut by the resolution"
    )
    max_unresolved_fraction: float = Field(
        0.3, ge=0, le=1, description="share of the interior grains under resolved_diameter (or under min_voxels) allowed"
    )
    max_radial_trend: float = Field(
        0.15, gt=0, description="|grey-level change of the solid from the scan axis to the rim| over the solid-pore contrast"
    )
    scan_axis: int = Field(0, ge=0, le=2, description="array axis of the scan's rotation axis (0: the TIFF slice index)")


def radial_trend(grey: np.ndarray, mask: np.ndarray, axis: int = 0) -> dict[str, Any]:
    """The median grey level of the solid (``mask``) in equal-area shells about the scan axis, and
    its weighted least-squares change from axis (r = 0) to rim (r = 1, the inscribed disc) over the
    contrast (median of the solid − median of the pores inside the disc). Shells holding under a
    quarter of the densest shell's solid fraction are left out (a rim of air or container)."""
    g = np.moveaxis(np.asarray(grey), axis, 0)
    m = np.moveaxis(np.asarray(mask, bool), axis, 0)
    stride = max(1, int(np.ceil((g.size / 4e6) ** (1 / 3))))  # medians of at most ~4 M voxels
    g, m = g[::stride, ::stride, ::stride], m[::stride, ::stride, ::stride]
    n1, n2 = g.shape[1:]
    R = min(n1, n2) / 2.0
    y, z = np.meshgrid(np.arange(n1) - (n1 - 1) / 2.0, np.arange(n2) - (n2 - 1) / 2.0, indexing="ij")
    r = np.hypot(y, z) / R
    shell2 = np.where(r <= 1.0, np.minimum((r**2 * SHELLS).astype(int), SHELLS - 1), SHELLS)
    shell = np.broadcast_to(shell2, g.shape)
    inside = shell < SHELLS
    solid, pore = g[m & inside], g[~m & inside]
    if solid.size == 0 or pore.size == 0:
        return {"radial_trend": 0.0, "solid_grey_by_shell": [], "solid_fraction_by_shell": []}
    contrast = float(np.median(solid)) - float(np.median(pore))
    s_solid = shell[m & inside]
    count = np.bincount(s_solid, minlength=SHELLS)
    fraction = count / np.maximum(np.bincount(shell[inside], minlength=SHELLS), 1)
    medians = np.array([float(np.median(solid[s_solid == k])) if count[k] else np.nan for k in range(SHELLS)])
    used = fraction >= 0.25 * fraction.max()
    centre = np.sqrt((np.arange(SHELLS) + 0.5) / SHELLS)  # r at each shell's mid-area
    slope = np.polyfit(centre[used], medians[used], 1, w=np.sqrt(count[used]))[0] if used.sum() >= 3 else 0.0
    return {
        "radial_trend": float(slope / contrast) if contrast > 0 else 0.0,
        "solid_grey_by_shell": [round(float(v), 3) for v in medians],
        "solid_fraction_by_shell": [round(float(f), 4) for f in fraction],
    }


def label_sizes(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(label ids, voxel counts, touches a face) of the labels present in a label volume."""
    counts = np.bincount(labels.ravel())
    ids = np.flatnonzero(counts)
    ids = ids[ids > 0]
    objects = ndimage.find_objects(labels)
    border = np.array([any(s.start == 0 or s.stop == n for s, n in zip(objects[i - 1], labels.shape)) for i in ids], bool)
    return ids, counts[ids], border


def measure_segmentation(
    labels: np.ndarray, grey: np.ndarray, limits: SegmentationLimits, min_voxels: int, drop_border: bool
) -> dict[str, Any]:
    """The record of a segmentation (see the module docstring); voxel counts, no physical unit."""
    ids, vox, border = label_sizes(labels)
    rec: dict[str, Any] = {"grains": int(ids.size)}
    if ids.size == 0:
        return rec
    big = int(np.argmax(vox))
    d_eq = np.cbrt(6.0 * vox / np.pi)
    interior = ~border
    cut = interior & ((vox < min_voxels) | (d_eq < limits.resolved_diameter))
    rec.update(
        {
            "largest_label": int(ids[big]),
            "largest_voxels": int(vox[big]),
            "largest_fraction": float(vox[big] / vox.sum()),
            "median_voxels": float(np.median(vox[vox >= min_voxels])) if np.any(vox >= min_voxels) else 0.0,
            "border_fraction": float(border.mean()),
            "border_grains": "dropped" if drop_border else "kept",
            "unresolved_fraction": float(cut.sum() / interior.sum()) if interior.any() else 0.0,
            "equivalent_diameter_voxels": {
                "min": float(d_eq[interior].min()) if interior.any() else 0.0,
                "median": float(np.median(d_eq[interior])) if interior.any() else 0.0,
                "max": float(d_eq.max()),
            },
        }
    )
    rec["largest_to_median"] = float(vox[big] / rec["median_voxels"]) if rec["median_voxels"] else None
    rec.update(radial_trend(grey, labels > 0, limits.scan_axis))
    return rec


# (record key, limit field) of each check, in the order they are tested
CHECKS = (
    ("largest_fraction", "max_largest_fraction"),
    ("radial_trend", "max_radial_trend"),
    ("largest_to_median", "max_largest_to_median"),
    ("unresolved_fraction", "max_unresolved_fraction"),
)

FIXES = {
    "radial_trend": "the grey level drifts from the scan axis to the rim, so one global threshold misses grains there: "
    "set parents.threshold: local (parents.local_block_size a few grains across) or parents.background: gaussian",
    "largest_fraction": "the threshold or the watershed joined grains into one body: set parents.threshold to a grey value "
    "between the grains and a binder (or multiotsu for a scan of three phases), lower parents.h to split more, "
    "or use parents.threshold: local if the grey level drifts",
    "largest_to_median": "the watershed kept merged grains: lower parents.h (or parents.min_distance with peak_local_max "
    "markers), or check the threshold on the overlays",
    "unresolved_fraction": "many grains are only a few voxels across, too coarse for their shape: scan at a finer voxel "
    "size, or raise parents.min_voxels to drop them",
}


def summary_line(rec: dict[str, Any]) -> str:
    """The record in one line, for the log."""
    if not rec.get("grains"):
        return "no grains"
    ratio = rec["largest_to_median"]
    return (
        f"{rec['grains']} grains; the largest {rec['largest_fraction']:.1%} of the solid, {ratio:.3g} x the median grain"
        if ratio is not None
        else "no grain over min_voxels"
    ) + (
        f"; {rec['unresolved_fraction']:.0%} of the interior grains cut by the resolution; "
        f"{rec['border_fraction']:.0%} touch a face ({rec['border_grains']}); "
        f"radial trend of the solid's grey {rec['radial_trend']:+.1%} of the contrast"
    )


def failed_checks(rec: dict[str, Any], limits: SegmentationLimits, skip: tuple[str, ...] = ()) -> list[str]:
    """The names of the checks (but ``skip``) whose measured value is past its limit, in the order of CHECKS."""
    return [k for k, lim in CHECKS if k not in skip and rec.get(k) is not None and abs(rec[k]) > getattr(limits, lim)]


def refuse_past_limits(rec: dict[str, Any], limits: SegmentationLimits, path: Any) -> None:
    """Raise an InputError for the first failed check: its value, its limit, the fix, and the
    limit to raise if the segmentation is meant to be so."""
    failed = rec.get("failed_checks", [])
    if not failed or not limits.refuse:
        return
    key = failed[0]
    lim = dict(CHECKS)[key]
    also = "; also past their limits: " + ", ".join(f"{k} {rec[k]:.3g}" for k in failed[1:]) if len(failed) > 1 else ""
    raise InputError(
        f"{path}: segmentation check {key} = {rec[key]:.3g} is past its limit parents.checks.{lim} = {getattr(limits, lim):g} "
        f"({rec['grains']} grain{'s' if rec['grains'] != 1 else ''}, the largest {rec['largest_fraction']:.0%} of the solid); "
        f"{FIXES[key]}; "
        f"or raise parents.checks.{lim} (parents.checks.refuse: false only reports) if the scan is meant so{also}"
    )


def centroids_outside(shapes: list) -> list[str]:
    """Ids of the shapes whose centroid lies outside their solid (level set > 0 at the nearest grid
    point: C- or ring-shaped grains, whose centroid is not a point of the grain)."""
    out = []
    for s in shapes:
        ls = s.levelset
        ijk = np.round((np.asarray(s.centroid, float) - ls.origin) / ls.spacing).astype(int)
        ijk = np.clip(ijk, 0, np.array(ls.values.shape) - 1)
        if ls.values[tuple(ijk)] > 0:
            out.append(str(s.meta.get("id", "")))
    return out
