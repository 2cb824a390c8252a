"""Quality controls: accept a finished clone only when it matches its reference within a tolerance."""
from __future__ import annotations

from typing import Literal, Mapping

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

    def fit(self, parents, sampler) -> "_ReferenceCheck":
        self.sampler_ = sampler
        self._fitted = True
        return self

    def measure(self, shape: Shape) -> float:  # pragma: no cover - per subclass
        raise NotImplementedError

    def reference(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> tuple[float, dict[str, float]]:
        col = self.column
        if self.params.mode == "target":
            if col not in targets:
                raise InputError(f"{self.name}: mode='target' needs a {col!r} target; add {col!r} to the sampler's columns or "
                                 f"use mode='conditional'")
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
        reason = "" if ok else f"{self.column} {value:.5g} is {err:.2%} from the reference {ref:.5g} (tolerance {self.params.tolerance:.2%})"
        return Verdict(ok, self.name or type(self).__name__, {self.column: value, "relative_error": err} | extra,
                       {self.column: ref}, reason)


class VolumeSurfaceCheck(_ReferenceCheck):
    """Volume-surface ratio QC (thesis section 2.4): accept when |V/A(clone) - ref| / ref <=
    ``tolerance`` (thesis: 1 %). V/A is measured on the clone's mesh
    (grains.descriptors.volume_surface.volume_surface_ratio). ``mode='target'``: ref is the
    clone's own sampled V/A target. ``mode='conditional'`` (the thesis): ref is drawn from the
    fitted sampler conditioned on the clone's measured shortest principal length c."""

    column = "volume_surface_ratio"

    class Params(Params):
        tolerance: float = Field(0.01, gt=0.0, le=1.0, description="relative tolerance on V/A (thesis: 0.01)")
        mode: Literal["target", "conditional"] = Field("target", description="reference: the target V/A, or a draw given the clone's c")

    def measure(self, shape: Shape) -> float:
        from grains.descriptors.volume_surface import volume_surface_ratio

        return float(volume_surface_ratio(shape))


class DiameterCheck(_ReferenceCheck):
    """Grain-diameter QC (the fix the thesis proposes in section 4 for its diameter bias): accept
    when |D(clone) - ref| / ref <= ``tolerance`` for the equivalent diameter D = (6V/pi)^(1/3).
    ``mode='target'``: ref is the clone's sampled ``equivalent_diameter``; ``mode='conditional'``:
    a draw from the fitted sampler given the clone's measured c."""

    column = "equivalent_diameter"

    class Params(Params):
        tolerance: float = Field(0.02, gt=0.0, le=1.0, description="relative tolerance on the equivalent diameter")
        mode: Literal["target", "conditional"] = Field("target", description="reference: the target diameter, or a draw given c")

    def measure(self, shape: Shape) -> float:
        return float((6.0 * shape.volume / np.pi) ** (1.0 / 3.0))
