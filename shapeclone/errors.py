"""Exceptions that tell the user what to pass instead."""

from __future__ import annotations

from typing import Any


class ShapeCloneError(Exception):
    """Base class of every error shapeclone raises on purpose."""


class ConfigError(ShapeCloneError, ValueError):
    """A configuration value is unknown, of the wrong type or out of range.

    The message names the path of the offending value, e.g.
    ``embryo.azimuthal_zones: must be >= 4, got 2``.
    """

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        super().__init__(message)
        self.problems = problems or [message]

    @classmethod
    def from_validation(cls, exc: Any, prefix: str = "") -> ConfigError:
        problems = [format_pydantic_error(err, prefix) for err in exc.errors()]
        return cls("\n".join(problems), problems)


def format_pydantic_error(err: dict, prefix: str = "") -> str:
    loc = [str(p) for p in err.get("loc", ())]
    path = ".".join([p for p in [prefix, *loc] if p])
    kind = err.get("type", "")
    ctx = err.get("ctx", {}) or {}
    got = err.get("input")
    if kind == "extra_forbidden":
        return f"{path}: unknown key"
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        op = {"greater_than_equal": ">=", "greater_than": ">", "less_than_equal": "<=", "less_than": "<"}[kind]
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"{path}: must be {op} {bound}, got {got!r}"
    if kind == "missing":
        return f"{path}: required"
    msg = err.get("msg", "invalid value")
    return f"{path}: {msg}, got {got!r}"


class UnknownPluginError(ConfigError, KeyError):
    """A plugin name that is not registered; the message lists close matches."""

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class NotFittedError(ShapeCloneError, RuntimeError):
    """A produce-method was called before ``fit``."""


class InputError(ShapeCloneError, ValueError):
    """An input file or array is unusable; the message names the file, field or value."""


class ShapeError(ShapeCloneError, ValueError):
    """A shape is invalid (not watertight, self-intersecting, zero volume, ...)."""


class SamplingError(ShapeCloneError, RuntimeError):
    """A Monte Carlo sampler or the clone loop hit its attempt bound."""


class SimulationError(ShapeCloneError, RuntimeError):
    """A simulation failed; the message names the phase and the step."""

    def __init__(self, message: str, phase: str = "", step: int | None = None, state_file: str | None = None):
        super().__init__(message)
        self.phase = phase
        self.step = step
        self.state_file = state_file


class LockedError(InputError):
    """An output folder is held by another run (the message names its pid, host and start time); exit status 2."""


class Interrupted(ShapeCloneError, RuntimeError):
    """The run was stopped by SIGINT/SIGTERM after committing what it had made; ``done`` of ``count`` clones."""

    def __init__(self, message: str, done: int = 0, count: int = 0) -> None:
        super().__init__(message)
        self.done = done
        self.count = count


class StoreWriteError(ShapeCloneError, OSError):
    """A store could not be written (full disk, file-size limit, permissions); the message says what is kept."""
