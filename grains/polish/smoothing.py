"""Laplacian smoothing on a fixed mesh topology as heat diffusion, as plain functions on arrays."""

from __future__ import annotations

import numpy as np

from shapeclone.geometry.inertia import batch_volume_area

from ..geometry.laplacian import graph_laplacian, laplacian_eigenbasis  # noqa: F401 - graph_laplacian re-exported
from .roots import Illinois


def diffuse(vertices: np.ndarray, faces: np.ndarray, time: float) -> np.ndarray:
    """Vertex positions after Laplacian (heat) smoothing for diffusion ``time``:
    x(t) = exp(-t L) x(0) = U diag(exp(-t w)) U^T x(0). ``time`` is continuous: it equals
    n iterations of the explicit umbrella step x <- x - lambda L x with n * lambda = t in the
    small-step limit. The centroid of the vertices is preserved (L has constant null vectors)."""
    w, U = laplacian_eigenbasis(len(vertices), faces)
    coeff = U.T @ np.asarray(vertices, float)
    return U @ (np.exp(-float(time) * w)[:, None] * coeff)


def rescale_volume(vertices: np.ndarray, faces: np.ndarray, volume: float) -> np.ndarray:
    """Scale about the centroid of the vertices so the closed mesh encloses ``volume``
    (:func:`rescale_batch` for one surface)."""
    return rescale_batch(np.asarray(vertices, float)[None], faces, np.array([float(volume)]))[0]


def diffuse_batch(vertices: np.ndarray, faces: np.ndarray, time: float) -> np.ndarray:
    """:func:`diffuse` for a batch (k, n, 3) of surfaces on one topology."""
    v = np.asarray(vertices, float)
    k, n, _ = v.shape
    w, U = laplacian_eigenbasis(n, faces)
    X = v.transpose(1, 0, 2).reshape(n, -1)
    Y = U @ (np.exp(-float(time) * w)[:, None] * (U.T @ X))
    return Y.reshape(n, k, 3).transpose(1, 0, 2)


def batch_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return batch_volume_area(vertices, faces)[0]


def rescale_batch(vertices: np.ndarray, faces: np.ndarray, volumes: np.ndarray) -> np.ndarray:
    """Scale each surface about its vertex centroid to enclose its entry of ``volumes`` (a surface
    that encloses no positive volume is returned unscaled)."""
    v = np.asarray(vertices, float)
    cur = batch_volumes(v, faces)
    c = v.mean(axis=1, keepdims=True)
    ratio = np.where(cur > 0, np.asarray(volumes, float) / np.where(cur > 0, cur, 1.0), 1.0)
    return c + (v - c) * np.cbrt(ratio)[:, None, None]


def stretch_batch(vertices: np.ndarray, axes: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Scale each surface of the batch (k, n, 3) about its vertex mean along the rows of ``axes``
    so its extents (max - min) along them, longest first, equal ``lengths`` (a >= b >= c): one
    vectorised pass of grains.embryo.spherical.match_principal_lengths with the axes held fixed
    (exact when the surfaces' own principal axes are ``axes``; the polisher uses it to rank and
    prune, then matches the chosen surface exactly). A compiled pass per surface (numba; the
    numpy version with (k, n, 3) products and reductions took ~10 ms for the 320 surfaces of the
    polisher's V/A grid); output in the input's dtype."""
    v = np.asarray(vertices)
    if v.dtype not in (np.float32, np.float64):
        v = v.astype(float)
    from .kernels import stretch_along_axes  # numba, imported on first use

    return stretch_along_axes(
        np.ascontiguousarray(v), np.ascontiguousarray(axes, dtype=float), np.ascontiguousarray(lengths, dtype=float)
    )


def volume_surface_after_diffusion(
    vertices: np.ndarray, faces: np.ndarray, times, axes: np.ndarray | None = None, lengths: np.ndarray | None = None
) -> np.ndarray:
    """(len(times), k) V/A of each surface of the batch (k, n, 3) after :func:`diffuse_batch` by
    each time and the rescale to its own raw volume (as the polisher does): a rescale by s turns
    V/A into s V/A, s = (V_raw / V_t)^(1/3), so no vertices need rescaling. One product into the
    eigenbasis, then one product per time (float32: V/A to ~1e-6 relative, 2 ms per time for
    32 surfaces of 506 vertices on one core). With ``axes`` and ``lengths`` each smoothed surface
    is then stretched back to those principal lengths (:func:`stretch_batch`), as the polisher
    does with ``keep_lengths``; the volume rescale is then irrelevant (the stretch fixes the extents)."""
    v = np.asarray(vertices, float)
    k, n, _ = v.shape
    w, U = laplacian_eigenbasis(n, faces)
    U32 = U.astype(np.float32)
    coeff = U32.T @ v.transpose(1, 0, 2).reshape(n, -1).astype(np.float32)
    vol0 = batch_volumes(v, faces)
    times = np.asarray(times, float)
    # all times in one product (one GEMM is faster than one per time)
    scaled = np.exp(-times[None, :, None] * w[:, None, None]).astype(np.float32) * coeff[:, None, :]
    x = (U32 @ scaled.reshape(n, -1)).reshape(n, len(times), k, 3).transpose(1, 2, 0, 3).reshape(-1, n, 3)
    if lengths is not None:
        x = stretch_batch(x, axes, lengths)
        vol, area = batch_volume_area(x, faces)
        return (vol / area).reshape(len(times), k)
    vol, area = batch_volume_area(x, faces)
    vol, area = vol.reshape(len(times), k), area.reshape(len(times), k)
    return np.cbrt(vol0 / vol) * vol / area


def window_intervals(
    times: np.ndarray, values: np.ndarray, low: float, high: float, fixed_cost: np.ndarray | None = None, aim: float | None = None
) -> np.ndarray:
    """Boolean per interval [times[i], times[i+1]]: whether the column of ``values``
    (len(times), k) that a selection would pick there can lie in [low, high], assuming each
    column is monotone between neighbouring times (then its range there is that of its two end
    values). Without ``aim`` any column counts. With ``aim`` the selection picks the column of
    least cost fixed_cost + log(value / aim)² (the polisher's re-selection), so only columns whose
    lowest possible cost in the interval is at most the least highest cost of any column count."""
    a, b = values[:-1], values[1:]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    meets = (lo <= high) & (hi >= low)
    if aim is None:
        return np.any(meets, axis=1)
    fixed = np.zeros(values.shape[1]) if fixed_cost is None else np.asarray(fixed_cost, float)
    ca, cb = np.log(a / aim) ** 2, np.log(b / aim) ** 2
    lowest = fixed + np.where((lo <= aim) & (hi >= aim), 0.0, np.minimum(ca, cb))
    highest = fixed + np.maximum(ca, cb)
    candidate = lowest <= highest.min(axis=1, keepdims=True)
    return np.any(meets & candidate, axis=1)


def split_detail(vertices: np.ndarray, faces: np.ndarray, kept_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(base, detail) with base + detail = vertices: base is the projection onto the first
    ``kept_modes`` eigenvectors of the mesh's graph Laplacian (lowest eigenvalues; on a sphere 9
    are the constant, linear and quadratic modes, an ellipsoid; on the 28 x 20 lat-long mesh they
    are only near that: an exact ellipsoid keeps 14 % of its norm as detail), detail the rest."""
    v = np.asarray(vertices, float)
    w, U = laplacian_eigenbasis(len(v), faces)
    Uk = U[:, :kept_modes]
    base = Uk @ (Uk.T @ v)
    return base, v - base


def inward_facing_counts(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per surface of the batch (k, n, 3): the number of triangles whose outward normal points
    towards the surface's vertex mean (0 for a surface star-shaped about that point, as the
    embryo's are; folds and overhangs make some)."""
    v = np.asarray(vertices, float)
    tri = v[:, faces]  # (k, F, 3, 3)
    normal = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    radial = tri.mean(axis=2) - v.mean(axis=1, keepdims=True)
    return ((normal * radial).sum(axis=2) < 0).sum(axis=1)


def detail_gain_for_volume_surface(
    vertices: np.ndarray,
    base: np.ndarray,
    faces: np.ndarray,
    target: float,
    finish,
    max_gain: float = 3.0,
    grid: int = 24,
    rtol: float = 1e-4,
    iterations: int = 10,
    min_radius_fraction: float = 0.25,
) -> tuple[float, np.ndarray, float]:
    """Gain g in [1/max_gain, max_gain] on the detail ``vertices - base`` (:func:`split_detail`),
    radially (each vertex's distance from the
    vertex mean becomes rb + g (r - rb), rb that of the base along the same ray), such that the
    finished surface (``finish``: the polisher's volume rescale and length matching) has V/A
    ``target``: (g, finished vertices, its V/A). Larger g means a rougher surface, hence more area
    for the volume and a lower V/A. A grid of gains is finished in one batch with the axes held
    (``finish(batch, approximate=True)``), the crossing of the target nearest g = 1 is bracketed
    there, and the exact finish refines it by the Illinois regula falsi (grains.polish.roots) to ``rtol`` relative V/A.
    When the target lies outside what the gains reach, the nearest end is returned (its V/A then
    misses the target; the quality control decides). The gains are limited to the run around
    g = 1 on the grid where no radius falls below ``min_radius_fraction`` of the base's; along
    fixed rays no triangle turns to face the vertex mean (:func:`inward_facing_counts` stays
    what it was at g = 1)."""
    gains = np.unique(np.r_[np.geomspace(1.0 / max_gain, max_gain, grid), 1.0])
    # the gain acts along each vertex's ray from the surface's vertex mean: the radius becomes
    # rb + g (r - rb), rb the base's radius along that ray, so vertices stay on their rays and a
    # surface star-shaped about that point stays so (a gain on the vertex positions folded 34 %
    # of accepted snow clones, and with a small allowance 11 in 112 self-intersected)
    surface = np.asarray(vertices, float)
    centre = surface.mean(axis=0)
    ray = surface - centre
    r = np.linalg.norm(ray, axis=1)
    u = ray / r[:, None]
    rb = ((base - centre) * u).sum(axis=1)

    def radii(g) -> np.ndarray:
        return rb[None] + np.atleast_1d(np.asarray(g, float))[:, None] * (r - rb)[None]

    def compose(rad: np.ndarray) -> np.ndarray:
        return centre + np.maximum(rad, 1e-6 * r.max())[..., None] * u[None]

    grid_radii = radii(gains)
    vol, area = batch_volume_area(finish(compose(grid_radii), approximate=True), faces)
    f = vol / area - target
    # admissible: the run of gains around g = 1 where no node's radius falls below
    # min_radius_fraction of the base's (or below its value at g = 1): a pit driven to the centre
    # (seen at 0.2 voxels, star-shapedness 0) is not a grain. No triangle can turn to face the
    # centre: along fixed rays a triangle's triple product det[p1, p2, p3] only scales by r1 r2 r3,
    # and the finish (rescale, stretch) is affine about the vertex mean (tested)
    one = int(np.flatnonzero(gains == 1.0)[0])
    first, last = _admissible_run(grid_radii / np.maximum(rb, 1e-9 * r.max())[None], one, min_radius_fraction)
    gains, f = gains[first : last + 1], f[first : last + 1]

    best: list = [np.inf, 1.0, None, np.nan]  # |V/A - target|, gain, vertices, V/A of the best exact finish

    def exact(g: float) -> float:
        x = finish(compose(radii(g))[0], approximate=False)
        vo, ar = batch_volume_area(x[None], faces)
        va = float(vo[0] / ar[0])
        if abs(va - target) < best[0]:
            best[:] = [abs(va - target), g, x, va]
        return va - target

    ends = _exact_bracket(gains, f, one - first, exact)
    if ends is None:
        return best[1], best[2], best[3]
    lo_i, flo, hi_i, fhi = ends
    search = Illinois(np.log(gains[lo_i]), flo, np.log(gains[hi_i]), fhi)  # in log gain
    for _ in range(iterations):
        if best[0] <= rtol * target or not search.straddles:
            break
        s = search.next_x()
        search.update(s, exact(float(np.exp(s))))
    return best[1], best[2], best[3]


def _admissible_run(depth: np.ndarray, one: int, min_radius_fraction: float) -> tuple[int, int]:
    """(first, last): the run of grid gains around g = 1 (index ``one``) where no node's radius
    falls below ``min_radius_fraction`` of the base's (``depth``: radius over base radius, one
    row per gain), or below its value at g = 1."""
    shallowest = depth.min(axis=1)
    ok = shallowest >= min(min_radius_fraction, float(shallowest[one]))
    first, last = one, one
    while first > 0 and ok[first - 1]:
        first -= 1
    while last < len(ok) - 1 and ok[last + 1]:
        last += 1
    return first, last


def _exact_bracket(gains: np.ndarray, f: np.ndarray, one: int, exact) -> tuple[int, float, int, float] | None:
    """(lo, f_lo, hi, f_hi): grid indices whose exact finishes (``exact(g)``: V/A - target)
    straddle the target, from the batch's values ``f`` (the crossing nearest g = 1, index ``one``);
    None when the target lies beyond what the gains reach."""
    cross = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
    if len(cross) == 0:  # unreachable on the batch: the end nearest the target...
        j = int(np.argmin(np.abs(f)))
        fj = exact(float(gains[j]))
        fk = exact(float(gains[one])) if j != one else fj
        if np.sign(fj) == np.sign(fk):
            return None
        # ...unless the exact finish crosses between it and g = 1 (the batch held the axes fixed,
        # which at large gains can move V/A by a few percent): refine there
        (lo_i, flo), (hi_i, fhi) = sorted([(j, fj), (one, fk)])
    else:
        i = int(cross[np.argmin(np.abs(np.log(gains[cross] * gains[cross + 1]) / 2))])
        lo_i, hi_i = i, i + 1
        flo, fhi = exact(float(gains[lo_i])), exact(float(gains[hi_i]))
    # the batch held the axes fixed: widen the bracket (a few grid steps) until the exact finish straddles
    for _ in range(4):
        if np.sign(flo) != np.sign(fhi) or (lo_i == 0 and hi_i == len(gains) - 1):
            break
        if lo_i > 0 and (abs(flo) < abs(fhi) or hi_i == len(gains) - 1):  # towards the nearer end
            lo_i -= 1
            flo = exact(float(gains[lo_i]))
        else:
            hi_i += 1
            fhi = exact(float(gains[hi_i]))
    return lo_i, flo, hi_i, fhi
