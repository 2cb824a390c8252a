"""shapeclone: clone 3-D shapes from the morphological DNA of real parents.

    parents (Source) -> DNA (Descriptor) -> fitted Sampler / Embryo -> clone -> polish (Polisher)
    -> QC (QualityControl) -> store -> compare/report -> simulate (Simulator)
"""
from .errors import ConfigError, InputError, NotFittedError, SamplingError, ShapeCloneError, ShapeError, SimulationError
from .geometry.levelset import LevelSet
from .interfaces import Descriptor, Embryo, Polisher, QualityControl, Sampler, Simulator, Source
from .population import DNA, Population
from .shape import Shape

__version__ = "0.1.0"

__all__ = [
    "Shape", "LevelSet", "Population", "DNA",
    "Source", "Descriptor", "Sampler", "Embryo", "Polisher", "QualityControl", "Simulator",
    "ShapeCloneError", "ConfigError", "InputError", "NotFittedError", "SamplingError", "ShapeError", "SimulationError",
    "create", "plugins",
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
