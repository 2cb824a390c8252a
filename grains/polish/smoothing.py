"""Laplacian smoothing on a fixed mesh topology as heat diffusion, as plain functions on arrays."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp


def graph_laplacian(n_vertices: int, faces: np.ndarray) -> sp.csr_matrix:
    """Combinatorial graph Laplacian L = D - A of the mesh's edge graph (symmetric, PSD):
    -L x is the (unnormalised) umbrella operator sum_j (x_j - x_i)."""
    f = np.asarray(faces, np.int64)
    e = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    A = (A + A.T).tocsr()
    return (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr()


@lru_cache(maxsize=8)
def _eigen(n_vertices: int, faces_bytes: bytes) -> tuple[np.ndarray, np.ndarray]:
    faces = np.frombuffer(faces_bytes, dtype=np.int64).reshape(-1, 3)
    L = graph_laplacian(n_vertices, faces).toarray()
    w, U = np.linalg.eigh(L)  # once per topology (506 nodes: ~30 ms), then every smoothing is two products
    return np.clip(w, 0.0, None), U


def laplacian_eigenbasis(n_vertices: int, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and orthonormal eigenvectors of :func:`graph_laplacian`, cached per topology."""
    return _eigen(int(n_vertices), np.ascontiguousarray(faces, dtype=np.int64).tobytes())


def diffuse(vertices: np.ndarray, faces: np.ndarray, time: float) -> np.ndarray:
    """Vertex positions after Laplacian (heat) smoothing for diffusion ``time``:
    x(t) = exp(-t L) x(0) = U diag(exp(-t w)) U^T x(0). ``time`` is continuous: it equals
    n iterations of the explicit umbrella step x <- x - lambda L x with n * lambda = t in the
    small-step limit. The centroid of the vertices is preserved (L has constant null vectors)."""
    w, U = laplacian_eigenbasis(len(vertices), faces)
    coeff = U.T @ np.asarray(vertices, float)
    return U @ (np.exp(-float(time) * w)[:, None] * coeff)


def rescale_volume(vertices: np.ndarray, faces: np.ndarray, volume: float) -> np.ndarray:
    """Scale about the centroid of the vertices so the closed mesh encloses ``volume``."""
    import trimesh

    v = np.asarray(vertices, float)
    cur = float(trimesh.Trimesh(v, faces, process=False).volume)
    if cur <= 0:
        return v
    c = v.mean(axis=0)
    return c + (v - c) * (volume / cur) ** (1.0 / 3.0)


def diffuse_batch(vertices: np.ndarray, faces: np.ndarray, time: float) -> np.ndarray:
    """:func:`diffuse` for a batch (k, n, 3) of surfaces on one topology."""
    v = np.asarray(vertices, float)
    k, n, _ = v.shape
    w, U = laplacian_eigenbasis(n, faces)
    X = v.transpose(1, 0, 2).reshape(n, -1)
    Y = U @ (np.exp(-float(time) * w)[:, None] * (U.T @ X))
    return Y.reshape(n, k, 3).transpose(1, 0, 2)


def batch_volume_area(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Volume (divergence theorem) and area of a batch of closed meshes (k, n, 3) on one topology."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    p0, p1, p2 = v[:, f[:, 0]], v[:, f[:, 1]], v[:, f[:, 2]]
    cr = np.cross(p1 - p0, p2 - p0)
    return np.einsum("kfj,kfj->k", cr, p0) / 6.0, 0.5 * np.linalg.norm(cr, axis=2).sum(axis=1)


def batch_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return batch_volume_area(vertices, faces)[0]


def rescale_batch(vertices: np.ndarray, faces: np.ndarray, volumes: np.ndarray) -> np.ndarray:
    """Scale each surface about its vertex centroid to enclose its entry of ``volumes``."""
    v = np.asarray(vertices, float)
    cur = batch_volumes(v, faces)
    c = v.mean(axis=1, keepdims=True)
    return c + (v - c) * np.cbrt(np.asarray(volumes) / cur)[:, None, None]
