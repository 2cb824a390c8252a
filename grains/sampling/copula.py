"""A Gaussian-copula sampler: every chosen DNA column jointly, every pairwise dependence kept."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone._lazy import module  # imported on first use: `shapeclone plugins` starts at once
from shapeclone.errors import InputError
from shapeclone.interfaces import Params, Sampler

from ..geometry.ellipsoid import SIZED_COLUMNS, from_shape_fractions, shape_fractions
from ._common import add_derived_ratios, constant_drawn_columns, require_columns, validated_given
from .pdf import cdf_function, normal_scores, quantile_function

special = module("scipy.special")  # ndtr and ndtri: scipy.stats.norm's cdf and ppf, without importing scipy.stats

# the lengths as c and the two ratios b/a, c/b (within (0, 1]): a >= b >= c holds for every draw
# without sorting, which would move the marginals (see _common.add_derived_ratios)
COPULA_COLUMNS = ["c", "elongation", "flatness", "roundness", "volume_surface_ratio", "equivalent_diameter"]


def gaussian_conditional(R: np.ndarray, given_idx: list[int], z_given: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Mean (m, k) and covariance (k, k) of the other standard-normal scores given ``z_given``
    (m, g) for a correlation matrix ``R``; the pseudo-inverse copes with singular blocks."""
    other = [i for i in range(len(R)) if i not in given_idx]
    Rgg = R[np.ix_(given_idx, given_idx)]
    Rog = R[np.ix_(other, given_idx)]
    K = Rog @ np.linalg.pinv(Rgg)
    mean = z_given @ K.T
    cov = R[np.ix_(other, other)] - K @ Rog.T
    return mean, 0.5 * (cov + cov.T), other


def correlated_normals(cov: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, k) normal draws with covariance ``cov`` (symmetric square root, so a semi-definite
    matrix from degenerate columns is fine)."""
    w, V = np.linalg.eigh(cov)
    root = V * np.sqrt(np.clip(w, 0.0, None))
    return rng.standard_normal((n, len(cov))) @ root.T


class GaussianCopulaSampler(Sampler):
    """Gaussian copula of the parents' DNA over ``columns`` (a shapeclone extension of GSC 2.0).

    Marginals: the empirical quantile function of each column (monotone PCHIP through the order
    statistics at Hazen plotting positions (i - 1/2)/n, scipy.interpolate.PchipInterpolator), so
    draws reproduce each marginal and stay within the parents' range. Dependence: the correlation
    matrix R of the van der Waerden normal scores Phi^-1(rank/(n+1)) (a constant column is
    independent of the rest). ``sample``: z ~ N(0, R), x_j = Q_j(Phi(z_j)) — every pairwise
    (rank) correlation is kept, not only the few pairs of the histogram sampler, with no
    rejection. ``sample_given``: the given values are mapped to scores through the interpolated
    empirical CDF and the other scores are drawn from the conditional Gaussian.
    Lengths: by default c, elongation = b/a and flatness = c/b are drawn and a, b derived, so
    a >= b >= c holds for every draw; with a, b, c as columns each draw is sorted instead.

    ``size_free`` (default on, when the lengths are drawn): V/A and the equivalent diameter are
    drawn as their fractions of the principal-length ellipsoid's (V/A over the ellipsoid's V/A,
    V over its volume; grains.geometry.ellipsoid.shape_fractions) and converted back with
    the draw's own lengths. Why: V/A and the volume are nearly fixed by a, b, c (an ellipsoid's
    are exactly), a dependence a Gaussian copula of rank scores does not hold to within a few
    percent. Drawn as they are, the targets' V/A fraction spread 1.8x the parents' and the volume
    fraction 3.3x (500 synthetic parents; snow 1.2x / 1.8x): target sets no grain has, which the
    polisher could only meet by distorting the clone.

    ``size_from`` (size-free mode with c, elongation, flatness and the equivalent diameter among
    the columns): which drawn variable carries the size. ``equivalent_diameter`` (default): D is
    drawn as it is, c's slot carries the volume fraction V / (pi abc / 6), and the lengths follow,
    a = (D³ / (fraction e² f))^(1/3), b = e a, c = f b; ``c``: c is drawn and D follows from the
    fraction. Why: a length is the product of the size and the shape ratios, a dependence the
    copula holds only loosely; drawn from c, b's spread came out +6 % and a's +4 % on 2000
    synthetic parents (D +3 %; snow a +4.5 %), from D within 3.5 % and 2 %.
    """

    min_parents = 3  # a correlation of two points is always ±1

    class Params(Params):
        columns: list[str] = Field(
            default_factory=lambda: list(COPULA_COLUMNS), min_length=1, description="DNA columns drawn jointly"
        )
        bandwidth: float = Field(
            1.0,
            gt=0.0,
            le=1.0,
            description="1: the Gaussian copula; below 1: a smoothed bootstrap that "
            "keeps more non-linear ties (docs/cloning.md#samplers)",
        )
        size_free: bool = Field(
            True, description="draw V/A and volume as fractions of the principal-length ellipsoid's (needs the lengths drawn)"
        )
        size_from: Literal["equivalent_diameter", "c"] = Field(
            "equivalent_diameter", description="in size-free mode, what sets the size: the equivalent diameter D or c"
        )

    def fit(self, dna) -> GaussianCopulaSampler:
        cols = list(dict.fromkeys(self.params.columns))
        who = self.name or "gaussian_copula"
        X = require_columns(dna, cols, who, self.min_parents)
        draws_lengths = {"c", "elongation", "flatness"} <= set(cols) or {"a", "b", "c"} <= set(cols)
        self.size_free_columns_ = [c for c in cols if c in SIZED_COLUMNS] if self.params.size_free and draws_lengths else []
        self.size_from_diameter_ = (
            bool(self.size_free_columns_)
            and self.params.size_from == "equivalent_diameter"
            and {"c", "elongation", "flatness", "equivalent_diameter"} <= set(cols)
        )
        if self.size_free_columns_:
            L = require_columns(dna, ["a", "b", "c"], who)
            frac = shape_fractions(L, {c: X[:, cols.index(c)] for c in self.size_free_columns_})
            X = X.copy()
            for c in self.size_free_columns_:
                # with the size from D, D is drawn as it is and c's slot carries the volume fraction
                slot = "c" if self.size_from_diameter_ and c == "equivalent_diameter" else c
                X[:, cols.index(slot)] = frac[c]
        self.columns_ = cols
        self.constant_columns_ = constant_drawn_columns(X, cols, who)
        self.quantiles_ = [quantile_function(X[:, j]) for j in range(len(cols))]
        self.cdfs_ = [cdf_function(X[:, j]) for j in range(len(cols))]
        Z = normal_scores(X) if len(X) > 1 else np.zeros_like(X)
        with np.errstate(invalid="ignore", divide="ignore"):
            R = np.atleast_2d(np.corrcoef(Z, rowvar=False)) if len(X) > 1 else np.eye(len(cols))
        R = np.nan_to_num(R)  # constant columns: no dependence
        for j in (cols.index(c) for c in self.constant_columns_):  # nor from the ranks of their rounding noise
            R[j, :] = R[:, j] = 0.0
        np.fill_diagonal(R, 1.0)
        self.correlation_ = R
        sd = Z.std(axis=0)
        self.scores_ = Z / np.where(sd > 0, sd, 1.0)  # unit variance: the smoothed bootstrap then keeps R exactly
        self._fitted = True
        return self

    def _to_values(self, Z: np.ndarray, idx: list[int]) -> dict[str, np.ndarray]:
        U = special.ndtr(Z)
        return {self.columns_[j]: self.quantiles_[j](U[:, k]) for k, j in enumerate(idx)}

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        h = float(self.params.bandwidth)
        if h >= 1.0:
            Z = correlated_normals(self.correlation_, int(n), rng)
        else:  # a smoothed bootstrap of the parents' scores (see Params.bandwidth)
            pick = rng.integers(0, len(self.scores_), size=int(n))
            Z = np.sqrt(1.0 - h * h) * self.scores_[pick] + h * correlated_normals(self.correlation_, int(n), rng)
        return self._with_sizes(
            add_derived_ratios(self._lengths_from_diameter(self._to_values(Z, list(range(len(self.columns_))))))
        )

    def _lengths_from_diameter(self, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``size_from='equivalent_diameter'``: c from the drawn D, ratios and volume fraction (in c's slot)."""
        if self.size_from_diameter_:
            e, f = out["elongation"], out["flatness"]
            a = np.cbrt(out["equivalent_diameter"] ** 3 / (out["c"] * e * e * f))
            out["c"] = f * e * a
        return out

    def _with_sizes(self, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Size-free draws (``size_free``) back to V/A and equivalent diameter, with the draw's lengths."""
        if not self.size_free_columns_:
            return out
        if all(k in out for k in ("a", "b", "c")):  # the fractions do not depend on the lengths' order
            L = np.column_stack([out["a"], out["b"], out["c"]])
        else:
            b = out["c"] / out["flatness"]
            L = np.column_stack([b / out["elongation"], b, out["c"]])
        back = [c for c in self.size_free_columns_ if not (self.size_from_diameter_ and c == "equivalent_diameter")]
        out.update(from_shape_fractions(L, {c: out[c] for c in back}))
        return out

    def sample_given(self, given: Mapping[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        who = self.name or "gaussian_copula"
        given = validated_given(given, self.columns_, who)
        if not given:
            return self.sample(1, rng)
        sized = [c for c in given if c in self.size_free_columns_ or (self.size_from_diameter_ and c == "c")]
        if sized:
            raise InputError(
                f"{who}.sample_given: {', '.join(map(repr, sized))} are drawn size-free (as fractions of "
                f"the principal-length ellipsoid's, or c from D), so they cannot be given; set "
                f"{who}.size_free: false to condition on them (or size_from: c to condition on c)"
            )
        gidx = [self.columns_.index(k) for k in given]
        n = len(next(iter(given.values())))
        zg = np.column_stack([special.ndtri(np.clip(self.cdfs_[j](given[self.columns_[j]]), 1e-9, 1 - 1e-9)) for j in gidx])
        out = dict(given)
        h = float(self.params.bandwidth)
        if h >= 1.0:
            mean, cov, other = gaussian_conditional(self.correlation_, gidx, zg)
            if other:
                out.update(self._to_values(mean + correlated_normals(cov, n, rng), other))
        else:
            # the smoothed bootstrap is a mixture of Gaussians N(sqrt(1 - h²) z_i, h² R): given the
            # scores zg, a parent i is picked with the weight of its component at zg, then the other
            # scores come from that component's conditional Gaussian
            c = np.sqrt(1.0 - h * h)
            mu = c * self.scores_  # (n_parents, k)
            resid = zg[:, None, :] - mu[None][:, :, gidx]  # (n, n_parents, g)
            Rgg = self.correlation_[np.ix_(gidx, gidx)]
            P = np.linalg.pinv(h * h * Rgg)
            logw = -0.5 * np.einsum("npg,gh,nph->np", resid, P, resid)
            w = np.exp(logw - logw.max(axis=1, keepdims=True))
            w /= w.sum(axis=1, keepdims=True)
            pick = np.array([rng.choice(len(mu), p=row) for row in w])
            mean, cov, other = gaussian_conditional(self.correlation_, gidx, zg - mu[pick][:, gidx])
            if other:
                Z = mu[pick][:, other] + mean + h * correlated_normals(cov, n, rng)
                out.update(self._to_values(Z, other))
        return self._with_sizes(self._lengths_from_diameter(out))

    @property
    def acceptance_rates(self) -> dict[str, float]:
        return {"copula": 1.0} if self._fitted else {}
