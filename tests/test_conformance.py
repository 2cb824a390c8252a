"""The conformance kit (shapeclone.testing) on every registered plugin, and on broken plugins it must catch."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field

from shapeclone import Descriptor, Embryo, Sampler, Shape, Source
from shapeclone.errors import ConfigError
from shapeclone.interfaces import KINDS, Params, QualityControl, Verdict
from shapeclone.testing import check_plugin, kit_shapes, parametrize_with_checks, registered_plugins
from shapeclone.testing._drivers import kind_of

PLUGINS = registered_plugins()


def test_the_kit_covers_every_kind_and_the_example_plugin():
    found = {(kind_of(cls), cls.name) for cls in PLUGINS}
    assert ("descriptors", "compactness") in found  # the third-party style package in plugins/
    assert {"sources", "descriptors", "samplers", "embryos", "polishers", "quality_controls", "simulators"} <= {
        k for k, _ in found
    }
    assert {k for k, _ in found} <= set(KINDS)


def test_every_registered_plugin_loads():
    from shapeclone import registry

    assert registry.disabled() == []
    for kind in KINDS:
        for info in registry.available(kind).values():
            assert info.load() in PLUGINS


# the checks that measure a 45³ shape several times: in the whole suite, not the quick loop
HEAVY = {
    "descriptors.roundness-same_seed_same_output",
    "descriptors.roundness-pickle_fitted",
    "descriptors.convexity-output_contract",
    "embryos.sdf_modes-same_seed_same_output",
    "embryos.sdf_modes-pickle_fitted",
    "embryos.sdf_modes-output_contract",
    "embryos.sdf_modes-fit_returns_self",
    "embryos.sdf_modes-inputs_not_mutated",
    "descriptors.convexity-same_seed_same_output",
    "sources.parts-output_contract",  # measures three generated parts with every descriptor
}


def _quick_loop_marks(mark):
    names, params = mark.args[0], mark.args[1]
    params = [pytest.param(*p.values, marks=[*p.marks, pytest.mark.slow], id=p.id) if p.id in HEAVY else p for p in params]
    return pytest.mark.parametrize(names, params)


@_quick_loop_marks(parametrize_with_checks(PLUGINS))
def test_registered_plugin(plugin, check):
    check(plugin)


def test_kit_shapes_are_closed_and_distinct():
    shapes = kit_shapes()
    volumes = [s.volume for s in shapes]
    assert len(shapes) == 8 and len(set(np.round(volumes, 6))) == 8
    assert abs(volumes[0] - 4 / 3 * np.pi) < 0.03 * 4 / 3 * np.pi  # the unit icosphere (subdivision 3)
    assert abs(volumes[4] - 1.8 * 1.4 * 1.0) < 1e-9  # the 1.8 x 1.4 x 1.0 box, rotated


def test_one_test_id_per_plugin_and_check():
    from shapeclone_compactness import Compactness

    mark = parametrize_with_checks([Compactness])
    ids = [p.id for p in mark.args[1]]
    assert "descriptors.compactness-unknown_parameter_refused" in ids
    assert "descriptors.compactness-inputs_not_mutated" in ids
    assert len(ids) == len(set(ids)) == 10


# -- deliberately broken plugins: the kit must name the plugin and the rule ------------------------
class _Volume(Descriptor):
    """Volume, for the broken variants below."""

    columns = {"kit_volume": "L^3"}

    def compute(self, shape):
        return {"kit_volume": float(shape.volume)}


class MissingColumn(_Volume):
    """Declares a column it never returns."""

    columns = {"kit_volume": "L^3", "kit_area": "L^2"}


class BadUnit(_Volume):
    """Declares a unit outside the allowed set."""

    columns = {"kit_volume": "mm^3"}


class WritesTargets(QualityControl):
    """Notes its measurement in the clone's targets."""

    def check(self, shape, targets, rng):
        targets["measured_volume"] = float(shape.volume)
        return Verdict(True, "writes_targets")


class _Bootstrap(Sampler):
    """Draws parent rows of column c, for the broken variants below."""

    def fit(self, dna):
        self.c_ = np.array(dna["c"], float)
        self._fitted = True
        return self

    def sample(self, n, rng):
        self._require_fitted()
        return {"c": rng.choice(self.c_, size=n)}

    def sample_given(self, given, rng):
        self._require_fitted()
        return {"c": np.asarray(given["c"], float)}


class FitReturnsNone(_Bootstrap):
    """Forgets to return self."""

    def fit(self, dna):
        super().fit(dna)


class StandardisesInPlace(_Bootstrap):
    """Centres the parents' column inside their DNA."""

    def fit(self, dna):
        dna.columns["c"] -= dna.columns["c"].mean()
        return super().fit(dna)


class NotPicklable(_Bootstrap):
    """Keeps a lambda once fitted."""

    def fit(self, dna):
        self.scale_ = lambda x: 2 * x
        return super().fit(dna)


class GlobalRandom(_Bootstrap):
    """Draws from numpy's global generator instead of the one passed in."""

    def sample(self, n, rng):
        self._require_fitted()
        return {"c": np.random.choice(self.c_, size=n)}


class BusyConstructor(_Bootstrap):
    """Computes in its constructor and forgets to check fitting."""

    def __init__(self, **params):
        super().__init__(**params)
        self.table_ = np.zeros(3)

    def sample(self, n, rng):
        return {"c": np.full(n, 1.0)}


class AcceptsAnything(_Volume):
    """Lets unknown parameters through."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="allow")


@pytest.mark.parametrize(
    "cls, rule, detail",
    [
        (MissingColumn, "output_contract", "missing ['kit_area']"),
        (BadUnit, "output_contract", "units {'kit_volume': 'mm^3'}"),
        (WritesTargets, "inputs_not_mutated", "a produce-method changed its input: inputs.targets.measured_volume appeared"),
        (FitReturnsNone, "fit_returns_self", "fit returned None"),
        (StandardisesInPlace, "inputs_not_mutated", "fit changed its input: inputs.dna.columns.c changed"),
        (NotPicklable, "pickle_fitted", "Can't pickle"),
        (GlobalRandom, "same_seed_same_output", "output.sample.c changed"),
        (BusyConstructor, "constructor_stores_only_params", "the constructor sets ['table_']"),
        (BusyConstructor, "not_fitted_error", "did not raise NotFittedError"),
        (AcceptsAnything, "unknown_parameter_refused", "did not raise ConfigError"),
        (AcceptsAnything, "params_model", "does not subclass shapeclone.interfaces.Params"),
    ],
)
def test_the_kit_catches_a_broken_plugin(cls, rule, detail):
    with pytest.raises(AssertionError) as exc:
        check_plugin(cls)
    line = next((ln for ln in str(exc.value).splitlines() if f"breaks {rule!r}" in ln), "")
    assert line.startswith(f"{__name__}:{cls.__qualname__} breaks {rule!r}"), str(exc.value)
    assert detail in line, line


def test_a_correct_plugin_passes_and_reports_each_check():
    results = check_plugin(_Volume)
    assert results["inputs_not_mutated"] == results["output_contract"] == "passed"
    assert "fit_returns_self" not in results and "not_fitted_error" not in results  # a descriptor has no fit


class _Inner(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    k: int = Field(3, ge=1, description="a nested count")


class Nested(_Volume):
    """A descriptor with a nested parameter model."""

    class Params(Params):
        inner: _Inner = Field(default_factory=_Inner, description="nested parameters")
        power: float = Field(1.0, gt=0, description="an exponent")


def test_set_params_validates_and_nests():
    d = Nested()
    assert d.set_params(inner__k=5, power=2.0) is d
    assert (d.params.inner.k, d.params.power) == (5, 2.0)
    with pytest.raises(ConfigError, match=r"Nested.inner.k: must be >= 1, got 0"):
        d.set_params(inner__k=0)
    with pytest.raises(ConfigError, match=r"Nested.power: not a nested parameter, so .power__k. cannot be set"):
        d.set_params(power__k=1)
    with pytest.raises(ConfigError, match=r"Nested.colour: unknown key"):
        d.set_params(colour="red")
    assert (d.params.inner.k, d.params.power) == (5, 2.0)  # refused calls change nothing
    check_plugin(Nested)


class NeedsPath(Source):
    """A source with a required parameter and no input hook."""

    class Params(Params):
        path: str = Field(..., description="where")

    def load(self):
        raise AssertionError("never called without an input")


def test_required_parameters_need_the_hook_or_params():
    with pytest.raises(
        AssertionError,
        match=r"NeedsPath breaks 'params_round_trip'.*required parameters \['path'\].*"
        r"_conformance_inputs",
    ):
        check_plugin(NeedsPath)
    results = check_plugin(NeedsPath(path="x"))
    assert results["set_params"] == "passed" and results["output_contract"].startswith("skipped")


class VolumeSphere(Embryo):
    """Grows the sphere of the target volume; needs the parents measured with _Volume."""

    @classmethod
    def _conformance_inputs(cls, workdir):
        return {"descriptors": [_Volume()]}

    def fit(self, parents):
        self.mean_volume_ = float(np.mean(parents.dna["kit_volume"]))  # KeyError without the declared descriptor
        self._fitted = True
        return self

    def grow(self, targets, rng):
        self._require_fitted()
        import trimesh

        radius = (3 * targets.get("kit_volume", self.mean_volume_) / (4 * np.pi)) ** (1 / 3)
        return Shape(mesh=trimesh.creation.icosphere(2, radius * (1 + 0.01 * rng.random())))


def test_an_embryo_declares_the_descriptors_its_parents_need():
    results = check_plugin(VolumeSphere)
    assert set(results.values()) == {"passed"} and len(results) == 12  # with fit_returns_self and not_fitted_error
