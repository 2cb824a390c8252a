"""Kind-specific drivers: how the checks feed, fit and run a plugin of each kind."""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import InputError
from ..interfaces import KINDS, PolishResult, SimulationResult, Verdict
from ..population import DNA, Population
from ..shape import Shape, check_mesh
from ._kit import Kit

#: the units a descriptor may declare for a column or vector ("L": the parents' length unit)
UNITS = ("-", "L", "L^2", "L^3", "L^-1", "L^-2", "rad", "deg")


def _timing(key: str) -> bool:
    """A key holding seconds (``..._s``, ``seconds_...``): provenance that two runs need not agree on."""
    return key.endswith("_s") or "seconds" in key


def _finite_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(float(value))


def _finite_arrays(out: Any, n: int, what: str) -> None:
    assert isinstance(out, Mapping) and out, f"{what} returned {type(out).__name__}, not a non-empty dict of column -> array"
    for col, values in out.items():
        arr = np.asarray(values, float)
        assert arr.shape == (n,), f"{what}: column {col!r} has shape {arr.shape}, expected ({n},)"
        assert np.all(np.isfinite(arr)), f"{what}: column {col!r} holds non-finite values {arr}"


class Driver(ABC):
    """Feeds one kind: ``inputs`` (fresh each call), ``fit``, ``produce`` (the kind's output) and ``validate``."""

    fits = False  # the checks call fit before producing
    slow = False

    def ready(self, cls: type, kit: Kit) -> str | None:
        return None  # a reason the driver cannot run this plugin, or None

    def inputs(self, kit: Kit, cls: type) -> dict[str, Any]:
        return {}

    def fit(self, obj: Any, inp: dict[str, Any]) -> Any:
        return obj

    @abstractmethod
    def produce(self, obj: Any, inp: dict[str, Any], rng: np.random.Generator) -> Any: ...

    def validate(self, obj: Any, out: Any, inp: dict[str, Any]) -> None:  # noqa: B027 - a driver may add no check
        return None

    def unfitted_calls(self, obj: Any, inp: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
        """Each produce-method, as a call to try before fit."""
        return {"produce": lambda: self.produce(obj, inp, rng)}

    def comparable(self, out: Any) -> Any:
        """The part of an output two runs must agree on."""
        return out


class DescriptorDriver(Driver):
    def inputs(self, kit, cls):
        return {"shapes": kit.parents(cls).shapes}

    def produce(self, obj, inp, rng):
        return [obj.compute(s) for s in inp["shapes"]]

    def validate(self, obj, out, inp):
        columns, vectors = dict(type(obj).columns), dict(type(obj).vectors)
        assert columns or vectors, "declares no columns and no vectors"
        assert not set(columns) & set(vectors), f"{sorted(set(columns) & set(vectors))} are both columns and vectors"
        bad = {k: u for k, u in {**columns, **vectors}.items() if u not in UNITS}
        assert not bad, f"units {bad} are not among {UNITS}"
        lengths: dict[str, set[int]] = {v: set() for v in vectors}
        for shape, row in zip(inp["shapes"], out):
            sid = shape.meta.get("id")
            assert isinstance(row, Mapping), f"compute({sid}) returned {type(row).__name__}, not a dict"
            missing, extra = (set(columns) | set(vectors)) - set(row), set(row) - set(columns) - set(vectors)
            assert not missing and not extra, (
                f"compute({sid}) returned keys {sorted(row)}: missing {sorted(missing)}, undeclared {sorted(extra)}"
            )
            bad_values = {c: row[c] for c in columns if not _finite_real(row[c])}
            assert not bad_values, f"compute({sid}): {bad_values} are not finite real numbers"
            for v in vectors:
                arr = np.asarray(row[v])
                assert arr.ndim == 1 and arr.size and np.all(np.isfinite(arr)), (
                    f"compute({sid}): vector {v!r} is not a non-empty finite 1-D array (shape {arr.shape})"
                )
                lengths[v].add(arr.size)
        uneven = {v: sorted(n) for v, n in lengths.items() if len(n) > 1}
        assert not uneven, f"vectors change length from shape to shape: {uneven}"
        dna = DNA({c: [r[c] for r in out] for c in columns}, columns, {v: np.vstack([r[v] for r in out]) for v in vectors})
        summary = obj.summarize(dna)
        assert isinstance(summary, Mapping), f"summarize returned {type(summary).__name__}, not a dict"
        bad_values = {k: v for k, v in summary.items() if not (_finite_real(v) or v is None)}
        assert not bad_values, f"summarize: {bad_values} are not real numbers"


class SamplerDriver(Driver):
    fits = True

    def inputs(self, kit, cls):
        return {"dna": kit.parents(cls).dna}

    def fit(self, obj, inp):
        return obj.fit(inp["dna"])

    def produce(self, obj, inp, rng):
        drawn = obj.sample(4, rng)
        for col in list(drawn):  # the first column it lets a caller give
            given = {col: np.asarray(drawn[col], float)[:2].copy()}
            try:
                return {"sample": drawn, "given": given, "sample_given": obj.sample_given(given, rng)}
            except InputError:
                continue
        return {"sample": drawn, "given": None, "sample_given": None}

    def unfitted_calls(self, obj, inp, rng):
        col = next(iter(inp["dna"].columns))
        return {
            "sample": lambda: obj.sample(2, rng),
            "sample_given": lambda: obj.sample_given({col: inp["dna"].columns[col][:1]}, rng),
        }

    def validate(self, obj, out, inp):
        _finite_arrays(out["sample"], 4, "sample(4, rng)")
        assert out["given"] is not None, f"sample_given refused every column sample draws ({', '.join(out['sample'])})"
        ((col, values),) = out["given"].items()
        _finite_arrays(out["sample_given"], 2, f"sample_given({{{col!r}: 2 values}})")
        assert np.array_equal(np.asarray(out["sample_given"][col], float), values), (
            f"sample_given changed the given {col!r} values {values} to {out['sample_given'][col]}"
        )
        rates = obj.acceptance_rates
        bad = {k: r for k, r in dict(rates).items() if not (_finite_real(r) and 0.0 <= r <= 1.0)}
        assert not bad, f"acceptance_rates {bad} are not rates in [0, 1]"


class EmbryoDriver(Driver):
    fits = True

    def inputs(self, kit, cls):
        return {"parents": kit.parents(cls), "targets": kit.targets(1, cls)}

    def fit(self, obj, inp):
        return obj.fit(inp["parents"])

    def produce(self, obj, inp, rng):
        return obj.grow(inp["targets"], rng)

    def validate(self, obj, out, inp):
        assert isinstance(out, Shape), f"grow returned {type(out).__name__}, not a Shape"
        check_mesh(out.mesh)
        assert math.isfinite(out.volume) and out.volume > 0, f"grow returned a shape of volume {out.volume}"


class PolisherDriver(Driver):
    fits = True

    def inputs(self, kit, cls):
        parents = kit.parents(cls)
        i = min(6, len(parents.shapes) - 1)  # a capsule, polished on a coarse grid: a few cheap evaluations
        embryo = (kit.inputs(cls) or {}).get("embryo")
        if embryo is not None:  # the hook names the embryo whose raw clones this polisher expects
            shape = kit.grown(embryo, i, cls)
        else:
            s = parents.shapes[i]
            shape = type(s)(mesh=s.mesh.copy(), meta=dict(s.meta), levelset_resolution=24, validate=False)
        return {"parents": parents, "shape": shape, "targets": kit.targets(i, cls)}

    def fit(self, obj, inp):
        return obj.fit(inp["parents"])

    def produce(self, obj, inp, rng):
        return obj.polish(inp["shape"], inp["targets"], rng)

    def validate(self, obj, out, inp):
        assert isinstance(out, PolishResult), f"polish returned {type(out).__name__}, not a PolishResult"
        assert isinstance(out.shape, Shape), f"PolishResult.shape is {type(out.shape).__name__}, not a Shape"
        assert isinstance(out.reached, (bool, np.bool_)), f"PolishResult.reached is {out.reached!r}, not a bool"
        assert isinstance(out.iterations, (int, np.integer)) and out.iterations >= 0, (
            f"PolishResult.iterations is {out.iterations!r}, not a count"
        )
        assert math.isfinite(out.shape.volume) and out.shape.volume > 0, f"the polished shape has volume {out.shape.volume}"


class QualityControlDriver(Driver):
    fits = True

    def inputs(self, kit, cls):
        parents = kit.parents(cls)
        return {
            "parents": parents,
            "sampler": kit.sampler(parents),
            "shape": kit.parents(cls).shapes[1],
            "targets": kit.targets(1, cls),
        }

    def fit(self, obj, inp):
        return obj.fit(inp["parents"], inp["sampler"])

    def produce(self, obj, inp, rng):
        return obj.check(inp["shape"], inp["targets"], rng)

    def validate(self, obj, out, inp):
        assert isinstance(out, Verdict), f"check returned {type(out).__name__}, not a Verdict"
        assert isinstance(out.accepted, (bool, np.bool_)), f"Verdict.accepted is {out.accepted!r}, not a bool"
        assert isinstance(out.check, str) and out.check, f"Verdict.check is {out.check!r}, not the check's name"
        assert out.accepted or out.reason, "a rejecting Verdict gives no reason"


class SourceDriver(Driver):
    def ready(self, cls, kit):
        return None if kit.inputs(cls) is not None else "no _conformance_inputs hook supplies an input to load"

    def produce(self, obj, inp, rng):
        return obj.load()

    def comparable(self, out):
        report = {k: v for k, v in out.report.items() if not _timing(k)}
        return {"shapes": out.shapes, "dna": out.dna, "name": out.name, "length_unit": out.length_unit, "report": report}

    def validate(self, obj, out, inp):
        assert isinstance(out, Population), f"load returned {type(out).__name__}, not a Population"
        assert out.shapes and all(isinstance(s, Shape) for s in out.shapes), "load returned no shapes, or non-Shape items"


class SimulatorDriver(Driver):
    slow = True

    def ready(self, cls, kit):
        return None if kit.inputs(cls) is not None else "no _conformance_inputs hook asks for a run"

    def inputs(self, kit, cls):
        return {"population": kit.parents(cls), "workdir": str(kit.workdir)}

    def produce(self, obj, inp, rng):
        import tempfile

        return obj.run(inp["population"], rng, tempfile.mkdtemp(prefix="run-", dir=inp["workdir"]))

    def comparable(self, out):
        return {"scalars": {k: v for k, v in out.scalars.items() if not _timing(k)}, "series": out.series}

    def validate(self, obj, out, inp):
        assert isinstance(out, SimulationResult), f"run returned {type(out).__name__}, not a SimulationResult"
        bad = {k: v for k, v in out.scalars.items() if not _finite_real(v)}
        assert not bad, f"SimulationResult.scalars {bad} are not finite"


DRIVERS: dict[str, Driver] = {
    "descriptors": DescriptorDriver(),
    "samplers": SamplerDriver(),
    "embryos": EmbryoDriver(),
    "polishers": PolisherDriver(),
    "quality_controls": QualityControlDriver(),
    "sources": SourceDriver(),
    "simulators": SimulatorDriver(),
}


def kind_of(cls: type) -> str | None:
    """The KINDS key of a plugin class (the most derived interface it subclasses)."""
    found = [k for k, base in KINDS.items() if isinstance(cls, type) and issubclass(cls, base)]
    return max(found, key=lambda k: len(KINDS[k].__mro__)) if found else None


def driver_for(cls: type) -> Driver | None:
    return DRIVERS.get(kind_of(cls) or "")
