"""Exceptions that tell the user what to pass instead."""

from __future__ import annotations

import os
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


class ClusterError(ShapeCloneError, RuntimeError):
    """The Dask cluster of a run cannot be reached or has lost every worker; the message names its address."""


class SimulationError(ShapeCloneError, RuntimeError):
    """A simulation failed; the message names the phase and the step."""

    def __init__(self, message: str, phase: str = "", step: int | None = None, state_file: str | None = None):
        super().__init__(message)
        self.phase = phase
        self.step = step
        self.state_file = state_file


class ResourceError(ShapeCloneError, RuntimeError):
    """The machine cannot hold the run (memory, disk); the message states the estimate, the limit and the fix."""


#: exit status of an error the user fixes in the command, config or input files
EXIT_INPUT = 2
#: exit status of an error of the machine (disk full, permissions, read-only filesystem, not enough memory)
EXIT_ENVIRONMENT = 1

_ENVIRONMENT_ERRNOS = {"ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "EMFILE", "ENFILE", "ENOMEM", "EIO", "EFBIG"}


def explain(exc: BaseException) -> tuple[str, int]:
    """(one sentence, exit status) for an error that reached the command line."""
    if isinstance(exc, ConfigError):
        return f"configuration error:\n{exc}", EXIT_INPUT
    if isinstance(exc, InputError):
        return f"input error: {exc}", EXIT_INPUT
    if isinstance(exc, ResourceError):
        return f"not enough resources: {exc}", EXIT_ENVIRONMENT
    if isinstance(exc, StoreWriteError):
        return str(exc), EXIT_ENVIRONMENT  # names the store, the cause, the fix and what is kept
    if isinstance(exc, ShapeCloneError):
        return f"{type(exc).__name__}: {exc}", EXIT_ENVIRONMENT
    inner = _hdf5_os_error(exc)
    if inner is not None:
        return explain_os_error(inner)
    if isinstance(exc, OSError):
        return explain_os_error(exc)
    if isinstance(exc, MemoryError):
        return "out of memory; lower clone.count, clone.levelset_resolution or clone.workers", EXIT_ENVIRONMENT
    return (
        f"internal error: {type(exc).__name__}: {exc}; rerun with --debug for the traceback and report it",
        EXIT_ENVIRONMENT,
    )


def _hdf5_os_error(exc: BaseException) -> OSError | None:
    """The system error inside an HDF5 error (h5py raises OSError or RuntimeError with ``errno = N`` in the text)."""
    import re

    if not isinstance(exc, (OSError, RuntimeError)) or (isinstance(exc, OSError) and exc.errno and exc.filename):
        return None
    text = str(exc)
    code = re.search(r"errno = (\d+)", text)
    if code is None:
        return None
    name = re.search(r"filename = '([^']*)'", text)
    return OSError(int(code.group(1)), os.strerror(int(code.group(1))), name.group(1) if name else None)


def explain_os_error(exc: OSError) -> tuple[str, int]:
    """A file-system or HDF5 error as a sentence naming the path and the fix."""
    import errno as _errno

    path = exc.filename if exc.filename is not None else ""
    where = f"{path}: " if path else ""
    name = _errno.errorcode.get(exc.errno or -1, "")
    fixes = {
        "ENOSPC": "the disk is full; free space or choose another output (--set output=DIR)",
        "EDQUOT": "the disk quota is exceeded; free space or choose another output (--set output=DIR)",
        "EROFS": "the file system is read-only; choose another output (--set output=DIR)",
        "EACCES": "permission denied; choose a path you may write (--set output=DIR) or fix its permissions",
        "EPERM": "operation not permitted; choose another path or fix its permissions",
        "ENOENT": "no such file or folder; check the path",
        "EISDIR": "is a folder, not a file; pass the file inside it",
        "ENOTDIR": "a part of this path is a file, not a folder; choose another path",
        "EEXIST": "already exists; remove it or choose another path",
        "EFBIG": "the file grew past the largest this process may write (ulimit -f); raise the limit or make fewer clones per run",
    }
    if name in fixes:
        return f"{where}{fixes[name]}", EXIT_ENVIRONMENT if name in _ENVIRONMENT_ERRNOS else EXIT_INPUT
    text = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno is None:  # h5py's errors carry no errno: an unreadable or corrupt HDF5 file
        return f"{where}cannot read or write this file ({text}); an HDF5 store so reported is damaged or incomplete", EXIT_INPUT
    code = EXIT_ENVIRONMENT if name in _ENVIRONMENT_ERRNOS else EXIT_INPUT
    return f"{where}{text} ({name or exc.errno})", code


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
