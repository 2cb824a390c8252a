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


def open3d_or_none():
    """The open3d module, or None where it cannot be imported (it needs libusb-1.0)."""
    try:
        import open3d  # noqa: F401
        return open3d
    except Exception:  # ImportError, or OSError for a missing libusb
        return None


def open3d_scene(vertices: np.ndarray, faces: np.ndarray):
    """An open3d RaycastingScene holding the mesh (needs open3d: a clear error without it)."""
    o3d = open3d_or_none()
    if o3d is None:
        raise ShapeError("this level-set path needs open3d (pip install open3d; apt-get install libusb-1.0-0)")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene


def scanline_occupancy(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float,
                       shape: tuple[int, int, int], scene=None) -> np.ndarray:
    """Inside mask of a closed mesh on the grid, by ray parity along each z line of the grid: every
    triangle's xy projection lists the lines through it, each crossing flips the parity of the
    nodes above it (compiled: ``_compiled.scanline_parity``).

    Why: open3d's ``compute_occupancy`` casts one ray per grid point, 91 125 rays for a 45³ grid
    (~10 ms); the 2 025 lines give the same parity (a closed surface is crossed an even number of
    times along a whole line, so the crossings below a point have the parity of those above) for
    ~0.3 ms (open3d's ``list_intersections`` on the lines took ~1.2 ms on both cores). A line that
    may have grazed an edge or a vertex (within 1e-7 spacings of one in projection, through a
    triangle seen edge-on, or an odd crossing count) falls back to ``compute_occupancy`` for its
    points (``scene``: an open3d RaycastingScene of the mesh, built here when needed). Tested equal
    to ``compute_occupancy`` in tests/test_shape.py.
    """
    from ._compiled import scanline_parity  # numba, imported on first use

    nx, ny, nz = (int(n) for n in shape)
    inside, suspect = scanline_parity(np.ascontiguousarray(vertices, dtype=float), np.ascontiguousarray(faces, dtype=np.int64),
                                      np.asarray(origin, float), float(spacing), nx, ny, nz)
    if suspect.any():
        import open3d as o3d

        scene = open3d_scene(vertices, faces) if scene is None else scene
        ii, jj = np.nonzero(suspect)
        k = np.arange(nz)
        pts = np.column_stack([np.repeat(origin[0] + spacing * ii, nz), np.repeat(origin[1] + spacing * jj, nz),
                               np.tile(origin[2] + spacing * k, len(ii))]).astype(np.float32)
        inside[ii, jj] = scene.compute_occupancy(o3d.core.Tensor(pts)).numpy().reshape(len(ii), nz).astype(bool)
    return inside


def banded_signed_distance(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float,
                           shape: tuple[int, int, int], band: float = 2.0) -> np.ndarray:
    """Signed distance (negative inside) of a closed mesh on the grid ``origin + spacing*(i,j,k)``:
    exact within ``band`` spacings of the surface, cheap and |grad phi| = 1 beyond.

    Why: open3d's exact signed distance on every grid point costs 80-180 ms per 45³ grid on one
    core, but only points near the zero level need the exact value (marching cubes and DEM
    contacts live there); the rest needs the right sign and a unit-gradient field. So:
    1. sign, exact: ray parity along the grid's z lines (:func:`scanline_occupancy`);
    2. band and its distances, exact: every triangle visits the grid points of its bounding box
       grown by ``band`` spacings (compiled, ``_compiled.narrow_band_sq_distances``; tested
       equal to open3d's ``compute_distance``), so the band is every grid point within ``band``
       spacings of the surface, sub-voxel spikes included; ``band`` >= 1 puts both ends of every
       grid edge that crosses the surface in it;
    3. beyond: |phi(nearest band point)| + distance to it (the band's exact Euclidean feature
       transform, compiled: ``_compiled.extend_beyond_band``), an upper bound of the true
       distance, exact along straight normals.
    Measured: exact wherever |phi| < one spacing (all marching cubes reads), at most one spacing
    too large further out (deep inside a sphere, diagonally off a cube's edges).
    Tested against the exact field in tests/test_shape.py.
    """
    if not band >= 1.0:
        raise ValueError(f"band must be >= 1 spacing (both ends of a grid edge crossing the surface lie within one), got {band}")
    inside = scanline_occupancy(vertices, faces, np.asarray(origin, float), spacing, shape)
    if not inside.any() or inside.all():
        import open3d as o3d

        scene = open3d_scene(vertices, faces)
        pts = grid_points(np.asarray(origin, float), spacing, shape).astype(np.float32)
        d = scene.compute_distance(o3d.core.Tensor(pts)).numpy().reshape(shape)
        return np.where(inside, -d, d)
    # exact distances on the band: every triangle visits the grid points of its box grown by the
    # band (compiled; ~2.4 ms per 45³ clone grid where open3d's compute_distance on the band
    # took ~12 ms, and no seeding or dilation is needed: a node next to a sign change lies within
    # one spacing of the surface, and sub-voxel spikes are reached by their own triangles)
    from ._compiled import extend_beyond_band, narrow_band_sq_distances  # numba, imported on first use

    radius = float(band) * spacing
    d2 = narrow_band_sq_distances(np.ascontiguousarray(vertices, dtype=float), np.ascontiguousarray(faces, dtype=np.int64),
                                  np.asarray(origin, float), float(spacing), int(shape[0]), int(shape[1]), int(shape[2]), radius)
    in_band = d2 <= radius * radius
    d = np.sqrt(d2[in_band])
    # a node on the surface (a grid line lying in a flat face) has no parity of its own: take the
    # per-point ray's answer, as the exact kernel's sign does. Any other node's crossing lies at
    # least its distance away along its line, so the float64 parity is exact down to ~1e-7
    # spacings (a 1e-3 threshold sent ~5 band nodes of almost every clone grid to open3d)
    on_surface = d < 1e-7 * spacing
    if on_surface.any():
        flat = np.flatnonzero(in_band.ravel())[on_surface]
        ijk = np.column_stack(np.unravel_index(flat, shape))
        pts = (np.asarray(origin, float) + spacing * ijk).astype(np.float32)
        import open3d as o3d

        np.put(inside, flat, open3d_scene(vertices, faces).compute_occupancy(o3d.core.Tensor(pts)).numpy().astype(bool))
    phi = np.where(inside, -1.0, 1.0)  # the sign everywhere, the distance in the band
    phi[in_band] *= d
    if not in_band.all():
        # beyond the band: the exact Euclidean feature transform of the band (compiled; scipy's
        # distance_transform_edt with indices gives the same distances in ~2.5x the time)
        phi = extend_beyond_band(phi, in_band, float(spacing))
    return phi


def mesh_to_levelset(mesh: trimesh.Trimesh, resolution: int = 45, padding: int = 2, spacing: float | None = None,
                     method: str = "exact") -> LevelSet:
    """Signed distance of a closed mesh on a grid (cubic ``resolution``³ fitted to the mesh, or
    the given ``spacing``).

    ``method="banded"``: :func:`banded_signed_distance`, exact within two spacings of
    the surface, 4x faster. ``method="exact"`` (default): open3d's RaycastingScene on every point (exact
    point-triangle distance, sign by ray parity). Without open3d both fall back to trimesh's
    proximity queries (exact, much slower).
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
    o3d = open3d_or_none()
    if o3d is not None and method == "banded":
        sd = banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape)
        return LevelSet(sd.astype(np.float32), origin, spacing)
    pts = grid_points(origin, spacing, shape)
    if o3d is not None:
        scene = open3d_scene(mesh.vertices, mesh.faces)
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
