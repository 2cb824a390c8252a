"""The plugin conformance kit: ``check_plugin(cls)`` runs the plugin contract on one class, and
``parametrize_with_checks(classes)`` gives one pytest test per (plugin, check). See docs/plugins.md."""

from ._checks import CHECKS, Check, CheckSkipped, check_plugin, checks_for, default_kit, parametrize_with_checks
from ._drivers import UNITS
from ._kit import HOOK, Kit, ResamplingSampler
from ._shapes import kit_shapes
from ._snapshot import difference, snapshot

__all__ = [
    "check_plugin",
    "parametrize_with_checks",
    "checks_for",
    "CHECKS",
    "Check",
    "CheckSkipped",
    "Kit",
    "ResamplingSampler",
    "kit_shapes",
    "default_kit",
    "snapshot",
    "difference",
    "UNITS",
    "HOOK",
    "registered_plugins",
]


def registered_plugins() -> list[type]:
    """Every registered plugin class that loads, over every kind in ``shapeclone.interfaces.KINDS``."""
    from .. import registry
    from ..interfaces import KINDS

    out = []
    for kind in KINDS:
        for info in registry.available(kind).values():
            try:
                out.append(info.load())
            except Exception:  # a plugin that does not load is reported by the registry, not here
                continue
    return out
