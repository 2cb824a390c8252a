"""Plugin registry: implementations are found through ``importlib.metadata`` entry points.

Each kind has an entry-point group ``shapeclone.<kind>`` (``shapeclone.descriptors``,
``shapeclone.samplers``, ...). The core registers nothing itself: the implementations bundled with
the project register from its pyproject exactly as a third-party package would.

A broken plugin disables itself, not the host: an entry point with a malformed name or value, a
name another package took first, or a module that fails to import (SystemExit included) is
disabled with one warning naming it and its package; the others keep working. Clash rule: the
``shapeclone`` distribution (the bundled implementations) keeps its names; among other packages the one
whose distribution name sorts first (case-insensitively) keeps a name.
"""

from __future__ import annotations

import inspect
import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass
from difflib import get_close_matches
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from .errors import ConfigError, UnknownPluginError
from .interfaces import KINDS, Plugin

GROUP_PREFIX = "shapeclone."
HOST = "shapeclone"  # the distribution whose entry points win every name clash
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")
_VALUE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*(\s*\[[^\]]*\])?$")

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PluginInfo:
    kind: str
    name: str
    value: str  # "module:Class"
    package: str  # distribution that registered it
    version: str

    def load(self) -> type[Plugin]:
        """The plugin class; a plugin that fails to load raises ConfigError (warned once, then cached)."""
        outcome = _load(self)
        if isinstance(outcome, ConfigError):
            raise outcome
        outcome.name = self.name
        return outcome

    @property
    def label(self) -> str:
        return f"{self.kind}.{self.name} from {self.package} {self.version} ({self.value})"


@cache
def _load(info: PluginInfo) -> type[Plugin] | ConfigError:
    ep = EntryPoint(name=info.name, value=info.value, group=GROUP_PREFIX + info.kind)
    try:
        cls = ep.load()
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # SystemExit and any failure in a plugin's import disable that plugin only
        return _disable(info, f"cannot be loaded: {type(exc).__name__}: {exc}")
    problem = _class_problem(info.kind, cls)
    return _disable(info, problem) if problem else cls


def _class_problem(kind: str, cls: Any) -> str:
    base = KINDS[kind]
    if not (isinstance(cls, type) and issubclass(cls, base)):
        return f"is not a {base.__name__} subclass"
    if inspect.isabstract(cls):
        return f"does not implement {', '.join(sorted(cls.__abstractmethods__))}"
    return ""


def _disable(info: PluginInfo, reason: str) -> ConfigError:
    log.warning("shapeclone: plugin %s disabled: %s", info.label, reason)
    return ConfigError(f"plugin {info.label} is disabled: {reason}")


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        close = get_close_matches(kind, KINDS, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownPluginError(f"unknown plugin kind {kind!r}{hint} (kinds: {', '.join(KINDS)})")
    return kind


def _entries(kind: str) -> list[PluginInfo]:
    """The group's entry points, once each, in the clash rule's order (the host first, then by package)."""
    try:
        eps = list(entry_points(group=GROUP_PREFIX + kind))
    except Exception as exc:  # unreadable installed metadata must not stop the host
        log.warning("shapeclone: entry points of %s%s unreadable: %s", GROUP_PREFIX, kind, exc)
        return []
    infos = set()
    for ep in eps:
        dist = getattr(ep, "dist", None)
        pkg = (dist.metadata["Name"] or "?") if dist is not None else "?"
        infos.add(PluginInfo(kind, ep.name, ep.value, pkg, dist.version if dist is not None else "?"))
    return sorted(infos, key=lambda i: (i.package != HOST, i.package.lower(), i.name, i.value))


@cache
def _discover() -> tuple[dict[str, dict[str, PluginInfo]], dict[str, list[tuple[PluginInfo, str]]]]:
    """(kind -> name -> usable entry, kind -> [(disabled entry, reason)])."""
    found: dict[str, dict[str, PluginInfo]] = {k: {} for k in KINDS}
    disabled: dict[str, list[tuple[PluginInfo, str]]] = {k: [] for k in KINDS}
    for kind in KINDS:
        for info in _entries(kind):
            first = found[kind].get(info.name)
            if first is not None and first.value == info.value:
                continue  # the same class registered twice (e.g. two copies of one distribution's metadata)
            if first is not None:
                reason = f"the name {kind}.{info.name} is taken by {first.package} ({first.value})"
            elif not _NAME.match(info.name) or not _VALUE.match(info.value):
                reason = "malformed entry point (name: letters, digits, _ . -; value: 'module:Class')"
            else:
                found[kind][info.name] = info
                continue
            log.warning("shapeclone: plugin %s disabled: %s", info.label, reason)
            disabled[kind].append((info, reason))
    return found, disabled


def refresh() -> None:
    """Forget cached discovery and loads (after installing a plugin in the same process)."""
    _discover.cache_clear()
    _load.cache_clear()


def available(kind: str) -> dict[str, PluginInfo]:
    """The usable entry points of ``kind`` by name (disabled ones left out; see :func:`disabled`)."""
    return dict(_discover()[0][_check_kind(kind)])


def disabled(kind: str | None = None) -> list[tuple[PluginInfo, str]]:
    """Entry points disabled at discovery (clash, malformed), with the reason."""
    return [d for k, items in _discover()[1].items() if kind in (None, k) for d in items]


def plugin_packages() -> list[str]:
    """The top-level module of every usable plugin (its logger is the parent of the plugin's loggers)."""
    return sorted({info.value.split(":")[0].split(".")[0] for kind in _discover()[0].values() for info in kind.values()})


def get(kind: str, name: str, path: str | None = None) -> type[Plugin]:
    """The plugin class registered as ``name`` for ``kind``; a misspelt name lists close matches."""
    plugins = available(kind)
    if name not in plugins:
        close = get_close_matches(name, plugins, n=3, cutoff=0.5)
        where = f"{path}: " if path else ""
        hint = (
            f"did you mean {', '.join(repr(c) for c in close)}?"
            if close
            else f"registered {kind}: {', '.join(sorted(plugins)) or '(none)'}"
        )
        raise UnknownPluginError(f"{where}unknown {kind[:-1] if kind.endswith('s') else kind} {name!r}; {hint}")
    try:
        return plugins[name].load()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") if path else exc from None


def create(kind: str, name: str, params: Mapping[str, Any] | None = None, path: str | None = None) -> Plugin:
    """Instantiate a registered plugin with validated parameters; errors name ``path``."""
    cls = get(kind, name, path)
    try:
        return cls(**dict(params or {}))
    except ConfigError as exc:
        if path:
            # The plugin prefixes its own name; re-prefix with the config path instead.
            problems = [path + p[len(cls.name) :] if p.startswith(cls.name) else f"{path}.{p}" for p in exc.problems]
            raise ConfigError("\n".join(problems), problems) from None
        raise


def describe_params(cls: type[Plugin]) -> list[dict[str, Any]]:
    """Each parameter's name, type, default and constraints, from the pydantic model."""
    out = []
    for fname, f in cls.Params.model_fields.items():
        ann = f.annotation
        tname = getattr(ann, "__name__", None) or str(ann).replace("typing.", "")
        constraints = []
        for m in f.metadata:
            for attr, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
                val = getattr(m, attr, None)
                if val is not None:
                    constraints.append(f"{op} {val}")
        default = None if f.is_required() else f.get_default(call_default_factory=True)
        out.append(
            {
                "name": fname,
                "type": tname,
                "default": default,
                "required": f.is_required(),
                "constraints": constraints,
                "description": f.description or "",
            }
        )
    return out


def list_plugins() -> list[dict[str, Any]]:
    """One row per entry point, disabled ones included with their ``error``."""
    rows = []
    found, off = _discover()
    for kind, plugins in found.items():
        for name, info in sorted(plugins.items()):
            entry: dict[str, Any] = {
                "kind": kind,
                "name": name,
                "package": info.package,
                "version": info.version,
                "value": info.value,
            }
            try:
                cls = info.load()
                entry["summary"] = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
                entry["params"] = describe_params(cls)
            except Exception as exc:  # a broken plugin must not hide the others; report it
                entry["error"] = str(exc)
            rows.append(entry)
        for info, reason in off[kind]:
            rows.append(
                {
                    "kind": kind,
                    "name": info.name,
                    "package": info.package,
                    "version": info.version,
                    "value": info.value,
                    "error": f"disabled: {reason}",
                }
            )
    return rows
