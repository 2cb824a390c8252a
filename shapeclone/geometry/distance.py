"""Compiled (numba) exact point-triangle queries: nearest distance through a bounding-volume
hierarchy, inside tests by the generalized winding number, and ray crossings.

Kept apart so that importing the core does not import numba: ``levelset`` imports this module on
first use. Tested against trimesh's exact ``proximity.signed_distance`` and ray queries in
tests/test_distance.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._compiled import _point_triangle_sq_distance, scanline_parity

_LEAF = 4


@njit(cache=True)
def build_bvh(V, F):
    """A bounding-volume hierarchy of the triangles: (lo, hi, child, start, count, order).

    Node n's box is lo[n]..hi[n]; an inner node's children are child[n] and child[n] + 1, a leaf
    (child[n] < 0) holds triangles order[start[n]:start[n] + count[n]]. Split at the median
    centroid along the box's longest axis."""
    m = F.shape[0]
    tlo = np.empty((m, 3))
    thi = np.empty((m, 3))
    cen = np.empty((m, 3))
    for f in range(m):
        for d in range(3):
            a, b, c = V[F[f, 0], d], V[F[f, 1], d], V[F[f, 2], d]
            tlo[f, d] = min(a, b, c)
            thi[f, d] = max(a, b, c)
            cen[f, d] = (a + b + c) / 3.0
    cap = 2 * max(m, 1)
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    child = np.full(cap, -1, np.int64)
    start = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    order = np.arange(m)
    start[0], count[0] = 0, m
    n_nodes = 1
    stack = np.empty(cap, np.int64)
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        n = stack[top]
        s, c = start[n], count[n]
        for d in range(3):
            lo[n, d] = np.inf
            hi[n, d] = -np.inf
        for t in range(s, s + c):
            for d in range(3):
                lo[n, d] = min(lo[n, d], tlo[order[t], d])
                hi[n, d] = max(hi[n, d], thi[order[t], d])
        if c <= _LEAF:
            continue
        axis = 0
        for d in range(1, 3):
            if hi[n, d] - lo[n, d] > hi[n, axis] - lo[n, axis]:
                axis = d
        seg = order[s : s + c]
        order[s : s + c] = seg[np.argsort(cen[seg, axis], kind="mergesort")]
        half = c // 2
        child[n] = n_nodes
        start[n_nodes], count[n_nodes] = s, half
        start[n_nodes + 1], count[n_nodes + 1] = s + half, c - half
        stack[top] = n_nodes
        stack[top + 1] = n_nodes + 1
        top += 2
        n_nodes += 2
    return lo[:n_nodes], hi[:n_nodes], child[:n_nodes], start[:n_nodes], count[:n_nodes], order


@njit(cache=True, inline="always")
def _box_sq_distance(px, py, pz, lo, hi, n):
    ex = max(lo[n, 0] - px, 0.0, px - hi[n, 0])
    ey = max(lo[n, 1] - py, 0.0, py - hi[n, 1])
    ez = max(lo[n, 2] - pz, 0.0, pz - hi[n, 2])
    return ex * ex + ey * ey + ez * ez


@njit(cache=True)
def _nearest_sq(px, py, pz, best, V, F, lo, hi, child, start, count, order, stack):
    """Squared distance to the nearest triangle, given an upper bound ``best`` (nearer box first)."""
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        n = stack[top]
        if _box_sq_distance(px, py, pz, lo, hi, n) >= best:
            continue
        if child[n] < 0:
            for t in range(start[n], start[n] + count[n]):
                f = order[t]
                d2 = _point_triangle_sq_distance(
                    px,
                    py,
                    pz,
                    V[F[f, 0], 0],
                    V[F[f, 0], 1],
                    V[F[f, 0], 2],
                    V[F[f, 1], 0],
                    V[F[f, 1], 1],
                    V[F[f, 1], 2],
                    V[F[f, 2], 0],
                    V[F[f, 2], 1],
                    V[F[f, 2], 2],
                )
                if d2 < best:
                    best = d2
            continue
        a, b = child[n], child[n] + 1
        if _box_sq_distance(px, py, pz, lo, hi, a) < _box_sq_distance(px, py, pz, lo, hi, b):
            a, b = b, a
        stack[top] = a
        stack[top + 1] = b
        top += 2
    return best


@njit(cache=True, parallel=True)
def exact_beyond_band(V, F, phi, in_band, origin, spacing):
    """``phi`` (float64, exact in the band, signed everywhere, beyond the band an upper bound of
    |distance|, as ``_compiled.extend_beyond_band`` leaves it) with the exact distance beyond
    the band: a nearest-triangle query of the hierarchy under that bound at each point, the
    grid's x slices shared among numba's threads (each point's answer is its own: the result
    does not depend on the thread count)."""
    lo, hi, child, start, count, order = build_bvh(V, F)
    out = phi.copy()
    nx, ny, nz = phi.shape
    for i in prange(nx):
        stack = np.empty(2 * lo.shape[0] + 2, np.int64)
        px = origin[0] + spacing * i
        for j in range(ny):
            py = origin[1] + spacing * j
            for k in range(nz):
                if in_band[i, j, k]:
                    continue
                pz = origin[2] + spacing * k
                u = abs(phi[i, j, k])
                # a hair above the bound so that rounding never drops the nearest triangle
                d = np.sqrt(
                    _nearest_sq(px, py, pz, u * u * (1.0 + 1e-9) + 1e-300, V, F, lo, hi, child, start, count, order, stack)
                )
                out[i, j, k] = -d if phi[i, j, k] < 0 else d
    return out


@njit(cache=True)
def winding_numbers(V, F, P):
    """Generalized winding number of the closed surface (V, F) at each point of P (m, 3): ~1 inside,
    ~0 outside, whatever the triangles' orientation sign (solid angles by A. Van Oosterom and
    J. Strackee, IEEE Trans. Biomed. Eng. 30, 1983)."""
    out = np.zeros(P.shape[0])
    for q in range(P.shape[0]):
        acc = 0.0
        for f in range(F.shape[0]):
            ax, ay, az = V[F[f, 0], 0] - P[q, 0], V[F[f, 0], 1] - P[q, 1], V[F[f, 0], 2] - P[q, 2]
            bx, by, bz = V[F[f, 1], 0] - P[q, 0], V[F[f, 1], 1] - P[q, 1], V[F[f, 1], 2] - P[q, 2]
            cx, cy, cz = V[F[f, 2], 0] - P[q, 0], V[F[f, 2], 1] - P[q, 1], V[F[f, 2], 2] - P[q, 2]
            la = np.sqrt(ax * ax + ay * ay + az * az)
            lb = np.sqrt(bx * bx + by * by + bz * bz)
            lc = np.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
            den = (
                la * lb * lc
                + (ax * bx + ay * by + az * bz) * lc
                + (bx * cx + by * cy + bz * cz) * la
                + (cx * ax + cy * ay + cz * az) * lb
            )
            acc += 2.0 * np.arctan2(det, den)
        out[q] = abs(acc) / (4.0 * np.pi)
    return out


def _parity_along(V, F, origin, spacing, shape, axis):
    """scanline_parity along grid ``axis`` instead of z: (inside, suspect) in the grid's (i, j, k) order."""
    perm = [(axis + 1) % 3, (axis + 2) % 3, axis]
    inside, suspect = scanline_parity(np.ascontiguousarray(V[:, perm]), F, origin[perm], spacing, *(int(shape[d]) for d in perm))
    back = np.argsort(perm)
    return inside.transpose(back), np.expand_dims(suspect, 2).transpose(back)


def grid_occupancy(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float, shape) -> np.ndarray:
    """Inside mask of a closed mesh on the grid: ray parity along the z lines; where a line grazes
    an edge or a vertex, the parity along x, then y, and where all three graze, the winding number."""
    V = np.ascontiguousarray(vertices, dtype=float)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    origin = np.asarray(origin, float)
    inside, suspect = _parity_along(V, F, origin, float(spacing), shape, 2)
    open_ = np.broadcast_to(suspect, inside.shape).copy()
    for axis in (0, 1):
        if not open_.any():
            break
        other, other_suspect = _parity_along(V, F, origin, float(spacing), shape, axis)
        settled = open_ & ~other_suspect
        inside[settled] = other[settled]
        open_ &= ~settled
    if open_.any():
        inside[open_] = points_inside(V, F, origin + spacing * np.argwhere(open_))
    return inside


def points_inside(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Inside test of arbitrary points (winding number > 1/2)."""
    return (
        winding_numbers(
            np.ascontiguousarray(vertices, dtype=float),
            np.ascontiguousarray(faces, dtype=np.int64),
            np.ascontiguousarray(np.reshape(points, (-1, 3)), dtype=float),
        )
        > 0.5
    )


def signed_distance(
    vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, spacing: float, shape, band: float = 2.0, exact: bool = False
) -> np.ndarray:
    """(nx, ny, nz) signed distance (negative inside, float64) of a closed mesh on the grid: exact
    within ``band`` spacings of the surface; beyond, with ``exact`` the exact distance, else
    |phi(q)| + |p - q| for q the nearest band point (an upper bound, exact along straight normals).
    Steps in :func:`shapeclone.geometry.levelset.banded_signed_distance`."""
    from ._compiled import extend_beyond_band, narrow_band_sq_distances

    V = np.ascontiguousarray(vertices, dtype=float)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    origin = np.asarray(origin, float)
    nx, ny, nz = (int(n) for n in shape)
    inside = grid_occupancy(V, F, origin, spacing, shape)
    radius = float(band) * spacing
    d2 = narrow_band_sq_distances(V, F, origin, float(spacing), nx, ny, nz, radius)
    in_band = d2 <= radius * radius
    d = np.sqrt(d2[in_band])
    # a node on the surface has no parity of its own: its winding number says (it is 1/2 there)
    on_surface = d < 1e-7 * spacing
    if on_surface.any():
        flat = np.flatnonzero(in_band.ravel())[on_surface]
        pts = origin + spacing * np.column_stack(np.unravel_index(flat, inside.shape))
        np.put(inside, flat, points_inside(V, F, pts))
    phi = np.where(inside, -1.0, 1.0)
    if not in_band.any():
        return exact_beyond_band(V, F, phi * np.inf, in_band, origin, float(spacing))
    phi[in_band] *= d
    if not in_band.all():
        phi = extend_beyond_band(phi, in_band, float(spacing))
        if exact:
            phi = exact_beyond_band(V, F, phi, in_band, origin, float(spacing))
    return phi


@njit(cache=True, inline="always")
def _slab(o, inv, d, lo, hi, t0, t1):
    """The ray's parameter interval [t0, t1] clipped to one axis' slab lo..hi (t0 > t1: missed)."""
    if d == 0.0:
        return (t0, t1) if lo <= o <= hi else (1.0, 0.0)
    a, b = (lo - o) * inv, (hi - o) * inv
    if a > b:
        a, b = b, a
    return max(t0, a), min(t1, b)


@njit(cache=True, inline="always")
def _ray_triangle(ox, oy, oz, dx, dy, dz, V, F, f, tol):
    """Moller-Trumbore: t > 0 where the ray meets triangle f (grown by ``tol`` in u, v), else -1."""
    ax, ay, az = V[F[f, 0], 0], V[F[f, 0], 1], V[F[f, 0], 2]
    e1x, e1y, e1z = V[F[f, 1], 0] - ax, V[F[f, 1], 1] - ay, V[F[f, 1], 2] - az
    e2x, e2y, e2z = V[F[f, 2], 0] - ax, V[F[f, 2], 1] - ay, V[F[f, 2], 2] - az
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return -1.0
    inv = 1.0 / det
    tx, ty, tz = ox - ax, oy - ay, oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < -tol or u > 1.0 + tol:
        return -1.0
    qx, qy, qz = ty * e1z - tz * e1y, tz * e1x - tx * e1z, tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < -tol or u + v > 1.0 + tol:
        return -1.0
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t > 0.0 else -1.0


@njit(cache=True)
def ray_hits(V, F, O, D, first):
    """Per ray origin O[r] + t D[r], t > 0 (Moller-Trumbore, float64): the number of triangles
    crossed, or with ``first`` the smallest t (inf where it misses). For ``first`` the triangles
    grow by 1e-9 of their size, so that a ray through a shared edge or vertex never slips between
    its triangles by rounding (a count would count such a ray twice instead).

    Through the bounding-volume hierarchy of :func:`build_bvh`, its boxes grown by 1e-7 of the
    mesh's extent so that rounding in the slab test never drops a triangle the test would meet;
    with ``first``, a box beyond the nearest hit so far is skipped."""
    out = np.zeros(O.shape[0]) if not first else np.full(O.shape[0], np.inf)
    if F.shape[0] == 0:
        return out
    tol = 1e-9 if first else 0.0
    lo, hi, child, start, count, order = build_bvh(V, F)
    ext = max(hi[0, 0] - lo[0, 0], hi[0, 1] - lo[0, 1], hi[0, 2] - lo[0, 2])
    pad = 1e-7 * ext + 1e-300
    stack = np.empty(2 * lo.shape[0] + 2, np.int64)
    for r in range(O.shape[0]):
        ox, oy, oz = O[r, 0], O[r, 1], O[r, 2]
        dx, dy, dz = D[r, 0], D[r, 1], D[r, 2]
        ix = 1.0 / dx if dx != 0.0 else 0.0
        iy = 1.0 / dy if dy != 0.0 else 0.0
        iz = 1.0 / dz if dz != 0.0 else 0.0
        best = out[r]  # inf with first; unused for a count
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            n = stack[top]
            t0, t1 = _slab(ox, ix, dx, lo[n, 0] - pad, hi[n, 0] + pad, 0.0, best if first else np.inf)
            if t0 > t1:
                continue
            t0, t1 = _slab(oy, iy, dy, lo[n, 1] - pad, hi[n, 1] + pad, t0, t1)
            if t0 > t1:
                continue
            t0, t1 = _slab(oz, iz, dz, lo[n, 2] - pad, hi[n, 2] + pad, t0, t1)
            if t0 > t1:
                continue
            if child[n] >= 0:
                stack[top] = child[n]
                stack[top + 1] = child[n] + 1
                top += 2
                continue
            for k in range(start[n], start[n] + count[n]):
                t = _ray_triangle(ox, oy, oz, dx, dy, dz, V, F, order[k], tol)
                if t < 0.0:
                    continue
                if first:
                    if t < best:
                        best = t
                else:
                    out[r] += 1.0
        if first:
            out[r] = best
    return out
