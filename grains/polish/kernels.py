"""Compiled (numba) kernel of the polisher's V/A grid (imported on first use by smoothing.py)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def stretch_along_axes(V, A, L):
    """Each surface of V (k, n, 3) scaled about its vertex mean along the rows of A so its extents
    along them, longest first, equal L (:func:`grains.polish.smoothing.stretch_batch`)."""
    k, n, _ = V.shape
    out = np.empty_like(V)
    local = np.empty((n, 3))
    for s in range(k):
        c = np.zeros(3)
        for i in range(n):
            for d in range(3):
                c[d] += V[s, i, d]
        c /= n
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for i in range(n):
            for j in range(3):
                x = (V[s, i, 0] - c[0]) * A[j, 0] + (V[s, i, 1] - c[1]) * A[j, 1] + (V[s, i, 2] - c[2]) * A[j, 2]
                local[i, j] = x
                lo[j] = min(lo[j], x)
                hi[j] = max(hi[j], x)
        ext = hi - lo
        order = np.argsort(-ext)
        scale = np.empty(3)
        for r in range(3):
            scale[order[r]] = L[r] / ext[order[r]]
        for i in range(n):
            for d in range(3):
                out[s, i, d] = (
                    c[d] + local[i, 0] * scale[0] * A[0, d] + local[i, 1] * scale[1] * A[1, d] + local[i, 2] * scale[2] * A[2, d]
                )
    return out
