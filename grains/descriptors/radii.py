"""Radii of a shape on the embryo's spherical mesh (in the principal frame)."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import ShapeError
from shapeclone.interfaces import Descriptor, Params
from shapeclone.shape import Shape

from ..geometry.sphere_mesh import SphereMesh, sphere_mesh
from .rays import first_hit_distance

trimesh = module("trimesh")


def outermost_radii(shape: Shape, local_directions: np.ndarray) -> np.ndarray:
    """Distance from the centroid to the OUTERMOST surface crossing along each unit direction
    (n, 3) given in the shape's principal frame (d_local maps to world d_local @ axes). The
    outermost crossing is found by casting the ray back towards the centroid from outside the
    shape; for a star-shaped shape it is the only crossing. A direction along which the line
    never meets the shape gets radius 0."""
    f = shape.principal_frame
    world = np.asarray(local_directions, float) @ f.axes
    reach = 2.0 * float(np.linalg.norm(np.ptp(shape.mesh.vertices, axis=0))) + 1.0
    starts = f.centroid + reach * world
    t = first_hit_distance(shape.mesh, starts, -world)
    if not np.any(np.isfinite(t)):
        raise ShapeError(f"all {len(t)} node rays missed the surface: is the mesh closed and non-empty?")
    # a line that never meets the shape (e.g. through a torus' hole) has no material: radius 0
    return np.where(np.isfinite(t), reach - t, 0.0)


def node_radii(shape: Shape, mesh: SphereMesh) -> np.ndarray:
    """:func:`outermost_radii` along the node directions of ``mesh`` (in the principal frame)."""
    return outermost_radii(shape, mesh.directions)


def affine_node_radii(shape: Shape, mesh: SphereMesh, lengths: np.ndarray | None = None) -> np.ndarray:
    """The radius field of the shape mapped onto the unit sphere by its principal-length
    ellipsoid (principal frame, x / (a/2), y / (b/2), z / (c/2)), along each node direction u of
    ``mesh``: rho(u) such that centroid + rho(u) (L/2) * u (in the principal frame) is the
    outermost surface crossing along that line; 1 everywhere for the ellipsoid itself. Measured
    by the ray along d = (L/2) * u / |(L/2) * u|: rho(u) = r(d) / |(L/2) * u|. ``lengths``:
    a, b, c (default: the shape's principal extents, as principal_lengths measures them).

    Why a second field: a field of ratios r(d) / r_ellipsoid(d) taken along the same direction d
    (``node_radii``) describes an elongated grain's relief on directions bunched towards its
    long axis; drawn from many parents and put on another ellipsoid, bumps keep the wrong
    extent. In this frame a grain is an affine image of a sphere with relief, so the relief of
    any parent fits any target's axes (as it does for grains stretched from one relief law)."""
    L = np.asarray(shape.principal_extents if lengths is None else lengths, float)
    local = mesh.directions * (0.5 * L)
    scale = np.linalg.norm(local, axis=1)
    return outermost_radii(shape, local / scale[:, None]) / scale


def star_mesh(radii: np.ndarray, mesh: SphereMesh) -> trimesh.Trimesh:
    """The star-shaped surface r_i * d_i on the spherical mesh (principal frame, centroid at 0)."""
    return trimesh.Trimesh(mesh.directions * np.asarray(radii, float)[:, None], mesh.faces, process=False)


def radii_volume_error(shape: Shape, radii: np.ndarray, mesh: SphereMesh) -> float:
    """(V_reconstruction - V) / V for the star-shaped reconstruction from the radii. It mixes two
    errors: the polyhedral discretisation (-0.7% for a sphere on the 28 x 18 mesh: chords cut
    inside) and, for non-star shapes, the volume the outermost crossing adds (cavities filled)."""
    return float(star_mesh(radii, mesh).volume / shape.volume - 1.0)


class NodeRadii(Descriptor):
    """Radii from the centroid along the embryo mesh's node directions, raw and affine.

    node_radii: for each node of the spherical embryo mesh (``sphere_mesh(azimuthal_zones,
    polar_zones)``, node directions in the shape's principal frame: +x longest, +z shortest), the
    distance from the centroid to the OUTERMOST surface crossing along that direction (compiled
    ray cast from outside back to the centroid). radii_volume_error = V(star reconstruction)/V - 1
    measures what the star-shaped reconstruction from these radii gets wrong. affine_node_radii:
    the same rays' field in the frame of the principal-length ellipsoid (:func:`affine_node_radii`,
    size-free; the embryo's default field)."""

    columns = {"radii_volume_error": "-"}
    vectors = {"node_radii": "L", "affine_node_radii": "-"}

    class Params(Params):
        azimuthal_zones: int = Field(28, ge=4, le=720, description="azimuthal nodes per ring of the spherical mesh")
        polar_zones: int = Field(18, ge=2, le=360, description="rings between the poles of the spherical mesh")

    def compute(self, shape: Shape) -> dict[str, Any]:
        sm = sphere_mesh(self.params.azimuthal_zones, self.params.polar_zones)
        r = node_radii(shape, sm)
        return {
            "node_radii": r,
            "affine_node_radii": affine_node_radii(shape, sm),
            "radii_volume_error": radii_volume_error(shape, r, sm),
        }
