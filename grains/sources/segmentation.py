"""Grains from volumes: CT segmentation (threshold + watershed) and labels -> Shapes.

Plain functions on arrays; the Source plugins in this package call them.

Axis convention: a volume array ``v[i, j, k]`` has its voxel centre at
``origin + voxel_size * (i, j, k)`` (the first array axis is x). For a TIFF stack read by
tifffile the first axis is the slice index, so "x" here is the stacking direction.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import InputError, ShapeError
from shapeclone.geometry.levelset import mesh_to_levelset
from shapeclone.interfaces import Params
from shapeclone.shape import Shape, check_mesh

trimesh = module("trimesh")
ndimage = module("scipy.ndimage")


# -- binarisation and watershed ---------------------------------------------------------------


def smooth_volume(volume: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing (in voxels) as float32; sigma 0 returns a float copy."""
    v = np.asarray(volume, dtype=np.float32)
    return ndimage.gaussian_filter(v, sigma) if sigma > 0 else v.copy()


def threshold_value(volume: np.ndarray, threshold: str | float = "otsu") -> float:
    """The grey value separating pores from grains: Otsu's, the upper of three-class Otsu's
    ('multiotsu': grains brighter than a binder brighter than pores; scikit-image) or a given number."""
    if isinstance(threshold, str):
        if threshold == "otsu":
            from skimage.filters import threshold_otsu

            return float(threshold_otsu(volume))
        if threshold == "multiotsu":
            from skimage.filters import threshold_multiotsu

            return float(threshold_multiotsu(volume, classes=3)[-1])
        raise InputError(f"threshold must be 'otsu', 'multiotsu', 'local' or a number, got {threshold!r}")
    return float(threshold)


def local_threshold(volume: np.ndarray, block_size: int, floor: float) -> np.ndarray:
    """Per-voxel threshold: the Gaussian-weighted local mean over ``block_size`` voxels
    (skimage.filters.threshold_local), never below ``floor`` (so a uniform region of air or pore
    is not split by its noise)."""
    from skimage.filters import threshold_local

    return np.maximum(threshold_local(volume, block_size | 1, method="gaussian"), floor).astype(np.float32)


def correct_background(volume: np.ndarray, method: str = "none", sigma: float = 20.0) -> np.ndarray:
    """The volume with a smooth multiplicative background divided out: ``method="gaussian"``
    divides by a Gaussian blur of ``sigma`` voxels (much wider than a grain) and rescales to the
    volume's mean, so a grey level drifting across the scan (beam hardening, flux) is flattened;
    ``"none"`` returns the volume unchanged."""
    if method == "none":
        return volume
    if method != "gaussian":
        raise InputError(f"background must be 'none' or 'gaussian', got {method!r}")
    v = np.asarray(volume, dtype=np.float32)
    blur = ndimage.gaussian_filter(v, sigma, mode="nearest")
    return (v / np.maximum(blur, 1e-6 * float(blur.max())) * float(v.mean())).astype(np.float32)


def binarize(
    volume: np.ndarray,
    smoothing_sigma: float = 1.0,
    threshold: str | float = "otsu",
    fill_holes: bool = True,
    bright_grains: bool = True,
    block_size: int = 31,
) -> tuple[np.ndarray, float]:
    """Solid mask of a grey-level volume and the threshold used (for ``threshold="local"`` the
    median of the per-voxel thresholds of :func:`local_threshold`, ``block_size`` voxels, floored
    at Otsu's threshold halfway to the pores' mean).

    Smoothing first removes voxel noise that would otherwise speckle the mask; ``fill_holes``
    closes internal voids (pores sealed inside a grain) that would break the distance transform.
    """
    smoothed = smooth_volume(volume, smoothing_sigma)
    if threshold == "local":
        t_global = threshold_value(smoothed, "otsu")
        dark = smoothed < t_global if bright_grains else smoothed > t_global
        floor = 0.5 * (t_global + float(smoothed[dark].mean())) if dark.any() else t_global
        t_map = local_threshold(smoothed if bright_grains else -smoothed, block_size, floor if bright_grains else -floor)
        mask = smoothed > t_map if bright_grains else -smoothed > t_map
        t = float(np.median(t_map)) * (1 if bright_grains else -1)
    else:
        t = threshold_value(smoothed, threshold)
        mask = smoothed > t if bright_grains else smoothed < t
    if fill_holes:
        mask = ndimage.binary_fill_holes(mask)
    return mask, t


def watershed_markers(
    distance: np.ndarray,
    mask: np.ndarray,
    method: str = "h_maxima",
    h: float = 0.9,
    min_distance: int = 6,
    distance_sigma: float = 0.5,
) -> np.ndarray:
    """Seeds of the watershed, one labelled blob per grain, from the distance map of the solid.

    ``method="h_maxima"`` keeps the extended maxima of the (``distance_sigma``-smoothed) distance
    map: the maxima that rise more than ``h`` voxels above the saddle joining them to another
    maximum (h-dome reconstruction, skimage.morphology.reconstruction); a grain is split only
    where its inscribed-sphere radius dips by more than ``h`` between two centres, which
    suppresses the spurious peaks of elongated or rough grains. ``method="peak_local_max"`` keeps local maxima at least ``min_distance`` voxels
    apart (skimage.feature.peak_local_max) instead.
    """
    peaks_of = ndimage.gaussian_filter(distance, distance_sigma) if distance_sigma > 0 else distance
    if method == "h_maxima":
        from skimage.morphology import local_maxima, reconstruction

        # Extended maxima: the regional maxima of the h-dome reconstruction (the distance map
        # lowered by h, dilated back under itself). Unlike skimage's h_maxima, which keeps only the
        # top points, two equal peaks joined by a shallow saddle form ONE plateau here -> one seed.
        peaks_of = peaks_of.astype(np.float64)
        domes = reconstruction(peaks_of - h, peaks_of, method="dilation")
        plateaus = local_maxima(domes, connectivity=3, allow_borders=True) & mask
        markers, _ = ndimage.label(plateaus, structure=np.ones((3, 3, 3), bool))
        return markers.astype(np.int32)
    if method == "peak_local_max":
        from skimage.feature import peak_local_max

        coords = peak_local_max(peaks_of, min_distance=min_distance, labels=mask.astype(np.int32), exclude_border=False)
        markers = np.zeros(mask.shape, np.int32)
        markers[tuple(coords.T)] = np.arange(1, len(coords) + 1, dtype=np.int32)
        return markers
    raise InputError(f"marker method must be 'h_maxima' or 'peak_local_max', got {method!r}")


def watershed_split(
    mask: np.ndarray,
    markers: str = "h_maxima",
    h: float = 0.9,
    min_distance: int = 6,
    distance_sigma: float = 0.5,
    compactness: float = 0.0,
) -> np.ndarray:
    """Split touching grains: marker-controlled watershed (scikit-image) of the negated Euclidean
    distance transform of the solid mask, seeded by :func:`watershed_markers`.

    Returns int32 labels (0 = background, 1..n grains).
    """
    from skimage.segmentation import watershed

    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return np.zeros(mask.shape, np.int32)
    distance = ndimage.distance_transform_edt(mask).astype(np.float32)
    seeds = watershed_markers(distance, mask, markers, h, min_distance, distance_sigma)
    labels = watershed(-distance, seeds, mask=mask, compactness=compactness)
    return labels.astype(np.int32)


def neck_ratios(labels: np.ndarray, distance: np.ndarray) -> dict[tuple[int, int], float]:
    """For every pair of face-adjacent labels: the thickest point of their shared boundary (the
    distance map there) over the smaller of the two grains' inscribed radii (their distance-map
    maxima). Real contacts between grains are thin necks (ratio well below 1); a ratio near 1
    means the watershed cut through one grain (over-segmentation)."""
    n = int(labels.max())
    if n == 0:
        return {}
    radius = np.asarray(ndimage.maximum(distance, labels, index=np.arange(1, n + 1)), float)
    keys, values = [], []
    for axis in range(labels.ndim):
        a = np.moveaxis(labels, axis, 0)
        d = np.moveaxis(distance, axis, 0)
        la, lb = a[:-1].ravel(), a[1:].ravel()
        sel = (la > 0) & (lb > 0) & (la != lb)
        lo, hi = np.minimum(la[sel], lb[sel]).astype(np.int64), np.maximum(la[sel], lb[sel]).astype(np.int64)
        keys.append(lo * (n + 1) + hi)
        values.append(np.minimum(d[:-1].ravel()[sel], d[1:].ravel()[sel]))
    if not keys or not sum(len(k) for k in keys):
        return {}
    key = np.concatenate(keys)
    val = np.concatenate(values)
    uniq, inv = np.unique(key, return_inverse=True)
    neck = np.zeros(len(uniq))
    np.maximum.at(neck, inv, val)
    a, b = uniq // (n + 1), uniq % (n + 1)
    ratio = neck / np.minimum(radius[a - 1], radius[b - 1])
    return {(int(i), int(j)): float(r) for i, j, r in zip(a, b, ratio)}


def segment(
    volume: np.ndarray,
    smoothing_sigma: float = 1.0,
    threshold: str | float = "otsu",
    fill_holes: bool = True,
    markers: str = "h_maxima",
    h: float = 0.9,
    min_distance: int = 6,
    distance_sigma: float = 0.5,
    compactness: float = 0.0,
    bright_grains: bool = True,
) -> np.ndarray:
    """Label the grains of a grey-level CT volume: smooth, threshold (Otsu by default), fill
    holes, then distance-transform watershed (see :func:`binarize`, :func:`watershed_split`)."""
    mask, _ = binarize(volume, smoothing_sigma, threshold, fill_holes, bright_grains)
    return watershed_split(mask, markers, h, min_distance, distance_sigma, compactness)


# -- labels -> shapes ---------------------------------------------------------------------------


def touches_border(bbox: tuple[slice, ...], shape: Sequence[int]) -> bool:
    """True when a bounding box (from ndimage.find_objects) reaches any face of the volume."""
    return any(s.start == 0 or s.stop == n for s, n in zip(bbox, shape))


def mask_to_mesh(
    mask: np.ndarray, voxel_size: float = 1.0, origin=(0.0, 0.0, 0.0), surface_sigma: float = 0.7, pad: int = 3
) -> trimesh.Trimesh:
    """Watertight surface of one grain's binary mask (voxel centres at ``origin + voxel_size*idx``).

    The mask is padded (so the surface closes), its 0/1 indicator Gaussian-smoothed by
    ``surface_sigma`` voxels (removes the staircase of the voxels; 0 meshes the raw voxels) and the
    0.5 level extracted by scikit-image's marching cubes (Lewiner), in physical units.
    """
    from skimage.measure import marching_cubes

    m = np.pad(np.asarray(mask, dtype=np.float32), pad)
    field = ndimage.gaussian_filter(m, surface_sigma) if surface_sigma > 0 else m
    if field.max() <= 0.5:
        raise ShapeError(f"grain too thin for surface smoothing sigma {surface_sigma}: nothing above the 0.5 level")
    # Smoothing can seal the mouth of a narrow pocket, leaving an air bubble below the 0.5 level
    # inside the solid: raise such sealed grid points so the mesh is one closed outer surface.
    sealed = ndimage.binary_fill_holes(field > 0.5) & (field <= 0.5)
    if sealed.any():
        field = np.where(sealed, 1.0, field).astype(np.float32)
    verts, faces, _n, _v = marching_cubes(field, level=0.5, spacing=(voxel_size,) * 3, allow_degenerate=False)
    verts = verts + np.asarray(origin, float) - pad * voxel_size
    mesh = trimesh.Trimesh(verts, faces, process=True)
    if mesh.volume < 0:  # orient outwards whatever winding marching cubes chose
        mesh.invert()
    return mesh


def largest_component(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The largest 26-connected component of a mask and the number of components it had."""
    comp, n = ndimage.label(mask, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return mask, n
    sizes = np.bincount(comp.ravel())[1:]
    return comp == (int(np.argmax(sizes)) + 1), n


def labels_to_shapes(
    labels: np.ndarray,
    voxel_size: float = 1.0,
    origin=(0.0, 0.0, 0.0),
    drop_border: bool = True,
    min_voxels: int = 100,
    surface_sigma: float = 0.7,
    levelset_padding: int = 2,
    id_prefix: str = "grain",
    source: str = "",
) -> tuple[list[Shape], dict[str, Any]]:
    """One :class:`Shape` per label of an integer label volume (0 = background).

    Grains whose bounding box reaches a face of the volume are cut by the field of view: with
    ``drop_border`` they are excluded and counted. Labels with fewer than ``min_voxels`` voxels are
    dropped and counted. A kept grain is its label's largest 26-connected part with any sealed
    cavity filled (recorded in meta). Each kept grain gets a watertight mesh (:func:`mask_to_mesh`) and a level
    set at native resolution (spacing = voxel_size) that is the exact signed distance of that same
    mesh. Grains whose mesh fails validation are dropped with the reason.

    Returns ``(shapes, report)``; report keys: labels_found, kept, dropped_border, dropped_small,
    dropped_invalid (counts) and border_labels, small_labels, invalid (label -> reason).
    """
    labels = np.asarray(labels)
    if labels.ndim != 3:
        raise InputError(f"label volume must be 3-D, got shape {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        raise InputError(f"label volume must have an integer dtype, got {labels.dtype}")
    if labels.min() < 0:
        raise InputError(f"label volume has negative labels (min {labels.min()}); use 0 for background and 1..n for grains")
    origin = np.asarray(origin, float).reshape(3)
    objects = ndimage.find_objects(labels)
    present = [lab for lab, sl in enumerate(objects, start=1) if sl is not None]
    counts = np.bincount(labels.ravel())
    shapes: list[Shape] = []
    border_labels: list[int] = []
    small_labels: list[int] = []
    invalid: dict[int, str] = {}
    for lab in present:
        bbox = objects[lab - 1]
        if drop_border and touches_border(bbox, labels.shape):
            border_labels.append(lab)
            continue
        n_vox = int(counts[lab])
        if n_vox < min_voxels:
            small_labels.append(lab)
            continue
        grain = labels[bbox] == lab
        grain, n_parts = largest_component(grain)
        # A grain is a solid: a cavity sealed inside its label (e.g. a pocket the watershed gave
        # to a neighbour) would add an inner surface to the mesh. Pad so the crop's edge is open.
        filled = ndimage.binary_fill_holes(np.pad(grain, 1))[1:-1, 1:-1, 1:-1]
        cavity_voxels = int(filled.sum() - grain.sum())
        grain = filled
        corner = origin + voxel_size * np.array([s.start for s in bbox], float)
        try:
            mesh = mask_to_mesh(grain, voxel_size, corner, surface_sigma)
            check_mesh(mesh)
            levelset = mesh_to_levelset(mesh, spacing=voxel_size, padding=levelset_padding)
        except ShapeError as exc:
            invalid[lab] = str(exc)
            continue
        meta = {
            "id": f"{id_prefix}-{lab:04d}",
            "label": lab,
            "source": source,
            "voxels": n_vox,
            "bbox": [[int(s.start), int(s.stop)] for s in bbox],
            "voxel_size": float(voxel_size),
        }
        if n_parts > 1:
            meta["disconnected_parts_dropped"] = n_parts - 1
        if cavity_voxels:
            meta["cavity_voxels_filled"] = cavity_voxels
        shapes.append(Shape(mesh=mesh, levelset=levelset, meta=meta, validate=False))
    report = {
        "labels_found": len(present),
        "kept": len(shapes),
        "dropped_border": len(border_labels),
        "dropped_small": len(small_labels),
        "dropped_invalid": len(invalid),
        "border_labels": border_labels,
        "small_labels": small_labels,
        "invalid": invalid,
    }
    return shapes, report


def equivalent_diameter(voxels: np.ndarray | float) -> np.ndarray:
    """Diameter of the sphere with the same volume (same unit as the cube root of ``voxels``)."""
    return np.cbrt(6.0 * np.asarray(voxels, float) / np.pi)


class GrainMeshingParams(Params):
    """Parameters shared by the sources that turn a label volume into grains (labels_to_shapes)."""

    voxel_size: float = Field(1.0, gt=0, description="edge of one voxel in length_unit")
    length_unit: str = Field(
        "voxel", min_length=1, description="physical unit of lengths (e.g. mm); 'voxel' when voxel_size is 1"
    )
    min_voxels: int = Field(100, ge=1, description="labels with fewer voxels are dropped as debris")
    drop_border: bool = Field(True, description="exclude grains touching a face of the volume (cut by the field of view)")
    surface_sigma: float = Field(
        0.7, ge=0, le=3, description="Gaussian smoothing of each grain's indicator before marching cubes [voxels]"
    )
    id_prefix: str = Field("", description="prefix of shape ids ('<prefix>-0042'); empty: the file's stem")


def mesh_labels(labels: np.ndarray, p: GrainMeshingParams, path: Path) -> tuple[list, dict]:
    """:func:`labels_to_shapes` with a source's meshing parameters; ids prefixed by ``id_prefix`` or the file's stem."""
    return labels_to_shapes(
        labels,
        p.voxel_size,
        (0.0, 0.0, 0.0),
        p.drop_border,
        p.min_voxels,
        p.surface_sigma,
        id_prefix=p.id_prefix or path.stem,
        source=str(path),
    )
