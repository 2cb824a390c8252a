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
