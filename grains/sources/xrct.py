"""`XRCTSource`: parent grains segmented from a grey-level X-ray CT volume."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import InputError
from shapeclone.interfaces import Source
from shapeclone.population import Population

from .segmentation import (
    GrainMeshingParams,
    binarize,
    correct_background,
    equivalent_diameter,
    mesh_labels,
    neck_ratios,
    watershed_split,
)
from .segmentation_checks import (
    SegmentationLimits,
    centroids_outside,
    failed_checks,
    label_sizes,
    measure_segmentation,
    refuse_past_limits,
    summary_line,
)

ndimage = module("scipy.ndimage")

TIFF_SUFFIXES = (".tif", ".tiff")


def bundled_scan() -> Path:
    """The real 100³ snow micro-CT scan shipped as data of the grain package (grains/data/snow/README.md: source, licence)."""
    return Path(__file__).resolve().parent.parent / "data" / "snow" / "snow.tif"


def read_volume(path: str | Path) -> np.ndarray:
    """A 3-D grey-level volume from a 3-D TIFF (or multi-page stack) or a folder of 2-D TIFF
    slices (sorted by file name). Raises InputError naming the file when it is not 3-D."""
    import tifffile

    path = Path(path)
    if not path.exists():
        raise InputError(
            f"{path}: no such file or folder; pass path= a 3-D TIFF, a folder of 2-D TIFF slices, or leave it empty for the bundled scan"
        )
    if path.is_dir():
        slices = sorted(p for p in path.iterdir() if p.suffix.lower() in TIFF_SUFFIXES)
        if not slices:
            raise InputError(f"{path}: folder holds no .tif/.tiff slices")
        try:
            volume = tifffile.imread([str(p) for p in slices])
        except Exception as exc:  # tifffile raises ValueError/TiffFileError for mismatched pages
            raise InputError(
                f"{path}: cannot stack its {len(slices)} TIFF slices ({exc}); they must all be 2-D of one size"
            ) from exc
    else:
        if path.suffix.lower() not in TIFF_SUFFIXES:
            raise InputError(f"{path}: not a TIFF file (suffix {path.suffix!r}); pass a .tif/.tiff volume or a folder of slices")
        try:
            volume = tifffile.imread(str(path))
        except Exception as exc:
            raise InputError(f"{path}: cannot read TIFF ({exc})") from exc
    volume = np.squeeze(np.asarray(volume))
    if volume.ndim != 3:
        raise InputError(f"{path}: expected a 3-D volume, got an array of shape {volume.shape}")
    if min(volume.shape) < 3:
        raise InputError(f"{path}: volume of shape {volume.shape} is too thin to hold whole grains")
    _require_finite(volume, path)
    return volume


def _require_finite(volume: np.ndarray, path: Path) -> None:
    """A float scan with NaN or infinite voxels is refused, naming how many and the first."""
    if volume.dtype.kind not in "fc":
        return
    bad = ~np.isfinite(volume)
    if not bad.any():
        return
    first = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), volume.shape))
    kinds = {"NaN": int(np.isnan(volume).sum()), "+inf": int(np.isposinf(volume).sum()), "-inf": int(np.isneginf(volume).sum())}
    counts = ", ".join(f"{n} {k}" for k, n in kinds.items() if n)
    raise InputError(
        f"{path}: {int(bad.sum())} of {volume.size} voxels are not finite ({counts}), the first at index {first}; "
        "replace them with a grey value before segmenting, e.g. numpy.nan_to_num(volume, nan=PORE, posinf=GRAIN, neginf=PORE)"
    )


log = logging.getLogger(__name__)


class XRCTSource(Source):
    """Parents segmented from an X-ray CT volume (bright grains in dark pores).

    Algorithm: optional background correction (``background``) -> Gaussian smoothing
    (``smoothing_sigma`` voxels) -> threshold (Otsu's by default; three-class Otsu's upper one, a
    local threshold or a number) -> fill enclosed voids -> Euclidean distance transform -> one marker per h-maximum of the
    (lightly smoothed) distance map, i.e. per inscribed-sphere centre that rises ``h`` voxels
    above its saddle (or per local maximum ``min_distance`` apart with
    ``markers="peak_local_max"``) -> marker-controlled watershed of the negated distance
    (scikit-image). Grains touching a face of
    the volume are cut by the field of view and are excluded (counted in the report), as are
    labels under ``min_voxels``. Each grain becomes a Shape with a watertight marching-cubes mesh
    of its lightly smoothed indicator and an exact signed-distance level set at the scan's
    resolution (spacing = ``voxel_size``). Lengths are in ``length_unit``.
    Defaults are tuned on the bundled snow scan: 90 whole grains, 8-24 voxels across, and no
    watershed cut thicker than 0.9 of the smaller grain's inscribed radius (see report['necks']).
    The segmentation then checks itself (segmentation_checks, limits in ``checks``): past a limit
    it refuses with an InputError naming the check, the value, the limit and the fix; the record is
    report['segmentation'], and `write_outputs` puts it and overlay slices in a run's folder.
    """

    class Params(GrainMeshingParams):
        path: str | None = Field(None, description="3-D TIFF, TIFF stack or folder of 2-D slices; empty: the bundled snow.tif")
        smoothing_sigma: float = Field(
            1.0, ge=0, le=10, description="Gaussian smoothing of the grey levels before thresholding [voxels]"
        )
        threshold: float | Literal["otsu", "multiotsu", "local"] = Field(
            "otsu",
            description="'otsu'; 'multiotsu' (the upper of three classes: grains in a binder); 'local' (a Gaussian-weighted "
            "local mean over local_block_size voxels, for a grey level that drifts); or a grey value between pores and grains",
        )
        local_block_size: int = Field(
            15, ge=3, le=501, description="threshold 'local': width of the neighbourhood, about 1-2 grains across [voxels]"
        )
        background: Literal["none", "gaussian"] = Field(
            "none", description="'gaussian': divide the grey levels by a blur of background_sigma (flattens a drift) first"
        )
        background_sigma: float = Field(
            20.0, gt=0, le=500, description="background 'gaussian': width of the blur, several grains across [voxels]"
        )
        bright_grains: bool = Field(True, description="grains are brighter than pores (False for inverted scans)")
        fill_holes: bool = Field(True, description="fill voids enclosed in the solid before the watershed")
        markers: Literal["h_maxima", "peak_local_max"] = Field(
            "h_maxima", description="watershed seeds: h-maxima of the distance map, or local maxima min_distance apart"
        )
        h: float = Field(
            0.9,
            gt=0,
            le=50,
            description="h_maxima markers: split a grain only where its inscribed radius dips by more than h [voxels]",
        )
        min_distance: int = Field(
            6, ge=1, le=100, description="peak_local_max markers: smallest distance between two grain centres [voxels]"
        )
        distance_sigma: float = Field(
            0.5, ge=0, le=10, description="Gaussian smoothing of the distance map before picking markers [voxels]"
        )
        compactness: float = Field(0.0, ge=0, description="compact watershed parameter (scikit-image); 0 = classic watershed")
        checks: SegmentationLimits = Field(
            default_factory=SegmentationLimits, description="limits of the segmentation's self-checks (refused past them)"
        )

    @classmethod
    def _conformance_inputs(cls, workdir: Path) -> dict:
        """The conformance kit's input: a 32³ grey TIFF of two bright balls in a dark pore space (two
        grains: the larger holds 62 % of the solid, so that check's limit is raised)."""
        import tifffile

        from .labelled import two_balls

        path = Path(workdir) / "two_balls.tif"
        tifffile.imwrite(path, np.where(two_balls(32) > 0, 200, 40).astype(np.uint8))
        return {"params": {"path": str(path), "checks": {"max_largest_fraction": 0.7}}}

    _last: dict | None = None  # the last load()'s record and overlay slices, for write_outputs

    def _segment(self, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """(grey volume as thresholded, solid mask, labels, threshold, solid fraction) of the scan at ``path``."""
        p = self.params
        volume = read_volume(path)
        lo, hi = float(volume.min()), float(volume.max())
        if not hi > lo:
            raise InputError(f"{path}: volume is constant (all voxels {lo:g}); nothing to segment")
        grey = correct_background(volume, p.background, p.background_sigma)
        mask, t = binarize(grey, p.smoothing_sigma, p.threshold, p.fill_holes, p.bright_grains, p.local_block_size)
        solid = float(mask.mean())
        if solid == 0.0 or solid == 1.0:
            side = "below" if solid == 0.0 else "above"
            raise InputError(
                f"{path}: every voxel is {side} the threshold {t:g} (grey range {lo:g}..{hi:g}); pass threshold= a value inside that range"
            )
        log.info("segmenting %s (%s voxels): threshold %g, watershed", path.name, "x".join(map(str, volume.shape)), t)
        labels = watershed_split(mask, p.markers, p.h, p.min_distance, p.distance_sigma, p.compactness)
        return grey, mask, labels, t, solid

    def _check(self, path: Path, grey: np.ndarray, labels: np.ndarray) -> dict:
        """The segmentation's record (logged, kept for write_outputs); refuses past the limits, before any meshing."""
        from .overlays import overlay_slices

        p = self.params
        rec = measure_segmentation(labels, grey, p.checks, p.min_voxels, p.drop_border)
        rec["radial_trend_checked"] = p.threshold != "local"
        rec["failed_checks"] = failed_checks(rec, p.checks, skip=() if rec["radial_trend_checked"] else ("radial_trend",))
        ids, vox, border = label_sizes(labels)
        whole = [int(i) for i in ids[(vox >= p.min_voxels) & ~(border & p.drop_border)]]
        self._last = {"record": rec, "slices": overlay_slices(grey, labels), "kept": whole}
        log.info("segmentation: %s", summary_line(rec))
        if rec["failed_checks"] and not p.checks.refuse:
            log.warning("segmentation past its limits (parents.checks.refuse is false): %s", ", ".join(rec["failed_checks"]))
        refuse_past_limits(rec, p.checks, path)
        return rec

    def load(self) -> Population:
        p = self.params
        path = Path(p.path) if p.path else bundled_scan()
        self._last = None
        t0 = time.perf_counter()
        grey, mask, labels, t, solid = self._segment(path)
        record = self._check(path, grey, labels)
        t_seg = time.perf_counter()
        log.info("segmented in %.1f s; meshing the grains", t_seg - t0)
        shapes, report = mesh_labels(labels, p, path)
        t_end = time.perf_counter()
        log.info("%d whole grains meshed in %.1f s", len(shapes), t_end - t_seg)
        if not shapes:
            raise InputError(
                f"{path}: no whole grains found ({report['labels_found']} labels: {report['dropped_border']} touch the border, "
                f"{report['dropped_small']} under min_voxels={p.min_voxels}, {report['dropped_invalid']} invalid); "
                "check threshold, bright_grains, h (or min_distance) and min_voxels"
            )
        self._last["kept"] = [int(s.meta["label"]) for s in shapes]
        record["centroid_outside"] = outside = centroids_outside(shapes)
        if outside:
            log.info(
                "%d parent(s) have their centroid outside their solid (C- or ring-shaped): %s", len(outside), ", ".join(outside)
            )
        voxels = np.array([s.meta["voxels"] for s in shapes], float)
        ratios = np.array(list(neck_ratios(labels, ndimage.distance_transform_edt(mask)).values()))
        report.update(
            {
                "file": str(path),
                "volume_shape": list(labels.shape),
                "threshold": t,
                "solid_fraction": solid,
                "mean_equivalent_diameter_voxels": float(equivalent_diameter(voxels).mean()),
                # over-segmentation check: cuts nearly as thick as the grain they split
                "necks": {
                    "pairs": int(ratios.size),
                    "ratio_over_0.8": int(np.sum(ratios > 0.8)),
                    "ratio_over_0.9": int(np.sum(ratios > 0.9)),
                },
                "segmentation": record,
                "seconds_segmentation": t_seg - t0,
                "seconds_meshing": t_end - t_seg,
            }
        )
        return Population(shapes=shapes, name=path.stem, length_unit=p.length_unit, report=report)

    def write_outputs(self, folder: str | Path) -> dict[str, str]:
        """The last load()'s segmentation record and overlay slices in ``folder``/segmentation/
        (segmentation.json, overlay_*.png); nothing before a load."""
        if self._last is None:
            return {}
        from .overlays import write_overlays

        out = Path(folder) / "segmentation"
        out.mkdir(parents=True, exist_ok=True)
        (out / "segmentation.json").write_text(json.dumps(self._last["record"], indent=2))
        pngs = write_overlays(self._last["slices"], self._last["kept"], out)
        log.info("segmentation record and %d overlay slices in %s", len(pngs), out)
        return {"segmentation": str(out / "segmentation.json"), "segmentation_overlays": str(out)}
