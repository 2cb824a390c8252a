"""Mass properties and the principal frame, as plain functions on arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PrincipalFrame:
    """The inertia frame of a shape.

    ``axes`` rows are unit vectors, ordered by increasing principal moment, so ``axes[0]`` is the
    direction of the longest dimension and ``axes[2]`` the shortest; the frame is right-handed and
    each axis' sign is fixed (largest |component| positive) so the frame is deterministic.
    ``rotation`` maps world vectors into the frame: ``local = (x - centroid) @ rotation.T``.
    """

    centroid: np.ndarray
    axes: np.ndarray  # (3, 3)
    moments: np.ndarray  # (3,) ascending

    @property
    def rotation(self) -> np.ndarray:
        return self.axes

    def to_local(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.centroid) @ self.axes.T

    def to_world(self, local: np.ndarray) -> np.ndarray:
        return np.asarray(local) @ self.axes + self.centroid


def principal_frame(inertia: np.ndarray, centroid: np.ndarray) -> PrincipalFrame:
    """Eigen-decomposition of a symmetric inertia tensor (about the centroid)."""
    inertia = 0.5 * (np.asarray(inertia, float) + np.asarray(inertia, float).T)
    moments, vecs = np.linalg.eigh(inertia)  # ascending moments
    axes = vecs.T.copy()
    for i in range(3):
        j = int(np.argmax(np.abs(axes[i])))
        if axes[i, j] < 0:
            axes[i] = -axes[i]
    if np.linalg.det(axes) < 0:
        axes[2] = -axes[2]
    return PrincipalFrame(np.asarray(centroid, float), axes, moments)


def extents_along(points: np.ndarray, axes: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Extent (max - min) of ``points`` projected on each row of ``axes``, in the axes' order."""
    # (3, n) rows: reductions along contiguous rows, 4x faster than along axis 0 of (n, 3)
    local = np.asarray(axes, float) @ (np.asarray(points, float) - np.asarray(origin, float)).T
    return local.max(axis=1) - local.min(axis=1)


# relative gaps of consecutive moments: the bounding-box rule below the first, the principal axes above the second
DEGENERATE_GAP = (0.005, 0.01)


def separations(moments: np.ndarray, gap: tuple[float, float] = DEGENERATE_GAP) -> np.ndarray:
    """Weights (w01, w12) in [0, 1] of the principal axes against the bounding-box rule for the
    pairs of consecutive ascending moments: 0 where their relative gap (I_k+1 - I_k) / I_k+1 is
    below ``gap[0]``, 1 above ``gap[1]``, linear between."""
    m = np.asarray(moments, float)
    rel = (m[1:] - m[:-1]) / np.maximum(m[1:], np.finfo(float).tiny)
    return np.clip((rel - gap[0]) / (gap[1] - gap[0]), 0.0, 1.0)


def _rectangle_extents(local: np.ndarray, pair: tuple[int, int], along: np.ndarray) -> np.ndarray:
    """``along`` with the pair's two extents replaced by the sides (longer first) of the
    minimum-area rectangle of the points projected on the pair's plane."""
    from trimesh.bounds import oriented_bounds_2D

    out = along.copy()
    out[list(pair)] = np.sort(oriented_bounds_2D(local[:, list(pair)])[1])[::-1]
    return out


def frame_extents(points: np.ndarray, frame: PrincipalFrame, gap: tuple[float, float] = DEGENERATE_GAP) -> np.ndarray:
    """Extents of ``points`` along the frame's axes (frame order), well defined when moments coincide.

    Axes within a degenerate eigenspace are arbitrary, so there the extents are those of a
    rotation-invariant box: for a pair of (nearly) equal moments, the minimum-area rectangle of
    the points projected on their plane (the third axis principal); for three, trimesh's
    minimum-volume oriented box (its candidate face normals told apart to 1e-3 rad). Weighted by
    :func:`separations`, bilinearly in (w01, w12), so the extents move continuously from that box
    to the principal axes' as the gaps open; at (1, 1) they are ``extents_along`` the axes.
    """
    ext = extents_along(points, frame.axes, frame.centroid)
    w01, w12 = separations(frame.moments, gap)
    if w01 == 1.0 and w12 == 1.0:
        return ext
    local = (np.asarray(points, float) - frame.centroid) @ frame.axes.T
    out = w01 * w12 * ext
    if w01 < 1.0 and w12 > 0.0:
        out = out + (1.0 - w01) * w12 * _rectangle_extents(local, (0, 1), ext)
    if w12 < 1.0 and w01 > 0.0:
        out = out + w01 * (1.0 - w12) * _rectangle_extents(local, (1, 2), ext)
    if w01 < 1.0 and w12 < 1.0:
        from trimesh.bounds import oriented_bounds

        out = out + (1.0 - w01) * (1.0 - w12) * np.sort(oriented_bounds(local, angle_digits=3)[1])[::-1]
    return out


def voxel_mass_properties(mask: np.ndarray, spacing: float = 1.0, origin=(0.0, 0.0, 0.0)) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume, centroid and inertia tensor (unit density, about the centroid) of a voxel mask.

    Each voxel is a cube of side ``spacing`` centred on its grid point (the cube's own inertia
    s^2/6 per unit mass is added to the diagonal).
    """
    idx = np.argwhere(mask).astype(float)
    if len(idx) == 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    pts = np.asarray(origin, float) + spacing * idx
    dv = spacing**3
    volume = len(idx) * dv
    centroid = pts.mean(axis=0)
    d = pts - centroid
    cov = d.T @ d * dv
    inertia = np.trace(cov) * np.eye(3) - cov + np.eye(3) * volume * spacing**2 / 6.0
    return volume, centroid, inertia


@dataclass(frozen=True)
class MeshIntegrals:
    """Volume, surface area, centroid and inertia tensor about the centroid (unit density) of a
    closed, outward-wound triangle mesh."""

    volume: float
    area: float
    centroid: np.ndarray
    inertia: np.ndarray


def mesh_integrals(vertices: np.ndarray, faces: np.ndarray) -> MeshIntegrals:
    """Mass properties of a closed triangle mesh by the divergence theorem, with the per-triangle
    polynomial sums of D. Eberly, "Polyhedral Mass Properties (Revisited)", Geometric Tools (2002),
    plus the area from the same edge cross products.

    Why not trimesh's ``mass_properties``: it takes ~3 ms on an 8 700-face mesh at 45³ (it
    gathers (n, 3, 3) triangle arrays and hashes the mesh for its cache); the same sums as one
    compiled pass over the faces (``_compiled.mesh_sums``, numba) take ~0.1 ms. Equal to trimesh to
    rounding (tests/test_shape.py). The vertices are shifted to their mean first, so the sums do
    not lose digits far from the origin.
    """
    V = np.ascontiguousarray(vertices, dtype=float)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    shift = V.mean(axis=0) if len(V) else np.zeros(3)
    from ._compiled import mesh_sums  # numba, imported on first use

    sums = mesh_sums(V, F, shift)
    volume = float(sums[0]) / 6.0
    first = sums[1:4] / 24.0
    second = sums[4:7] / 60.0  # ∫x², ∫y², ∫z² about the shift
    xy, yz, zx = sums[7:10] / 120.0
    area = 0.5 * float(sums[10])
    if volume == 0.0:
        return MeshIntegrals(0.0, area, shift.copy(), np.zeros((3, 3)))
    c = first / volume
    sxx, syy, szz = second - volume * c * c  # second moments about the centroid
    pxy, pyz, pzx = xy - volume * c[0] * c[1], yz - volume * c[1] * c[2], zx - volume * c[2] * c[0]
    inertia = np.array([[syy + szz, -pxy, -pzx], [-pxy, sxx + szz, -pyz], [-pzx, -pyz, sxx + syy]])
    return MeshIntegrals(volume, area, c + shift, inertia)


def batch_volume_area(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(volumes, areas) of a batch of closed meshes (k, n, 3) on one topology ``faces`` (m, 3):
    the divergence theorem and the sum of triangle areas, accumulated in float64 whatever the
    input's dtype. One compiled pass over the faces of every surface (numba): the polisher's V/A
    grid needs it for 320 surfaces of 1008 faces per clone attempt, where the numpy version
    (gathered (k, m) coordinate arrays) took ~4 ms per call; tested equal to trimesh."""
    v = np.asarray(vertices)
    if v.dtype not in (np.float32, np.float64):
        v = v.astype(float)
    from ._compiled import batch_volume_area_sums

    return batch_volume_area_sums(np.ascontiguousarray(v), np.ascontiguousarray(faces, dtype=np.int64))
