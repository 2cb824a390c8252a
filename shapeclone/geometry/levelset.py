"""Signed-distance level sets on regular grids: the grid, mesh -> SDF, SDF -> mesh.

Convention (shared with Yade's LevelSet module): phi < 0 inside, phi > 0 outside, |grad phi| ~ 1,
grid point (i, j, k) sits at ``origin + spacing * (i, j, k)``; the spacing is isotropic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ShapeError

if TYPE_CHECKING:
    import trimesh


@dataclass(frozen=True)
class LevelSet:
    """A signed-distance field sampled on a regular, isotropic grid; immutable (read-only arrays)."""

    values: np.ndarray  # (nx, ny, nz) float32, negative inside
    origin: np.ndarray  # (3,) position of grid point (0, 0, 0)
    spacing: float

    def __post_init__(self) -> None:
        values = np.ascontiguousarray(self.values, dtype=np.float32)
        if values.ndim != 3 or min(values.shape) < 2:
            raise ShapeError(f"level set values must be a 3-D grid with >= 2 points per axis, got shape {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ShapeError("level set values contain NaN or infinity")
        if not (np.isfinite(self.spacing) and self.spacing > 0):
            raise ShapeError(f"level set spacing must be > 0, got {self.spacing}")
        object.__setattr__(self, "values", _read_only(values))
        object.__setattr__(self, "origin", _read_only(np.asarray(self.origin, dtype=float).reshape(3)))
        object.__setattr__(self, "spacing", float(self.spacing))

    def __setstate__(self, state: dict) -> None:
        # unpickled arrays are writeable again
        self.__dict__.update(state, values=_read_only(state["values"]), origin=_read_only(state["origin"]))

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)  # type: ignore[return-value]

    @property
    def extent(self) -> np.ndarray:
        return self.origin + self.spacing * (np.array(self.values.shape) - 1)

    def grid_points(self) -> np.ndarray:
        """(nx*ny*nz, 3) coordinates of every grid point, C order."""
        return grid_points(self.origin, self.spacing, self.values.shape)

    def inside_fraction_at_border(self) -> float:
        """Fraction of border grid points that are inside (should be 0 for a closed shape)."""
        v = self.values
        border = np.concatenate(
            [v[0].ravel(), v[-1].ravel(), v[:, 0].ravel(), v[:, -1].ravel(), v[:, :, 0].ravel(), v[:, :, -1].ravel()]
        )
        return float(np.mean(border < 0))

    def gradient_norm_near_surface(self, band: float = 1.5) -> np.ndarray:
        """|grad phi| at grid points within ``band`` spacings of the surface (should be ~1)."""
        g = np.gradient(self.values.astype(float), self.spacing)
        norm = np.sqrt(g[0] ** 2 + g[1] ** 2 + g[2] ** 2)
        inner = np.zeros_like(norm, dtype=bool)
        inner[1:-1, 1:-1, 1:-1] = True
        mask = (np.abs(self.values) < band * self.spacing) & inner
        return norm[mask]


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array`` (the caller's array itself is left writeable)."""
    view = array.view()
    view.flags.writeable = False
    return view


def grid_points(origin: np.ndarray, spacing: float, shape: tuple[int, ...]) -> np.ndarray:
    axes = [origin[d] + spacing * np.arange(shape[d]) for d in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


def fit_grid(bounds: np.ndarray, resolution: int = 45, padding: int = 2) -> tuple[np.ndarray, float, tuple[int, int, int]]:
    """A cubic grid of ``resolution`` points per axis holding ``bounds`` with ``padding`` cells.

    The longest extent of the box spans ``resolution - 1 - 2*padding`` cells; the box is centred.
    """
    if resolution - 1 - 2 * padding < 2:
        raise ShapeError(f"resolution {resolution} leaves no interior with padding {padding}: need resolution >= 2*padding + 3")
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    span = float(np.max(hi - lo))
    if span <= 0:
        raise ShapeError("cannot fit a grid to a shape of zero extent")
    spacing = span / (resolution - 1 - 2 * padding)
    centre = 0.5 * (lo + hi)
    origin = centre - spacing * (resolution - 1) / 2.0
    return origin, spacing, (resolution, resolution, resolution)


def scanline_occupancy(
    vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float, shape: tuple[int, int, int]
) -> np.ndarray:
    """Inside mask of a closed mesh on the grid, by ray parity along each z line of the grid: every
    triangle's xy projection lists the lines through it, each crossing flips the parity of the
    nodes above it (compiled: ``_compiled.scanline_parity``).

    Why: one ray per grid point costs 91 125 rays for a 45³ grid; the 2 025 lines give the same
    parity (a closed surface is crossed an even number of times along a whole line, so the
    crossings below a point have the parity of those above). A line that may have grazed an edge
    or a vertex (within 1e-7 spacings of one in projection, through a triangle seen edge-on, or an
    odd crossing count) takes the parity along x or y instead, and where those graze too, each
    point's generalized winding number (``distance.grid_occupancy``). Tested against trimesh's
    ``contains`` in tests/test_shape.py.
    """
    from .distance import grid_occupancy  # numba, imported on first use

    return grid_occupancy(vertices, faces, origin, spacing, shape)


def banded_signed_distance(
    vertices: np.ndarray,
    faces: np.ndarray,
    origin: np.ndarray,
    spacing: float,
    shape: tuple[int, int, int],
    band: float = 2.0,
    exact: bool = False,
) -> np.ndarray:
    """Signed distance (negative inside, float64) of a closed mesh on the grid ``origin + spacing*(i,j,k)``:
    exact within ``band`` spacings of the surface; beyond, exact with ``exact``, else cheap with |grad phi| = 1.

    Why: only points near the zero level need the exact value (marching cubes and DEM contacts
    live there); the rest needs the right sign and a unit-gradient field. So:
    1. sign, exact: ray parity along the grid's lines (:func:`scanline_occupancy`); a node on the
       surface takes its winding number's answer;
    2. band and its distances, exact: every triangle visits the grid points of its bounding box
       grown by ``band`` spacings (compiled, ``_compiled.narrow_band_sq_distances``), so the band
       is every grid point within ``band`` spacings of the surface, sub-voxel spikes included;
       ``band`` >= 1 puts both ends of every grid edge that crosses the surface in it;
    3. beyond: |phi(nearest band point)| + distance to it (the band's exact Euclidean feature
       transform, compiled: ``_compiled.extend_beyond_band``), an upper bound of the true
       distance, exact along straight normals, at most one spacing too large (deep inside a
       sphere, diagonally off a cube's edges); with ``exact``, that bound starts a nearest-triangle
       query in a bounding-volume hierarchy (``distance.exact_beyond_band``).
    Tested against trimesh's exact ``proximity.signed_distance`` in tests/test_distance.py.
    """
    if not band >= 1.0:
        raise ValueError(f"band must be >= 1 spacing (both ends of a grid edge crossing the surface lie within one), got {band}")
    from .distance import signed_distance  # numba, imported on first use

    return signed_distance(vertices, faces, origin, spacing, shape, band=band, exact=exact)


def mesh_to_levelset(
    mesh: trimesh.Trimesh, resolution: int = 45, padding: int = 2, spacing: float | None = None, method: str = "exact"
) -> LevelSet:
    """Signed distance of a closed mesh on a grid (cubic ``resolution``³ fitted to the mesh, or
    the given ``spacing``), by :func:`banded_signed_distance`.

    ``method="exact"`` (default): exact on every grid point. ``method="banded"``: exact within
    two spacings of the surface, an upper bound beyond (several times faster).
    """
    if method not in ("banded", "exact"):
        raise ValueError(f"method must be 'banded' or 'exact', got {method!r}")
    if spacing is None:
        origin, spacing, shape = fit_grid(mesh.bounds, resolution, padding)
    else:
        lo, hi = mesh.bounds
        n = np.ceil((hi - lo) / spacing).astype(int) + 1 + 2 * padding
        origin = 0.5 * (lo + hi) - spacing * (n - 1) / 2.0
        shape = tuple(int(x) for x in n)
    sd = banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape, exact=method == "exact")
    return LevelSet(sd.astype(np.float32), origin, spacing)


def levelset_to_mesh(ls: LevelSet, level: float = 0.0) -> trimesh.Trimesh:
    """Marching cubes (scikit-image, Lewiner) of the zero level; outward-facing triangles."""
    import trimesh
    from skimage.measure import marching_cubes

    v = ls.values
    if v.min() >= level or v.max() <= level:
        raise ShapeError("level set has no zero crossing: the shape is empty or fills the grid")
    if ls.inside_fraction_at_border() > 0:
        # Close the surface at the grid's border so the mesh stays watertight.
        v = np.pad(v, 1, mode="constant", constant_values=max(float(v.max()), ls.spacing))
        origin = ls.origin - ls.spacing
    else:
        origin = ls.origin
    # Grid values at (or within 1e-3 spacing of) the level make marching cubes emit zero-area triangles whose
    # removal would open holes: nudge them off the level, keep degenerate triangles and let
    # trimesh merge the duplicate vertices.
    eps = 1e-3 * ls.spacing
    v = np.where(np.abs(v - level) < eps, level + eps, v)
    verts, faces, _normals, _ = marching_cubes(v, level=level, spacing=(ls.spacing,) * 3, allow_degenerate=True)
    mesh = trimesh.Trimesh(verts + origin, faces[:, ::-1], process=True)
    if not mesh.is_watertight:
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.remove_unreferenced_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def occupancy_to_levelset(
    mask: np.ndarray, spacing: float = 1.0, origin=(0.0, 0.0, 0.0), padding: int = 2, smooth_sigma: float = 0.0
) -> LevelSet:
    """Signed distance of a binary voxel mask (True inside) by Euclidean distance transforms.

    The zero level lies half way between inside and outside voxel centres. ``smooth_sigma`` (in
    voxels) applies a Gaussian to the field before re-distancing-free use; keep 0 for exact EDT.
    """
    from scipy import ndimage

    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise ShapeError("occupancy mask is empty")
    m = np.pad(mask, padding, mode="constant", constant_values=False)
    outside = ndimage.distance_transform_edt(~m)
    inside = ndimage.distance_transform_edt(m)
    phi = np.where(m, -(inside - 0.5), outside - 0.5).astype(np.float32)
    if smooth_sigma > 0:
        phi = ndimage.gaussian_filter(phi, smooth_sigma)
    origin = np.asarray(origin, float) - padding * spacing
    return LevelSet(phi * spacing, origin, spacing)
