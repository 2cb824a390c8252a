"""3-D Wadell roundness: mean radius of curvature of the corners over the maximum inscribed radius.

Algorithm (``wadell_roundness``), on the shape's surface mesh (a level-set-only shape is meshed
by marching cubes):

1. Maximum inscribed radius R: the largest distance from an interior point to the surface. For a
   shape with a level set, the deepest grid nodes are scored by their exact distance to the
   nearest mesh vertex and a pattern search climbs from the best to sub-voxel precision
   (``levelset_mesh_inscribed_radius``, compiled; the same climb on scipy's cKDTree is its tested
   reference); for a bare mesh, a coarse grid of candidate centres
   inside the bounding box is scored by the distance to the nearest surface sample (vertices +
   face centroids; inside = on the inner side of the nearest vertex normal), then two finer grids
   around the best centre refine it (``mesh_inscribed_radius``).
2. Principal curvatures k1 >= k2 per vertex: from the Hessian of the Gaussian-smoothed level set
   (``curvature.levelset_principal_curvatures``) when the shape has one, sampled on the mesh,
   midpoint-subdivided where it is coarser than the grid (below), else on the mesh
   (``curvature.principal_curvatures``: Euler-formula fit to the edge normal curvatures, then
   ``smoothing_rings`` of area-weighted averaging).
3. Corners: vertices whose largest curvature k1 exceeds the inscribed sphere's, 1/R. Their radius
   of curvature is 1/k1 (the sharpest direction: 1/k1 = r on a cylindrical edge of radius r, where
   the mean curvature would give 2r).
4. roundness = area-weighted mean over corner vertices of (1/k1) / R, in (0, 1]; 1 when there is no
   corner (a sphere: k1 = 1/R everywhere, noise puts about half its vertices just above 1/R, all
   with radius ~R, so it still gives ~1).

For a cube of half-side L with edges rounded to radius r this gives r/L; for a sphere 1.

Why the subdivision (level-set shapes whose mesh is coarser than 1.5 grid spacings, at most
once by default): the mesh's vertices are where a faceted mesh is
sharpest, so a coarse mesh read at its own vertices samples the smoothed level set's curvature at
its peaks, and both steps above depended on how the surface was meshed, not only on the surface.
Measured (60 snow clones of 506 vertices, 45³): roundness 0.6386 at the vertices, 0.6532 after one
subdivision, 0.6541 after two, 0.6487 on the marching-cubes mesh of the same level set; their
snow parents (marching-cubes meshes): 0.6392, 0.6420, 0.6422, 0.6370. At the vertices clones
and parents read alike while the clones are 1.7 % rounder by every sampling finer than the
facets. One subdivision puts the samples within about a voxel of each other on a 28 x 18 node
mesh (two change roundness by under 0.2 %) and costs ~1 ms per measurement.

Resolution: the curvature of a corner of radius r is resolved when r spans >= ~3 mesh edges (or
voxels); sharper corners are measured at about the mesh/voxel scale, so roundness of sharp grains
is biased upwards at coarse resolution (see docs/descriptors.md).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import attribute  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import ShapeError
from shapeclone.geometry.levelset import LevelSet
from shapeclone.interfaces import Descriptor, Params
from shapeclone.shape import Shape

from .curvature import levelset_principal_curvatures, principal_curvatures, vertex_areas

cKDTree = attribute("scipy.spatial", "cKDTree")


def mesh_inscribed_radius(
    vertices: np.ndarray, faces: np.ndarray, vertex_normals: np.ndarray, grid: int = 9, refinements: int = 2
) -> tuple[float, np.ndarray]:
    """(R, centre) of the largest sphere inside a closed mesh, by grid search on the distance to
    surface samples (vertices and face centroids) then ``refinements`` zoomed grids."""
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    samples = np.vstack([V, V[F].mean(axis=1)])
    tree = cKDTree(samples)
    vtree_n = len(V)
    lo, hi = V.min(axis=0), V.max(axis=0)
    best_r, best_c = -np.inf, 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    centre = 0.5 * (lo + hi)
    for _level in range(refinements + 1):
        axes = [np.linspace(centre[d] - half[d], centre[d] + half[d], grid) for d in range(3)]
        P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        dist, nearest = tree.query(P)
        # inside test: the offset from the nearest vertex points against its outward normal
        vid = np.where(nearest < vtree_n, nearest, F[np.clip(nearest - vtree_n, 0, len(F) - 1), 0])
        inside = np.einsum("ij,ij->i", P - V[vid], vertex_normals[vid]) < 0
        if inside.any():
            k = int(np.argmax(np.where(inside, dist, -np.inf)))
            if dist[k] > best_r:
                best_r, best_c = float(dist[k]), P[k]
        centre = best_c
        half = 2.0 * half / (grid - 1)  # next grid spans two cells of this one around the best
    if not np.isfinite(best_r) or best_r <= 0:
        raise ShapeError("no interior point found for the inscribed sphere: is the mesh closed and outward-wound?")
    return best_r, np.asarray(best_c)


def levelset_mesh_inscribed_radius(
    ls: LevelSet,
    vertices: np.ndarray,
    faces: np.ndarray,
    candidates: int = 16,
    tolerance: float = 0.02,
    max_rounds: int = 60,
    vertices_only: bool = True,
) -> tuple[float, np.ndarray]:
    """(R, centre) of the largest sphere inside a shape that has both a level set and its mesh.

    The level set says where to look, the mesh says how far. The ``candidates`` deepest grid
    nodes (phi deep inside may be a spacing too large with the banded kernel, so it only ranks)
    are scored by their distance to the nearest surface sample (the mesh vertices, or with
    ``vertices_only=False`` also the face centroids as :func:`mesh_inscribed_radius` uses). From
    the best, a pattern search climbs: the 26 neighbours at a step (from half a spacing) are
    scored, the search moves to the best while it improves and halves the step when none does,
    until the step is below ``tolerance`` spacings (at most ``max_rounds`` rounds). Vertices
    alone: marching-cubes vertices are under a voxel apart, and the face centroids changed R by
    under 0.1 % on the snow grains at 45³ while tripling the work.

    The nearest-sample distances are exact, by a compiled brute force over only the samples that
    can be nearest to a trial point (``kernels.pattern_search_inscribed``): 0.4 ms per 45³ grain
    where scipy's cKDTree took 2.5 ms (a deep query on a near-spherical surface visits most of its
    leaves). :func:`levelset_mesh_inscribed_radius_reference` is the same climb on cKDTree; the
    two agree to rounding (tests/test_descriptors.py). Compared with the bounding-box search of
    :func:`mesh_inscribed_radius` there too, and timed in benchmarks/descriptor_speed.py."""
    from .kernels import NEIGHBOURS_26, nearest_distances, pattern_search_inscribed

    samples, nodes = _inscribed_start(ls, vertices, faces, candidates, vertices_only)
    d = nearest_distances(samples, nodes)
    best = int(np.argmax(d))
    radius, centre = pattern_search_inscribed(
        samples, nodes[best].copy(), 0.5 * ls.spacing, tolerance * ls.spacing, max_rounds, NEIGHBOURS_26
    )
    return float(radius), np.asarray(centre)


def _inscribed_start(
    ls: LevelSet, vertices: np.ndarray, faces: np.ndarray, candidates: int, vertices_only: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(surface samples, the ``candidates`` deepest grid nodes) for the inscribed-sphere climb."""
    V = np.ascontiguousarray(vertices, dtype=float)
    samples = V if vertices_only else np.vstack([V, V[np.asarray(faces)].mean(axis=1)])
    phi = ls.values.ravel()
    if float(phi.min()) >= 0:
        raise ShapeError("level set has no interior point (min phi >= 0)")
    k = min(candidates, phi.size - 1)
    # the deepest k nodes: partition only the nodes within two spacings of the minimum (a few
    # hundred), not the whole grid (0.2 ms per 45³ grid for numpy.argpartition)
    near = np.flatnonzero(phi <= float(phi.min()) + 2.0 * ls.spacing)
    if len(near) < k:
        near = np.arange(phi.size)
    deepest = near[np.argpartition(phi[near], k - 1)[:k]] if len(near) > k else near
    nodes = ls.origin + ls.spacing * np.column_stack(np.unravel_index(deepest, ls.values.shape))
    return samples, np.ascontiguousarray(nodes, dtype=float)


def levelset_mesh_inscribed_radius_reference(
    ls: LevelSet,
    vertices: np.ndarray,
    faces: np.ndarray,
    candidates: int = 16,
    tolerance: float = 0.02,
    max_rounds: int = 60,
    vertices_only: bool = True,
) -> tuple[float, np.ndarray]:
    """:func:`levelset_mesh_inscribed_radius` with every nearest-sample distance from scipy's
    cKDTree: the library version the compiled climb is tested against."""
    samples, nodes = _inscribed_start(ls, vertices, faces, candidates, vertices_only)
    tree = cKDTree(samples)
    d = tree.query(nodes)[0]
    best = int(np.argmax(d))
    centre, radius = nodes[best], float(d[best])
    step = 0.5 * ls.spacing
    for _ in range(max_rounds):
        if step < tolerance * ls.spacing:
            break
        trial = centre + step * _NEIGHBOURS_26
        dist = tree.query(trial)[0]
        j = int(np.argmax(dist))
        if dist[j] > radius:
            centre, radius = trial[j], float(dist[j])
        else:
            step *= 0.5
    return radius, np.asarray(centre)


_NEIGHBOURS_26 = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)], float
)


def inscribed_radius(
    shape: Shape,
    grid: int = 9,
    refinements: int = 2,
    subdivisions: int = 1,
    sample_spacing: float = 1.5,
    surface: tuple[np.ndarray, np.ndarray] | None = None,
) -> float:
    """Radius of the maximum inscribed sphere: from the level set's deepest nodes refined on the
    mesh (as :func:`sampled_surface` samples it) when the shape has a level set
    (:func:`levelset_mesh_inscribed_radius`), else by a grid search on the mesh
    (:func:`mesh_inscribed_radius`). -min(phi) alone is not used: the grid misses the true centre
    by up to half a cell and the SDF is a cone there, so a parabola cannot refine it (a 30-point
    sphere of radius 1 gave 0.949 from the grid, 0.997 from the mesh). ``surface``: that sampled
    (vertices, faces) of a level-set shape, when the caller already has it."""
    if shape.has_levelset:
        V, F = sampled_surface(shape, subdivisions, sample_spacing) if surface is None else surface
        return levelset_mesh_inscribed_radius(shape.levelset, V, F)[0]
    m = shape.mesh
    return mesh_inscribed_radius(m.vertices, m.faces, m.vertex_normals, grid, refinements)[0]


def surface_curvatures(
    shape: Shape, smoothing_rings: int = 1, sigma: float = 1.0, points: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2): from the level set's Hessian at ``points`` (default the mesh vertices) when the
    shape has a level set (robust on marching-cubes meshes), else at the mesh vertices from the
    mesh (Euler-formula fit)."""
    if shape.has_levelset:
        ls = shape.levelset
        at = shape.mesh.vertices if points is None else points
        return levelset_principal_curvatures(ls.values, ls.origin, ls.spacing, at, sigma)
    return principal_curvatures(shape.mesh, smoothing_rings=smoothing_rings)


def midpoint_subdivision(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle into four through its edge midpoints: (vertices + one midpoint per edge,
    faces). The same surface as trimesh.remesh.subdivide (tested equal), with the topology
    computed once per face array: clones share one topology, and trimesh's per-call edge search
    (0.43 ms on 1008 faces) was a third of a roundness measurement."""
    faces = np.asarray(faces)
    edges, new_faces = _midpoint_topology(faces.tobytes(), faces.shape, str(faces.dtype))
    vertices = np.asarray(vertices, float)
    return np.vstack([vertices, 0.5 * (vertices[edges[:, 0]] + vertices[edges[:, 1]])]), new_faces


@lru_cache(maxsize=16)
def _midpoint_topology(face_bytes: bytes, shape: tuple[int, int], dtype: str) -> tuple[np.ndarray, np.ndarray]:
    F = np.frombuffer(face_bytes, dtype=dtype).reshape(shape).astype(np.int64)
    n = int(F.max()) + 1
    per_face = np.sort(np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
    edges, inverse = np.unique(per_face, axis=0, return_inverse=True)
    m01, m12, m20 = (n + inverse.reshape(-1, 3)).T
    a, b, c = F.T
    new_faces = np.column_stack([a, m01, m20, b, m12, m01, c, m20, m12, m01, m12, m20]).reshape(-1, 3)
    return edges, new_faces


def median_edge_length(vertices: np.ndarray, faces: np.ndarray, max_faces: int = 256) -> float:
    """Median length of the faces' edges (each interior edge counted twice, which leaves the
    median), over at most ``max_faces`` faces taken at a fixed stride. It only decides whether to
    subdivide: on a 45³ marching-cubes mesh (~9300 faces) the whole median took ~0.5 ms of a
    2.3 ms roundness reading, 256 strided faces take 0.06 ms and give it to ~2 %."""
    V, F = np.asarray(vertices), np.asarray(faces)
    if len(F) > max_faces:
        F = F[:: -(-len(F) // max_faces)]
    return float(np.median(np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2)))


def sampled_surface(shape: Shape, subdivisions: int, sample_spacing: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) where roundness samples a level-set shape's surface: its mesh, midpoint
    subdivided (at most ``subdivisions`` times) while the median edge is longer than
    ``sample_spacing`` grid spacings. A mesh finer than that (marching cubes: under a spacing) is
    kept as it is: its facets are chords of the level set, so their midpoints lie off its surface,
    while a coarse mesh whose level set was computed from it is that surface, facets included."""
    m = shape.mesh
    V, F = m.vertices, m.faces
    limit = float(sample_spacing) * shape.levelset.spacing
    for _ in range(int(subdivisions)):
        if median_edge_length(V, F) <= limit:
            break
        V, F = midpoint_subdivision(V, F)
    return np.asarray(V, float), np.asarray(F)


def wadell_roundness_details(
    shape: Shape,
    smoothing_rings: int = 1,
    grid: int = 9,
    refinements: int = 2,
    sigma: float = 1.0,
    subdivisions: int = 1,
    sample_spacing: float = 1.5,
) -> dict[str, float]:
    """roundness, inscribed_radius, corner_fraction (area fraction of the surface that is corner)."""
    # the inscribed sphere and the curvatures on one sampled surface (the mesh itself without a level set)
    V, F = sampled_surface(shape, subdivisions, sample_spacing) if shape.has_levelset else (shape.mesh.vertices, shape.mesh.faces)
    R = inscribed_radius(shape, grid, refinements, surface=(V, F))
    k1, _k2 = surface_curvatures(shape, smoothing_rings, sigma, points=V)
    area = vertex_areas(V, F)
    corner = np.isfinite(k1) & (k1 > 1.0 / R)
    if not corner.any() or area[corner].sum() <= 0:
        return {"roundness": 1.0, "inscribed_radius": R, "corner_fraction": 0.0}
    ratio = np.minimum(1.0 / (k1[corner] * R), 1.0)
    w = area[corner]
    roundness = float(np.sum(ratio * w) / np.sum(w))
    return {"roundness": roundness, "inscribed_radius": R, "corner_fraction": float(w.sum() / area.sum())}


def wadell_roundness(
    shape: Shape,
    smoothing_rings: int = 1,
    grid: int = 9,
    refinements: int = 2,
    sigma: float = 1.0,
    subdivisions: int = 1,
    sample_spacing: float = 1.5,
) -> float:
    """3-D Wadell roundness of any Shape (mesh or level set) in (0, 1]; see the module docstring."""
    return wadell_roundness_details(shape, smoothing_rings, grid, refinements, sigma, subdivisions, sample_spacing)["roundness"]


class WadellRoundness(Descriptor):
    """3-D Wadell roundness: mean corner radius of curvature over the inscribed radius.

    3-D Wadell roundness = area-weighted mean radius of curvature 1/k1 of the corners (surface
    vertices whose largest principal curvature k1 exceeds 1/R) divided by R, the radius of the
    maximum inscribed sphere; 1 for a sphere, r/L for a cube of half-side L with edges rounded to
    radius r. Curvatures from the Hessian of the level set (Gaussian-smoothed by ``sigma``
    voxels) at the marching-cubes vertices, or on a bare mesh by a per-vertex Euler-formula fit
    smoothed over ``smoothing_rings`` rings; R from the level set's deepest nodes refined on the
    mesh, or a zoomed grid search on a bare mesh. Columns: roundness [-], inscribed_radius [L]."""

    columns = {"roundness": "-", "inscribed_radius": "L"}
    summary_columns = ("roundness",)

    class Params(Params):
        smoothing_rings: int = Field(
            1, ge=0, le=5, description="rings of area-weighted curvature averaging (damps marching-cubes staircase noise)"
        )
        grid: int = Field(9, ge=3, le=41, description="candidate centres per axis for the mesh inscribed-sphere search")
        refinements: int = Field(2, ge=0, le=6, description="zoomed grid refinements of the inscribed-sphere centre")
        sigma: float = Field(
            1.0, ge=0.0, le=4.0, description="Gaussian smoothing of the level set before its Hessian [voxels] (level-set shapes)"
        )
        subdivisions: int = Field(
            1, ge=0, le=3, description="midpoint subdivisions of a coarse mesh before sampling (docs/descriptors.md)"
        )
        sample_spacing: float = Field(
            1.5, gt=0.0, le=100.0, description="subdivide while the mesh's median edge exceeds this many grid spacings"
        )

    def compute(self, shape: Shape) -> dict[str, Any]:
        p = self.params
        d = wadell_roundness_details(shape, p.smoothing_rings, p.grid, p.refinements, p.sigma, p.subdivisions, p.sample_spacing)
        return {"roundness": d["roundness"], "inscribed_radius": d["inscribed_radius"]}
