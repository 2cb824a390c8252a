"""Compiled (numba) kernels for the two hot loops of roundness, each tested against the library
route it replaces (tests/test_descriptors.py) and timed in benchmarks/descriptor_speed.py.

Why compiled: with numpy, both are a chain of ~100 small array operations per grain whose
per-call overhead, not arithmetic, sets the time (measured per 45³ snow grain: curvature at the
4 400 marching-cubes vertices 2.5 ms, the inscribed-sphere climb 2.5 ms with scipy's cKDTree,
whose nearest-neighbour query from deep inside a near-spherical surface visits most leaves).
One pass over the points in compiled code does the same arithmetic in a few hundred microseconds.

- :func:`levelset_curvatures_at` — principal curvatures of a (smoothed) level set at arbitrary
  points: central-difference gradient and Hessian at the 8 corner nodes of each point's cell
  (the stencils numpy.gradient gives applied twice; indices clamped to the grid, as an
  edge-padded array), trilinear interpolation, and the shape operator's two tangent
  eigenvalues in closed form. The reference is ``curvature.levelset_principal_curvatures_reference``
  (numpy.gradient + scipy map_coordinates + numpy eigh).
- :func:`level_curvatures` — the nodes next to a level of a (smoothed) level set, each with the
  largest principal curvature of its own level (the same stencils at the node) and the area of
  the level it stands for; roundness samples its grown level there.
- :func:`pattern_search_inscribed` — the pattern search of ``roundness.levelset_mesh_inscribed_radius``
  on the exact nearest-vertex distance, by brute force over only the vertices that can be nearest
  to a trial point (those within d(centre) + 2·|trial offset| of the centre); the reference is the
  same climb on scipy's cKDTree.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from shapeclone.geometry._compiled import _point_triangle_sq_distance

# the 26 neighbour offsets of the pattern search
NEIGHBOURS_26 = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)], float)


@njit(cache=True, inline="always")
def _clamp(i, n):
    return min(max(i, 0), n - 1)


@njit(cache=True)
def _add_node_derivatives(phi, i, j, k, h, w, acc):
    """acc += w * (gx, gy, gz, hxx, hyy, hzz, hxy, hxz, hyz) at node (i, j, k)."""
    nx, ny, nz = phi.shape
    im1, ip1, im2, ip2 = _clamp(i - 1, nx), _clamp(i + 1, nx), _clamp(i - 2, nx), _clamp(i + 2, nx)
    jm1, jp1, jm2, jp2 = _clamp(j - 1, ny), _clamp(j + 1, ny), _clamp(j - 2, ny), _clamp(j + 2, ny)
    km1, kp1, km2, kp2 = _clamp(k - 1, nz), _clamp(k + 1, nz), _clamp(k - 2, nz), _clamp(k + 2, nz)
    f0 = phi[i, j, k]
    d1 = 2.0 * h
    d2 = 4.0 * h * h
    acc[0] += w * (phi[ip1, j, k] - phi[im1, j, k]) / d1
    acc[1] += w * (phi[i, jp1, k] - phi[i, jm1, k]) / d1
    acc[2] += w * (phi[i, j, kp1] - phi[i, j, km1]) / d1
    acc[3] += w * (phi[ip2, j, k] - 2.0 * f0 + phi[im2, j, k]) / d2
    acc[4] += w * (phi[i, jp2, k] - 2.0 * f0 + phi[i, jm2, k]) / d2
    acc[5] += w * (phi[i, j, kp2] - 2.0 * f0 + phi[i, j, km2]) / d2
    acc[6] += w * (phi[ip1, jp1, k] - phi[ip1, jm1, k] - phi[im1, jp1, k] + phi[im1, jm1, k]) / d2
    acc[7] += w * (phi[ip1, j, kp1] - phi[ip1, j, km1] - phi[im1, j, kp1] + phi[im1, j, km1]) / d2
    acc[8] += w * (phi[i, jp1, kp1] - phi[i, jp1, km1] - phi[i, jm1, kp1] + phi[i, jm1, km1]) / d2


@njit(cache=True)
def levelset_curvatures_at(phi, origin, spacing, points, snap=1e-9):
    """(k1, k2) of the field ``phi`` (phi < 0 inside) at ``points`` (n, 3): trilinear interpolation
    of the node derivatives (coordinates within ``snap`` of an integer grid coordinate are taken
    as on it, so a marching-cubes vertex reads the two nodes of its edge), then the shape
    operator S = P H P / |grad phi| (P = I - n n^T): tr S = (tr H - n.Hn) / |g| and
    tr S² = (tr H² - 2 |Hn|² + (n.Hn)²) / |g|² give its two tangent eigenvalues."""
    n = points.shape[0]
    shape = phi.shape
    k1 = np.empty(n)
    k2 = np.empty(n)
    acc = np.empty(9)
    base = np.empty(3, np.int64)
    frac = np.empty(3)
    for p in range(n):
        for a in range(3):
            u = (points[p, a] - origin[a]) / spacing
            r = np.rint(u)
            if abs(u - r) <= snap:
                u = r
            b = int(np.floor(u))
            b = min(max(b, 0), shape[a] - 2)
            f = u - b
            frac[a] = min(max(f, 0.0), 1.0)
            base[a] = b
        acc[:] = 0.0
        for ci in range(2):
            wx = frac[0] if ci else 1.0 - frac[0]
            if wx <= 1e-12:
                continue
            for cj in range(2):
                wy = frac[1] if cj else 1.0 - frac[1]
                if wy <= 1e-12:
                    continue
                for ck in range(2):
                    wz = frac[2] if ck else 1.0 - frac[2]
                    if wz <= 1e-12:
                        continue
                    _add_node_derivatives(phi, base[0] + ci, base[1] + cj, base[2] + ck, spacing, wx * wy * wz, acc)
        k1[p], k2[p] = _principal(acc, 0)
    return k1, k2


@njit(cache=True)
def nearest_distances(samples, points):
    """Distance from each of ``points`` to its nearest row of ``samples`` (brute force)."""
    out = np.empty(points.shape[0])
    for q in range(points.shape[0]):
        best = np.inf
        for s in range(samples.shape[0]):
            dx = samples[s, 0] - points[q, 0]
            dy = samples[s, 1] - points[q, 1]
            dz = samples[s, 2] - points[q, 2]
            d = dx * dx + dy * dy + dz * dz
            if d < best:
                best = d
        out[q] = np.sqrt(best)
    return out


@njit(cache=True)
def pattern_search_inscribed(samples, centre, step, min_step, max_rounds, offsets):
    """Climb the nearest-sample distance from ``centre``: each round scores ``centre + step *
    offsets``, moves to the best while it improves on the centre's distance, else halves the
    step; stops when the step is below ``min_step`` or after ``max_rounds`` rounds. Returns
    (distance, centre). Each round only the samples within d(centre) + 2 step |offset|max of the
    centre are scored: no trial point can have a nearer one (triangle inequality)."""
    m = samples.shape[0]
    c = centre.copy()
    keep = np.empty(m, np.int64)
    d2c = np.empty(m)
    reach = 0.0
    for t in range(offsets.shape[0]):
        reach = max(reach, np.sqrt(offsets[t, 0] ** 2 + offsets[t, 1] ** 2 + offsets[t, 2] ** 2))
    best_centre2 = np.inf
    for s in range(m):
        dx = samples[s, 0] - c[0]
        dy = samples[s, 1] - c[1]
        dz = samples[s, 2] - c[2]
        d2c[s] = dx * dx + dy * dy + dz * dz
        best_centre2 = min(best_centre2, d2c[s])
    radius2 = best_centre2
    for _ in range(max_rounds):
        if step < min_step:
            break
        bound = np.sqrt(radius2) + 2.0 * step * reach
        bound2 = bound * bound
        count = 0
        for s in range(m):
            if d2c[s] <= bound2:
                keep[count] = s
                count += 1
        best_d2 = -1.0
        best_t = -1
        for t in range(offsets.shape[0]):
            tx = c[0] + step * offsets[t, 0]
            ty = c[1] + step * offsets[t, 1]
            tz = c[2] + step * offsets[t, 2]
            near = np.inf
            for q in range(count):
                s = keep[q]
                dx = samples[s, 0] - tx
                dy = samples[s, 1] - ty
                dz = samples[s, 2] - tz
                d = dx * dx + dy * dy + dz * dz
                if d < near:
                    near = d
            if near > best_d2:
                best_d2 = near
                best_t = t
        if best_d2 > radius2:
            for a in range(3):
                c[a] += step * offsets[best_t, a]
            radius2 = best_d2
            for s in range(m):
                dx = samples[s, 0] - c[0]
                dy = samples[s, 1] - c[1]
                dz = samples[s, 2] - c[2]
                d2c[s] = dx * dx + dy * dy + dz * dz
        else:
            step *= 0.5
    return np.sqrt(radius2), c


@njit(cache=True)
def inward_facing(vertices, faces, point):
    """Mask of the triangles whose outward normal points towards ``point``: the triple product
    (a - p) . ((b - p) x (c - p)) < 0 (the sign of n . (x - p), the same at every x of a plane)."""
    m = faces.shape[0]
    out = np.empty(m, np.bool_)
    px, py, pz = point[0], point[1], point[2]
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ax, ay, az = vertices[a, 0] - px, vertices[a, 1] - py, vertices[a, 2] - pz
        bx, by, bz = vertices[b, 0] - px, vertices[b, 1] - py, vertices[b, 2] - pz
        cx, cy, cz = vertices[c, 0] - px, vertices[c, 1] - py, vertices[c, 2] - pz
        out[f] = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx) < 0.0
    return out


@njit(cache=True)
def crossings_along(vertices, faces, origin, e1, e2, d):
    """Number of triangles the half-line origin + t·d (t > 0) passes through: the 2-D
    point-in-triangle test in the plane spanned by the unit vectors ``e1``, ``e2`` normal to the
    unit ``d``, then the sign of the depth at the crossing. A ray through an edge or a vertex is
    not counted. Tested against the whole-mesh ray count (grains.descriptors.rays)."""
    n = vertices.shape[0]
    x = np.empty(n)
    y = np.empty(n)
    z = np.empty(n)
    for v in range(n):
        qx, qy, qz = vertices[v, 0] - origin[0], vertices[v, 1] - origin[1], vertices[v, 2] - origin[2]
        x[v] = qx * e1[0] + qy * e1[1] + qz * e1[2]
        y[v] = qx * e2[0] + qy * e2[1] + qz * e2[2]
        z[v] = qx * d[0] + qy * d[1] + qz * d[2]
    count = 0
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        # twice the signed areas of the sub-triangles (ray, b, c), (ray, c, a), (ray, a, b)
        wa = x[b] * y[c] - x[c] * y[b]
        wb = x[c] * y[a] - x[a] * y[c]
        wc = x[a] * y[b] - x[b] * y[a]
        if (wa > 0 and wb > 0 and wc > 0) or (wa < 0 and wb < 0 and wc < 0):
            if (wa * z[a] + wb * z[b] + wc * z[c]) / (wa + wb + wc) > 0:
                count += 1
    return count


@njit(cache=True, inline="always")
def _extrapolated(phi, i, j, k):
    """phi at node (i, j, k), continued linearly beyond the grid along each axis it leaves (the
    corner offsets of roundness reach a few spacings past a clone's 2-cell padding)."""
    nx, ny, nz = phi.shape
    ci, cj, ck = _clamp(i, nx), _clamp(j, ny), _clamp(k, nz)
    v = phi[ci, cj, ck]
    if i != ci:
        v += abs(i - ci) * (phi[ci, cj, ck] - phi[ci - 1 if i > ci else ci + 1, cj, ck])
    if j != cj:
        v += abs(j - cj) * (phi[ci, cj, ck] - phi[ci, cj - 1 if j > cj else cj + 1, ck])
    if k != ck:
        v += abs(k - ck) * (phi[ci, cj, ck] - phi[ci, cj, ck - 1 if k > ck else ck + 1])
    return v


@njit(cache=True, inline="always")
def _principal(acc, o):
    """(k1, k2) from the gradient acc[o:o+3] and the Hessian acc[o+3:o+9] (xx, yy, zz, xy, xz, yz):
    the shape operator P H P / |grad phi|, its tangent eigenvalues in closed form."""
    gx, gy, gz = acc[o], acc[o + 1], acc[o + 2]
    hxx, hyy, hzz, hxy, hxz, hyz = acc[o + 3], acc[o + 4], acc[o + 5], acc[o + 6], acc[o + 7], acc[o + 8]
    g = np.sqrt(gx * gx + gy * gy + gz * gz)
    if g <= 1e-12:
        g = 1.0
    nx, ny, nz = gx / g, gy / g, gz / g
    mx = hxx * nx + hxy * ny + hxz * nz
    my = hxy * nx + hyy * ny + hyz * nz
    mz = hxz * nx + hyz * ny + hzz * nz
    nm = nx * mx + ny * my + nz * mz
    trace = (hxx + hyy + hzz - nm) / g
    trace_h2 = hxx * hxx + hyy * hyy + hzz * hzz + 2.0 * (hxy * hxy + hxz * hxz + hyz * hyz)
    trace_sq = (trace_h2 - 2.0 * (mx * mx + my * my + mz * mz) + nm * nm) / (g * g)
    spread = 2.0 * trace_sq - trace * trace
    spread = np.sqrt(spread) if spread > 0.0 else 0.0
    return 0.5 * (trace + spread), 0.5 * (trace - spread)


@njit(cache=True, inline="always")
def _node(phi, i, j, k):
    """phi at node (i, j, k), :func:`_extrapolated` past the grid."""
    nx, ny, nz = phi.shape
    if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
        return phi[i, j, k]
    return _extrapolated(phi, i, j, k)


@njit(cache=True)
def level_curvatures(phi, origin, spacing, level, extend, width):
    """(nodes (n, 3), k1, phi - ``level``, area) at the nodes (also ``extend`` past the grid,
    :func:`_extrapolated`) where |phi - ``level``| < ``width`` spacings: the largest principal
    curvature of the level through each node (central first and three-point second differences
    there, shape operator P H P / |grad phi|), and the area of that level the node stands for
    by the coarea formula with a tent of half-width ``width`` spacings,
    spacing² |grad phi| (1 - |phi - level| / (width spacing)) / width."""
    nx, ny, nz = phi.shape
    h = spacing
    half = width * h
    cap = (nx + 2 * extend) * (ny + 2 * extend) * (nz + 2 * extend)
    nodes = np.empty((cap, 3))
    k1 = np.empty(cap)
    gap = np.empty(cap)
    area = np.empty(cap)
    acc = np.empty(10)
    d1, d2, c2 = 2.0 * h, h * h, 4.0 * h * h
    n = 0
    for i in range(-extend, nx + extend):
        for j in range(-extend, ny + extend):
            row = 0 <= i < nx and 0 <= j < ny
            for k in range(-extend, nz + extend):
                f0 = phi[i, j, k] if row and 0 <= k < nz else _extrapolated(phi, i, j, k)
                v = f0 - level
                if not (-half < v < half):
                    continue
                xp, xm = _node(phi, i + 1, j, k), _node(phi, i - 1, j, k)
                yp, ym = _node(phi, i, j + 1, k), _node(phi, i, j - 1, k)
                zp, zm = _node(phi, i, j, k + 1), _node(phi, i, j, k - 1)
                acc[1], acc[2], acc[3] = (xp - xm) / d1, (yp - ym) / d1, (zp - zm) / d1
                acc[4], acc[5], acc[6] = (xp - 2.0 * f0 + xm) / d2, (yp - 2.0 * f0 + ym) / d2, (zp - 2.0 * f0 + zm) / d2
                acc[7] = (
                    _node(phi, i + 1, j + 1, k)
                    - _node(phi, i + 1, j - 1, k)
                    - _node(phi, i - 1, j + 1, k)
                    + _node(phi, i - 1, j - 1, k)
                ) / c2
                acc[8] = (
                    _node(phi, i + 1, j, k + 1)
                    - _node(phi, i + 1, j, k - 1)
                    - _node(phi, i - 1, j, k + 1)
                    + _node(phi, i - 1, j, k - 1)
                ) / c2
                acc[9] = (
                    _node(phi, i, j + 1, k + 1)
                    - _node(phi, i, j + 1, k - 1)
                    - _node(phi, i, j - 1, k + 1)
                    + _node(phi, i, j - 1, k - 1)
                ) / c2
                nodes[n, 0], nodes[n, 1], nodes[n, 2] = origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                k1[n] = _principal(acc, 1)[0]
                gap[n] = v
                g = np.sqrt(acc[1] * acc[1] + acc[2] * acc[2] + acc[3] * acc[3])
                area[n] = h * h * g * (1.0 - abs(v) / half) / width
                n += 1
    return nodes[:n], k1[:n], gap[:n], area[:n]


@njit(cache=True)
def nearest_triangle_distance(vertices, faces, point):
    """Exact distance from ``point`` to the nearest of the triangles (brute force; the core's
    point-triangle distance). The reference is trimesh.proximity.closest_point."""
    best = np.inf
    px, py, pz = point[0], point[1], point[2]
    for f in range(faces.shape[0]):
        a, b, c = vertices[faces[f, 0]], vertices[faces[f, 1]], vertices[faces[f, 2]]
        d = _point_triangle_sq_distance(px, py, pz, a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])
        best = min(best, d)
    return np.sqrt(best)
