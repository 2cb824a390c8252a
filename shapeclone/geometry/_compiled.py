"""Compiled (numba) face loops behind ``inertia.mesh_integrals`` and ``inertia.batch_volume_area``.

Kept apart so that importing the core does not import numba: ``inertia`` imports this module on
first use. Each is tested equal to trimesh in tests/test_shape.py and tests/test_polish_qc.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _eberly(w0, w1, w2):
    """Eberly's per-triangle subexpressions of one coordinate: f1, f2, f3, g0, g1, g2."""
    t0 = w0 + w1
    f1 = t0 + w2
    t1 = w0 * w0
    t2 = t1 + w1 * t0
    f2 = t2 + w2 * f1
    f3 = w0 * t1 + w1 * t2 + w2 * f2
    return f1, f2, f3, f2 + w0 * (f1 + w0), f2 + w1 * (f1 + w1), f2 + w2 * (f1 + w2)


@njit(cache=True)
def mesh_sums(V, F, shift):
    """The divergence-theorem sums of D. Eberly, "Polyhedral Mass Properties (Revisited)" (2002),
    about ``shift``: [Σ d0 f1x, Σ d0 f2x, Σ d1 f2y, Σ d2 f2z, Σ d0 f3x, Σ d1 f3y, Σ d2 f3z,
    Σ d0 (y g)x, Σ d1 (z g)y, Σ d2 (x g)z, Σ |d|] with d the triangles' doubled-area normals."""
    out = np.zeros(11)
    for f in range(F.shape[0]):
        x0, y0, z0 = V[F[f, 0], 0] - shift[0], V[F[f, 0], 1] - shift[1], V[F[f, 0], 2] - shift[2]
        x1, y1, z1 = V[F[f, 1], 0] - shift[0], V[F[f, 1], 1] - shift[1], V[F[f, 1], 2] - shift[2]
        x2, y2, z2 = V[F[f, 2], 0] - shift[0], V[F[f, 2], 1] - shift[1], V[F[f, 2], 2] - shift[2]
        ax, ay, az = x1 - x0, y1 - y0, z1 - z0
        bx, by, bz = x2 - x0, y2 - y0, z2 - z0
        d0 = ay * bz - az * by
        d1 = az * bx - ax * bz
        d2 = ax * by - ay * bx
        f1x, f2x, f3x, g0x, g1x, g2x = _eberly(x0, x1, x2)
        _f1y, f2y, f3y, g0y, g1y, g2y = _eberly(y0, y1, y2)
        _f1z, f2z, f3z, g0z, g1z, g2z = _eberly(z0, z1, z2)
        out[0] += d0 * f1x
        out[1] += d0 * f2x
        out[2] += d1 * f2y
        out[3] += d2 * f2z
        out[4] += d0 * f3x
        out[5] += d1 * f3y
        out[6] += d2 * f3z
        out[7] += d0 * (y0 * g0x + y1 * g1x + y2 * g2x)
        out[8] += d1 * (z0 * g0y + z1 * g1y + z2 * g2y)
        out[9] += d2 * (x0 * g0z + x1 * g1z + x2 * g2z)
        out[10] += np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return out


@njit(cache=True)
def batch_volume_area_sums(V, F):
    """(volumes, areas) of the surfaces V (k, n, 3) on the faces F, accumulated in float64."""
    k = V.shape[0]
    vol = np.zeros(k)
    area = np.zeros(k)
    for s in range(k):
        acc_v = 0.0
        acc_a = 0.0
        for f in range(F.shape[0]):
            a, b, c = F[f, 0], F[f, 1], F[f, 2]
            x0, y0, z0 = float(V[s, a, 0]), float(V[s, a, 1]), float(V[s, a, 2])
            ux, uy, uz = V[s, b, 0] - x0, V[s, b, 1] - y0, V[s, b, 2] - z0
            wx, wy, wz = V[s, c, 0] - x0, V[s, c, 1] - y0, V[s, c, 2] - z0
            cx = uy * wz - uz * wy
            cy = uz * wx - ux * wz
            cz = ux * wy - uy * wx
            acc_v += cx * x0 + cy * y0 + cz * z0
            acc_a += np.sqrt(cx * cx + cy * cy + cz * cz)
        vol[s] = acc_v / 6.0
        area[s] = 0.5 * acc_a
    return vol, area


@njit(cache=True, inline="always")
def _sq_minus(ux, uy, uz, t, ex, ey, ez):
    """|u - t e|²."""
    qx, qy, qz = ux - t * ex, uy - t * ey, uz - t * ez
    return qx * qx + qy * qy + qz * qz


@njit(cache=True, inline="always")
def _segment_sq(ux, uy, uz, ex, ey, ez):
    """Squared distance from the point at offset u from a segment's start to the segment e."""
    ee = ex * ex + ey * ey + ez * ez
    t = 0.0 if ee == 0.0 else min(max((ux * ex + uy * ey + uz * ez) / ee, 0.0), 1.0)
    return _sq_minus(ux, uy, uz, t, ex, ey, ez)


@njit(cache=True, inline="always")
def _point_triangle_sq_distance(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Squared distance from p to the triangle abc: the closest point found by the Voronoi region
    of p (vertex, edge or face), as in C. Ericson, Real-Time Collision Detection (2005), 5.1.5."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:  # vertex a
        return _sq_minus(apx, apy, apz, 0.0, abx, aby, abz)
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:  # vertex b
        return _sq_minus(bpx, bpy, bpz, 0.0, abx, aby, abz)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge ab (d1 - d3 = |ab|²)
        return _sq_minus(apx, apy, apz, d1 / (d1 - d3), abx, aby, abz)
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:  # vertex c
        return _sq_minus(cpx, cpy, cpz, 0.0, acx, acy, acz)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge ac
        return _sq_minus(apx, apy, apz, d2 / (d2 - d6), acx, acy, acz)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge bc
        return _sq_minus(bpx, bpy, bpz, (d4 - d3) / ((d4 - d3) + (d5 - d6)), cx - bx, cy - by, cz - bz)
    denom = va + vb + vc  # face: p minus its projection onto the plane
    if denom <= 0.0:  # a degenerate (zero-area) triangle with p in no edge region: its nearest edge
        return min(
            _segment_sq(apx, apy, apz, abx, aby, abz),
            _segment_sq(apx, apy, apz, acx, acy, acz),
            _segment_sq(bpx, bpy, bpz, cx - bx, cy - by, cz - bz),
        )
    v = vb / denom
    w = vc / denom
    qx, qy, qz = apx - v * abx - w * acx, apy - v * aby - w * acy, apz - v * abz - w * acz
    return qx * qx + qy * qy + qz * qz


@njit(cache=True, inline="always")
def _grid_span(a, b, c, grow, origin, inv, n):
    """(first, last) grid index along one axis whose node lies within [min(a, b, c) - grow,
    max(a, b, c) + grow], clipped to 0..n-1 (first > last when none does)."""
    first = max(int(np.ceil((min(a, b, c) - grow - origin) * inv)), 0)
    last = min(int(np.floor((max(a, b, c) + grow - origin) * inv)), n - 1)
    return first, last


@njit(cache=True)
def narrow_band_sq_distances(V, F, origin, spacing, nx, ny, nz, radius):
    """(nx, ny, nz) squared distance from each grid point origin + spacing (i, j, k) to the
    nearest triangle of (V, F), exact wherever that distance is <= ``radius``; inf where no
    triangle lies within ``radius`` (larger values may also appear there, from triangles whose
    box reached the point). Each triangle visits the grid points of its bounding box grown by
    ``radius``, skipping those farther than ``radius`` from its plane or from the best so far."""
    out = np.full((nx, ny, nz), np.inf)
    r2 = radius * radius
    inv = 1.0 / spacing
    for f in range(F.shape[0]):
        ax, ay, az = V[F[f, 0], 0], V[F[f, 0], 1], V[F[f, 0], 2]
        bx, by, bz = V[F[f, 1], 0], V[F[f, 1], 1], V[F[f, 1], 2]
        cx, cy, cz = V[F[f, 2], 0], V[F[f, 2], 1], V[F[f, 2], 2]
        i0, i1 = _grid_span(ax, bx, cx, radius, origin[0], inv, nx)
        j0, j1 = _grid_span(ay, by, cy, radius, origin[1], inv, ny)
        k0, k1 = _grid_span(az, bz, cz, radius, origin[2], inv, nz)
        # unit normal for the plane test (a zero-area triangle skips it)
        nxv = (by - ay) * (cz - az) - (bz - az) * (cy - ay)
        nyv = (bz - az) * (cx - ax) - (bx - ax) * (cz - az)
        nzv = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        nn = np.sqrt(nxv * nxv + nyv * nyv + nzv * nzv)
        plane = nn > 0.0
        if plane:
            nxv, nyv, nzv = nxv / nn, nyv / nn, nzv / nn
        for i in range(i0, i1 + 1):
            px = origin[0] + spacing * i
            for j in range(j0, j1 + 1):
                py = origin[1] + spacing * j
                for k in range(k0, k1 + 1):
                    pz = origin[2] + spacing * k
                    best = out[i, j, k]
                    if plane:
                        h = (px - ax) * nxv + (py - ay) * nyv + (pz - az) * nzv
                        h2 = h * h
                        if h2 > r2 or h2 >= best:
                            continue
                    d2 = _point_triangle_sq_distance(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz)
                    if d2 < best:
                        out[i, j, k] = d2
    return out


@njit(cache=True)
def _lower_envelope_1d(f, n, out, arg, v, z):
    """Squared distance transform of one line: out[q] = min_p (q - p)² + f[p] and its argmin,
    by the lower envelope of parabolas (P. Felzenszwalb and D. Huttenlocher, "Distance
    Transforms of Sampled Functions", Theory of Computing 8, 2012). Samples with f = inf are
    skipped; a line with none finite stays inf (arg -1). ``v`` and ``z`` are scratch."""
    k = -1
    for q in range(n):
        if f[q] == np.inf:
            continue
        if k < 0:
            k = 0
            v[0] = q
            z[0] = -np.inf
            z[1] = np.inf
            continue
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            out[q] = np.inf
            arg[q] = -1
        return
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        d = q - v[k]
        out[q] = d * d + f[v[k]]
        arg[q] = v[k]


@njit(cache=True)
def extend_beyond_band(phi, in_band, spacing):
    """Fill ``phi`` (float64, valid where ``in_band``, its sign already set everywhere by a
    first pass: any value, only its sign is read) beyond the band with sign * (|phi(q)| + |p - q|),
    q the band point nearest p: the exact Euclidean feature transform of the band by three
    separable passes of the lower envelope of parabolas (scipy.ndimage.distance_transform_edt's
    transform, which took ~5 ms per 45³ grid, here ~1.5 ms; tested to give the same distances).
    Returns the filled copy."""
    nx, ny, nz = phi.shape
    n = max(nx, ny, nz)
    f = np.empty(n)
    out = np.empty(n)
    arg = np.empty(n, np.int64)
    v = np.empty(n, np.int64)
    z = np.empty(n + 1)
    g = np.empty((nx, ny, nz))
    fi = np.empty((nx, ny, nz), np.int64)
    fj = np.empty((nx, ny, nz), np.int64)
    # pass 1, along x: nearest band point on the line
    for j in range(ny):
        for k in range(nz):
            for i in range(nx):
                f[i] = 0.0 if in_band[i, j, k] else np.inf
            _lower_envelope_1d(f, nx, out, arg, v, z)
            for i in range(nx):
                g[i, j, k] = out[i]
                fi[i, j, k] = arg[i]
    # pass 2, along y: carry the x feature of the winning sample
    ti = np.empty(n, np.int64)
    for i in range(nx):
        for k in range(nz):
            for j in range(ny):
                f[j] = g[i, j, k]
                ti[j] = fi[i, j, k]
            _lower_envelope_1d(f, ny, out, arg, v, z)
            for j in range(ny):
                g[i, j, k] = out[j]
                if arg[j] >= 0:
                    fi[i, j, k] = ti[arg[j]]
                    fj[i, j, k] = arg[j]
                else:
                    fi[i, j, k] = -1
                    fj[i, j, k] = -1
    # pass 3, along z: the feature itself; fill the far points
    res = phi.copy()
    tj = np.empty(n, np.int64)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                f[k] = g[i, j, k]
                ti[k] = fi[i, j, k]
                tj[k] = fj[i, j, k]
            _lower_envelope_1d(f, nz, out, arg, v, z)
            for k in range(nz):
                if in_band[i, j, k] or arg[k] < 0:
                    continue
                q = phi[ti[arg[k]], tj[arg[k]], arg[k]]
                d = abs(q) + spacing * np.sqrt(out[k])
                res[i, j, k] = -d if phi[i, j, k] < 0 else d
    return res


@njit(cache=True)
def scanline_parity(V, F, origin, spacing, nx, ny, nz):
    """(inside (nx, ny, nz), suspect (nx, ny)): ray parity along the grid's z lines. Each triangle
    is projected onto the xy plane; every z line through its projection's interior crosses it once,
    at the z of its barycentric combination, and flips the parity of the nodes above. A line
    within 1e-7 spacings of a projected edge or vertex (a graze, or a hit on a shared edge that
    both triangles might count), through a triangle seen edge-on, or with an odd number of
    crossings, is marked suspect: its nodes need another test."""
    flips = np.zeros((nx, ny, nz + 1), np.uint8)
    count = np.zeros((nx, ny), np.int64)
    suspect = np.zeros((nx, ny), np.bool_)
    inv = 1.0 / spacing
    eps = 1e-7 * spacing
    for f in range(F.shape[0]):
        ax, ay, az = V[F[f, 0], 0], V[F[f, 0], 1], V[F[f, 0], 2]
        bx, by, bz = V[F[f, 1], 0], V[F[f, 1], 1], V[F[f, 1], 2]
        cx, cy, cz = V[F[f, 2], 0], V[F[f, 2], 1], V[F[f, 2], 2]
        i0, i1 = _grid_span(ax, bx, cx, eps, origin[0], inv, nx)
        j0, j1 = _grid_span(ay, by, cy, eps, origin[1], inv, ny)
        if i0 > i1 or j0 > j1:
            continue
        area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        lab = np.sqrt((bx - ax) ** 2 + (by - ay) ** 2)
        lbc = np.sqrt((cx - bx) ** 2 + (cy - by) ** 2)
        lca = np.sqrt((ax - cx) ** 2 + (ay - cy) ** 2)
        longest = max(lab, lbc, lca)
        if abs(area2) <= eps * longest:  # seen edge-on: lines on its projected segment lie in its plane
            _mark_edge_on(suspect, ax, ay, bx, by, cx, cy, lab, lbc, longest, i0, i1, j0, j1, origin, spacing, eps)
            continue
        sign = 1.0 if area2 > 0.0 else -1.0
        for i in range(i0, i1 + 1):
            px = origin[0] + spacing * i
            for j in range(j0, j1 + 1):
                py = origin[1] + spacing * j
                # twice the signed areas of p with each edge: the barycentric weights of c, a, b
                wc = sign * ((bx - ax) * (py - ay) - (by - ay) * (px - ax))
                wa = sign * ((cx - bx) * (py - by) - (cy - by) * (px - bx))
                wb = sign * ((ax - cx) * (py - cy) - (ay - cy) * (px - cx))
                if wa < -eps * lbc or wb < -eps * lca or wc < -eps * lab:
                    continue
                if wa <= eps * lbc or wb <= eps * lca or wc <= eps * lab:
                    suspect[i, j] = True
                    continue
                z = (wa * az + wb * bz + wc * cz) / (sign * area2)
                k = int(np.ceil((z - origin[2]) * inv))
                k = min(max(k, 0), nz)
                flips[i, j, k] ^= 1
                count[i, j] += 1
    return _parity_inside(flips, count, suspect, nx, ny, nz), suspect


@njit(cache=True)
def _mark_edge_on(suspect, ax, ay, bx, by, cx, cy, lab, lbc, longest, i0, i1, j0, j1, origin, spacing, eps):
    """Mark the z lines within ``eps`` of an edge-on triangle's projected (longest) edge as suspect."""
    for i in range(i0, i1 + 1):
        px = origin[0] + spacing * i
        for j in range(j0, j1 + 1):
            py = origin[1] + spacing * j
            if longest == 0.0:
                near = abs(px - ax) <= eps and abs(py - ay) <= eps
            else:
                # distance from p to the longest projected edge's segment
                if longest == lab:
                    ux, uy, vx, vy = ax, ay, bx, by
                elif longest == lbc:
                    ux, uy, vx, vy = bx, by, cx, cy
                else:
                    ux, uy, vx, vy = cx, cy, ax, ay
                dx, dy = vx - ux, vy - uy
                s = ((px - ux) * dx + (py - uy) * dy) / (longest * longest)
                s = min(max(s, 0.0), 1.0)
                qx, qy = ux + s * dx - px, uy + s * dy - py
                near = qx * qx + qy * qy <= eps * eps
            if near:
                suspect[i, j] = True


@njit(cache=True)
def _parity_inside(flips, count, suspect, nx, ny, nz):
    """Inside flags from the per-line parity flips; a line with an odd crossing count is suspect."""
    inside = np.zeros((nx, ny, nz), np.bool_)
    for i in range(nx):
        for j in range(ny):
            if count[i, j] & 1:
                suspect[i, j] = True
            p = 0
            for k in range(nz):
                p ^= flips[i, j, k]
                inside[i, j, k] = p == 1
    return inside
