"""The GSC 2.0 sampler: correlated pairs of DNA columns through 2-D histogram PDFs."""

from __future__ import annotations

from collections.abc import Mapping
from itertools import combinations
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone.interfaces import Params, Sampler

from ._common import add_derived_ratios, constant_drawn_columns, require_columns, validated_given
from .pdf import PDFTable, conditional_sample, histogram_pdf, rejection_sample

THESIS_COLUMNS = ["aspect_ratio", "c", "roundness", "volume_surface_ratio"]


def correlated_pairs(
    corr: np.ndarray, columns: list[str], threshold: float, fixed: list[tuple[str, str]] | None = None
) -> list[tuple[str, str]]:
    """Disjoint pairs for the joint draw: ``fixed`` pairs first, then greedily the remaining pairs
    in order of decreasing |corr| while |corr| >= threshold. Undefined correlations count as 0."""
    used: set[str] = set()
    pairs: list[tuple[str, str]] = []
    for p, q in fixed or []:
        pairs.append((p, q))
        used |= {p, q}
    c = np.nan_to_num(corr)
    order = sorted(combinations(range(len(columns)), 2), key=lambda ij: -abs(c[ij]))
    for i, j in order:
        if abs(c[i, j]) < threshold:
            break
        if columns[i] in used or columns[j] in used:
            continue
        pairs.append((columns[i], columns[j]))
        used |= {columns[i], columns[j]}
    return pairs


class HistogramPDFSampler(Sampler):
    """GSC 2.0 sampler (thesis sections 2.1-2.2), made exact.

    1. Pearson correlation matrix of the parents' DNA over ``columns``.
    2. Every pair with |corr| >= ``threshold`` gets a 2-D histogram (``bins`` per axis, one empty
       bin padded on each side) turned into a PDF by ``method`` interpolation of the bin-centre
       densities (linear / cubic: scipy RegularGridInterpolator; biharmonic: RBFInterpolator with
       the exact thin-plate (r² log r) kernel; thin_plate_spline: the smoothing thin-plate spline),
       clipped >= 0, tabulated ``refine`` times finer and normalised. Columns left out of the joint
       pairs get 1-D PDFs the same way.
    3. ``sample``: disjoint pairs (``pairs`` first, then greedily by |corr|) and the single columns
       are drawn independently of each other by vectorised acceptance-rejection (uniform proposals
       under the PDF's maximum). With the defaults this is the thesis: (aspect_ratio, c) for the
       embryo, roundness for the polisher, V/A from its own pair.
    4. ``sample_given``: each missing column is drawn from the slice p(y | x) of the most
       correlated fitted pair (x a given column), else from its 1-D PDF — e.g. V/A given the
       clone's c for the quality control.
    When a, b, c are all drawn the ratios are recomputed from them.
    """

    min_parents = 3  # a correlation of two points is always ±1

    class Params(Params):
        columns: list[str] = Field(
            default_factory=lambda: list(THESIS_COLUMNS), min_length=1, description="DNA columns to learn and draw"
        )
        threshold: float = Field(0.3, ge=0.0, le=1.0, description="|Pearson corr| from which a pair gets a 2-D PDF")
        bins: int = Field(50, ge=2, le=1000, description="histogram bins per axis (thesis: 50)")
        method: Literal["linear", "cubic", "biharmonic", "thin_plate_spline"] = Field(
            "cubic", description="interpolation turning the histogram into a PDF (thesis: cubic)"
        )
        refine: int = Field(4, ge=1, le=16, description="the PDF is tabulated this many times finer than the bins")
        smoothing: float = Field(
            1e-3, ge=0.0, description="penalty weight of the smoothing thin-plate spline (method thin_plate_spline)"
        )
        pairs: list[tuple[str, str]] = Field(
            default_factory=lambda: [("aspect_ratio", "c")],
            description="pairs always drawn jointly (ignored where a column is not in columns)",
        )

    def fit(self, dna) -> HistogramPDFSampler:
        cols = list(dict.fromkeys(self.params.columns))
        X = require_columns(dna, cols, self.name or "gsc_histogram", self.min_parents)
        self.columns_ = cols
        self.data_ = X
        const = [cols.index(c) for c in constant_drawn_columns(X, cols, self.name or "gsc_histogram")]
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.corrcoef(X, rowvar=False) if len(X) > 1 else np.full((len(cols), len(cols)), np.nan)
        corr = np.array(corr, float, ndmin=2)
        corr[const, :] = corr[:, const] = np.nan  # a constant column has no correlation, not that of its rounding noise
        np.fill_diagonal(corr, 1.0)
        self.correlation_ = corr
        idx = {c: i for i, c in enumerate(cols)}
        fixed = [(p, q) for p, q in self.params.pairs if p in idx and q in idx and p != q]
        self.joint_pairs_ = correlated_pairs(corr, cols, self.params.threshold, fixed)
        # every pair above the threshold gets a PDF (for conditional draws), plus the joint ones
        wanted = set(self.joint_pairs_)
        for i, j in combinations(range(len(cols)), 2):
            if abs(np.nan_to_num(corr[i, j])) >= max(self.params.threshold, 1e-12):
                wanted.add((cols[i], cols[j]))
        self.pdfs_: dict[tuple[str, ...], PDFTable] = {}
        for p, q in sorted(wanted):
            self.pdfs_[(p, q)] = histogram_pdf(
                X[:, [idx[p], idx[q]]], self.params.bins, self.params.method, self.params.refine, self.params.smoothing
            )
        for c in cols:  # 1-D PDFs of every column: singles in sample(), unconditioned ones in sample_given()
            self.pdfs_[(c,)] = histogram_pdf(
                X[:, [idx[c]]], self.params.bins, self.params.method, self.params.refine, self.params.smoothing
            )
        self._fitted = True
        return self

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        out: dict[str, np.ndarray] = {}
        for p, q in self.joint_pairs_:
            xy = rejection_sample(self.pdfs_[(p, q)], n, rng)
            out[p], out[q] = xy[:, 0], xy[:, 1]
        for c in self.columns_:
            if c not in out:
                out[c] = rejection_sample(self.pdfs_[(c,)], n, rng)[:, 0]
        return add_derived_ratios(out)

    def sample_given(self, given: Mapping[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        given = validated_given(given, self.columns_, self.name or "gsc_histogram")
        n = len(next(iter(given.values()))) if given else 1
        out = dict(given)
        idx = {c: i for i, c in enumerate(self.columns_)}
        for c in self.columns_:
            if c in out:
                continue
            best, best_corr = None, -1.0
            for g in given:
                key = (g, c) if (g, c) in self.pdfs_ else (c, g) if (c, g) in self.pdfs_ else None
                if key is not None and abs(np.nan_to_num(self.correlation_[idx[g], idx[c]])) > best_corr:
                    best, best_corr = key, abs(np.nan_to_num(self.correlation_[idx[g], idx[c]]))
            if best is None:
                out[c] = rejection_sample(self.pdfs_[(c,)], n, rng)[:, 0]
            else:
                gdim = 0 if best[0] in given else 1
                out[c] = conditional_sample(self.pdfs_[best], gdim, given[best[gdim]], rng)
        return out

    @property
    def acceptance_rates(self) -> dict[str, float]:
        if not self._fitted:
            return {}
        return {"|".join(k): t.acceptance_rate for k, t in self.pdfs_.items() if t.proposals}
