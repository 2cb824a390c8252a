"""Matplotlib figures of a `Comparison`, built without pyplot's global state.

Each function returns a ``matplotlib.figure.Figure`` of a fixed size (inches) so that the saved
PNG is exactly ``size * DPI`` pixels; ``save_figure`` writes it in every requested format.
Margins are fixed in inches (:func:`set_margins`) rather than found by constrained layout, which
draws each figure once more (a third of a histogram's time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from .stats import Comparison

DPI = 100
COLORS = ("#1f77b4", "#d62728")  # a (parents), b (clones)
HISTOGRAM_SIZE = (6.4, 4.0)
MAX_HISTOGRAM_BINS = 40
MAX_SCATTER_PAIRS = 12


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = ("png",)) -> dict[str, Path]:
    """Write ``fig`` as ``stem.<fmt>`` for each format at ``DPI``; returns format -> path."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = {}
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        # no bbox_inches="tight": the pixel size must stay figsize * DPI
        fig.savefig(path, format=fmt, dpi=DPI)
        out[fmt] = path
    return out


def set_margins(
    fig: Figure, left: float, right: float, bottom: float, top: float, wspace: float = 0.0, hspace: float = 0.0
) -> None:
    """The subplots' margins in inches (``wspace``, ``hspace``: between panels, in inches too)."""
    w, h = fig.get_size_inches()
    grid = next(ax.get_subplotspec().get_gridspec() for ax in fig.axes if ax.get_subplotspec() is not None)
    panel_w = (w - left - right - wspace * (grid.ncols - 1)) / grid.ncols
    panel_h = (h - bottom - top - hspace * (grid.nrows - 1)) / grid.nrows
    fig.subplots_adjust(
        left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, wspace=wspace / panel_w, hspace=hspace / panel_h
    )


def label_inches(labels: Sequence[str], fontsize: float) -> float:
    """Room a column of tick labels takes (inches): ~0.55 em per character."""
    return 0.55 * fontsize / 72.0 * max((len(t) for t in labels), default=0) + 0.1


def axis_label(name: str, unit: str) -> str:
    return name.replace("_", " ") + ("" if unit in ("-", "") else f" [{unit}]")


def histogram_figure(comp: Comparison, column: str) -> Figure:
    """Overlaid density histograms and Gaussian KDEs of one descriptor, with mean lines."""
    x, y = comp.values[column]
    row = comp.descriptors[column]
    fig = Figure(figsize=HISTOGRAM_SIZE)
    ax = fig.add_subplot()
    set_margins(fig, left=0.75, right=0.15, bottom=0.55, top=0.3)
    both = np.concatenate([x, y])
    edges = np.histogram_bin_edges(both, bins="auto")
    if len(edges) - 1 > MAX_HISTOGRAM_BINS:
        edges = np.histogram_bin_edges(both, bins=MAX_HISTOGRAM_BINS)
    grid = np.linspace(edges[0], edges[-1], 256)
    for data, label, color in ((x, comp.labels[0], COLORS[0]), (y, comp.labels[1], COLORS[1])):
        kw = {"density": True, "alpha": 0.35, "color": color, "histtype": "stepfilled"}  # one patch, not one per bin
        ax.hist(data, bins=edges, label=f"{label} (n={data.size})", **kw)
        if data.size > 2 and np.ptp(data) > 0:
            try:
                ax.plot(grid, stats.gaussian_kde(data)(grid), color=color, lw=1.8)
            except np.linalg.LinAlgError:  # degenerate (e.g. two distinct values): histogram only
                pass
        ax.axvline(np.mean(data), color=color, ls="--", lw=1)
    ax.set_xlabel(axis_label(column, comp.units.get(column, "-")))
    ax.set_ylabel("probability density")
    ax.set_title(
        f"{column.replace('_', ' ')}: mean error {row['mean_error_pct']:+.2f} %, "
        f"std error {row['std_error_pct']:+.2f} %, KS {row['ks_statistic']:.3f} (p={row['ks_pvalue']:.2g})",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    return fig


def correlation_figure(comp: Comparison, method: str = "pearson") -> Figure:
    """Heat maps of a's and b's correlation matrices and of their difference b - a."""
    mats = comp.correlation[method]
    cols = comp.correlation_columns
    k = len(cols)
    side = max(3.2, 0.32 * k + 1.6)
    names = [c.replace("_", " ") for c in cols]
    room = label_inches(names, 7)
    fig = Figure(figsize=(3 * side, side + 0.6))
    axes = fig.subplots(1, 3)
    diff_max = max(0.1, float(np.nanmax(np.abs(mats["difference"]))))
    panels = (
        (mats["a"], comp.labels[0], 1.0),
        (mats["b"], comp.labels[1], 1.0),
        (mats["difference"], f"{comp.labels[1]} - {comp.labels[0]}", diff_max),
    )
    for ax, (m, title, vmax) in zip(axes, panels):
        im = ax.imshow(m, cmap="RdBu_r", vmin=-vmax, vmax=vmax)
        ax.set_xticks(range(k), names, rotation=90, fontsize=7)
        ax.set_yticks(range(k), names if ax is axes[0] else [""] * k, fontsize=7)
        ax.set_title(f"{method} {title}", fontsize=9)
        if k <= 10:
            for i in range(k):
                for j in range(k):
                    if np.isfinite(m[i, j]):
                        ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=6)
        fig.colorbar(im, ax=ax, shrink=0.7, fraction=0.05, pad=0.03)
    set_margins(fig, left=room + 0.1, right=0.55, bottom=room + 0.1, top=0.3, wspace=0.8)
    return fig


def scatter_figure(comp: Comparison, threshold: float = 0.3, method: str = "pearson") -> Figure | None:
    """Scatter of each pair correlated with |r| > threshold in a (strongest first), a and b overlaid."""
    pairs = comp.correlated_pairs(threshold, method)[:MAX_SCATTER_PAIRS]
    if not pairs:
        return None
    ncol = min(4, len(pairs))
    nrow = math.ceil(len(pairs) / ncol)
    fig = Figure(figsize=(3.2 * ncol, 3.0 * nrow))
    axes = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
    set_margins(fig, left=0.55, right=0.1, bottom=0.5, top=0.3, wspace=0.75, hspace=0.8)
    Xa, Xb = comp.correlated_values
    cols = comp.correlation_columns
    rb = comp.correlation[method]["b"]
    for ax, (c1, c2, r) in zip(axes, pairs):
        i, j = cols.index(c1), cols.index(c2)
        for X, label, color in ((Xa, comp.labels[0], COLORS[0]), (Xb, comp.labels[1], COLORS[1])):
            ax.scatter(X[:, i], X[:, j], s=4, alpha=0.4, color=color, label=label, rasterized=True)
        ax.set_xlabel(axis_label(c1, comp.units.get(c1, "-")), fontsize=8)
        ax.set_ylabel(axis_label(c2, comp.units.get(c2, "-")), fontsize=8)
        ax.set_title(f"r: {r:+.2f} vs {rb[i, j]:+.2f}", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, markerscale=3)
    for ax in axes[len(pairs) :]:
        ax.set_visible(False)
    return fig
