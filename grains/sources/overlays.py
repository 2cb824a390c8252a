"""Overlay slices of a segmentation: the grey scan with each grain's label tinted and outlined,
written as PNG so a user sees what was segmented (kept grains in colour with yellow outlines,
dropped ones — cut by a face, debris, invalid — outlined in red)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: kept grains' tints, cycled by label
PALETTE = np.array(
    [[0.90, 0.30, 0.25], [0.25, 0.60, 0.90], [0.30, 0.80, 0.35], [0.95, 0.65, 0.15], [0.70, 0.40, 0.90], [0.20, 0.80, 0.80]]
)
KEPT_EDGE, DROPPED_EDGE = np.array([1.0, 0.95, 0.1]), np.array([1.0, 0.1, 0.1])


def overlay_slices(grey: np.ndarray, labels: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """name -> (grey slice scaled to [0, 1] by the volume's 1st-99th percentiles, label slice): three
    slices across axis 0 (at 1/4, 1/2, 3/4) and the middle slice across each other axis."""
    step = max(2, int(np.ceil((grey.size / 4e6) ** (1 / 3))))  # percentiles of at most ~4 M voxels
    lo, hi = np.percentile(grey[::step, ::step, ::step], [1, 99])
    scale = float(hi - lo) or 1.0
    picks = [(0, grey.shape[0] // 4), (0, grey.shape[0] // 2), (0, 3 * grey.shape[0] // 4)]
    picks += [(1, grey.shape[1] // 2), (2, grey.shape[2] // 2)]
    out = {}
    for axis, i in picks:
        g = np.clip((np.take(grey, i, axis=axis).astype(np.float32) - lo) / scale, 0, 1)
        out[f"overlay_{'xyz'[axis]}{i:04d}"] = (g, np.take(labels, i, axis=axis).copy())
    return out


def overlay_rgb(grey: np.ndarray, labels: np.ndarray, kept: set[int], zoom: int = 3) -> np.ndarray:
    """An RGB image (values in [0, 1]) of one slice, each pixel ``zoom`` × ``zoom``."""
    from skimage.segmentation import find_boundaries

    g = np.repeat(np.repeat(grey, zoom, 0), zoom, 1)
    lab = np.repeat(np.repeat(labels, zoom, 0), zoom, 1)
    rgb = np.repeat(g[..., None], 3, axis=2)
    is_kept = np.isin(lab, list(kept)) if kept else np.zeros(lab.shape, bool)
    tint = PALETTE[lab % len(PALETTE)]
    rgb = np.where(is_kept[..., None], 0.6 * rgb + 0.4 * tint, rgb)
    edge = find_boundaries(lab, mode="inner") & (lab > 0)
    rgb[edge & is_kept] = KEPT_EDGE
    rgb[edge & ~is_kept] = DROPPED_EDGE
    return rgb


def write_overlays(slices: dict[str, tuple[np.ndarray, np.ndarray]], kept: list[int], folder: str | Path) -> list[Path]:
    """Each slice of :func:`overlay_slices` as ``folder/NAME.png``; returns the paths."""
    from matplotlib.image import imsave

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, (g, lab) in slices.items():
        path = folder / f"{name}.png"
        imsave(path, overlay_rgb(g, lab, set(kept)))
        paths.append(path)
    return paths
