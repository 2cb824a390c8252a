"""Quality controls: accept a finished clone only when it matches its reference within a tolerance."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from pydantic import Field

from shapeclone.errors import InputError
from shapeclone.interfaces import Params, QualityControl, Verdict
from shapeclone.shape import Shape


def relative_error(measured: float, reference: float) -> float:
    return abs(measured - reference) / abs(reference) if reference != 0 else float("inf")


def shortest_length(shape: Shape) -> float:
    from grains.descriptors.principal import principal_lengths

    return float(principal_lengths(shape)[2])


class _ReferenceCheck(QualityControl):
    column: str = ""

    def fit(self, parents, sampler) -> _ReferenceCheck:
        self.sampler_ = sampler
        self._fitted = True
        return self

    def measure(self, shape: Shape) -> float:  # pragma: no cover - per subclass
        raise NotImplementedError

    def reference(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> tuple[float, dict[str, float]]:
        col = self.column
        if self.params.mode == "target":
            if col not in targets:
                raise InputError(
                    f"{self.name}: mode='target' needs a {col!r} target; add {col!r} to the sampler's columns or "
                    f"use mode='conditional'"
                )
            return float(targets[col]), {}
        c = shortest_length(shape)
        ref = float(np.asarray(self.sampler_.sample_given({"c": np.array([c])}, rng)[col]).ravel()[0])
        return ref, {"c": c}

    def check(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> Verdict:
        self._require_fitted()
        value = self.measure(shape)
        ref, extra = self.reference(shape, targets, rng)
        err = relative_error(value, ref)
        ok = err <= self.params.tolerance
        reason = (
            ""
            if ok
            else f"{self.column} {value:.5g} is {err:.2%} from the reference {ref:.5g} (tolerance {self.params.tolerance:.2%})"
        )
        return Verdict(
            ok,
            self.name or type(self).__name__,
            {self.column: value, "relative_error": err} | extra,
            {self.column: ref},
            reason,
            excess=err / self.params.tolerance,
        )


class VolumeSurfaceCheck(_ReferenceCheck):
    """Accept a clone whose V/A is within tolerance of its reference (thesis section 2.4).

    Volume-surface ratio QC (thesis section 2.4): accept when |V/A(clone) - ref| / ref <=
    ``tolerance`` (thesis: 1 %). V/A is measured on the clone's mesh
    (grains.descriptors.volume_surface.volume_surface_ratio). ``mode='target'``: ref is the
    clone's own sampled V/A target. ``mode='conditional'`` (the thesis): ref is drawn from the
    fitted sampler conditioned on the clone's measured shortest principal length c."""

    column = "volume_surface_ratio"

    class Params(Params):
        tolerance: float = Field(0.01, gt=0.0, le=1.0, description="relative tolerance on V/A (thesis: 0.01)")
        mode: Literal["target", "conditional"] = Field(
            "target", description="reference: the target V/A, or a draw given the clone's c"
        )

    def measure(self, shape: Shape) -> float:
        from grains.descriptors.volume_surface import volume_surface_ratio

        return float(volume_surface_ratio(shape))


class DiameterCheck(_ReferenceCheck):
    """Accept a clone whose equivalent diameter is within tolerance of its reference.

    Grain-diameter QC (the fix the thesis proposes in section 4 for its diameter bias): accept
    when |D(clone) - ref| / ref <= ``tolerance`` for the equivalent diameter D = (6V/pi)^(1/3).
    ``mode='target'``: ref is the clone's sampled ``equivalent_diameter``; ``mode='conditional'``:
    a draw from the fitted sampler given the clone's measured c."""

    column = "equivalent_diameter"

    class Params(Params):
        tolerance: float = Field(0.02, gt=0.0, le=1.0, description="relative tolerance on the equivalent diameter")
        mode: Literal["target", "conditional"] = Field("target", description="reference: the target diameter, or a draw given c")

    def measure(self, shape: Shape) -> float:
        return float((6.0 * shape.volume / np.pi) ** (1.0 / 3.0))


class DescriptorCheck(QualityControl):
    """Accept a clone whose descriptor column is within tolerance of its sampled target.

    Any descriptor against the clone's own sampled target: accept when
    |value - target| <= ``tolerance`` x |target| (``relative``, default) or <= ``tolerance``
    (absolute). ``descriptor`` is a registered descriptor's name (e.g. ``convexity``,
    ``roundness``); ``column`` one of its columns (default: its only one, or the one named like
    the descriptor); the sampler must draw
    that column (e.g. the copula's ``columns``), else fit says so.

    Why: a check on a target is unbiased only if a rejected candidate is regrown for the same
    targets (``clone.attempts_per_target`` = ``clone.max_attempts_per_clone``): then every drawn
    target set is kept, and the clones' joint distribution is the targets' (the copula's, the
    parents') blurred by at most the tolerance in that column. With a fresh target per attempt the
    check would instead prefer the targets that are easy to reach. It trades time for accuracy:
    see docs/cloning.md, "Accuracy against time: descriptor checks"."""

    class Params(Params):
        descriptor: str = Field(..., min_length=1, description="registered descriptor that measures the column")
        column: str | None = Field(
            None, description="the descriptor's column (None: its only one, or the one named like the descriptor)"
        )
        tolerance: float = Field(..., gt=0.0, le=1.0, description="accepted difference from the target")
        relative: bool = Field(True, description="tolerance relative to |target| (else absolute)")

    @classmethod
    def _conformance_inputs(cls, workdir) -> dict:
        """The conformance kit's parameters: a check of the (always registered) volume_surface descriptor."""
        return {"params": {"descriptor": "volume_surface", "column": "volume_surface_ratio", "tolerance": 0.05}}

    def fit(self, parents, sampler) -> DescriptorCheck:
        from shapeclone import registry

        self.descriptor_ = registry.create("descriptors", self.params.descriptor, {})
        columns = list(self.descriptor_.columns)
        column = self.params.column
        if column is None and self.params.descriptor in columns:
            column = self.params.descriptor  # e.g. roundness (besides its inscribed_radius)
        if column is None:
            if len(columns) != 1:
                raise InputError(
                    f"{self.name or 'descriptor'} check: descriptor {self.params.descriptor!r} has columns "
                    f"{columns}; say which one with column:"
                )
            column = columns[0]
        elif column not in columns:
            raise InputError(
                f"{self.name or 'descriptor'} check: descriptor {self.params.descriptor!r} has no column "
                f"{column!r}; its columns are {columns}"
            )
        # one throwaway draw (its own generator: the run's streams are untouched) shows the targets
        sampled = list(sampler.sample(1, np.random.default_rng(0))) if sampler is not None else None
        if sampled is not None and column not in sampled:
            raise InputError(
                f"{self.name or 'descriptor'} check on {column!r}: the sampler does not draw it (it draws "
                f"{sampled}); add {column!r} to the sampler's columns"
            )
        self.column_ = column
        self._fitted = True
        return self

    def check(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> Verdict:
        self._require_fitted()
        col = self.column_
        if col not in targets:
            raise InputError(f"{self.name or 'descriptor'} check: no {col!r} target; add {col!r} to the sampler's columns")
        value = float(self.descriptor_.compute(shape)[col])
        ref = float(targets[col])
        err = relative_error(value, ref) if self.params.relative else abs(value - ref)
        ok = err <= self.params.tolerance
        unit = "relative" if self.params.relative else "absolute"
        reason = (
            ""
            if ok
            else f"{col} {value:.5g} is {err:.3g} ({unit}) from its target {ref:.5g} (tolerance {self.params.tolerance:.3g})"
        )
        # named by its column too: several descriptor checks report (and count rejections) apart
        return Verdict(
            ok,
            f"{self.name or 'descriptor'}:{col}",
            {col: value, "error": err},
            {col: ref},
            reason,
            excess=err / self.params.tolerance,
        )
