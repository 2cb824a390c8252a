"""Signed-distance level sets on regular grids: the grid, mesh -> SDF, SDF -> mesh.

Convention (shared with Yade's LevelSet module): phi < 0 inside, phi > 0 outside, |grad phi| ~ 1,
grid point (i, j, k) sits at ``origin + spacing * (i, j, k)``; the spacing is isotropic.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

from ..errors import ShapeError


@dataclass(frozen=True)
class LevelSet:
    """A signed-distance field sampled on a regular, isotropic grid."""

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
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=float).reshape(3))
        object.__setattr__(self, "spacing", float(self.spacing))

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
        border = np.concatenate([v[0].ravel(), v[-1].ravel(), v[:, 0].ravel(), v[:, -1].ravel(), v[:, :, 0].ravel(), v[:, :, -1].ravel()])
        return float(np.mean(border < 0))

    def gradient_norm_near_surface(self, band: float = 1.5) -> np.ndarray:
        """|grad phi| at grid points within ``band`` spacings of the surface (should be ~1)."""
        g = np.gradient(self.values.astype(float), self.spacing)
        norm = np.sqrt(g[0] ** 2 + g[1] ** 2 + g[2] ** 2)
        inner = np.zeros_like(norm, dtype=bool)
        inner[1:-1, 1:-1, 1:-1] = True
        mask = (np.abs(self.values) < band * self.spacing) & inner
        return norm[mask]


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


def open3d_or_none():
    """The open3d module, or None where it cannot be imported (it needs libusb-1.0)."""
    try:
        import open3d  # noqa: F401
        return open3d
    except Exception:  # ImportError, or OSError for a missing libusb
        return None


def mesh_to_levelset(mesh: trimesh.Trimesh, resolution: int = 45, padding: int = 2, spacing: float | None = None) -> LevelSet:
    """Exact signed distance of a closed mesh on a grid.

    Uses open3d's RaycastingScene (exact point-triangle distance, sign by ray parity) when
    available, else trimesh's proximity queries (same values, much slower). For star-shaped clones
    a faster kernel lives with the cloning engine; this is the general reference path.
    """
    if spacing is None:
        origin, spacing, shape = fit_grid(mesh.bounds, resolution, padding)
    else:
        lo, hi = mesh.bounds
        n = np.ceil((hi - lo) / spacing).astype(int) + 1 + 2 * padding
        origin = 0.5 * (lo + hi) - spacing * (n - 1) / 2.0
        shape = tuple(int(x) for x in n)
    pts = grid_points(origin, spacing, shape)
    o3d = open3d_or_none()
    if o3d is not None:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
        sd = scene.compute_signed_distance(o3d.core.Tensor(pts.astype(np.float32)), nsamples=3).numpy()
    else:
        warnings.warn("open3d is not importable; falling back to trimesh's slow signed distance", RuntimeWarning, stacklevel=2)
        sd = -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside
    return LevelSet(sd.reshape(shape).astype(np.float32), origin, spacing)


def levelset_to_mesh(ls: LevelSet, level: float = 0.0) -> trimesh.Trimesh:
    """Marching cubes (scikit-image, Lewiner) of the zero level; outward-facing triangles."""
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


def occupancy_to_levelset(mask: np.ndarray, spacing: float = 1.0, origin=(0.0, 0.0, 0.0), padding: int = 2, smooth_sigma: float = 0.0) -> LevelSet:
    """Signed distance of a binary voxel mask (True inside) by Euclidean distance transforms.

    The zero level lies half way between inside and outside voxel centres. ``smooth_sigma`` (in
    voxels) applies a Gaussian to the field before re-distancing-free use; keep 0 for exact EDT.
    """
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
