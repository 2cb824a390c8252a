"""shapeclone: clone 3-D shapes from the morphological DNA of real parents.

parents (Source) -> DNA (Descriptor) -> fitted Sampler / Embryo -> clone -> polish (Polisher)
-> QC (QualityControl) -> store -> compare/report -> simulate (Simulator)
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

from .errors import ConfigError, InputError, NotFittedError, SamplingError, ShapeCloneError, ShapeError, SimulationError

try:
    __version__ = version("shapeclone")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

# imported on first use, as scikit-image does, so that `import shapeclone` and the CLI start at once
_LAZY = {
    "Shape": ".shape",
    "LevelSet": ".geometry.levelset",
    "Population": ".population",
    "DNA": ".population",
    "Source": ".interfaces",
    "Descriptor": ".interfaces",
    "Sampler": ".interfaces",
    "Embryo": ".interfaces",
    "Polisher": ".interfaces",
    "QualityControl": ".interfaces",
    "Simulator": ".interfaces",
}

__all__ = [
    "Shape",
    "LevelSet",
    "Population",
    "DNA",
    "Source",
    "Descriptor",
    "Sampler",
    "Embryo",
    "Polisher",
    "QualityControl",
    "Simulator",
    "ShapeCloneError",
    "ConfigError",
    "InputError",
    "NotFittedError",
    "SamplingError",
    "ShapeError",
    "SimulationError",
    "create",
    "plugins",
]


def create(kind: str, name: str, **params):
    """Instantiate a registered plugin by kind and name, e.g. ``create("descriptors", name, **params)``."""
    from .registry import create as _create

    return _create(kind, name, params)


def plugins(kind: str | None = None):
    """Registered implementations: ``{kind: {name: PluginInfo}}`` or one kind's mapping."""
    from .interfaces import KINDS
    from .registry import available

    return available(kind) if kind else {k: available(k) for k in KINDS}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'shapeclone' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
