"""Multi-sphere clumps from a level set: medial-axis candidates and overlap-aware max coverage.

A clump is a set of overlapping spheres standing in for one grain in the DEM. Each candidate
sphere is centred on a point of the grain's medial axis or deep interior (skeleton of the inside
mask, local maxima of the inner distance field and a regular subsample of the deep interior) with the radius of the largest inscribed sphere there, so no
sphere pokes out of the grain by more than the grid's discretisation. The spheres are chosen to
maximise the grain volume covered by their *union* (overlaps count once):

1. greedy max coverage: repeatedly add the candidate that covers most still-uncovered inside
   grid points (a (1 - 1/e)-approximation of the optimum for this submodular objective), stopping
   when the next sphere adds less than ``min_gain_fraction`` of the volume;
2. swap refinement: for each chosen sphere, drop it and put back the candidate that covers most of
   what the others leave uncovered; repeat sweeps until no swap improves the union.

Measures of fidelity: ``coverage`` (fraction of the grain volume inside the union), ``excess``
(union volume outside the grain, as a fraction of the grain volume) and the surface error: the
distance from the grain's surface (marching-cubes vertices) to the union's surface, as a fraction
of the grain's volume-equivalent diameter (mean and max).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shapeclone._lazy import attribute, module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import ShapeError
from shapeclone.geometry.levelset import LevelSet, grid_points, levelset_to_mesh

ndimage, sparse = module("scipy.ndimage"), module("scipy.sparse")
cKDTree = attribute("scipy.spatial", "cKDTree")


@dataclass
class ClumpFit:
    """Sphere centres (k, 3) and radii (k,) in the level set's coordinates, plus fit measures."""

    centers: np.ndarray
    radii: np.ndarray
    coverage: float
    excess: float
    surface_error_mean: float
    surface_error_max: float
    union_volume: float
    grain_volume: float
    measures: dict = field(default_factory=dict)
    surface_rms: float = float("nan")
    union_surface_rms: float = float("nan")

    @property
    def n_spheres(self) -> int:
        return int(len(self.radii))


def medial_candidates(
    values: np.ndarray, origin: np.ndarray, spacing: float, min_radius_fraction: float = 0.1, max_candidates: int = 3000
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate sphere centres (skeleton ∪ local maxima of the inner distance ∪ deep interior) and their
    inscribed radii, largest first."""
    from skimage.morphology import skeletonize

    inside = values < 0
    if not inside.any():
        raise ShapeError("level set has no inside grid point (no value < 0): cannot build a clump")
    depth = np.where(inside, -values, 0.0).astype(float)
    skeleton = skeletonize(inside) > 0
    local_max = (depth == ndimage.maximum_filter(depth, size=3)) & inside
    deep = inside & (depth >= min_radius_fraction * depth.max())
    # The voxel skeleton of a smooth convex grain is often only a handful of points, so the
    # candidates also include a regular subsample of the deep interior (inscribed balls there are
    # what the medial axis would give after discretisation); the objective discards redundant ones.
    stride = max(1, int(np.ceil((deep.sum() / max_candidates) ** (1.0 / 3.0))))
    sub = np.zeros_like(deep)
    sub[::stride, ::stride, ::stride] = True
    cand = (skeleton | local_max | sub) & deep
    idx = np.argwhere(cand).astype(float)
    radii = depth[cand]
    # Local maxima sit up to half a cell off the true medial point, which costs a shell of
    # ~0.9 cells of uncovered volume (and spurious extra spheres): move each to the maximum of the
    # cubic-spline interpolated depth within its cell.
    lm = local_max[cand]
    if lm.any():
        idx[lm], radii[lm] = refine_maxima(depth, idx[lm], radii[lm])
    order = np.argsort(-radii, kind="stable")
    idx, radii = idx[order], radii[order]
    centers = np.asarray(origin, float) + spacing * idx
    return centers, radii


def refine_maxima(depth: np.ndarray, idx: np.ndarray, radii: np.ndarray, max_points: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Sub-cell maxima of the depth field: the cubic-spline interpolated depth is evaluated on a
    1/8-cell lattice within +-0.75 cell of each grid-point maximum ``idx`` (float grid indices) and
    the deepest point kept; returns refined indices and depths (only the ``max_points`` deepest
    maxima are refined: they are the ones the coverage objective picks)."""
    coeffs = ndimage.spline_filter(depth, order=3)
    ticks = np.arange(-0.75, 0.75 + 1e-9, 0.125)
    offsets = np.stack(np.meshgrid(ticks, ticks, ticks, indexing="ij"), -1).reshape(-1, 3)
    out_idx, out_r = idx.copy(), radii.copy()
    for k in np.argsort(-radii)[:max_points]:
        pts = idx[k] + offsets
        vals = ndimage.map_coordinates(coeffs, pts.T, order=3, prefilter=False, mode="nearest")
        best = int(np.argmax(vals))
        if vals[best] > radii[k]:
            out_idx[k], out_r[k] = pts[best], float(vals[best])
    return out_idx, out_r


def coverage_matrix(centers: np.ndarray, radii: np.ndarray, points: np.ndarray) -> sparse.csr_matrix:
    """Boolean sparse matrix (candidates x points): point j lies in candidate sphere i."""
    tree = cKDTree(points)
    rows, cols = [], []
    for i, hits in enumerate(tree.query_ball_point(centers, radii)):
        rows.append(np.full(len(hits), i, np.int64))
        cols.append(np.asarray(hits, np.int64))
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    return sparse.csr_matrix((np.ones(len(r), np.float64), (r, c)), shape=(len(centers), len(points)))


def max_coverage(
    A: sparse.csr_matrix, n_spheres: int, min_gain_fraction: float = 0.0, refine_sweeps: int = 3, target_coverage: float = 1.0
) -> list[int]:
    """Indices of up to ``n_spheres`` rows of A whose union covers most columns (greedy, then
    swap refinement). Stops adding when a row gains less than ``min_gain_fraction`` of all columns
    or once the union covers ``target_coverage`` of them."""
    n_points = A.shape[1]
    counts = np.zeros(n_points)
    chosen: list[int] = []
    for _ in range(n_spheres):
        if chosen and np.count_nonzero(counts) >= target_coverage * n_points:
            break
        gain = A @ (counts == 0).astype(float)
        if chosen:
            gain[chosen] = -1
        best = int(np.argmax(gain))
        if gain[best] <= 0 or (chosen and gain[best] < min_gain_fraction * n_points):
            break
        chosen.append(best)
        counts += A[best].toarray().ravel()
    for _ in range(refine_sweeps):
        improved = False
        for slot in range(len(chosen)):
            row = A[chosen[slot]].toarray().ravel()
            others = counts - row
            uncovered = (others == 0).astype(float)
            gain = A @ uncovered
            current = float(row @ uncovered)
            gain[[c for c in chosen if c != chosen[slot]]] = -1
            best = int(np.argmax(gain))
            if gain[best] > current + 0.5:  # at least one more grid point covered
                chosen[slot] = best
                counts = others + A[best].toarray().ravel()
                improved = True
        if not improved:
            break
    return chosen


def union_signed_distance(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Signed distance of points to the union of spheres (negative inside), exact for a union."""
    d = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=2) - radii[None, :]
    return d.min(axis=1)


def clump_from_levelset(
    ls: LevelSet,
    n_spheres: int = 10,
    min_gain_fraction: float = 0.002,
    min_radius_fraction: float = 0.1,
    refine_sweeps: int = 3,
    target_coverage: float = 1.0,
) -> ClumpFit:
    """Fit a clump of at most ``n_spheres`` inscribed spheres to a level set (see module doc);
    fewer when the union already covers ``target_coverage`` of the grain's volume."""
    if n_spheres < 1:
        raise ShapeError(f"n_spheres must be >= 1, got {n_spheres}")
    values = np.asarray(ls.values, float)
    centers_c, radii_c = medial_candidates(values, ls.origin, ls.spacing, min_radius_fraction)
    pts_all = grid_points(ls.origin, ls.spacing, values.shape)
    inside = values.ravel() < 0
    pts_in = pts_all[inside]
    A = coverage_matrix(centers_c, radii_c, pts_in)
    chosen = max_coverage(A, n_spheres, min_gain_fraction, refine_sweeps, target_coverage)
    centers, radii = centers_c[chosen], radii_c[chosen]
    return measure_clump(ls, centers, radii)


def sphere_directions(n: int) -> np.ndarray:
    """``n`` near-uniform unit vectors (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    t = np.pi * (1.0 + 5**0.5) * k
    s = np.sqrt(1.0 - z**2)
    return np.column_stack([s * np.cos(t), s * np.sin(t), z])


def union_surface_rms(ls: LevelSet, centers: np.ndarray, radii: np.ndarray, per_sphere: int = 200) -> float:
    """Area-weighted RMS of the grain's signed distance (trilinear) over the union's surface: points
    on each sphere that lie inside no other sphere."""
    centers, radii = np.asarray(centers, float).reshape(-1, 3), np.asarray(radii, float).ravel()
    dirs = sphere_directions(per_sphere)
    pts = (centers[:, None, :] + radii[:, None, None] * dirs[None]).reshape(-1, 3)
    weight = np.repeat(radii**2, per_sphere)
    own = np.repeat(np.arange(len(radii)), per_sphere)
    gap = np.linalg.norm(pts[:, None, :] - centers[None], axis=2) - radii[None]
    gap[np.arange(len(pts)), own] = np.inf
    keep = gap.min(axis=1) >= -1e-12 * radii.max()
    idx = ((pts[keep] - np.asarray(ls.origin, float)) / ls.spacing).T
    phi = ndimage.map_coordinates(np.asarray(ls.values, float), idx, order=1, mode="nearest")
    return float(np.sqrt(np.sum(weight[keep] * phi**2) / np.sum(weight[keep])))


def measure_clump(ls: LevelSet, centers: np.ndarray, radii: np.ndarray) -> ClumpFit:
    """Coverage, excess and surface error of a union of spheres against a level set."""
    values = np.asarray(ls.values, float)
    pts_all = grid_points(ls.origin, ls.spacing, values.shape)
    inside = values.ravel() < 0
    cell = ls.spacing**3
    # Only points near some sphere matter for the union: query each sphere's ball.
    tree = cKDTree(pts_all)
    in_union = np.zeros(len(pts_all), bool)
    for hits in tree.query_ball_point(centers, radii):
        in_union[np.asarray(hits, np.int64)] = True
    grain_volume = float(inside.sum() * cell)
    coverage = float((in_union & inside).sum() / max(inside.sum(), 1))
    excess = float((in_union & ~inside).sum() / max(inside.sum(), 1))
    surface = np.asarray(levelset_to_mesh(ls).vertices)
    sd = np.abs(union_signed_distance(surface, centers, radii))
    d_eq = (6.0 * grain_volume / np.pi) ** (1.0 / 3.0)
    return ClumpFit(
        surface_rms=float(np.sqrt(np.mean(sd**2)) / (0.5 * d_eq)),
        union_surface_rms=union_surface_rms(ls, centers, radii) / (0.5 * d_eq),
        centers=np.asarray(centers, float).reshape(-1, 3),
        radii=np.asarray(radii, float).ravel(),
        coverage=coverage,
        excess=excess,
        surface_error_mean=float(sd.mean() / d_eq),
        surface_error_max=float(sd.max() / d_eq),
        union_volume=float(in_union.sum() * cell),
        grain_volume=grain_volume,
        measures={"equivalent_diameter": float(d_eq), "n_candidates_surface_points": int(len(surface))},
    )


def fit_clump(
    ls: LevelSet,
    max_spheres: int = 50,
    target_coverage: float = 0.95,
    target_rms: float = 0.05,
    overshoot_cells: tuple[float, ...] = (0.0, 0.25, 0.5),
    outside_weight: float = 2.0,
    min_radius_fraction: float = 0.1,
) -> ClumpFit:
    """Fit a clump to a level set without inflation: greedy minimum symmetric difference.

    Candidates are the medial / deep-interior centres of :func:`medial_candidates`, each with its
    inscribed radius plus ``overshoot_cells`` grid cells (a sphere may poke out by up to that much,
    so the union can reach the surface between its touching points). Each step adds the sphere
    whose new inside grid points minus new outside grid points is largest; it stops once the union
    covers ``target_coverage`` of the grain and the RMS distance of the grain's surface to the
    union's (in equivalent radii) is at most ``target_rms``, when no sphere adds net volume, or at
    ``max_spheres``."""
    if max_spheres < 1:
        raise ShapeError(f"max_spheres must be >= 1, got {max_spheres}")
    values = np.asarray(ls.values, float)
    h = float(ls.spacing)
    centres_c, depth_c = medial_candidates(values, ls.origin, h, min_radius_fraction)
    centres_c = np.tile(centres_c, (len(overshoot_cells), 1))
    radii_c = np.concatenate([depth_c + d * h for d in overshoot_cells])
    flat = values.ravel()
    pts = grid_points(ls.origin, h, values.shape)
    band = (flat >= 0) & (flat <= (max(overshoot_cells) + 1.0) * h)
    A_in = coverage_matrix(centres_c, radii_c, pts[flat < 0])
    A_out = coverage_matrix(centres_c, radii_c, pts[band])
    n_in = A_in.shape[1]
    r_eq = (3.0 * n_in * h**3 / (4.0 * np.pi)) ** (1.0 / 3.0)
    surface = np.asarray(levelset_to_mesh(ls).vertices)
    covered_in, covered_out = np.zeros(n_in, bool), np.zeros(A_out.shape[1], bool)
    dist = np.full(len(surface), np.inf)
    chosen: list[int] = []
    while len(chosen) < max_spheres:
        gain = A_in @ (~covered_in).astype(float) - outside_weight * (A_out @ (~covered_out).astype(float))
        gain[chosen] = -np.inf
        best = int(np.argmax(gain))
        if gain[best] <= 0:
            break
        chosen.append(best)
        covered_in |= A_in[best].toarray().ravel() > 0
        covered_out |= A_out[best].toarray().ravel() > 0
        dist = np.minimum(dist, np.linalg.norm(surface - centres_c[best], axis=1) - radii_c[best])
        rms = float(np.sqrt(np.mean(dist**2))) / r_eq
        if covered_in.mean() >= target_coverage and rms <= target_rms:
            break
    return measure_clump(ls, centres_c[chosen], radii_c[chosen])


def union_mass_properties(centers: np.ndarray, radii: np.ndarray, spacing: float) -> dict[str, np.ndarray | float]:
    """Volume, centroid and inertia tensor (unit density) of a union of spheres, integrated on a
    grid of ``spacing`` (overlaps count once)."""
    centers, radii = np.asarray(centers, float).reshape(-1, 3), np.asarray(radii, float).ravel()
    lo, hi = (centers - radii[:, None]).min(axis=0), (centers + radii[:, None]).max(axis=0)
    shape = tuple(int(n) for n in np.ceil((hi - lo) / spacing) + 1)
    pts = grid_points(lo + 0.5 * spacing, spacing, shape)
    inside = np.zeros(len(pts), bool)
    for hits in cKDTree(pts).query_ball_point(centers, radii):
        inside[np.asarray(hits, np.int64)] = True
    p = pts[inside]
    dv = spacing**3
    centroid = p.mean(axis=0)
    r = p - centroid
    inertia = dv * (np.eye(3) * np.sum(r * r) - r.T @ r)
    return {"volume": float(len(p) * dv), "centroid": centroid, "inertia": inertia}
