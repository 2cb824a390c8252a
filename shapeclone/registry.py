"""Plugin registry: implementations are found through ``importlib.metadata`` entry points.

Each kind has an entry-point group ``shapeclone.<kind>`` (``shapeclone.descriptors``,
``shapeclone.samplers``, ...). The core registers nothing itself: the implementations bundled with
the project register from its pyproject exactly as a third-party package would.
"""
from __future__ import annotations

from dataclasses import dataclass
from difflib import get_close_matches
from functools import lru_cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Mapping

from .errors import ConfigError, UnknownPluginError
from .interfaces import KINDS, Plugin

GROUP_PREFIX = "shapeclone."


@dataclass(frozen=True)
class PluginInfo:
    kind: str
    name: str
    value: str  # "module:Class"
    package: str  # distribution that registered it
    version: str

    def load(self) -> type[Plugin]:
        ep = EntryPoint(name=self.name, value=self.value, group=GROUP_PREFIX + self.kind)
        try:
            cls = ep.load()
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"plugin {self.kind}.{self.name} from {self.package} cannot be loaded ({self.value}): {exc}") from exc
        base = KINDS[self.kind]
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise ConfigError(f"plugin {self.kind}.{self.name} ({self.value}) from {self.package} is not a {base.__name__} subclass")
        cls.name = self.name
        return cls


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        close = get_close_matches(kind, KINDS, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownPluginError(f"unknown plugin kind {kind!r}{hint} (kinds: {', '.join(KINDS)})")
    return kind


@lru_cache(maxsize=None)
def _discover() -> dict[str, dict[str, PluginInfo]]:
    found: dict[str, dict[str, PluginInfo]] = {k: {} for k in KINDS}
    for kind in KINDS:
        for ep in entry_points(group=GROUP_PREFIX + kind):
            dist = getattr(ep, "dist", None)
            pkg = dist.metadata["Name"] if dist is not None else "?"
            ver = dist.version if dist is not None else "?"
            if ep.name in found[kind] and found[kind][ep.name].value != ep.value:
                other = found[kind][ep.name]
                raise ConfigError(f"plugin name clash: {kind}.{ep.name} is registered by {other.package} ({other.value}) and {pkg} ({ep.value})")
            found[kind][ep.name] = PluginInfo(kind, ep.name, ep.value, pkg, ver)
    return found


def refresh() -> None:
    """Forget cached discovery (after installing a plugin in the same process)."""
    _discover.cache_clear()


def available(kind: str) -> dict[str, PluginInfo]:
    return dict(_discover()[_check_kind(kind)])


def get(kind: str, name: str, path: str | None = None) -> type[Plugin]:
    """The plugin class registered as ``name`` for ``kind``; a misspelt name lists close matches."""
    plugins = available(kind)
    if name not in plugins:
        close = get_close_matches(name, plugins, n=3, cutoff=0.5)
        where = f"{path}: " if path else ""
        hint = f"did you mean {', '.join(repr(c) for c in close)}?" if close else f"registered {kind}: {', '.join(sorted(plugins)) or '(none)'}"
        raise UnknownPluginError(f"{where}unknown {kind[:-1] if kind.endswith('s') else kind} {name!r}; {hint}")
    return plugins[name].load()


def create(kind: str, name: str, params: Mapping[str, Any] | None = None, path: str | None = None) -> Plugin:
    """Instantiate a registered plugin with validated parameters; errors name ``path``."""
    cls = get(kind, name, path)
    try:
        return cls(**dict(params or {}))
    except ConfigError as exc:
        if path:
            # The plugin prefixes its own name; re-prefix with the config path instead.
            problems = [path + p[len(cls.name):] if p.startswith(cls.name) else f"{path}.{p}" for p in exc.problems]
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
        out.append({"name": fname, "type": tname, "default": default, "required": f.is_required(),
                    "constraints": constraints, "description": f.description or ""})
    return out


def list_plugins() -> list[dict[str, Any]]:
    rows = []
    for kind, plugins in _discover().items():
        for name, info in sorted(plugins.items()):
            entry: dict[str, Any] = {"kind": kind, "name": name, "package": info.package, "version": info.version, "value": info.value}
            try:
                cls = info.load()
                entry["summary"] = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
                entry["params"] = describe_params(cls)
            except Exception as exc:  # a broken plugin must not hide the others; report it
                entry["error"] = f"{type(exc).__name__}: {exc}"
            rows.append(entry)
    return rows
