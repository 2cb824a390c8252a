"""The spherical mesh of the GSC embryo: ``azimuthal`` x ``polar`` zones plus two poles.

Node order: north pole (theta = 0, the +z axis), then ``polar`` rings from north to south
(theta_j = j*pi/(polar+1), j = 1..polar), each with ``azimuthal`` nodes at phi_i = 2*pi*i/azimuthal
(i = 0..azimuthal-1), then the south pole. In a shape's principal frame the +x axis (phi = 0,
theta = pi/2) is the longest principal direction and +z (theta = 0) the shortest, as in the thesis
(section 2.3). The default 28 x (18 + 2) mesh has 28*18 + 2 = 506 nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class SphereMesh:
    azimuthal: int
    polar: int
    directions: np.ndarray  # (n_nodes, 3) unit vectors
    theta: np.ndarray  # (n_nodes,) polar angle
    phi: np.ndarray  # (n_nodes,) azimuth
    faces: np.ndarray  # (n_faces, 3) outward-wound triangles
    neighbours: tuple[np.ndarray, ...]  # per node: indices of adjacent nodes

    @property
    def n_nodes(self) -> int:
        return len(self.directions)

    def node(self, ring: int, i: int) -> int:
        """Index of azimuthal node ``i`` on ring ``ring`` (1..polar); 0 and n-1 are the poles."""
        return 1 + (ring - 1) * self.azimuthal + (i % self.azimuthal)

    def grid_neighbours(self) -> np.ndarray:
        """(n_nodes, 4) indices of the (i-1,j), (i+1,j), (i,j-1), (i,j+1) neighbours of each node
        in the thesis's Table 2 sense (azimuthal and polar neighbours); a pole's four entries are
        nodes of the adjacent ring spaced a quarter turn apart."""
        A, P = self.azimuthal, self.polar
        out = np.zeros((self.n_nodes, 4), dtype=np.int64)
        q = [0, A // 4, A // 2, (3 * A) // 4]
        out[0] = [self.node(1, k) for k in q]
        out[-1] = [self.node(P, k) for k in q]
        for j in range(1, P + 1):
            for i in range(A):
                n = self.node(j, i)
                north = 0 if j == 1 else self.node(j - 1, i)
                south = self.n_nodes - 1 if j == P else self.node(j + 1, i)
                out[n] = [self.node(j, i - 1), self.node(j, i + 1), north, south]
        return out


@lru_cache(maxsize=16)
def sphere_mesh(azimuthal: int = 28, polar: int = 18) -> SphereMesh:
    if azimuthal < 3 or polar < 1:
        raise ValueError(f"a spherical mesh needs azimuthal >= 3 and polar >= 1, got {azimuthal} x {polar}")
    A, P = azimuthal, polar
    thetas = [0.0]
    phis = [0.0]
    for j in range(1, P + 1):
        t = j * np.pi / (P + 1)
        for i in range(A):
            thetas.append(t)
            phis.append(2 * np.pi * i / A)
    thetas.append(np.pi)
    phis.append(0.0)
    theta = np.array(thetas)
    phi = np.array(phis)
    d = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    n = len(d)

    def node(j: int, i: int) -> int:
        return 1 + (j - 1) * A + (i % A)

    faces = []
    for i in range(A):  # north cap
        faces.append([0, node(1, i), node(1, i + 1)])
    for j in range(1, P):
        for i in range(A):
            a, b = node(j, i), node(j, i + 1)
            c, e = node(j + 1, i), node(j + 1, i + 1)
            faces.append([a, c, e])
            faces.append([a, e, b])
    for i in range(A):  # south cap
        faces.append([n - 1, node(P, i + 1), node(P, i)])
    faces = np.array(faces, dtype=np.int64)
    # make every triangle wind outwards (normal along the position vector)
    v0, v1, v2 = d[faces[:, 0]], d[faces[:, 1]], d[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(v1 - v0, v2 - v0), v0 + v1 + v2) < 0
    faces[inward] = faces[inward][:, ::-1]
    nb: list[set[int]] = [set() for _ in range(n)]
    for f in faces:
        for x in f:
            nb[x].update(int(y) for y in f if y != x)
    neighbours = tuple(np.array(sorted(s), dtype=np.int64) for s in nb)
    return SphereMesh(A, P, d, theta, phi, faces, neighbours)
