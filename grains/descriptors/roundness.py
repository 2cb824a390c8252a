"""3-D Wadell roundness: the mean radius of the corners over the radius of the maximum inscribed sphere.

Definition (``wadell_roundness``), on a shape's level set (a mesh-only shape is given its level
set at ``shape.levelset_resolution``):

1. R, the maximum inscribed radius: the deepest grid nodes scored by their exact distance to the
   nearest sample of the surface (its mesh vertices, midpoint-subdivided where the mesh is coarser
   than the grid, ``sampled_surface``), then a pattern search to sub-voxel precision
   (``levelset_mesh_inscribed_radius``).
2. The corner radius: the level set phi = s outside the surface (s = ``offset`` spacings) is the
   surface grown by s, so a corner of radius r is a corner of radius r + s there, and a sharp edge
   or tip (r = 0) one of radius s, which the grid resolves. That level is sampled at the grid
   nodes within a spacing of it, each weighted by the area it stands for (coarea formula, a tent
   in phi - s), so a sharp edge's arc on it is sampled alike wherever the edge falls in its cell.
   At each node the largest principal curvature k of its own level (Hessian of the
   ``sigma``-smoothed field, narrowest stencils, compiled: ``kernels.level_curvatures``) gives the
   radius 1/k - (phi - s) of the level s there, r = 1/k - phi.
3. Corners: the points with r < ``corner_limit`` R (curved more than the inscribed sphere, with a
   margin against noise; a cylinder's side, r = R, is no corner).
4. roundness = the mean of min(max(r / R, 0), 1) over the corner points, weighted by the angle
   the normal turns there (k1 times the area on the level s, so a corner counts alike
   whatever its radius and a sharp edge keeps its weight as r -> 0), leaving out the ``trim``
   fraction of that weight at each end (the transition bands where faces meet corners); 1 when
   there is no corner. A sphere gives 1, a box whose edges are rounded to r gives r / R, a sharp
   polyhedron or cylinder ~0.

Limits: a corner radius is resolved to about half a grid spacing (sharp shapes read 0.02-0.07 of
R at 40-96 points across, docs/descriptors.md); corners rounder than ``corner_limit`` R are not
corners (a rounded cube of r > 0.9 R reads 1); the sampled band reaches ``offset`` + 1 spacings
past the surface, the field continued linearly beyond the grid; concave regions are never corners.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import attribute, module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import ShapeError
from shapeclone.geometry.levelset import LevelSet
from shapeclone.interfaces import Descriptor, Params
from shapeclone.shape import Shape

cKDTree = attribute("scipy.spatial", "cKDTree")
trimesh = module("trimesh")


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
    shape: Shape, subdivisions: int = 1, sample_spacing: float = 1.5, surface: tuple[np.ndarray, np.ndarray] | None = None
) -> float:
    """Radius of the maximum inscribed sphere: the level set's deepest nodes refined on the mesh
    as :func:`sampled_surface` samples it (:func:`levelset_mesh_inscribed_radius`; a mesh-only
    shape is given its level set). -min(phi) alone is not used: the grid misses the true centre
    by up to half a cell and the SDF is a cone there, so a parabola cannot refine it (a 30-point
    sphere of radius 1 gave 0.949 from the grid, 0.997 from the mesh). ``surface``: that sampled
    (vertices, faces), when the caller already has it. The radius is the exact distance from the
    found centre to the mesh's triangles."""
    from .kernels import nearest_triangle_distance

    V, F = sampled_surface(shape, subdivisions, sample_spacing) if surface is None else surface
    centre = levelset_mesh_inscribed_radius(shape.levelset, V, F)[1]
    # the radius at that centre to the nearest triangle, not vertex: vertices alone overestimate it between them
    m = shape.mesh
    return float(nearest_triangle_distance(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64), centre))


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


@lru_cache(maxsize=16)
def _bend_topology(face_bytes: bytes, shape: tuple[int, int], dtype: str, max_edges: int) -> tuple[np.ndarray, np.ndarray]:
    """(pairs, edges): the face pairs sharing an edge and that edge's two vertices (trimesh.graph),
    at most ``max_edges`` of them drawn once per topology (a stride would follow the mesh's pattern)."""
    F = np.frombuffer(face_bytes, dtype=dtype).reshape(shape)
    pairs, edges = trimesh.graph.face_adjacency(faces=F, return_edges=True)
    if len(pairs) > max_edges:
        keep = np.sort(np.random.default_rng(0).choice(len(pairs), max_edges, replace=False))
        pairs, edges = pairs[keep], edges[keep]
    return pairs, edges


def facet_width(
    vertices: np.ndarray, faces: np.ndarray, flat: float = 1e-4, feature: float = np.pi / 3, max_edges: int = 512
) -> float:
    """Median width of a mesh's facets across the edges where the surface bends by a small angle
    (``flat`` < turning < ``feature`` rad): the scale on which a tessellation of a curved surface
    is faceted. A facet's width across an edge is its height over it (2 area / length); coplanar
    edges bend nothing, and edges turning by ``feature`` or more are the shape's own edges, so a
    box or a finely sectioned cylinder has no facet width however long its faces. 0 if none bends.
    Over at most ``max_edges`` shared edges, drawn once per topology (the polisher reads it per step)."""
    V, F = np.asarray(vertices, float), np.ascontiguousarray(faces)
    if len(F) < 2:
        return 0.0
    pairs, edges = _bend_topology(F.tobytes(), F.shape, F.dtype.str, int(max_edges))
    if len(pairs) == 0:
        return 0.0
    T = V[F[pairs]]  # (edges, 2 faces, 3 corners, 3)
    cross = np.cross(T[:, :, 1] - T[:, :, 0], T[:, :, 2] - T[:, :, 0])
    double_area = np.sqrt(np.einsum("ijk,ijk->ij", cross, cross))
    cosine = np.einsum("ik,ik->i", cross[:, 0], cross[:, 1]) / np.maximum(double_area[:, 0] * double_area[:, 1], 1e-300)
    turning = np.arccos(np.clip(cosine, -1.0, 1.0))
    length = np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1)
    bends = (turning > flat) & (turning < feature) & (length > 0) & (double_area.min(axis=1) > 0)
    if not bends.any():
        return 0.0
    return float(np.median(double_area[bends].mean(axis=1) / length[bends]))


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


def corner_radii(ls: LevelSet, sigma: float, offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r, k1, area) per sample of the level phi = s outside the surface (s = ``offset`` spacings):
    the corner radius r = 1/k1 - s (inf where not convex) from its largest principal curvature
    k1, and the area of that level the sample stands for, at the grid nodes within a spacing
    of it (``kernels.level_curvatures``): evenly spread on that level, where the surface's
    vertices moved out along their normals can miss a sharp edge's arc."""
    from scipy import ndimage

    from .kernels import level_curvatures

    pad = 0
    phi, origin = ls.values, ls.origin  # float32: the filter's pass over the grid is the largest cost
    if sigma > 0:  # smoothed past the border as continued linearly (odd reflection): "nearest" would flatten it there
        pad = int(3.0 * sigma + 0.5)  # the filter's radius (truncate = 3)
        phi = ndimage.gaussian_filter(np.pad(phi, pad, mode="reflect", reflect_type="odd"), sigma, mode="nearest", truncate=3.0)
        origin = origin - pad * ls.spacing
    s = float(offset) * ls.spacing
    width = 1.0  # the tent's half-width [spacings]: a node's share varies smoothly with its distance to the level
    # the band reaches offset + width spacings past the surface, which may touch the grid's border
    extend = max(int(np.ceil(offset + width)) - pad, 0)
    _nodes, k, gap, area = level_curvatures(np.ascontiguousarray(phi), np.asarray(origin, float), ls.spacing, s, extend, width)
    # a node's level is the level s grown by gap: its radius there is 1/k - gap
    rho = np.where(k > 0, 1.0 / np.where(k > 0, k, 1.0), np.inf) - gap
    convex = np.isfinite(rho) & (rho > 0)
    rho = np.where(convex, rho, 1.0)
    # the normal's turning, k times area, is the same on every level: the area at level s is k area / k1
    return np.where(convex, rho - s, np.inf), np.where(convex, 1.0 / rho, 0.0), np.where(convex, k * area * rho, 0.0)


def trimmed_mean(x: np.ndarray, w: np.ndarray, trim: float) -> float:
    """Weighted mean of ``x`` without the lowest and highest ``trim`` fraction of the weight
    (a point straddling a cut keeps the part of its weight inside)."""
    order = np.argsort(x)
    x, w = x[order], w[order] / w.sum()
    upper = np.cumsum(w)
    kept = np.clip(np.minimum(upper, 1.0 - trim) - np.maximum(upper - w, trim), 0.0, None)
    return float(np.sum(kept * x) / kept.sum()) if kept.sum() > 0 else float(np.median(x))


def wadell_roundness_details(
    shape: Shape,
    sigma: float = 0.7,
    offset: float = 3.0,
    corner_limit: float = 0.9,
    trim: float = 0.1,
    min_corner: float = 0.25,
    facet_smoothing: float = 0.75,
    subdivisions: int = 1,
    sample_spacing: float = 1.5,
) -> dict[str, float]:
    """roundness, inscribed_radius, corner_fraction (the fraction of the samples of the grown level that are corners)."""
    V, F = sampled_surface(shape, subdivisions, sample_spacing)
    R = inscribed_radius(shape, surface=(V, F))
    ls = shape.levelset
    s = float(offset) * ls.spacing
    # a surface is known to its facets' scale: a coarse tessellation's level set is smoothed over its facets
    width = facet_width(shape.mesh.vertices, shape.mesh.faces) / ls.spacing
    r, k1, area = corner_radii(ls, max(sigma, facet_smoothing * width), offset)
    corner = (r < corner_limit * R) & (area > 0)
    if not corner.any():
        return {"roundness": 1.0, "inscribed_radius": R, "corner_fraction": 0.0}
    turning = k1[corner] * area[corner]
    mean = trimmed_mean(np.clip(r[corner] / R, 0.0, 1.0), turning, trim)
    # how much corner there is: the turning in excess of the limit's, which fades as a corner's radius nears the limit
    excess = float(np.sum((k1[corner] - 1.0 / (corner_limit * R + s)) * area[corner]))
    share = min(excess / (min_corner * R), 1.0) if min_corner > 0 else 1.0
    roundness = share * mean + (1.0 - share)
    return {"roundness": roundness, "inscribed_radius": R, "corner_fraction": float(corner.mean())}


def wadell_roundness(shape: Shape, **settings: Any) -> float:
    """3-D Wadell roundness of any Shape (mesh or level set) in [0, 1]; ``settings`` those of
    :func:`wadell_roundness_details`; see the module docstring."""
    return wadell_roundness_details(shape, **settings)["roundness"]


class WadellRoundness(Descriptor):
    """3-D Wadell roundness: mean corner radius over the inscribed radius.

    Corner radius at each surface point from the curvature of the level set grown by ``offset``
    spacings (r = 1/k1 - s, so sharp edges read ~0 and rounded ones their radius), corners where
    r < ``corner_limit`` R, their mean weighted by the normal's turning and trimmed by ``trim``
    at each end, over R, the radius of the maximum inscribed sphere (grains.descriptors.roundness).
    1 for a sphere, r/R for a box with edges rounded to r, ~0 for sharp ones.
    Columns: roundness [-], inscribed_radius [L]."""

    columns = {"roundness": "-", "inscribed_radius": "L"}
    summary_columns = ("roundness",)

    class Params(Params):
        sigma: float = Field(0.7, ge=0.0, le=4.0, description="Gaussian smoothing of the level set before its Hessian [voxels]")
        offset: float = Field(
            3.0, ge=1.0, le=8.0, description="distance outside the surface at which corner curvature is read [grid spacings]"
        )
        corner_limit: float = Field(0.9, gt=0.0, le=1.0, description="corners: points whose radius is below this fraction of R")
        trim: float = Field(0.1, ge=0.0, lt=0.5, description="fraction of the corners' weight left out at each end of the radii")
        min_corner: float = Field(
            0.25,
            ge=0.0,
            le=100.0,
            description="corner turning [R] below which the corners' mean blends towards 1 (noise is no corner)",
        )
        facet_smoothing: float = Field(
            0.75,
            ge=0.0,
            le=4.0,
            description="smoothing of at least this many facet widths (facet_width: a coarse tessellation's facets are no corners)",
        )
        subdivisions: int = Field(
            1, ge=0, le=3, description="midpoint subdivisions of a coarse mesh before sampling (docs/descriptors.md)"
        )
        sample_spacing: float = Field(
            1.5, gt=0.0, le=100.0, description="subdivide while the mesh's median edge exceeds this many grid spacings"
        )

    def compute(self, shape: Shape) -> dict[str, Any]:
        p = self.params
        d = wadell_roundness_details(
            shape, p.sigma, p.offset, p.corner_limit, p.trim, p.min_corner, p.facet_smoothing, p.subdivisions, p.sample_spacing
        )
        return {"roundness": d["roundness"], "inscribed_radius": d["inscribed_radius"]}
