"""The core interfaces of shapeclone.

Data flows through them in this order (see docs/architecture.md)::

    Source.load()                       -> Population (parents: shapes, no DNA yet)
    Descriptor.compute(shape)           -> one row of the DNA table per shape
    Sampler.fit(dna).sample(n, rng)     -> target descriptor values for n clones
    Embryo.fit(parents).grow(t, rng)    -> a raw clone Shape for one target row t
    Polisher.polish(shape, t, rng)      -> the clone moved towards its targets
    QualityControl.check(shape, t, rng) -> Verdict: keep or reject the clone
    Simulator.run(population, rng)      -> SimulationResult (mechanical test)
    TableReader.read(path)              -> DNA of a table measured by another tool
    NamedRun.path()                     -> the YAML file of a packaged run configuration
    ReportSection.contribute(comp, rng) -> ReportContribution (sections, summary rows, verdict items)

Conventions shared by every implementation (scikit-learn style):

* The constructor only stores parameters. Parameters are declared as a pydantic model in the
  nested class ``Params``; ``Plugin(**params)`` validates them and keeps them in ``self.params``.
  Unknown or out-of-range parameters raise :class:`shapeclone.errors.ConfigError`.
  ``get_params()`` / ``set_params(**params)`` read and replace them (``a__b`` reaches into a nested one).
* ``fit(...)`` learns from parents and returns ``self``; produce-methods take a
  ``numpy.random.Generator`` that the caller passes in (never a global seed). Calling a
  produce-method before ``fit`` raises :class:`shapeclone.errors.NotFittedError`.
* Lengths are in the physical unit of the parents (e.g. mm, or voxels when no voxel size is given).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from .errors import ConfigError, NotFittedError

if TYPE_CHECKING:
    from .population import DNA, Population
    from .shape import Shape


class Params(BaseModel):
    """Base class of every plugin's parameter model: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Plugin(ABC):
    """A registered, parameterised implementation of one interface.

    Subclasses declare ``Params`` (a :class:`Params` model). The registry sets ``name`` to the
    entry-point name it was found under.
    """

    kind: ClassVar[str] = "plugin"
    name: ClassVar[str] = ""

    class Params(Params):
        pass

    def __init__(self, **params: Any) -> None:
        try:
            self.params = self.Params(**params)
        except ValidationError as exc:
            label = self.name or type(self).__name__
            raise ConfigError.from_validation(exc, prefix=label) from None

    def get_params(self) -> dict[str, Any]:
        return self.params.model_dump()

    def set_params(self, **params: Any) -> Plugin:
        """Replace some parameters (validated; ``a__b=v`` sets field ``b`` of a nested parameter ``a``)
        and return self; on a ConfigError the parameters stay as they were."""
        merged = self.params.model_dump()
        for key, value in params.items():
            _set_nested(merged, key.split("__"), value, self.name or type(self).__name__)
        try:
            self.params = self.Params(**merged)
        except ValidationError as exc:
            raise ConfigError.from_validation(exc, prefix=self.name or type(self).__name__) from None
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def __getstate__(self) -> dict[str, Any]:
        # the registry names the class on discovery; a worker unpickling the instance has discovered nothing
        return {**self.__dict__, "name": self.name} if self.name else dict(self.__dict__)

    # -- helpers for fitted state -------------------------------------------------------
    _fitted: bool = False

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise NotFittedError(f"{type(self).__name__} is not fitted yet: call .fit(...) on the parents first")


def _set_nested(params: dict[str, Any], path: list[str], value: Any, label: str) -> None:
    """Set ``params[path[0]][path[1]]... = value``; every step but the last must be a nested parameter."""
    node = params
    for depth, key in enumerate(path[:-1]):
        if not isinstance(node.get(key), dict):
            where = ".".join([label, *path[: depth + 1]])
            raise ConfigError(f"{where}: not a nested parameter, so {'__'.join(path)!r} cannot be set; pass {path[0]}= itself")
        node[key] = dict(node[key])
        node = node[key]
    node[path[-1]] = value


class Source(Plugin):
    """Where parents come from (a CT scan, a labelled volume, meshes, a store).

    ``load()`` returns a :class:`Population` of shapes (no DNA yet) whose ``report`` dict says
    what was found, kept and dropped and why. Raises :class:`shapeclone.errors.InputError`
    naming the file or value when the input is unusable.
    """

    kind = "source"

    @abstractmethod
    def load(self) -> Population: ...

    def write_outputs(self, folder: Path) -> dict[str, str]:
        """Files about the last ``load()`` (e.g. a segmentation's record and overlays) written into a
        run's ``folder``, as {name: path}; the pipeline calls it after ``load``, also when ``load``
        refused its input. Default: none."""
        return {}


class Descriptor(Plugin):
    """One morphological measurement of a shape (a few columns of the DNA table).

    ``columns`` maps each produced column to its unit: ``"-"`` for dimensionless, ``"L"`` for a
    length, ``"L^2"``/``"L^3"`` for area/volume (the DNA table writes the physical unit).
    ``compute(shape)`` returns a dict with exactly those keys (floats). A descriptor that
    produces a per-shape vector (e.g. one radius per node of a fixed mesh) lists it in ``vectors``
    instead and returns a 1-D array under that key.
    ``summarize(dna)`` may add population-level figures (e.g. percentiles of a size distribution)
    and ``notes(dna)`` sentences for the printed summary; ``summary_columns`` names the columns
    worth a correlation table there.
    Raises :class:`shapeclone.errors.ShapeError` for a shape it cannot measure.
    """

    kind = "descriptor"
    columns: ClassVar[Mapping[str, str]] = {}
    vectors: ClassVar[Mapping[str, str]] = {}
    summary_columns: ClassVar[tuple[str, ...]] = ()

    @abstractmethod
    def compute(self, shape: Shape) -> dict[str, Any]: ...

    def summarize(self, dna: DNA) -> dict[str, float]:
        return {}

    def notes(self, dna: DNA) -> list[str]:
        return []


class Sampler(Plugin):
    """Learns the joint distribution of the parents' DNA and draws clone targets.

    ``fit(dna)`` -> self. ``sample(n, rng)`` returns a dict of column -> array of length n with
    target values for n clones. ``sample_given(given, rng)`` draws the remaining columns
    conditioned on known values (dict of column -> array). ``acceptance_rates`` reports the
    acceptance rate of every Monte Carlo draw it made. ``min_parents``: the fewest parents ``fit``
    accepts (fewer are refused with InputError).
    """

    kind = "sampler"
    min_parents: ClassVar[int] = 2

    @abstractmethod
    def fit(self, dna: DNA) -> Sampler: ...

    @abstractmethod
    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]: ...

    @abstractmethod
    def sample_given(self, given: Mapping[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]: ...

    @property
    def acceptance_rates(self) -> dict[str, float]:
        return {}


class Embryo(Plugin):
    """Grows a raw clone from one row of targets.

    ``fit(parents)`` learns what it needs from the parent Population (e.g. per-node radii).
    ``grow(targets, rng)`` returns a new :class:`Shape` (a mesh; a level set on demand).
    """

    kind = "embryo"

    @abstractmethod
    def fit(self, parents: Population) -> Embryo: ...

    @abstractmethod
    def grow(self, targets: Mapping[str, float], rng: np.random.Generator) -> Shape: ...


class Polisher(Plugin):
    """Moves a raw clone towards its targets (e.g. a surface measure) without changing its identity.

    ``polish(shape, targets, rng)`` returns a :class:`PolishResult`.
    """

    kind = "polisher"

    def fit(self, parents: Population) -> Polisher:
        self._fitted = True
        return self

    def bind_quality_controls(self, quality_controls: list[QualityControl]) -> None:
        """Told by the clone loop which checks will judge its output, so a polisher may stop
        early on a candidate that cannot pass them (it must never skip the checks themselves)."""
        self.quality_controls = list(quality_controls)

    @abstractmethod
    def polish(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> PolishResult: ...


class QualityControl(Plugin):
    """Accepts or rejects a finished clone against its targets.

    ``fit(parents, sampler)`` -> self; ``check(shape, targets, rng)`` returns a :class:`Verdict`.
    A QC may draw its own reference value from the fitted sampler (conditioned on the clone).
    """

    kind = "quality_control"

    def fit(self, parents: Population, sampler: Sampler) -> QualityControl:
        self._fitted = True
        return self

    @abstractmethod
    def check(self, shape: Shape, targets: Mapping[str, float], rng: np.random.Generator) -> Verdict: ...


class Simulator(Plugin):
    """A mechanical (or other) test of a population, e.g. a discrete-element simulation.

    ``run(population, rng, workdir)`` returns a :class:`SimulationResult`. Raises
    :class:`shapeclone.errors.SimulationError` naming the phase and step when the run fails.
    """

    kind = "simulator"
    #: scalar -> equivalence margin in its unit: differences of these scalars get a TOST verdict
    equivalence_margins: Mapping[str, float] = {}

    @abstractmethod
    def run(self, population: Population, rng: np.random.Generator, workdir: str | None = None) -> SimulationResult: ...

    def run_many(
        self,
        populations: Mapping[str, Population],
        packings: int = 8,
        seed: int = 0,
        workers: int = 2,
        out_dir: str | None = None,
    ) -> dict[str, Any]:
        """Several independent runs (seeds) per population, ``workers`` at a time, and a table of
        means with 95 % confidence intervals; with two populations, their difference.

        The default runs ``self.run`` in threads (a simulator that drives an external engine as a
        subprocess releases the GIL while it waits); a plugin may override it."""
        from concurrent.futures import ThreadPoolExecutor
        from pathlib import Path

        from .mechanics import summarize_runs

        root = np.random.SeedSequence(seed)
        jobs = []
        for name, pop in populations.items():
            for k, child in enumerate(root.spawn(packings)):
                wd = str(Path(out_dir) / name / f"packing-{k:02d}") if out_dir else None
                jobs.append((name, k, pop, child, wd))
        with ThreadPoolExecutor(max_workers=workers) as ex:
            futures = [ex.submit(self.run, pop, np.random.default_rng(child), wd) for name, k, pop, child, wd in jobs]
            results: dict[str, list[SimulationResult]] = {}
            for (name, *_), fut in zip(jobs, futures):
                results.setdefault(name, []).append(fut.result())
        return summarize_runs(results, out_dir, margins=self.equivalence_margins)


class TableReader(Plugin):
    """Reads a table of per-shape measurements made by another tool (one row per shape) as DNA.

    ``sniff(path)`` says, from the file's name and header alone, whether this reader understands
    the file; it never raises for a foreign file. ``read(path)`` returns ``(dna, report)``: the
    DNA (the table's columns renamed to descriptor columns, units as in ``Descriptor.columns``)
    and a report dict with at least ``file``, ``rows_read``, ``rows_kept``, ``dropped`` (a list of
    ``{"line", "id", "reason"}``, with ``"column"`` and ``"value"`` where one cell is at fault),
    ``length_unit`` (the unit of the table's lengths), optionally ``notes`` (sentences), and
    ``metadata`` (what the table says about itself: source, sample, instrument, ...; may be empty).
    Raises :class:`shapeclone.errors.InputError` naming the file, line or column when the table is
    unusable.
    """

    kind = "table"

    @abstractmethod
    def sniff(self, path: str | Path) -> bool: ...

    @abstractmethod
    def read(self, path: str | Path) -> tuple[DNA, dict[str, Any]]: ...


class NamedRun(Plugin):
    """A run configuration shipped by a package under a name; ``shapeclone run`` with no config
    runs the one registered as ``default``. ``path()`` returns its YAML file."""

    kind = "run"

    @abstractmethod
    def path(self) -> Path: ...

    def calibration(self) -> list[dict[str, Any]]:
        """The chains ``calibrate:`` may choose from, cheapest first: ``{"name", "patch"}`` (a config patch,
        ``shapeclone.calibrate.patch_config``), optionally ``ms_per_clone`` and ``worst_band_ratio`` as charted."""
        return []


class ReportSection(Plugin):
    """Adds sections, summary rows and verdict items to the likeness report (``shapeclone.report``).

    ``applies(comparison)`` says whether it has anything to add (e.g. only when both tables have
    the columns it reads); ``contribute(comparison, rng)`` returns a :class:`ReportContribution`.
    ``comparison`` is a :class:`shapeclone.report.Comparison`: ``dna_a``/``dna_b`` (both tables),
    ``labels``, ``units`` (in the run's length unit), ``descriptors`` (per-column statistics),
    ``settings`` (``n_boot``, ``confidence``). Numbers only: figures are returned as zero-argument
    callables that build a ``matplotlib.figure.Figure`` when the report is written.
    """

    kind = "report_section"

    def applies(self, comparison: Any) -> bool:
        return True

    @abstractmethod
    def contribute(self, comparison: Any, rng: np.random.Generator) -> ReportContribution: ...


@dataclass
class SectionContent:
    """One report section: ``tables`` name -> rows; ``figures`` name -> callable returning a
    matplotlib Figure, or the path of a PNG/SVG; ``captions`` name -> caption of a table or figure;
    ``placement`` "summary" shows it in the summary, "body" after the descriptor statistics."""

    title: str
    text: str = ""
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    captions: dict[str, str] = field(default_factory=dict)
    placement: str = "body"


@dataclass
class VerdictItem:
    """One figure the verdict judges: ``value`` against ``band`` (low, high); ``test`` "noise"
    (outside the sampling-noise band), or "ks" / "ad" (a rejected distribution test)."""

    figure: str
    value: float
    band: tuple[float, float]
    inside: bool
    test: str = "noise"
    unit: str = "%"


@dataclass
class ReportContribution:
    """What one :class:`ReportSection` adds: sections, rows of the summary table (keys
    ``figure``, ``unit``, the two labels, ``error_pct``, ``noise_band_pct``, ``within_noise``),
    verdict items, notes and JSON-ready ``data`` (written to comparison.json)."""

    sections: list[SectionContent] = field(default_factory=list)
    summary_rows: list[dict[str, Any]] = field(default_factory=list)
    verdict: list[VerdictItem] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class PolishResult:
    shape: Shape
    reached: bool
    iterations: int
    measured: dict[str, float] = field(default_factory=dict)
    message: str = ""
    gap: float = float("nan")  # |polished value - its target| (nan: not reported); ranks unreached polishes


@dataclass
class Verdict:
    accepted: bool
    check: str
    measured: dict[str, float] = field(default_factory=dict)
    reference: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    # the check's error over its tolerance (<= 1 accepts; nan: not reported); with
    # clone.exhausted_targets = 'keep_nearest' it ranks the rejected attempts of a target set
    excess: float = float("nan")


@dataclass
class SimulationResult:
    """Scalars (e.g. peak friction angle), time series (name -> array) and files written."""

    scalars: dict[str, float] = field(default_factory=dict)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    log: str = ""


#: the interface class of every plugin kind, keyed by the entry-point group suffix
KINDS: dict[str, type[Plugin]] = {
    "sources": Source,
    "descriptors": Descriptor,
    "samplers": Sampler,
    "embryos": Embryo,
    "polishers": Polisher,
    "quality_controls": QualityControl,
    "simulators": Simulator,
    "tables": TableReader,
    "runs": NamedRun,
    "report_sections": ReportSection,
}
