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

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once

sp = module("scipy.sparse")
trimesh = module("trimesh")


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


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle, from 1-D coordinate columns (trimesh's ``area_faces`` gathers (n, 3, 3)
    triangles and hashes the mesh for its cache: 0.8 vs 0.1 ms on an 8 700-face grain)."""
    V = np.asarray(vertices, float)
    corners = np.ascontiguousarray(np.asarray(faces, np.int64).T)
    x, y, z = ([np.ascontiguousarray(V[:, k])[corners[j]] for j in range(3)] for k in range(3))
    ux, uy, uz = x[1] - x[0], y[1] - y[0], z[1] - z[0]
    vx, vy, vz = x[2] - x[0], y[2] - y[0], z[2] - z[0]
    return 0.5 * np.sqrt((uy * vz - uz * vy) ** 2 + (uz * vx - ux * vz) ** 2 + (ux * vy - uy * vx) ** 2)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Barycentric vertex areas (a third of each incident face's area)."""
    faces = np.asarray(faces)
    area = triangle_areas(vertices, faces)
    return np.bincount(faces.ravel(), np.repeat(area / 3.0, 3), minlength=len(vertices))


def levelset_principal_curvatures_reference(
    values: np.ndarray, origin: np.ndarray, spacing: float, points: np.ndarray, sigma: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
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


def levelset_principal_curvatures(
    values: np.ndarray, origin: np.ndarray, spacing: float, points: np.ndarray, sigma: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) at ``points`` from a signed-distance grid (phi < 0 inside): the eigenvalues of the
    shape operator P H P / |grad phi| (P = I - n n^T, H the Hessian of phi), with gradient and
    Hessian by central differences of the field Gaussian-smoothed by ``sigma`` voxels (scipy),
    trilinearly interpolated to the points.

    Far more robust than mesh-based estimates on marching-cubes meshes, whose vertex normals carry
    staircase noise that short edges amplify into spurious curvature.

    Why a hand-written kernel: the library route (numpy.gradient on the whole grid, nine scipy
    map_coordinates calls, numpy eigh; :func:`levelset_principal_curvatures_reference`) took
    11-16 ms per 45³ grain, the largest part of roundness, and a numpy version restricted to the
    cells holding the points still 2.5 ms. The derivatives are only needed at the corners of
    those cells and the tangent eigenvalues have a closed form, so one compiled pass over the
    points does it (:func:`grains.descriptors.kernels.levelset_curvatures_at`, ~0.2 ms); same
    stencils, same interpolation, equal to the reference to rounding in the grid's interior
    (tests/test_descriptors.py). Measured in benchmarks/descriptor_speed.py.
    """
    from scipy import ndimage

    from .kernels import levelset_curvatures_at

    phi = np.asarray(values, float)
    points = np.ascontiguousarray(points, dtype=float)
    origin = np.asarray(origin, float)
    if sigma > 0:
        phi = ndimage.gaussian_filter(phi, sigma, mode="nearest")
    return levelset_curvatures_at(np.ascontiguousarray(phi), origin, float(spacing), points)


def linear_extension(values: np.ndarray, cells: int) -> np.ndarray:
    """``values`` padded by ``cells`` nodes per side, continued linearly along each axis it leaves
    (each axis's term added, as ``kernels._extrapolated`` does node by node)."""
    phi = np.asarray(values, float)
    idx = [np.arange(-cells, n + cells) for n in phi.shape]
    clamped = [np.clip(i, 0, n - 1) for i, n in zip(idx, phi.shape)]
    nodes = np.meshgrid(*clamped, indexing="ij")
    out = phi[tuple(nodes)].copy()
    for axis, (i, c) in enumerate(zip(idx, clamped)):
        beyond = i - c
        inner = np.where(beyond > 0, c - 1, np.where(beyond < 0, c + 1, c))
        shape = [1, 1, 1]
        shape[axis] = -1
        other = list(nodes)
        other[axis] = np.broadcast_to(inner.reshape(shape), out.shape)
        out += np.abs(beyond).reshape(shape) * (phi[tuple(nodes)] - phi[tuple(other)])
    return out


def level_curvatures_reference(
    values: np.ndarray, origin: np.ndarray, spacing: float, level: float, extend: int, width: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The library version of ``kernels.level_curvatures`` (the reference it is tested against): the
    field extended by ``extend`` + 1 nodes (:func:`linear_extension`), whole-grid numpy differences,
    the band's nodes, numpy eigh of the shape operator, the coarea tent area."""
    h = float(spacing)
    phi = linear_extension(values, extend + 1)
    inner = (slice(1, -1),) * 3
    d = {}
    for a in range(3):
        up, down = np.roll(phi, -1, axis=a), np.roll(phi, 1, axis=a)
        d[(a,)] = ((up - down) / (2 * h))[inner]
        d[(a, a)] = ((up - 2 * phi + down) / h**2)[inner]
    for a, b in ((0, 1), (0, 2), (1, 2)):
        r = [[np.roll(np.roll(phi, -sa, axis=a), -sb, axis=b) for sb in (1, -1)] for sa in (1, -1)]
        d[(a, b)] = ((r[0][0] - r[0][1] - r[1][0] + r[1][1]) / (4 * h * h))[inner]
    gap = phi[inner] - level
    band = np.abs(gap) < width * h
    ijk = np.argwhere(band)
    g = np.stack([d[(a,)][band] for a in range(3)], axis=1)
    H = np.stack([d[tuple(sorted((a, b)))][band] for a in range(3) for b in range(3)], axis=1).reshape(-1, 3, 3)
    norm = np.linalg.norm(g, axis=1)
    n = g / np.where(norm > 1e-12, norm, 1.0)[:, None]
    Pm = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    w, vecs = np.linalg.eigh(Pm @ H @ Pm / np.where(norm > 1e-12, norm, 1.0)[:, None, None])
    keep = np.argsort(np.abs(np.einsum("nij,ni->nj", vecs, n)), axis=1)[:, :2]
    k1 = np.take_along_axis(w, keep, axis=1).max(axis=1)
    nodes = np.asarray(origin, float) + (ijk - extend) * h
    area = h * h * norm * (1.0 - np.abs(gap[band]) / (width * h)) / width
    return nodes, k1, gap[band], area
