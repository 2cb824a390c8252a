"""The graph Laplacian of a mesh's edge graph and its eigenbasis, cached per topology (the
polisher's heat diffusion and the embryo's spectral bands both work in it)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once

sp = module("scipy.sparse")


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
    # one BLAS thread, wherever the first call happens: the sphere mesh's Laplacian has repeated
    # eigenvalues, so eigh's basis of those eigenspaces depends on the BLAS thread count, and a
    # basis cached by a multi-threaded caller rounds the diffusions differently from the workers'
    # (the same seed then gave different clones with 1 and 2 workers after other work in-process)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        w, U = np.linalg.eigh(L)  # once per topology (506 nodes: ~30 ms), then every smoothing is two products
    return np.clip(w, 0.0, None), U


def laplacian_eigenbasis(n_vertices: int, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and orthonormal eigenvectors of :func:`graph_laplacian`, cached per topology."""
    return _eigen(int(n_vertices), np.ascontiguousarray(faces, dtype=np.int64).tobytes())
