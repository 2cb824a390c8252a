"""Radius fields on the embryo's spherical mesh, as plain functions on arrays."""
from __future__ import annotations

import numpy as np

from shapeclone.geometry.inertia import batch_volume_area


def ellipsoid_radius(directions: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Radius along each unit direction (n, 3) of the ellipsoid with full axes ``lengths``
    (a, b, c) along x, y, z: 1 / sqrt(sum (d_i / (L_i/2))²)."""
    semi = 0.5 * np.asarray(lengths, float)
    return 1.0 / np.sqrt(np.sum((np.asarray(directions) / semi) ** 2, axis=-1))


def normalised_radii(node_radii: np.ndarray, lengths: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Parents' node radii (n_parents, n_nodes) divided by the radius of their own principal-length
    ellipsoid (lengths (n_parents, 3)) along each node: 1 everywhere for an ellipsoid."""
    ell = np.vstack([ellipsoid_radius(directions, L) for L in np.asarray(lengths, float)])
    return np.asarray(node_radii, float) / ell


def node_correlations(rho: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Pearson correlation (n_nodes, 4) of each node's normalised radius with each of its grid
    neighbours' across the parents (the thesis's Table 2); 0 where undefined (constant radii)."""
    X = rho - rho.mean(axis=0)
    sd = np.sqrt(np.mean(X**2, axis=0))
    num = np.mean(X[:, :, None] * X[:, neighbours], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = num / (sd[:, None] * sd[neighbours])
    return np.nan_to_num(r, nan=0.0)


def thesis_radii(rho: np.ndarray, neighbours: np.ndarray, weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """GSC 2.0 radii (thesis section 2.3): each node draws independently one of the parents'
    normalised radii at that node, then takes the weighted average with its grid neighbours'
    draws, the weights being the measured node-neighbour correlations (clipped at 0; self weight 1)."""
    n_parents, n_nodes = rho.shape
    pick = rng.integers(0, n_parents, size=n_nodes)
    draw = rho[pick, np.arange(n_nodes)]
    w = np.clip(weights, 0.0, None)
    return (draw + np.sum(w * draw[neighbours], axis=1)) / (1.0 + w.sum(axis=1))


def gaussian_radii(rho: np.ndarray, rng: np.random.Generator, k: int | None = None) -> np.ndarray:
    """A correlated draw of the whole normalised radius field with the parents' mean and exact
    sample covariance: mean + Xc.T g / sqrt(n - 1), Xc the centred data matrix, g ~ N(0, I_n).
    With ``k``, k independent fields (k, n_nodes)."""
    n = len(rho)
    mean = rho.mean(axis=0)
    if n < 2:
        return mean.copy() if k is None else np.repeat(mean[None], k, axis=0)
    Xc = rho - mean
    g = rng.standard_normal(n if k is None else (k, n))
    return mean + (g @ Xc) / np.sqrt(n - 1)


def loop_subdivision_operator(n_vertices: int, faces: np.ndarray, iterations: int) -> tuple[object, np.ndarray]:
    """Loop subdivision (trimesh.remesh.subdivide_loop) is linear in the vertex positions for a
    fixed topology: returns the sparse (n_fine, n_vertices) matrix S with fine = S @ coarse and
    the fine faces, found by subdividing the coordinate basis once (cache it per topology)."""
    import scipy.sparse as sp
    from trimesh.remesh import subdivide_loop

    cols = []
    fine_faces = None
    for s0 in range(0, n_vertices, 3):
        basis = np.zeros((n_vertices, 3))
        for k in range(3):
            if s0 + k < n_vertices:
                basis[s0 + k, k] = 1.0
        fv, fine_faces = subdivide_loop(basis, np.asarray(faces), iterations=iterations)
        for k in range(3):
            if s0 + k < n_vertices:
                cols.append(sp.csc_matrix(fv[:, k:k + 1]))
    S = sp.hstack(cols).tocsr()
    S.data[np.abs(S.data) < 1e-14] = 0.0
    S.eliminate_zeros()
    return S, np.asarray(fine_faces, np.int64)


def star_volume_area(radii: np.ndarray, directions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Volume and area of the star meshes r_k * d_k for a batch of radius fields (m, n_nodes):
    divergence theorem (sum of det/6 over faces) and the sum of triangle areas."""
    return batch_volume_area(np.asarray(radii)[..., None] * directions, faces)


def ellipsoid_volume_surface(lengths: np.ndarray) -> np.ndarray:
    """V/A of the solid ellipsoids with full axes ``lengths`` (..., 3): V = pi abc / 6 and the exact
    area A = 4 pi p q r R_G(1/p², 1/q², 1/r²) (p, q, r the semi-axes; Carlson's symmetric
    elliptic integral, scipy.special.elliprg)."""
    from scipy.special import elliprg

    semi = 0.5 * np.asarray(lengths, float)
    p, q, r = semi[..., 0], semi[..., 1], semi[..., 2]
    volume = 4.0 / 3.0 * np.pi * p * q * r
    area = 4.0 * np.pi * p * q * r * elliprg(1.0 / p**2, 1.0 / q**2, 1.0 / r**2)
    return volume / area


def kernel_weights(features: np.ndarray, target: np.ndarray, bandwidth: float) -> np.ndarray:
    """Normalised Gaussian kernel weights (n,) of the rows of ``features`` (n, m) around ``target``
    (m,), each feature in units of its standard deviation across the rows times ``bandwidth``
    (a constant feature is ignored). Far from every row the weights still sum to 1 (the nearest
    rows dominate), computed stably in log space."""
    X = np.asarray(features, float)
    sd = X.std(axis=0)
    use = sd > 0
    if not np.any(use):
        return np.full(len(X), 1.0 / len(X))
    z = (X[:, use] - np.asarray(target, float)[use]) / (bandwidth * sd[use])
    logw = -0.5 * np.sum(z * z, axis=1)
    w = np.exp(logw - logw.max())
    return w / w.sum()


def weighted_gaussian_radii(rho: np.ndarray, weights: np.ndarray, rng: np.random.Generator, k: int | None = None) -> np.ndarray:
    """:func:`gaussian_radii` with the parents weighted (weights (n,) summing to 1): a draw with
    the weighted mean and the unbiased weighted covariance sum w_i (x_i - m)(x_i - m)^T / (1 - sum w²),
    as mean + sum_i g_i sqrt(w_i / (1 - sum w²)) (x_i - m). Equal weights give gaussian_radii's law."""
    w = np.asarray(weights, float)
    mean = w @ rho
    denom = 1.0 - float(np.sum(w * w))
    if len(rho) < 2 or denom <= 1e-12:
        return mean.copy() if k is None else np.repeat(mean[None], k, axis=0)
    Xc = (rho - mean) * np.sqrt(w / denom)[:, None]
    g = rng.standard_normal(len(rho) if k is None else (k, len(rho)))
    return mean + g @ Xc
