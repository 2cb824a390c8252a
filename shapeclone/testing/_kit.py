"""The kit's inputs: analytic parents measured with the registered descriptors, a resampling sampler."""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..interfaces import Descriptor, Plugin, Sampler
from ..population import DNA, Population
from ._shapes import kit_shapes

log = logging.getLogger(__name__)

#: the hook a plugin may define: ``_conformance_inputs(workdir: Path) -> dict`` (a classmethod)
HOOK = "_conformance_inputs"


class ResamplingSampler(Sampler):
    """The kit's sampler: draws whole parent rows; ``sample_given`` takes the parent nearest the given values."""

    def fit(self, dna: DNA) -> ResamplingSampler:
        self.columns_ = list(dna.columns)
        self.data_ = dna.matrix(self.columns_)
        self._fitted = True
        return self

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        rows = self.data_[rng.integers(0, len(self.data_), size=int(n))]
        return {c: rows[:, j] for j, c in enumerate(self.columns_)}

    def sample_given(self, given: Mapping[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
        self._require_fitted()
        unknown = [c for c in given if c not in self.columns_]
        if unknown:
            raise InputError(f"resampling sampler: no column {unknown[0]!r}; columns are {', '.join(self.columns_)}")
        idx = [self.columns_.index(c) for c in given]
        scale = np.where(self.data_.std(axis=0) > 0, self.data_.std(axis=0), 1.0)[idx]
        g = np.column_stack([np.asarray(v, float) for v in given.values()])
        nearest = np.argmin((((g[:, None, :] - self.data_[None][:, :, idx]) / scale) ** 2).sum(axis=2), axis=1)
        out = {c: self.data_[nearest, j] for j, c in enumerate(self.columns_)}
        out.update({c: np.asarray(v, float) for c, v in given.items()})
        return out


def registered_descriptors() -> list[Descriptor]:
    """One default instance of every registered descriptor that loads and needs no parameter."""
    from .. import registry

    out = []
    for name, info in registry.available("descriptors").items():
        try:
            out.append(info.load()())
        except Exception as exc:  # a broken descriptor fails its own checks; the kit's parents do without it
            log.debug("conformance parents: descriptor %s left out (%s)", name, exc)
    return out


def measured(shapes: list, descriptors: list[Descriptor], name: str = "kit") -> Population:
    """A Population of ``shapes`` measured with each descriptor that measures all of them."""
    usable = []
    for d in descriptors:
        try:
            for s in shapes:
                d.compute(s)
        except Exception as exc:
            log.debug("conformance parents: descriptor %s left out (%s)", d.name or type(d).__name__, exc)
            continue
        usable.append(d)
    pop = Population(shapes=shapes, name=name, length_unit="mm", report={"source": "shapeclone.testing"})
    pop.measure(usable)
    return pop


class Kit:
    """What the checks feed plugins: ``parents`` (the analytic shapes measured with every registered
    descriptor, or the ones passed), target rows of their DNA, a fitted resampling sampler, a workdir."""

    def __init__(
        self, parents: Population | None = None, workdir: str | Path | None = None, params: Mapping[str, Any] | None = None
    ) -> None:
        self._parents = parents
        self._workdir = Path(workdir) if workdir is not None else None
        self.params = dict(params or {})
        self._inputs: dict[type, dict[str, Any] | None] = {}
        self._populations: dict[tuple, Population] = {}

    def _measured(self, cls: type | None) -> Population:
        """The caller's parents, or the kit's shapes measured with the descriptors ``cls``'s hook names
        (registered names or instances; default: every registered descriptor), measured once."""
        from .. import registry

        if self._parents is not None:
            return self._parents
        names = tuple((self.inputs(cls) or {}).get("descriptors") or ()) if cls is not None else ()
        if names not in self._populations:
            chosen = [registry.create("descriptors", n) if isinstance(n, str) else n for n in names] if names else None
            self._populations[names] = measured(kit_shapes(), chosen or registered_descriptors())
        return self._populations[names]

    def parents(self, cls: type | None = None) -> Population:
        """A fresh Population of the parents for ``cls`` (new Shape objects, the same data)."""
        p = self._measured(cls)
        dna = p.dna
        copy = (
            DNA(
                {k: v.copy() for k, v in dna.columns.items()},
                dict(dna.units),
                {k: v.copy() for k, v in dna.vectors.items()},
                list(dna.ids),
            )
            if dna is not None
            else None
        )
        shapes = [
            type(s)(mesh=s.mesh.copy(), meta=dict(s.meta), levelset_resolution=s.levelset_resolution, validate=False)
            for s in p.shapes
        ]
        return Population(shapes=shapes, dna=copy, name=p.name, length_unit=p.length_unit, report=dict(p.report))

    def targets(self, i: int, cls: type | None = None) -> dict[str, float]:
        """Parent ``i``'s DNA columns as one row of targets."""
        dna = self._measured(cls).dna
        return {c: float(v[i % len(v)]) for c, v in dna.columns.items()} if dna is not None else {}

    def grown(self, embryo: str | Any, i: int, cls: type | None = None) -> Any:
        """A raw clone for parent ``i``'s targets from ``embryo`` (a registered name or an instance) fitted on the parents."""
        from .. import registry

        obj = registry.create("embryos", embryo) if isinstance(embryo, str) else embryo
        return obj.fit(self.parents(cls)).grow(self.targets(i, cls), np.random.default_rng(i))

    def sampler(self, parents: Population) -> ResamplingSampler:
        return ResamplingSampler().fit(parents.dna)

    @property
    def workdir(self) -> Path:
        if self._workdir is None:  # removed with the kit
            self._tmp = tempfile.TemporaryDirectory(prefix="shapeclone-conformance-")
            self._workdir = Path(self._tmp.name)
        return self._workdir

    def inputs(self, cls: type[Plugin]) -> dict[str, Any] | None:
        """What the plugin's ``_conformance_inputs`` hook supplies (None without the hook)."""
        if cls not in self._inputs:
            hook = getattr(cls, HOOK, None)
            workdir = self.workdir / f"{cls.__module__}.{cls.__qualname__}"
            if hook is not None:
                workdir.mkdir(parents=True, exist_ok=True)
            self._inputs[cls] = None if hook is None else hook(workdir)
        found = self._inputs[cls]
        return None if found is None else dict(found)

    def constructor_params(self, cls: type[Plugin]) -> dict[str, Any]:
        return {**(self.inputs(cls) or {}).get("params", {}), **self.params}

    def make(self, cls: type[Plugin]) -> Plugin:
        """A plugin built with the hook's and the caller's parameters."""
        try:
            return cls(**self.constructor_params(cls))
        except Exception as exc:
            required = [n for n, f in cls.Params.model_fields.items() if f.is_required()]
            need = (
                f"; its required parameters {required} need values: define the classmethod {HOOK}(workdir) "
                f"returning {{'params': {{...}}}}, or pass params= to check_plugin"
                if required
                else ""
            )
            raise AssertionError(f"cannot be constructed ({type(exc).__name__}: {exc}){need}") from exc
