"""The plugin contract as named checks, ``check_plugin`` and the pytest helper ``parametrize_with_checks``."""

from __future__ import annotations

import pickle
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..errors import ConfigError, NotFittedError
from ..interfaces import KINDS, Plugin
from ..interfaces import Params as BaseParams
from ._drivers import Driver, driver_for, kind_of
from ._kit import Kit
from ._snapshot import difference, snapshot

SEED = 20181
UNKNOWN = "conformance_unknown_parameter"


class CheckSkipped(Exception):
    """A check that cannot run on this plugin (e.g. a source without input); not a failure."""


@dataclass(frozen=True)
class Check:
    """One rule of the contract; ``check(cls)`` raises AssertionError naming the plugin and the rule."""

    name: str
    rule: str
    func: Callable[[type, Kit, Driver | None], None]
    needs_driver: bool = False
    applies: Callable[[type, Driver | None], bool] = lambda cls, driver: True

    def __call__(self, cls: type, kit: Kit | None = None) -> None:
        try:
            run_check(self, cls, kit or default_kit())
        except CheckSkipped as skip:
            if "pytest" in sys.modules:
                import pytest

                pytest.skip(str(skip))

    def __repr__(self) -> str:
        return self.name


def label(cls: type) -> str:
    where = f"{cls.__module__}:{cls.__qualname__}"
    name = getattr(cls, "name", "")
    return f"{kind_of(cls) or 'plugin'}.{name} ({where})" if name else where


def run_check(check: Check, cls: type, kit: Kit) -> None:
    """Run one check; a failure (or any exception the plugin raises) becomes one AssertionError."""
    driver = driver_for(cls)
    if check.needs_driver:
        reason = "generic checks only for this kind" if driver is None else driver.ready(cls, kit)
        if reason:
            raise CheckSkipped(f"{label(cls)}: {check.name} skipped: {reason}")
    try:
        check.func(cls, kit, driver)
    except AssertionError as exc:
        raise AssertionError(f"{label(cls)} breaks {check.name!r} ({check.rule}): {exc}") from None
    except CheckSkipped:
        raise
    except Exception as exc:
        raise AssertionError(f"{label(cls)} breaks {check.name!r} ({check.rule}): raised {type(exc).__name__}: {exc}") from exc


CHECKS: list[Check] = []


def _check(rule: str, needs_driver: bool = False, applies: Callable[[type, Driver | None], bool] | None = None):
    def register(func):
        CHECKS.append(Check(func.__name__.removeprefix("check_"), rule, func, needs_driver, applies or Check.applies))
        return func

    return register


def _raises(kind: type[BaseException], func: Callable, *args, **kwargs) -> BaseException:
    try:
        func(*args, **kwargs)
    except kind as exc:
        return exc
    raise AssertionError(f"{getattr(func, '__name__', func)} did not raise {kind.__name__}")


@lru_cache(maxsize=1)
def default_kit() -> Kit:
    """The kit shared by every check of a process (its parents are measured once)."""
    return Kit()


# -- generic checks (every kind) -----------------------------------------------------------------
@_check("Params is a shapeclone.interfaces.Params model, every parameter described, the class docstring has a summary line")
def check_params_model(cls, kit, driver):
    assert isinstance(cls.Params, type) and issubclass(cls.Params, BaseParams), (
        "its Params does not subclass shapeclone.interfaces.Params (which refuses unknown keys)"
    )
    assert cls.Params.model_config.get("extra") == "forbid", "its Params accepts unknown keys (model_config extra != 'forbid')"
    bare = [n for n, f in cls.Params.model_fields.items() if not (f.description or "").strip()]
    assert not bare, f"parameters {bare} have no description (Field(..., description=...)); `shapeclone plugins` shows them"
    assert (cls.__doc__ or "").strip(), "the class has no docstring; its first line is the summary `shapeclone plugins` shows"


@_check("an unknown parameter raises ConfigError naming it")
def check_unknown_parameter_refused(cls, kit, driver):
    exc = _raises(ConfigError, cls, **kit.constructor_params(cls), **{UNKNOWN: 1})
    assert UNKNOWN in str(exc), f"the ConfigError does not name the key: {exc}"


@_check("cls(**obj.get_params()) has equal parameters; repr shows them")
def check_params_round_trip(cls, kit, driver):
    obj = kit.make(cls)
    params = obj.get_params()
    assert isinstance(params, dict), f"get_params returned {type(params).__name__}, not a dict"
    found = difference(snapshot(params), snapshot(cls(**params).get_params()), "params")
    assert not found, f"rebuilt from get_params(): {found}"
    assert isinstance(repr(obj), str)


@_check(
    "set_params(**params) validates, returns self, supports a__b for nested parameters, and leaves the "
    "parameters unchanged when it refuses"
)
def check_set_params(cls, kit, driver):
    obj = kit.make(cls)
    params = obj.get_params()
    assert obj.set_params(**params) is obj, "set_params did not return self"
    found = difference(snapshot(params), snapshot(obj.get_params()), "params")
    assert not found, f"set_params(**get_params()): {found}"
    exc = _raises(ConfigError, obj.set_params, **{UNKNOWN: 1})
    assert UNKNOWN in str(exc), f"set_params: the ConfigError does not name the key: {exc}"
    found = difference(snapshot(params), snapshot(obj.get_params()), "params")
    assert not found, f"a refused set_params changed the parameters: {found}"
    for key, value in params.items():
        if isinstance(value, dict) and value:
            sub, subvalue = next(iter(value.items()))
            assert obj.set_params(**{f"{key}__{sub}": subvalue}) is obj
            found = difference(snapshot(params), snapshot(obj.get_params()), "params")
            assert not found, f"set_params({key}__{sub}=its value): {found}"


@_check("the constructor only stores the validated parameters: no other attribute, nothing fitted")
def check_constructor_stores_only_params(cls, kit, driver):
    params = kit.constructor_params(cls)
    obj = kit.make(cls)
    extra = sorted(k for k in vars(obj) if k != "params")
    assert not extra, f"the constructor sets {extra}; keep __init__ to storing parameters and compute in fit or lazily"
    assert not getattr(obj, "_fitted", False), "a new instance claims to be fitted"
    found = difference(snapshot(cls.Params(**params).model_dump()), snapshot(obj.get_params()), "params")
    assert not found, f"the stored parameters differ from the ones passed: {found}"


@_check("an unfitted instance pickles and unpickles with equal parameters (Dask ships plugins)")
def check_pickle_unfitted(cls, kit, driver):
    obj = kit.make(cls)
    twin = pickle.loads(pickle.dumps(obj))
    assert type(twin) is cls, f"unpickled as {type(twin).__name__}"
    found = difference(snapshot(obj.get_params()), snapshot(twin.get_params()), "params")
    assert not found, f"after pickling: {found}"


# -- driven checks (a kind's inputs, fit and output) ---------------------------------------------
def _fitted(cls, kit, driver) -> tuple[Any, dict[str, Any]]:
    obj = kit.make(cls)
    inp = driver.inputs(kit, cls)
    if driver.fits:
        driver.fit(obj, inp)
    return obj, inp


def _output(obj, inp, driver) -> Any:
    return snapshot(driver.comparable(driver.produce(obj, inp, np.random.default_rng(SEED))))


def _has_fit(cls, driver) -> bool:
    return driver is not None and driver.fits


def _has_own_fit(cls, driver) -> bool:
    """fit is the interface's abstract one, or the plugin's own (a default fit needs no NotFittedError)."""
    base = KINDS[kind_of(cls)]
    return _has_fit(cls, driver) and (
        cls.fit is not getattr(base, "fit", None) or getattr(base.fit, "__isabstractmethod__", False)
    )


@_check("fit(...) returns self", needs_driver=True, applies=_has_fit)
def check_fit_returns_self(cls, kit, driver):
    obj = kit.make(cls)
    out = driver.fit(obj, driver.inputs(kit, cls))
    assert out is obj, f"fit returned {type(out).__name__ if out is not None else 'None'}, not self"


@_check("every produce-method called before fit raises NotFittedError", needs_driver=True, applies=_has_own_fit)
def check_not_fitted_error(cls, kit, driver):
    obj = kit.make(cls)
    for method, call in driver.unfitted_calls(obj, driver.inputs(kit, cls), np.random.default_rng(SEED)).items():
        try:
            call()
        except NotFittedError:
            continue
        raise AssertionError(f"{method} before fit did not raise NotFittedError")


@_check(
    "the output has the kind's declared form (a descriptor: exactly its columns and vectors, declared units, finite values)",
    needs_driver=True,
)
def check_output_contract(cls, kit, driver):
    obj, inp = _fitted(cls, kit, driver)
    driver.validate(obj, driver.produce(obj, inp, np.random.default_rng(SEED)), inp)


@_check("the same seed gives the same output, from a fresh instance and from a reused one", needs_driver=True)
def check_same_seed_same_output(cls, kit, driver):
    first, inp = _fitted(cls, kit, driver)
    a = _output(first, inp, driver)
    second, inp2 = _fitted(cls, kit, driver)
    found = difference(a, _output(second, inp2, driver), "output")
    assert not found, f"two fitted instances, one seed: {found}"
    found = difference(a, _output(first, inp, driver), "output")
    assert not found, f"one instance run twice with one seed: {found}"


@_check("a fitted instance pickles, and the unpickled one gives the same output", needs_driver=True)
def check_pickle_fitted(cls, kit, driver):
    obj, inp = _fitted(cls, kit, driver)
    twin = pickle.loads(pickle.dumps(obj))
    found = difference(_output(obj, inp, driver), _output(twin, inp, driver), "output")
    assert not found, f"the unpickled instance differs: {found}"


@_check("fit and produce-methods never change their inputs (arrays, shapes, DNA, targets: by value and bytes)", needs_driver=True)
def check_inputs_not_mutated(cls, kit, driver):
    obj = kit.make(cls)
    inp = driver.inputs(kit, cls)
    before = snapshot(inp)
    if driver.fits:
        driver.fit(obj, inp)
        found = difference(before, snapshot(inp), "inputs")
        assert not found, f"fit changed its input: {found}"
    driver.produce(obj, inp, np.random.default_rng(SEED))
    found = difference(before, snapshot(inp), "inputs")
    assert not found, f"a produce-method changed its input: {found}"


# -- running them ------------------------------------------------------------------------------------
def checks_for(cls: type) -> Iterator[Check]:
    """The checks that apply to ``cls`` (every generic one; the driven ones where its kind has a driver)."""
    driver = driver_for(cls)
    for check in CHECKS:
        if (not check.needs_driver or driver is not None) and check.applies(cls, driver):
            yield check


def is_slow(cls: type, check: Check) -> bool:
    driver = driver_for(cls)
    return check.needs_driver and driver is not None and driver.slow


def check_plugin(
    cls: type, *, params: dict[str, Any] | None = None, parents: Any = None, workdir: Any = None, slow: bool = True
) -> dict[str, str]:
    """Run every applicable check on the plugin class ``cls``; return check name -> "passed" or "skipped: ...".

    ``cls`` may be an instance: its class is checked with its parameters.
    ``params``: constructor parameters (over those of the class's ``_conformance_inputs`` hook);
    ``parents``: a measured Population to fit on instead of the kit's analytic shapes; ``slow``:
    also the slow checks (a simulator's run). Raises one AssertionError naming the plugin and every
    broken rule."""
    if isinstance(cls, Plugin):
        cls, params = type(cls), {**cls.get_params(), **(params or {})}
    kit = Kit(parents=parents, workdir=workdir, params=params) if (params or parents is not None or workdir) else default_kit()
    results, failures = {}, []
    for check in checks_for(cls):
        if is_slow(cls, check) and not slow:
            results[check.name] = "skipped: slow"
            continue
        try:
            run_check(check, cls, kit)
            results[check.name] = "passed"
        except CheckSkipped as skip:
            results[check.name] = f"skipped: {skip}"
        except AssertionError as exc:
            results[check.name] = "failed"
            failures.append(str(exc))
    if failures:
        raise AssertionError("\n".join(failures))
    return results


def parametrize_with_checks(classes: Iterable[type]):
    """A ``pytest.mark.parametrize("plugin, check", ...)`` with one test id per (plugin, check); the
    checks of a kind with a slow driver carry the ``slow`` mark. Use::

        @parametrize_with_checks([MyDescriptor])
        def test_conformance(plugin, check):
            check(plugin)
    """
    import pytest

    cases = []
    for cls in classes:
        for check in checks_for(cls):
            marks = [pytest.mark.slow] if is_slow(cls, check) else []
            ident = f"{getattr(cls, 'name', '') or cls.__qualname__}-{check.name}"
            kind = kind_of(cls)
            cases.append(pytest.param(cls, check, id=f"{kind}.{ident}" if kind else ident, marks=marks))
    return pytest.mark.parametrize("plugin, check", cases)
