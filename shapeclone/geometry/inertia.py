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
