"""Ray casting against a shape's surface: open3d's RaycastingScene (Embree BVH, C++), falling
back to trimesh's pure-numpy ray/triangle intersector when open3d is not importable."""
from __future__ import annotations

import numpy as np
import trimesh

from shapeclone.geometry.levelset import open3d_or_none, open3d_scene


def _scene(mesh: trimesh.Trimesh):
    """The mesh's open3d RaycastingScene, or None without open3d (the trimesh fallback)."""
    return open3d_scene(mesh.vertices, mesh.faces) if open3d_or_none() is not None else None


def _prepared(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray):
    """Broadcast origins, float directions, and (open3d scene, ray tensor) or (None, None)."""
    origins = np.broadcast_to(np.asarray(origins, float), np.shape(directions))
    directions = np.asarray(directions, float)
    scene = _scene(mesh)
    if scene is None:
        return origins, directions, None, None
    import open3d as o3d

    return origins, directions, scene, o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))


def count_crossings(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Number of surface crossings of each half-line origin + t*direction, t > 0."""
    origins, directions, scene, rays = _prepared(mesh, origins, directions)
    if scene is not None:
        return scene.count_intersections(rays).numpy().astype(np.int64)
    _loc, idx_ray, _tri = mesh.ray.intersects_location(origins, directions, multiple_hits=True)
    return np.bincount(idx_ray, minlength=len(directions)).astype(np.int64)


def first_hit_distance(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Distance t to the first surface hit of each ray (unit directions); inf where it misses."""
    origins, directions, scene, rays = _prepared(mesh, origins, directions)
    if scene is not None:
        return scene.cast_rays(rays)["t_hit"].numpy().astype(float)
    loc, idx_ray, _tri = mesh.ray.intersects_location(origins, directions, multiple_hits=True)
    t = np.full(len(directions), np.inf)
    dist = np.einsum("ij,ij->i", loc - origins[idx_ray], directions[idx_ray])
    np.minimum.at(t, idx_ray, dist)
    return t


def fibonacci_directions(n: int) -> np.ndarray:
    """n quasi-uniform unit vectors on the sphere (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
