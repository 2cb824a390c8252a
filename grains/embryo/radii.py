"""Radius fields on the embryo's spherical mesh, as plain functions on arrays."""

from __future__ import annotations

import numpy as np

from shapeclone.geometry.inertia import batch_volume_area

from ..geometry.ellipsoid import ellipsoid_volume_surface  # noqa: F401 - re-exported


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
                cols.append(sp.csc_matrix(fv[:, k : k + 1]))
    S = sp.hstack(cols).tocsr()
    S.data[np.abs(S.data) < 1e-14] = 0.0
    S.eliminate_zeros()
    return S, np.asarray(fine_faces, np.int64)


def star_volume_area(radii: np.ndarray, directions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Volume and area of the star meshes r_k * d_k for a batch of radius fields (m, n_nodes):
    divergence theorem (sum of det/6 over faces) and the sum of triangle areas."""
    return batch_volume_area(np.asarray(radii)[..., None] * directions, faces)


def kernel_weights(
    features: np.ndarray, target: np.ndarray, bandwidth: float, min_effective: float = 0.0, scales: np.ndarray | None = None
) -> np.ndarray:
    """Normalised Gaussian kernel weights (n,) of the rows of ``features`` (n, m) around ``target``
    (m,), each feature in units of its standard deviation across the rows times ``bandwidth``
    (a constant feature is ignored). Far from every row the weights still sum to 1 (the nearest
    rows dominate), computed stably in log space.

    ``min_effective``: where fewer than that many rows carry the weight (the effective number
    1 / sum w², Kish's), the bandwidth is widened (bisection in log bandwidth) until that many
    do (capped at n). Why: a conditioned draw combines the deviations of only ~1 / sum w² parents,
    so its roughness is chi-square with that few degrees of freedom; targets that fall between
    parents (a copula's often do) otherwise get fields built from one to three parents.
    ``scales`` (m,): a relative bandwidth per feature column (default 1 each)."""
    X = np.asarray(features, float)
    sd = X.std(axis=0)
    use = sd > 0
    if not np.any(use):
        return np.full(len(X), 1.0 / len(X))
    z = (X[:, use] - np.asarray(target, float)[use]) / sd[use]
    if scales is not None:
        z = z / np.broadcast_to(np.asarray(scales, float), (X.shape[1],))[use]
    d2 = np.sum(z * z, axis=1)

    def at(bw: float) -> np.ndarray:
        logw = -0.5 * d2 / (bw * bw)
        w = np.exp(logw - logw.max())
        return w / w.sum()

    w = at(bandwidth)
    need = min(float(min_effective), float(len(X)) * (1.0 - 1e-9))
    if need <= 1.0 or 1.0 / np.sum(w * w) >= need:
        return w
    lo, hi = np.log(bandwidth), np.log(bandwidth) + np.log(2.0)
    while 1.0 / np.sum(at(np.exp(hi)) ** 2) < need and hi < np.log(bandwidth) + 30.0:
        lo, hi = hi, hi + np.log(2.0)
    for _ in range(30):  # the effective number grows with the bandwidth
        mid = 0.5 * (lo + hi)
        if 1.0 / np.sum(at(np.exp(mid)) ** 2) < need:
            lo = mid
        else:
            hi = mid
    return at(np.exp(hi))


def cross_validated_bandwidth(features: np.ndarray, responses: np.ndarray, candidates: np.ndarray) -> tuple[float, np.ndarray]:
    """(bandwidth, errors): the kernel bandwidth among ``candidates`` (in standard deviations of
    each feature, as :func:`kernel_weights` uses them) whose leave-one-out Nadaraya–Watson
    prediction of ``responses`` (n, p; each column standardised) from ``features`` (n, m) has
    the least mean squared error, and that error per candidate. A candidate of ``np.inf`` is
    the unconditioned prediction (the mean of the others): when the responses do not depend on
    the features it wins, and a conditioned draw then gains nothing but noise."""
    X = np.asarray(features, float)
    Y = np.asarray(responses, float)
    n = len(X)
    sd = X.std(axis=0)
    use = sd > 0
    ysd = Y.std(axis=0)
    Y = (Y - Y.mean(axis=0)) / np.where(ysd > 0, ysd, 1.0)
    if n < 3 or not np.any(use):
        return float(np.inf), np.full(len(candidates), np.nan)
    Z = X[:, use] / sd[use]
    sq = np.sum(Z * Z, axis=1)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * Z @ Z.T, 0.0)
    errors = []
    for h in candidates:
        if np.isinf(h):
            W = np.ones((n, n))
        else:
            logw = -0.5 * d2 / (h * h)
            np.fill_diagonal(logw, -np.inf)
            W = np.exp(logw - logw.max(axis=1, keepdims=True))
        np.fill_diagonal(W, 0.0)
        pred = (W @ Y) / W.sum(axis=1, keepdims=True)
        errors.append(float(np.mean((pred - Y) ** 2)))
    errors = np.array(errors)
    return float(candidates[int(np.argmin(errors))]), errors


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


def spectral_bands(n_nodes: int, faces: np.ndarray, n_bands: int) -> tuple[np.ndarray, np.ndarray]:
    """The orthonormal eigenvectors U (n_nodes, n_nodes) of the mesh's graph Laplacian
    (grains.geometry.laplacian, the polisher's cached basis; ascending eigenvalues, so columns
    run from the large-scale shape to node-scale roughness) and the band (0..n_bands-1) of each
    column: equal counts of eigenvectors per band, each boundary moved to the nearest eigenvalue
    gap so no (numerically) repeated eigenspace is split — a band's projector U_b U_bᵀ then does
    not depend on which basis of a repeated eigenspace eigh returned."""
    from ..geometry.laplacian import laplacian_eigenbasis

    w, U = laplacian_eigenbasis(n_nodes, faces)
    gap_ok = np.r_[True, np.diff(w) > 1e-8 * max(w[-1], 1.0)]  # a boundary may sit before index k
    band = np.zeros(n_nodes, dtype=np.int64)
    starts = [0]
    for b in range(1, n_bands):
        k = int(round(b * n_nodes / n_bands))
        allowed = np.nonzero(gap_ok)[0]
        k = int(allowed[np.argmin(np.abs(allowed - k))])
        if k > starts[-1]:
            starts.append(k)
    for b, s in enumerate(starts):
        band[s:] = b
    return U, band


def band_energies(fields: np.ndarray, U: np.ndarray, band: np.ndarray) -> np.ndarray:
    """Energy (sum of squared coefficients) of each field (m, n_nodes) in each spectral band:
    (m, n_bands)."""
    coeff = np.asarray(fields, float) @ U
    return np.stack([np.sum(coeff[:, band == b] ** 2, axis=1) for b in range(int(band.max()) + 1)], axis=1)


def banded_weighted_gaussian_radii(
    rho: np.ndarray, weights: np.ndarray, U: np.ndarray, band: np.ndarray, prior_parents: float, rng: np.random.Generator, k: int
) -> np.ndarray:
    """A conditioned draw that keeps the parents' full-rank field statistics: the field is
    mean + shift + fluctuation, where
    - the fluctuation is gaussian_radii's full-rank draw about the parents' mean (all n parents:
      its roughness energy has ~n_nodes degrees of freedom, like a parent's), rescaled in each
      spectral band b (:func:`spectral_bands`) to the kernel's weighted fluctuation energy in that
      band, shrunk towards the population's with ``prior_parents`` pseudo-parents:
      v_b = (ess * v_b,weighted + prior_parents * v_b,all) / (ess + prior_parents),
      ess = 1 / sum w² the kernel's effective number of parents (a conjugate, inverse-gamma-like
      estimate of a variance from ess observations);
    - the shift is the kernel's weighted mean minus the population mean, shrunk by
      ess / (ess + prior_parents) (a weighted mean of ess parents carries 1/ess of their
      fluctuation, which the draw would otherwise add twice).
    Why: weighted_gaussian_radii draws each field as a combination of the ~ess weighted parents'
    deviations, so its roughness energy is chi-square with ~ess degrees of freedom: with ess of
    1-3 (targets the copula places between the parents) the candidates' convexity spread was 6x the
    parents' (measured on 500 synthetic parents). Equal weights and prior_parents = 0 give
    gaussian_radii's law."""
    w = np.asarray(weights, float)
    n = len(rho)
    mean = rho.mean(axis=0)
    if n < 2:
        return np.repeat(mean[None], k, axis=0)
    ess = 1.0 / float(np.sum(w * w))
    keep = ess / (ess + prior_parents)
    wmean = w @ rho
    Xc = rho - mean
    population = band_energies(Xc, U, band).sum(axis=0) / (n - 1)  # (n_bands,) expected energy per draw
    denom = 1.0 - float(np.sum(w * w))
    local = (w @ band_energies(rho - wmean, U, band)) / denom if denom > 1e-12 else population
    target = keep * local + (1.0 - keep) * population
    scale = np.sqrt(np.divide(target, population, out=np.ones_like(target), where=population > 0))
    fluct = (rng.standard_normal((k, n)) @ Xc) / np.sqrt(n - 1)
    fluct = ((fluct @ U) * scale[band]) @ U.T
    return mean + keep * (wmean - mean) + fluct
