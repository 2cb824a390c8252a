"""Probability densities of DNA columns as plain functions on arrays.

Two families, used by the registered samplers in this package:

* histogram PDFs (GSC 2.0, thesis section 2.1): a 1-D or 2-D histogram of the parents' values,
  turned into a density by interpolation, clipped to be non-negative, normalised, tabulated on a
  fine grid, and drawn from by vectorised Monte Carlo acceptance-rejection (thesis section 2.2);
* empirical marginals for a Gaussian copula: interpolated quantile functions and normal scores.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import SamplingError

interpolate, stats = module("scipy.interpolate"), module("scipy.stats")

#: which scipy call turns the histogram into a PDF for each interpolation method
INTERPOLATORS = {
    "linear": "scipy.interpolate.RegularGridInterpolator(method='linear') on the bin centres",
    "cubic": "scipy.interpolate.RegularGridInterpolator(method='cubic') on the bin centres (tensor-product cubic spline)",
    "biharmonic": "scipy.interpolate.RBFInterpolator(kernel='thin_plate_spline', smoothing=0): the exact interpolating "
    "biharmonic spline (r^2 log r is the biharmonic Green's function in 2-D; MATLAB griddata 'v4')",
    "thin_plate_spline": "scipy.interpolate.RBFInterpolator(kernel='thin_plate_spline', smoothing=s > 0): the smoothing "
    "thin-plate spline (MATLAB tpaps)",
}


@dataclass
class PDFTable:
    """A density tabulated on a regular grid (1-D or 2-D), ready for acceptance-rejection.

    ``axes[d]`` are the grid coordinates of dimension d, ``values`` the non-negative density,
    normalised so its integral over the grid box is 1. A degenerate (constant) dimension has a
    single grid coordinate and is drawn as that constant.
    """

    axes: tuple[np.ndarray, ...]
    values: np.ndarray
    method: str
    proposals: int = 0
    accepted: int = 0
    fallback_draws: int = 0  # conditional draws taken by inverse CDF after max_rounds of rejection
    _lookup: object = field(default=None, repr=False)

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def acceptance_rate(self) -> float:
        return self.accepted / self.proposals if self.proposals else float("nan")

    def density(self, points: np.ndarray) -> np.ndarray:
        """Density at ``points`` (m, ndim) by linear lookup in the table; 0 outside the box."""
        live = [d for d in range(self.ndim) if len(self.axes[d]) > 1]
        if not live:
            return np.ones(len(points))
        if self._lookup is None:
            self._lookup = interpolate.RegularGridInterpolator(
                tuple(self.axes[d] for d in live), np.squeeze(self.values), method="linear", bounds_error=False, fill_value=0.0
            )
        return self._lookup(np.asarray(points, float)[:, live])


def _degenerate(x: np.ndarray) -> bool:
    span = float(np.ptp(x)) if len(x) else 0.0
    return not np.isfinite(span) or span <= 1e-12 * max(1.0, float(np.max(np.abs(x))) if len(x) else 1.0)


def histogram_pdf(
    samples: np.ndarray, bins: int = 50, method: str = "cubic", refine: int = 4, smoothing: float = 1e-3
) -> PDFTable:
    """Histogram of ``samples`` (n, d) with d in {1, 2}, turned into a PDF by ``method``.

    The histogram spans the data range and is padded with one empty bin on each side so the
    density falls to zero just outside the data; the interpolant through the bin-centre densities
    is evaluated on a grid ``refine`` times finer, clipped to >= 0 and normalised. ``smoothing``
    is the thin-plate spline's penalty weight (axes scaled to the unit box).
    """
    samples = np.atleast_2d(np.asarray(samples, float).T).T
    n, d = samples.shape
    if n == 0:
        raise SamplingError("cannot build a PDF from zero samples")
    if method not in INTERPOLATORS:
        raise SamplingError(f"interpolation method {method!r} is unknown; use one of {', '.join(INTERPOLATORS)}")
    if d not in (1, 2):
        raise SamplingError(f"histogram PDFs are 1-D or 2-D, got {d} columns")
    edges, centres, fine = [], [], []
    for k in range(d):
        x = samples[:, k]
        if _degenerate(x):
            c = np.array([float(np.mean(x))])
            edges.append(np.array([c[0] - 0.5, c[0] + 0.5]))
            centres.append(c)
            fine.append(c)
            continue
        lo, hi = float(x.min()), float(x.max())
        w = (hi - lo) / bins
        e = np.linspace(lo - w, hi + w, bins + 3)  # one empty bin padded on each side
        edges.append(e)
        centres.append(0.5 * (e[:-1] + e[1:]))
        fine.append(np.linspace(e[0], e[-1], refine * (bins + 2) + 1))
    counts, _ = np.histogramdd(samples, bins=edges)
    live = [k for k in range(d) if len(centres[k]) > 1]
    if not live:
        return PDFTable(tuple(fine), np.ones([1] * d), method)
    widths = np.prod([edges[k][1] - edges[k][0] for k in live])
    dens = np.squeeze(counts, axis=tuple(k for k in range(d) if k not in live)) / (n * widths)
    c_live = tuple(centres[k] for k in live)
    f_live = tuple(fine[k] for k in live)
    mesh = np.meshgrid(*f_live, indexing="ij")
    query = np.column_stack([m.ravel() for m in mesh])
    if method in ("linear", "cubic"):
        kind = method
        if method == "cubic" and min(len(c) for c in c_live) < 4:
            kind = "linear"  # a cubic spline needs 4 points per axis
        interp = interpolate.RegularGridInterpolator(c_live, dens, method=kind, bounds_error=False, fill_value=None)
        vals = interp(query)
    else:
        cm = np.meshgrid(*c_live, indexing="ij")
        nodes = np.column_stack([m.ravel() for m in cm])
        # scale axes to unit boxes so the radial kernel is isotropic in bin units
        scale = np.array([c[-1] - c[0] for c in c_live])
        smoothing = 0.0 if method == "biharmonic" else smoothing
        rbf = interpolate.RBFInterpolator(
            nodes / scale,
            dens.ravel(),
            kernel="thin_plate_spline",
            smoothing=smoothing,
            neighbors=None if len(nodes) <= 1500 else 64,
        )
        vals = rbf(query / scale)
    vals = np.clip(vals, 0.0, None).reshape(mesh[0].shape)
    total = _integral(vals, f_live)
    if not total > 0:
        raise SamplingError(f"the {method} interpolation of the histogram has no positive mass; try method='linear'")
    full_shape = [len(fine[k]) for k in range(d)]
    return PDFTable(tuple(fine), (vals / total).reshape(full_shape), method)


def _integral(vals: np.ndarray, axes: tuple[np.ndarray, ...]) -> float:
    out = vals
    for ax in reversed(axes):
        out = np.trapezoid(out, ax, axis=-1)
    return float(out)


def rejection_sample(table: PDFTable, n: int, rng: np.random.Generator, max_rounds: int = 100) -> np.ndarray:
    """``n`` draws (n, ndim) from a tabulated PDF by vectorised acceptance-rejection: uniform
    proposals in the grid box, accepted where ``u * max(pdf) < pdf(x)``."""
    d = table.ndim
    lo = np.array([a[0] for a in table.axes])
    hi = np.array([a[-1] for a in table.axes])
    peak = float(table.values.max())
    out = np.empty((0, d))
    # proposals per round from the exact acceptance probability, 1 / (peak x box volume) for a
    # density normalised on the box, never from the table's running counts: those depend on
    # which draws this process made before, and so would the random stream (the thesis chain
    # gave other clones with 2 workers than with 1 until this was fixed)
    span = hi - lo
    volume = float(np.prod(np.where(span > 0, span, 1.0)))
    rate = 1.0 / (peak * volume) if peak > 0 else 0.25
    for _ in range(max_rounds):
        need = n - len(out)
        if need <= 0:
            break
        m = int(np.ceil(1.3 * need / max(rate, 1e-3))) + 8
        x = lo + (hi - lo) * rng.random((m, d))
        keep = rng.random(m) * peak < table.density(x)
        table.proposals += m
        table.accepted += int(keep.sum())
        out = np.vstack([out, x[keep]])
    if len(out) < n:
        raise SamplingError(f"acceptance-rejection got {len(out)} of {n} draws in {max_rounds} rounds (rate {rate:.2%})")
    return out[:n]


def conditional_sample(
    table: PDFTable, given_dim: int, given: np.ndarray, rng: np.random.Generator, max_rounds: int = 200
) -> np.ndarray:
    """Draw the other coordinate of a 2-D PDF given ``given`` values of dimension ``given_dim``:
    acceptance-rejection on each slice p(y | x) ∝ pdf(x, y), every slice at once. Given values
    outside the table are clipped to it; a slice without mass falls back to the nearest slice
    that has some."""
    if table.ndim != 2:
        raise SamplingError("conditional draws need a 2-D PDF")
    other = 1 - given_dim
    gx = table.axes[given_dim]
    oy = table.axes[other]
    given = np.clip(np.asarray(given, float).ravel(), gx[0], gx[-1])
    vals = table.values if given_dim == 0 else table.values.T  # rows indexed by the given axis
    if len(gx) > 1:
        mass = vals.sum(axis=1)
        ok = np.flatnonzero(mass > 0)
        idx = np.clip(np.searchsorted(gx, given), 0, len(gx) - 1)
        nearest = ok[np.abs(ok[None, :] - idx[:, None]).argmin(axis=1)]
        given = np.where(mass[idx] > 0, given, gx[nearest])
        j = np.clip(np.searchsorted(gx, given) - 1, 0, len(gx) - 2)
        t = ((given - gx[j]) / (gx[j + 1] - gx[j]))[:, None]
        rows = (1 - t) * vals[j] + t * vals[j + 1]  # (m, ny): the slice of the PDF at each given value
    else:
        rows = np.repeat(vals[:1], len(given), axis=0)
    if len(oy) == 1:
        return np.full(len(given), oy[0])
    peak = rows.max(axis=1)
    out = np.full(len(given), np.nan)
    todo = np.arange(len(given))
    for _ in range(max_rounds):
        if len(todo) == 0:
            break
        y = oy[0] + (oy[-1] - oy[0]) * rng.random(len(todo))
        dens = _row_interp(rows[todo], oy, y)
        keep = rng.random(len(todo)) * peak[todo] < dens
        table.proposals += len(todo)
        table.accepted += int(keep.sum())
        out[todo[keep]] = y[keep]
        todo = todo[~keep]
    if len(todo):
        # a slice whose mass is a narrow spike accepts ~1 proposal in 100 (seen with the thesis
        # chain's V/A given an extreme c, 1 attempt in ~1000): draw those few exactly, from the
        # slice's own piecewise-linear density by its inverse CDF
        out[todo] = _inverse_cdf_rows(rows[todo], oy, rng)
        table.fallback_draws += len(todo)
    return out


def _inverse_cdf_rows(rows: np.ndarray, grid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One exact draw per row from the piecewise-linear density through (grid, row): a segment
    by its trapezoid mass, then the inverse of the segment's quadratic CDF."""
    h = np.diff(grid)
    d0, d1 = rows[:, :-1], rows[:, 1:]
    seg_mass = 0.5 * (d0 + d1) * h
    cum = np.cumsum(seg_mass, axis=1)
    if np.any(cum[:, -1] <= 0):
        raise SamplingError("a conditional slice of the PDF has no mass")
    u = rng.random(len(rows)) * cum[:, -1]
    k = np.minimum((cum < u[:, None]).sum(axis=1), len(h) - 1)
    r = np.arange(len(rows))
    a, b, w = d0[r, k], d1[r, k], h[k]
    m = u - (cum[r, k] - seg_mass[r, k])  # mass still to cover inside segment k
    slope = (b - a) / w
    # a x + slope x² / 2 = m, the root in [0, w]
    lin = np.abs(slope) < 1e-12 * np.maximum(a, 1e-300) / w
    x = np.where(
        lin, m / np.where(a > 0, a, 1.0), (-a + np.sqrt(np.maximum(a * a + 2.0 * slope * m, 0.0))) / np.where(lin, 1.0, slope)
    )
    return grid[k] + np.clip(x, 0.0, w)


def _row_interp(rows: np.ndarray, grid: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation of each row of ``rows`` (on the common ``grid``) at its own ``y``."""
    j = np.clip(np.searchsorted(grid, y) - 1, 0, len(grid) - 2)
    t = (y - grid[j]) / (grid[j + 1] - grid[j])
    r = np.arange(len(y))
    return (1 - t) * rows[r, j] + t * rows[r, j + 1]


# -- Gaussian copula pieces -----------------------------------------------------------------
def plotting_positions(n: int) -> np.ndarray:
    """Hazen plotting positions (i - 1/2) / n of the sorted sample."""
    return (np.arange(1, n + 1) - 0.5) / n


def quantile_function(x: np.ndarray):
    """The empirical quantile function of ``x``: a monotone PCHIP interpolant through the sorted
    values at their plotting positions, held constant beyond the first and last one (so draws
    stay within the parents' range)."""
    xs = np.sort(np.asarray(x, float))
    p = plotting_positions(len(xs))
    if len(xs) < 2 or _degenerate(xs):
        return partial(_constant, value=float(np.mean(xs)))
    # ties make the plotting positions map to repeated x: PCHIP needs strictly increasing p only
    f = interpolate.PchipInterpolator(p, xs, extrapolate=False)
    return partial(_clipped, f=f, lo=p[0], hi=p[-1])


def cdf_function(x: np.ndarray):
    """The inverse of :func:`quantile_function`: value -> probability (linear between order
    statistics, ties averaged), clipped to the first/last plotting position."""
    xs = np.sort(np.asarray(x, float))
    p = plotting_positions(len(xs))
    if len(xs) < 2 or _degenerate(xs):
        return partial(_constant, value=0.5)
    ux, inv = np.unique(xs, return_inverse=True)
    up = np.bincount(inv, weights=p) / np.bincount(inv)
    return partial(np.interp, xp=ux, fp=up)


# module-level pieces of the functions above, so a fitted sampler pickles (Dask ships it)
def _constant(u, value: float) -> np.ndarray:
    return np.full(np.shape(u), value)


def _clipped(u, f, lo: float, hi: float) -> np.ndarray:
    return f(np.clip(u, lo, hi))


def normal_scores(x: np.ndarray) -> np.ndarray:
    """Van der Waerden normal scores Phi^-1(rank / (n + 1)) of each column of ``x`` (n, d)."""
    x = np.asarray(x, float)
    ranks = stats.rankdata(x, axis=0)
    return stats.norm.ppf(ranks / (len(x) + 1))
