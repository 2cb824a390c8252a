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
