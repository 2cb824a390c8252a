"""Radius fields on the embryo's spherical mesh, as plain functions on arrays."""
from __future__ import annotations

import numpy as np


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


def gaussian_radii(rho: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A correlated draw of the whole normalised radius field with the parents' mean and exact
    sample covariance: mean + Xc.T g / sqrt(n - 1), Xc the centred data matrix, g ~ N(0, I_n)."""
    n = len(rho)
    mean = rho.mean(axis=0)
    if n < 2:
        return mean.copy()
    Xc = rho - mean
    return mean + Xc.T @ rng.standard_normal(n) / np.sqrt(n - 1)
