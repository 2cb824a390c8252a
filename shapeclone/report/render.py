"""Offscreen rendering of shapes for the gallery: matplotlib mplot3d, no display.

Every shape is drawn in its principal frame (a along x, c along z), from the same view and at the
same scale, so sizes and forms compare directly between the two rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from ..shape import Shape
from .figures import COLORS

GALLERY_TILE_INCHES = 2.2
VIEW_ELEVATION_DEG = 20.0
VIEW_AZIMUTH_DEG = -60.0


def principal_frame_triangles(shapes: Sequence[Shape]) -> list[np.ndarray]:
    """(F, 3, 3) triangle arrays of each shape's mesh moved into its principal frame."""
    return [np.asarray(s.in_principal_frame().mesh.triangles) for s in shapes]


def gallery_figure(
    shapes_a: Sequence[Shape], shapes_b: Sequence[Shape], labels: tuple[str, str] = ("parents", "clones"), max_per_row: int = 5
) -> Figure:
    """Two rows (a above b) of shaded renderings with one shared view and one shared scale."""
    rows = [list(shapes_a)[:max_per_row], list(shapes_b)[:max_per_row]]
    rows = [r for r in rows if r]
    row_labels = [lab for lab, r in zip(labels, (shapes_a, shapes_b)) if list(r)[:max_per_row]]
    tris = [principal_frame_triangles(r) for r in rows]
    half = max(float(np.abs(t).max()) for row in tris for t in row)  # one scale for every tile
    ncol = max(len(r) for r in rows)
    fig = Figure(figsize=(GALLERY_TILE_INCHES * ncol, GALLERY_TILE_INCHES * len(rows) + 0.3))
    light = LightSource(azdeg=315, altdeg=45)
    for ri, (row, label) in enumerate(zip(tris, row_labels)):
        color = COLORS[0] if label == labels[0] else COLORS[1]
        for ci in range(ncol):
            ax = fig.add_subplot(len(rows), ncol, ri * ncol + ci + 1, projection="3d")
            ax.set_axis_off()
            if ci >= len(row):
                continue
            ax.add_collection3d(
                Poly3DCollection(row[ci], shade=True, lightsource=light, facecolors=color, edgecolors=color, linewidths=0.2)
            )
            ax.set_xlim(-half, half)
            ax.set_ylim(-half, half)
            ax.set_zlim(-half, half)
            ax.set_box_aspect((1, 1, 1), zoom=1.35)  # mplot3d pads the cube; fill the tile
            ax.view_init(elev=VIEW_ELEVATION_DEG, azim=VIEW_AZIMUTH_DEG)
            ax.set_title(f"{label} {ci + 1}", fontsize=8)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95, wspace=0, hspace=0.05)
    return fig
