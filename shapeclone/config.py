"""YAML run configuration: read with ``yaml.safe_load``, validated by pydantic.

Stages are chosen by registered name only (``name: <plugin>``); their parameters sit beside the name
and are validated by the plugin's own ``Params`` model, so an error names its path, e.g.
``embryo.azimuthal_zones: must be >= 4, got 2``. No YAML value is ever imported as code.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from . import registry
from .calibrate import CalibrateSection
from .cloning import CloneSettings
from .errors import ConfigError

STEPS = ("extract", "clone", "compare", "simulate")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CloneSection(CloneSettings):
    """The ``clone:`` section: the clone loop's settings plus where the run makes and keeps its clones."""

    first_clone: int = Field(
        0,
        ge=0,
        description="index of the first clone: a run makes clones first_clone .. "
        "first_clone + count - 1 exactly as one longer run does (`shapeclone merge` joins such ranges)",
    )
    workers: int = Field(1, ge=1, description="worker processes (Dask distributed local cluster)")
    scheduler: str | None = Field(None, description="address of an existing Dask scheduler to use instead of a local cluster")
    store_meshes: bool = Field(True, description="store each clone's mesh beside its level set")
    measure_parents_on_clone_grid: bool = Field(
        True,
        description="measure the parents on level sets at the clones' "
        "resolution, so both are measured alike (docs/architecture.md)",
    )


class ReportSection(_Strict):
    enabled: bool = True
    formats: list[Literal["png", "svg"]] = Field(
        ["png"], description="figure files; add svg for vector copies (about a third more report time)"
    )
    gallery: int = Field(5, ge=0, le=50, description="parents and clones shown side by side")
    bootstrap: int = Field(2000, ge=100, description="bootstrap resamples for the parents' 95 % intervals")
    sections: list[str | dict[str, Any]] | None = Field(
        None,
        description="report_sections plugins, by name (parameters beside it: {name: gradation, weighting: mass}); "
        "unset: every registered one that applies; []: none",
    )


class SimulateSection(_Strict):
    simulator: dict[str, Any] = Field(description="the registered Simulator and its parameters, e.g. {name: my_simulator}")
    packings: int = Field(8, ge=1, description="independent packings (seeds) per population")
    workers: int = Field(2, ge=1, description="packings run in parallel")
    populations: list[Literal["parents", "clones"]] = ["parents", "clones"]


class RunConfig(_Strict):
    name: str = "shapeclone-run"
    seed: int = Field(0, ge=0, description="root seed; each clone gets its own child seed")
    output: str = Field("shapeclone-results", description="folder for the store, tables, figures and report")
    overwrite: bool = Field(False, description="replace an existing output folder's results")
    steps: list[Literal["extract", "clone", "compare", "simulate"]] = ["extract", "clone", "compare"]
    parents: dict[str, Any]
    descriptors: list[str | dict[str, Any]]
    sampler: dict[str, Any] | None = None
    embryo: dict[str, Any] | None = None
    polisher: dict[str, Any] | None = None
    quality_control: list[dict[str, Any]] = []
    clone: CloneSection = Field(default_factory=CloneSection)
    report: ReportSection = ReportSection()
    simulate: SimulateSection | None = None
    calibrate: CalibrateSection | None = None

    @field_validator("parents", "sampler", "embryo", "polisher")
    @classmethod
    def _has_name(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        if v is not None and "name" not in v:
            raise ValueError("needs a 'name:' naming a registered plugin (see `shapeclone plugins`)")
        return v


def run_config_path(name: str) -> Path:
    """The YAML file of the run configuration a package registered as ``name`` (group ``shapeclone.runs``)."""
    runs = registry.available("runs")
    if name not in runs:
        registered = ", ".join(sorted(runs)) or "none"
        raise ConfigError(
            f"no run configuration named {name!r} is registered (entry-point group shapeclone.runs; "
            f"registered: {registered}); pass a YAML config file, e.g. `shapeclone run my.yaml`"
        )
    path = Path(registry.create("runs", name).path())
    if not path.is_file():
        raise ConfigError(
            f"run configuration {name!r} of {runs[name].package} points at {path}, which is not a file; reinstall that package"
        )
    return path


def default_config_path() -> Path:
    """The run ``shapeclone run`` makes with no config: the one registered as ``default``."""
    return run_config_path("default")


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a mapping naming one key twice (plain YAML keeps the last silently)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key, line = self.construct_object(key_node, deep=False), key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeConstructor reports it
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first on line {first}); keep one of them", key_node.start_mark
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def safe_load(text: str) -> Any:
    """``yaml.safe_load`` that refuses duplicate mapping keys."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML error on one line: where, then what."""
    mark = getattr(exc, "problem_mark", None)
    what = "; ".join(str(x) for x in (getattr(exc, "context", None), getattr(exc, "problem", None)) if x) or str(exc)
    return f"line {mark.line + 1}, column {mark.column + 1}: {what}" if mark is not None else what


def read_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a config file; pass the YAML file, e.g. {path / 'config.yaml'}")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config file ({exc.strerror or exc}); check its permissions") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{path}: not UTF-8 text (byte {raw[exc.start]:#04x} on line {line}); save the config as UTF-8"
        ) from None
    try:
        data = safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, got {type(data).__name__}")
    return data


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """``key.sub=value`` overrides; values are parsed as YAML scalars; list items by index."""
    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. clone.count=100")
        key, raw = item.split("=", 1)
        value = _override_value(key, raw)
        parts = key.strip().split(".")
        node: Any = data
        for i, p in enumerate(parts[:-1]):
            nxt = parts[i + 1]
            _check_section(node, parts[:i], key)
            if isinstance(node, list):
                node = node[_index(node, p, key)]
            else:
                if p not in node or node[p] is None:
                    node[p] = [] if nxt.isdigit() else {}
                node = node[p]
        last = parts[-1]
        _check_section(node, parts[:-1], key)
        if isinstance(node, list):
            node[_index(node, last, key)] = value
        else:
            node[last] = value
    return data


def _override_value(key: str, raw: str) -> Any:
    if raw == "":
        return ""
    try:
        return safe_load(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"--set {key}={raw}: the value is not valid YAML ({yaml_problem(exc)}); fix it, or quote it to pass it as text, "
            f"e.g. --set '{key}=\"{raw}\"'"
        ) from None


def _check_section(node: Any, parts: list[str], key: str) -> None:
    """``node`` (reached by ``parts``) must be a section or a list to take a sub-key."""
    if not isinstance(node, (dict, list)):
        where = ".".join(parts)
        raise ConfigError(
            f"--set {key}: {where} is {node!r} ({type(node).__name__}), not a section with keys; set {where}=VALUE instead"
        )


def _index(node: list, p: str, key: str) -> int:
    if not p.isdigit() or int(p) >= len(node):
        raise ConfigError(f"--set {key}: {p!r} is not an index of a list of {len(node)} items")
    return int(p)


def validate(data: dict[str, Any]) -> ValidatedRun:
    """Check the whole config, structure and every stage's parameters, collecting all errors."""
    cfg = parse(data)
    problems: list[str] = []
    stages = build_stages(cfg, problems)
    if problems:
        raise ConfigError("\n".join(problems), problems)
    return ValidatedRun(cfg, stages, data)


def parse(data: dict[str, Any]) -> RunConfig:
    """The config's structure (sections, the clone settings and their cross-field rules), no plugin built yet."""
    odd = [k for k in data if not isinstance(k, str)]
    if odd:
        raise ConfigError(f"{odd[0]!r}: a top-level key must be a section name (text), got {type(odd[0]).__name__}")
    try:
        return RunConfig(**data)
    except ValidationError as exc:
        raise ConfigError.from_validation(exc) from None


def build_stages(cfg: RunConfig, problems: list[str]) -> dict[str, Any]:
    """Every stage instance the config names (None where one failed; its problems appended)."""

    def build(kind: str, section: dict[str, Any], path: str) -> Any:
        params = {k: v for k, v in section.items() if k != "name"}
        try:
            return registry.create(kind, str(section["name"]), params, path=path)
        except ConfigError as exc:
            problems.extend(exc.problems)
            return None

    def build_list(kind: str, sections: list[Any], path: str) -> list[Any]:
        out = []
        for i, item in enumerate(sections):
            section = {"name": item} if isinstance(item, str) else item
            if "name" not in section:
                problems.append(f"{path}.{i}: needs a 'name:'")
                continue
            out.append(build(kind, section, f"{path}.{i}"))
        return out

    stages = {
        "source": build("sources", cfg.parents, "parents"),
        "descriptors": build_list("descriptors", cfg.descriptors, "descriptors"),
    }
    stages.update(_chain_stages(cfg, build, problems))
    stages["quality_controls"] = build_list("quality_controls", cfg.quality_control, "quality_control")
    if cfg.report.sections is not None:  # checked before the run; the report builds its own
        build_list("report_sections", cfg.report.sections, "report.sections")
    stages["simulator"] = _simulator_stage(cfg, build, problems)
    return stages


def _chain_stages(cfg: RunConfig, build: Any, problems: list[str]) -> dict[str, Any]:
    """Sampler, embryo and polisher; the first two are required when the run clones."""
    sim = cfg.simulate
    needs_cloner = "clone" in cfg.steps or ("simulate" in cfg.steps and sim is not None and "clones" in sim.populations)
    stages: dict[str, Any] = {}
    for key, kind in (("sampler", "samplers"), ("embryo", "embryos"), ("polisher", "polishers")):
        section = getattr(cfg, key)
        if section is None and needs_cloner and key != "polisher":
            problems.append(f"{key}: required when steps include 'clone'")
        stages[key] = None if section is None else build(kind, section, key)
    return stages


def _simulator_stage(cfg: RunConfig, build: Any, problems: list[str]) -> Any:
    if "simulate" not in cfg.steps:
        return None
    if cfg.simulate is None:
        problems.append("simulate: required when steps include 'simulate'")
        return None
    if "name" not in cfg.simulate.simulator:
        problems.append("simulate.simulator: needs a 'name:'")
        return None
    return build("simulators", cfg.simulate.simulator, "simulate.simulator")


def report_section_plugins(sections: list[str | dict[str, Any]] | None) -> list[Any] | None:
    """Instances of the ``report.sections`` a run names (None: unset, every registered one applies)."""
    if sections is None:
        return None
    items = [{"name": s} if isinstance(s, str) else s for s in sections]
    return [registry.create("report_sections", str(s["name"]), {k: v for k, v in s.items() if k != "name"}) for s in items]


def stage_section(plugin: Any) -> dict[str, Any]:
    """The config section that names ``plugin`` and its parameters (for a pipeline built in Python)."""
    name = getattr(plugin, "name", "") or type(plugin).__name__
    params = plugin.params.model_dump(mode="json") if hasattr(plugin, "params") else {}
    return {"name": name, **params}


def run_config(stages: dict[str, Any], **fields: Any) -> RunConfig:
    """A validated RunConfig for stage instances built in Python plus keyword settings (seed, output,
    clone=CloneSettings(...) or a dict, report={...}, ...), through the same rules as a YAML run."""
    data = {k: (v.model_dump() if isinstance(v, BaseModel) else str(v) if isinstance(v, Path) else v) for k, v in fields.items()}
    data.setdefault("parents", stage_section(stages["source"]))
    data.setdefault("descriptors", [stage_section(d) for d in stages["descriptors"]])
    for key in ("sampler", "embryo", "polisher"):
        if stages.get(key) is not None:
            data.setdefault(key, stage_section(stages[key]))
    data.setdefault("quality_control", [stage_section(q) for q in stages.get("quality_controls") or ()])
    if stages.get("simulator") is not None:
        data.setdefault("simulate", {}).setdefault("simulator", stage_section(stages["simulator"]))
    return parse(data)


class ValidatedRun:
    """A validated config with its stage instances (constructed, not fitted)."""

    def __init__(self, config: RunConfig, stages: dict[str, Any], raw: dict[str, Any]) -> None:
        self.config = config
        self.stages = stages
        self.raw = raw

    @property
    def yaml_text(self) -> str:
        return yaml.safe_dump(self.raw, sort_keys=False)


def yaml_text(cfg: RunConfig) -> str:
    """The validated config as YAML that re-runs (every default written out)."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)


def load(path: str | Path | None = None, overrides: list[str] | None = None) -> ValidatedRun:
    data = read_yaml(path or default_config_path())
    data = apply_overrides(data, overrides or [])
    return validate(data)
