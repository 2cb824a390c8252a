"""Convex-hull volume of a point cloud: manifold3d's quickhull, checked, with scipy's qhull as the fallback."""

from __future__ import annotations

import numpy as np


def winding_about(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray) -> float:
    """Winding number of the closed triangle surface about ``point`` (sum of the faces' solid
    angles over 4 pi, Van Oosterom & Strackee 1983): 1 for a simple outward surface around it."""
    a, b, c = (np.asarray(vertices, float)[np.asarray(faces)[:, k]] - point for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la
    return float(2.0 * np.arctan2(num, den).sum() / (4.0 * np.pi))


def hull_volume(points: np.ndarray) -> float:
    """Volume of the convex hull of ``points`` (n, 3); 0 for fewer than 4 points or a flat set.

    manifold3d's quickhull (the route the DNA's convexity has been measured by) can wrap a cloud with large
    near-coplanar patches twice or fold a face inwards (elalish/manifold#1785): its surface then
    winds more than once about the points' mean (which lies inside the true hull), or a face
    faces that mean. Such a hull is replaced by scipy's qhull.
    """
    import manifold3d as m3d

    pts = np.ascontiguousarray(points, dtype=np.float64)
    if len(pts) < 4:
        return 0.0
    hull = m3d.Manifold.hull_points(pts)
    if hull.num_tri() == 0:
        return 0.0  # a flat or collinear set
    mesh = hull.to_mesh()
    V = np.asarray(mesh.vert_properties, float)[:, :3]
    F = np.asarray(mesh.tri_verts, np.int64)
    centre = pts.mean(axis=0)
    a, b, c = (V[F[:, k]] - centre for k in range(3))
    facing = np.einsum("ij,ij->i", np.cross(b - a, c - a), a)  # 6 x the signed volume of each face's cone from the centre
    if facing.min() < -1e-9 * np.abs(facing).max() or abs(winding_about(V, F, centre) - 1.0) > 1e-6:
        from scipy.spatial import ConvexHull

        return float(ConvexHull(pts).volume)
    return float(max(hull.volume(), 0.0))
