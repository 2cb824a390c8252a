"""Descriptors grains do not use: the genus (handle count) and the shape diameter (wall thickness)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from shapeclone import Descriptor, Shape
from shapeclone._lazy import module
from shapeclone.errors import ShapeError
from shapeclone.interfaces import Params

trimesh = module("trimesh")


def genus(mesh: trimesh.Trimesh) -> int:
    """Total genus of a closed mesh: sum over its connected surfaces of (2 - chi) / 2, i.e.
    (2 x surfaces - chi) / 2 with chi = V - E + F."""
    if not mesh.is_watertight:
        raise ShapeError("genus: the mesh is not closed (not watertight); the Euler characteristic gives no genus")
    twice = 2 * int(mesh.body_count) - int(mesh.euler_number)
    return twice // 2


def inward_ray_lengths(mesh: trimesh.Trimesh, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Lengths of rays cast from face centres along the inward normal to the next crossing of the
    surface (inf where none), and the faces' areas: every face, or ``count`` evenly spaced in face order."""
    from shapeclone.geometry.distance import ray_hits  # numba, imported on first use

    faces = np.arange(len(mesh.faces))
    if len(faces) > count:
        faces = np.unique(np.linspace(0, len(faces) - 1, count).round().astype(int))
    inward = -np.asarray(mesh.face_normals[faces], float)
    origins = mesh.triangles_center[faces] + 1e-7 * float(mesh.scale) * inward  # off the own face
    V = np.ascontiguousarray(mesh.vertices, dtype=float)
    F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    return ray_hits(V, F, np.ascontiguousarray(origins), np.ascontiguousarray(inward), True), mesh.area_faces[faces]


def interquartile_mean(values: np.ndarray, weights: np.ndarray) -> float:
    """Weighted mean of the middle half of ``values`` (the lowest and highest quarter of the
    weight left out; a value straddling a cut keeps its share inside). Unlike the median it moves
    continuously when two thicknesses share the area about equally (a box's faces)."""
    order = np.argsort(values)
    v, w = values[order], weights[order] / weights.sum()
    upper = np.cumsum(w)
    kept = np.clip(np.minimum(upper, 0.75) - np.maximum(upper - w, 0.25), 0.0, None)
    return float(np.sum(kept * v) / kept.sum())


class Genus(Descriptor):
    """Genus (number of handles) of the closed surface, from its Euler characteristic.

    g = (2 S - chi) / 2 with chi = V - E + F of the mesh and S its connected surfaces: a sphere
    0, a torus or a plate with one through hole 1, a plate with two holes 2. A hollow shell's inner
    surface counts as a surface of genus 0."""

    columns = {"genus": "-"}

    class Params(Params):
        pass

    def compute(self, shape: Shape) -> dict[str, float]:
        return {"genus": float(genus(shape.mesh))}


class ShapeDiameter(Descriptor):
    """Shape diameter: typical length of rays cast inward along the surface normal (wall thickness).

    From each face centre (at most ``rays`` of them, evenly spaced in face order) a ray runs along
    the inward normal to the next crossing of the surface, the local thickness of the solid there
    (the shape diameter function of Shapira et al. 2008, one ray per point); the result is the
    area-weighted mean of the middle half of the lengths (interquartile mean). A slab of thickness
    t gives t, a hollow sphere shell R - r, a torus of tube radius r gives 2r. ``shape_diameter_ratio`` divides it by the equivalent diameter (6V/pi)^(1/3)."""

    columns = {"shape_diameter": "L", "shape_diameter_ratio": "-"}

    class Params(Params):
        rays: int = Field(3000, ge=16, le=200000, description="most face centres ray cast")

    def compute(self, shape: Shape) -> dict[str, float]:
        lengths, areas = inward_ray_lengths(shape.mesh, self.params.rays)
        ok = np.isfinite(lengths)
        if not ok.any():
            raise ShapeError("shape_diameter: no inward ray met the surface again; the mesh is not closed")
        d = interquartile_mean(lengths[ok], areas[ok])
        return {"shape_diameter": d, "shape_diameter_ratio": d / float(np.cbrt(6.0 * shape.volume / np.pi))}
