"""Per-vertex principal curvatures of a triangle mesh, vectorised.

Why a hand-written kernel: trimesh only offers ball-integral *measures* of mean and Gaussian
curvature (``trimesh.curvature.discrete_*_curvature_measure``), which need a ball radius and a
proximity query per vertex (tens of ms to seconds on a 2500-vertex mesh, see
benchmarks/descriptor_speed.py) — far too slow for the polisher's bisection loop. Here, as in
Taubin (1995) / Meyer et al. (2003), each edge (i -> j) gives the normal curvature of the circle
through v_j tangent to the surface at v_i,

    kappa_ij = 2 n_i . (v_i - v_j) / |v_i - v_j|^2,

and Euler's formula kappa(theta) = A cos² + 2B cos sin + C sin² is fitted per vertex by least
squares over its edges (tangent-plane angle theta). The eigenvalues of [[A, B], [B, C]] are the
principal curvatures. Positive = convex (outward normals). Tested against analytic spheres,
cylinders and ellipsoids (tests/test_descriptors.py).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh


def vertex_adjacency_matrix(n_vertices: int, edges: np.ndarray) -> sp.csr_matrix:
    """Symmetric 0/1 adjacency of the undirected ``edges`` (m, 2)."""
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    return sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices))


def principal_curvatures(mesh: trimesh.Trimesh, smoothing_rings: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) per vertex, k1 >= k2, by per-vertex least-squares fit of Euler's formula.

    ``smoothing_rings`` > 0 averages the fitted curvature tensor components over that many rings
    of neighbours (area-weighted), which damps the staircase noise of marching-cubes meshes.
    Vertices with fewer than three distinct edge directions get the mean of their neighbours.
    """
    V = np.asarray(mesh.vertices, float)
    N = np.asarray(mesh.vertex_normals, float)
    E = np.asarray(mesh.edges_unique, np.int64)
    n = len(V)
    # both directions of every edge
    src = np.concatenate([E[:, 0], E[:, 1]])
    dst = np.concatenate([E[:, 1], E[:, 0]])
    e = V[dst] - V[src]
    ns = N[src]
    len2 = np.einsum("ij,ij->i", e, e)
    len2 = np.where(len2 > 0, len2, np.inf)
    kappa = -2.0 * np.einsum("ij,ij->i", ns, e) / len2
    # a tangent basis (u, w) per vertex: u = normalised projection of a fixed helper axis
    helper = np.where(np.abs(N[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = helper - np.einsum("ij,ij->i", helper, N)[:, None] * N
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(N, u)
    t = e - np.einsum("ij,ij->i", e, ns)[:, None] * ns
    tl = np.linalg.norm(t, axis=1)
    ok = tl > 1e-12 * np.sqrt(np.where(np.isfinite(len2), len2, 0.0)).max()
    c = np.where(ok, np.einsum("ij,ij->i", t, u[src]) / np.where(ok, tl, 1.0), 0.0)
    s = np.where(ok, np.einsum("ij,ij->i", t, w[src]) / np.where(ok, tl, 1.0), 0.0)
    basis = np.column_stack([c * c, 2 * c * s, s * s]) * ok[:, None]
    kappa = np.where(ok & np.isfinite(kappa), kappa, 0.0)
    # normal equations per vertex: M (n,3,3), rhs (n,3)
    outer = basis[:, :, None] * basis[:, None, :]
    M = np.zeros((n, 3, 3))
    np.add.at(M, src, outer)
    rhs = np.zeros((n, 3))
    np.add.at(rhs, src, basis * kappa[:, None])
    det = np.linalg.det(M)
    scale = np.einsum("nii->n", M) ** 3
    good = det > 1e-6 * np.maximum(scale, 1e-300)
    coef = np.zeros((n, 3))
    coef[good] = np.linalg.solve(M[good], rhs[good][:, :, None])[:, :, 0]
    adjacency = vertex_adjacency_matrix(n, E)
    if not good.all():  # too few directions: take the neighbours' mean tensor
        A = adjacency[~good][:, good]
        cnt = np.asarray(A.sum(axis=1)).ravel()
        coef[~good] = (A @ coef[good]) / np.maximum(cnt, 1)[:, None]
    if smoothing_rings > 0:
        # the tensors live in different tangent bases; average the basis-free invariants
        # (mean curvature H and the squared anisotropy) instead of A, B, C
        H = 0.5 * (coef[:, 0] + coef[:, 2])
        D2 = (0.5 * (coef[:, 0] - coef[:, 2])) ** 2 + coef[:, 1] ** 2
        area = np.asarray(mesh.area_faces)
        varea = np.bincount(np.asarray(mesh.faces).ravel(), np.repeat(area / 3.0, 3), minlength=n)
        W = adjacency + sp.identity(n, format="csr")
        for _ in range(smoothing_rings):
            norm = W @ varea
            H = (W @ (H * varea)) / norm
            D2 = (W @ (D2 * varea)) / norm
        D = np.sqrt(np.clip(D2, 0.0, None))
        return H + D, H - D
    H = 0.5 * (coef[:, 0] + coef[:, 2])
    D = np.sqrt((0.5 * (coef[:, 0] - coef[:, 2])) ** 2 + coef[:, 1] ** 2)
    return H + D, H - D


def vertex_areas(mesh: trimesh.Trimesh) -> np.ndarray:
    """Barycentric vertex areas (a third of each incident face's area)."""
    area = np.asarray(mesh.area_faces)
    return np.bincount(np.asarray(mesh.faces).ravel(), np.repeat(area / 3.0, 3), minlength=len(mesh.vertices))


def _principal_from_shape_operator(grad: np.ndarray, hess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) from gradient (n, 3) and Hessian (n, 3, 3) of phi: the two tangent eigenvalues of
    S = P H P / |grad phi| (P = I - n n^T). S has the eigenvalue 0 along n, so its trace is
    k1 + k2 and the trace of S² is k1² + k2², and with m = H n both reduce to
    tr S = (tr H - n.m) / |g|, tr S² = (tr H² - 2 |m|² + (n.m)²) / |g|²: closed form, no
    eigen-solver and no 3x3 products (5 ms saved per 45³ grain)."""
    norm = np.linalg.norm(grad, axis=1)
    norm = np.where(norm > 1e-12, norm, 1.0)
    n = grad / norm[:, None]
    m = np.einsum("nij,nj->ni", hess, n)
    nm = np.einsum("ni,ni->n", n, m)
    trace = (np.einsum("nii->n", hess) - nm) / norm
    trace_sq = (np.einsum("nij,nij->n", hess, hess) - 2.0 * np.einsum("ni,ni->n", m, m) + nm ** 2) / norm ** 2
    spread = np.sqrt(np.clip(2.0 * trace_sq - trace ** 2, 0.0, None))
    return 0.5 * (trace + spread), 0.5 * (trace - spread)


def levelset_principal_curvatures_reference(values: np.ndarray, origin: np.ndarray, spacing: float, points: np.ndarray,
                                            sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The library version of :func:`levelset_principal_curvatures`: derivative fields on the
    whole grid (numpy.gradient twice), scipy map_coordinates to the points, numpy eigh. Kept as
    the reference the fast kernel is tested against (11-16 ms per 45³ grain vs ~3 ms)."""
    from scipy import ndimage

    phi = np.asarray(values, float)
    if sigma > 0:
        phi = ndimage.gaussian_filter(phi, sigma, mode="nearest")
    g = np.gradient(phi, spacing)
    coords = ((np.asarray(points, float) - origin) / spacing).T
    grad = np.column_stack([ndimage.map_coordinates(gi, coords, order=1, mode="nearest") for gi in g])
    H = np.zeros((len(grad), 3, 3))
    for i in range(3):
        gi = np.gradient(g[i], spacing, axis=tuple(range(i, 3)))
        gi = [gi] if isinstance(gi, np.ndarray) else list(gi)
        for j, gij in zip(range(i, 3), gi):
            H[:, i, j] = H[:, j, i] = ndimage.map_coordinates(gij, coords, order=1, mode="nearest")
    norm = np.linalg.norm(grad, axis=1)
    norm = np.where(norm > 1e-12, norm, 1.0)
    n = grad / norm[:, None]
    P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    S = P @ H @ P / norm[:, None, None]
    w, vecs = np.linalg.eigh(0.5 * (S + np.transpose(S, (0, 2, 1))))
    along = np.abs(np.einsum("nij,ni->nj", vecs, n))  # |v_j . n|: drop the normal direction
    keep = np.argsort(along, axis=1)[:, :2]
    kk = np.take_along_axis(w, keep, axis=1)
    return kk.max(axis=1), kk.min(axis=1)


def _node_derivatives(phi: np.ndarray, nodes: np.ndarray, spacing: float) -> np.ndarray:
    """Gradient and Hessian of the grid field at integer ``nodes`` (m, 3), packed as (m, 9)
    columns gx, gy, gz, hxx, hyy, hzz, hxy, hxz, hyz, with
    the stencils numpy.gradient gives when applied twice (first derivative (f[i+1] - f[i-1]) / 2h;
    second (f[i+2] - 2 f[i] + f[i-2]) / 4h²; mixed (f[+1,+1] - f[+1,-1] - f[-1,+1] + f[-1,-1]) / 4h²),
    so in the grid's interior it equals the whole-grid numpy.gradient result. The field is
    edge-padded by two (as map_coordinates' mode='nearest'), so every stencil read is one add on
    a flat index; nodes that close to a face are not used for surface points of a padded grid."""
    padded = np.pad(phi, 2, mode="edge")
    flat = padded.ravel()
    strides = np.array([padded.shape[1] * padded.shape[2], padded.shape[2], 1], np.int64)
    centre = (nodes + 2) @ strides
    step = [int(x) for x in strides]
    f0 = flat[centre]
    out = np.empty((len(nodes), 9))  # gx gy gz, hxx hyy hzz, hxy hxz hyz
    h2 = 4.0 * spacing ** 2
    for i in range(3):
        e = step[i]
        out[:, i] = (flat[centre + e] - flat[centre - e]) / (2.0 * spacing)
        out[:, 3 + i] = (flat[centre + 2 * e] - 2.0 * f0 + flat[centre - 2 * e]) / h2
    for col, (i, j) in zip((6, 7, 8), ((0, 1), (0, 2), (1, 2))):
        e, u = step[i], step[j]
        out[:, col] = (flat[centre + e + u] - flat[centre + e - u] - flat[centre - e + u] + flat[centre - e - u]) / h2
    return out


def _unpack_derivatives(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gradient (n, 3), symmetric Hessian (n, 3, 3)) from the packed (n, 9) columns."""
    hess = np.empty((len(d), 3, 3))
    hess[:, [0, 1, 2], [0, 1, 2]] = d[:, 3:6]
    hess[:, 0, 1] = hess[:, 1, 0] = d[:, 6]
    hess[:, 0, 2] = hess[:, 2, 0] = d[:, 7]
    hess[:, 1, 2] = hess[:, 2, 1] = d[:, 8]
    return d[:, :3], hess


def levelset_principal_curvatures(values: np.ndarray, origin: np.ndarray, spacing: float, points: np.ndarray,
                                  sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) at ``points`` from a signed-distance grid (phi < 0 inside): the eigenvalues of the
    shape operator P H P / |grad phi| (P = I - n n^T, H the Hessian of phi), with gradient and
    Hessian by central differences of the field Gaussian-smoothed by ``sigma`` voxels (scipy),
    trilinearly interpolated to the points.

    Far more robust than mesh-based estimates on marching-cubes meshes, whose vertex normals carry
    staircase noise that short edges amplify into spurious curvature.

    Why a hand-written kernel: the library route (numpy.gradient on the whole grid, nine scipy
    map_coordinates calls, numpy eigh; :func:`levelset_principal_curvatures_reference`) took
    11-16 ms per 45³ grain, the largest part of roundness. The derivatives are only needed at the
    8 corners of the cells holding points (about a tenth of the grid), and the tangent eigenvalues
    have a closed form; same stencils, same interpolation, equal to the reference to rounding in
    the grid's interior (tests/test_descriptors.py). Measured in benchmarks/descriptor_speed.py.
    """
    from scipy import ndimage

    phi = np.asarray(values, float)
    if sigma > 0:
        phi = ndimage.gaussian_filter(phi, sigma, mode="nearest")
    u = (np.asarray(points, float) - origin) / spacing
    strides = np.array([phi.shape[1] * phi.shape[2], phi.shape[2], 1], np.int64)
    on_edge = _edge_interpolation(u, phi.shape, strides)
    if on_edge is not None:
        # marching-cubes vertices lie on grid edges: two nodes each, no 8-corner weights
        keys, w, starts = on_edge
    else:
        base = np.clip(np.floor(u).astype(np.int64), 0, np.array(phi.shape) - 2)
        frac = np.clip(u - base, 0.0, 1.0)
        corner_offsets = np.array([i * strides[0] + j * strides[1] + k * strides[2]
                                   for i in (0, 1) for j in (0, 1) for k in (0, 1)], np.int64)
        keys = (base @ strides)[:, None] + corner_offsets[None]
        wx = np.column_stack([1.0 - frac[:, 0], frac[:, 0]])
        wy = np.column_stack([1.0 - frac[:, 1], frac[:, 1]])
        wz = np.column_stack([1.0 - frac[:, 2], frac[:, 2]])
        w = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(len(u), 8)
        # only corners with weight (a quarter of the nodes to differentiate and of the values to gather)
        weighted = w > 1e-12
        keys, w = keys[weighted], w[weighted]
        starts = np.r_[0, np.cumsum(weighted.sum(axis=1))[:-1]]
    # the nodes involved, numbered once each (a mask on the grid: no sort)
    used = np.zeros(phi.size, bool)
    used[keys] = True
    unique = np.flatnonzero(used)
    number = np.cumsum(used) - 1
    at_nodes = _node_derivatives(phi, np.column_stack(np.unravel_index(unique, phi.shape)), spacing)
    at_points = np.add.reduceat(at_nodes[number[keys]] * w[:, None], starts, axis=0)
    grad, hess = _unpack_derivatives(at_points)
    return _principal_from_shape_operator(grad, hess)


def _edge_interpolation(u: np.ndarray, shape: tuple[int, int, int], strides: np.ndarray, eps: float = 1e-9):
    """(flat node keys, weights, start of each point's run) for trilinear interpolation when every
    point (grid coordinates ``u``) has at most one non-integer coordinate, as marching-cubes
    vertices do: the two end nodes of its edge, weights 1 - f and f. None otherwise."""
    nearest = np.rint(u)
    fractional = np.abs(u - nearest) > eps
    if np.any(fractional.sum(axis=1) > 1):
        return None
    axis = np.argmax(fractional, axis=1)
    rows = np.arange(len(u))
    lo = nearest.astype(np.int64)
    lo[rows, axis] = np.floor(u[rows, axis]).astype(np.int64)
    lo = np.clip(lo, 0, np.array(shape) - 1)
    f = np.where(fractional[rows, axis], u[rows, axis] - lo[rows, axis], 0.0)
    if np.any(lo[rows, axis] + (f > 0) > np.array(shape)[axis] - 1):
        return None  # an edge leaving the grid: use the general path
    k0 = lo @ strides
    keys = np.column_stack([k0, k0 + strides[axis]]).ravel()
    w = np.column_stack([1.0 - f, f]).ravel()
    keep = w > 1e-12
    counts = keep.reshape(-1, 2).sum(axis=1)
    return keys[keep], w[keep], np.r_[0, np.cumsum(counts)[:-1]]
