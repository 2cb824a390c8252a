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

    Why not trimesh's ``mass_properties``: it takes ~3 ms on an 8 700-face grain at 45³, as
    it gathers (n, 3, 3) triangle arrays, where gathering each coordinate as a 1-D column is ~5x
    faster in numpy; this is ~0.5 ms. Equal to trimesh to rounding (tests/test_shape.py). The
    vertices are shifted to their mean first, so the sums do not lose digits far from the origin.
    """
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    shift = V.mean(axis=0)
    corners = np.ascontiguousarray(F.T)
    x, y, z = ([np.ascontiguousarray(V[:, k] - shift[k])[corners[j]] for j in range(3)] for k in range(3))
    # twice-area normal d = (p1 - p0) x (p2 - p0)
    e1 = [x[1] - x[0], y[1] - y[0], z[1] - z[0]]
    e2 = [x[2] - x[0], y[2] - y[0], z[2] - z[0]]
    d0 = e1[1] * e2[2] - e1[2] * e2[1]
    d1 = e1[2] * e2[0] - e1[0] * e2[2]
    d2 = e1[0] * e2[1] - e1[1] * e2[0]

    def sums(w):
        w0, w1, w2 = w
        t0 = w0 + w1
        f1 = t0 + w2
        t1 = w0 * w0
        t2 = t1 + w1 * t0
        f2 = t2 + w2 * f1
        f3 = w0 * t1 + w1 * t2 + w2 * f2
        return f1, f2, f3, (f2 + w0 * (f1 + w0), f2 + w1 * (f1 + w1), f2 + w2 * (f1 + w2))

    f1x, f2x, f3x, gx = sums(x)
    _f1y, f2y, f3y, gy = sums(y)
    _f1z, f2z, f3z, gz = sums(z)
    volume = float(np.dot(d0, f1x)) / 6.0
    first = np.array([np.dot(d0, f2x), np.dot(d1, f2y), np.dot(d2, f2z)]) / 24.0
    second = np.array([np.dot(d0, f3x), np.dot(d1, f3y), np.dot(d2, f3z)]) / 60.0  # ∫x², ∫y², ∫z²
    xy = float(np.dot(d0, y[0] * gx[0] + y[1] * gx[1] + y[2] * gx[2])) / 120.0
    yz = float(np.dot(d1, z[0] * gy[0] + z[1] * gy[1] + z[2] * gy[2])) / 120.0
    zx = float(np.dot(d2, x[0] * gz[0] + x[1] * gz[1] + x[2] * gz[2])) / 120.0
    area = 0.5 * float(np.sum(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)))
    if volume == 0.0:
        return MeshIntegrals(0.0, area, shift.copy(), np.zeros((3, 3)))
    c = first / volume
    sxx, syy, szz = second - volume * c * c  # second moments about the centroid
    pxy, pyz, pzx = xy - volume * c[0] * c[1], yz - volume * c[1] * c[2], zx - volume * c[2] * c[0]
    inertia = np.array([[syy + szz, -pxy, -pzx], [-pxy, sxx + szz, -pyz], [-pzx, -pyz, sxx + syy]])
    return MeshIntegrals(volume, area, c + shift, inertia)
