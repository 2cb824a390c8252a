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
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from . import registry
from .cloning import EXHAUSTED_TARGETS, exhausted_targets_problem, unreached_patience_problem
from .errors import ConfigError

STEPS = ("extract", "clone", "compare", "simulate")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CloneSection(_Strict):
    count: int = Field(300, ge=1, description="number of accepted clones to make")
    workers: int = Field(1, ge=1, description="worker processes (Dask distributed local cluster)")
    scheduler: str | None = Field(None, description="address of an existing Dask scheduler to use instead of a local cluster")
    max_attempts_per_clone: int = Field(200, ge=1, description="rejected candidates allowed per clone before the run stops")
    attempts_per_target: int = Field(1, ge=1, description="candidates grown for one sampled target set before new targets "
                                     "are drawn (1 = the thesis: new targets after every rejection, so the checks select "
                                     "targets and bias the clones towards easy ones; larger keeps the sampled "
                                     "distribution, see docs/cloning.md)")
    require_polish_target: bool = Field(False, description="reject a clone whose polish could not reach its target (e.g. a raw "
                                        "clone already rounder than its roundness target) instead of keeping it")
    unreached_patience: int = Field(0, ge=0, description="with require_polish_target: after this many misses of the polish "
                                    "target on one target set, keep the nearest of them that passed every check instead of "
                                    "growing on (0 = off: the targets the embryo cannot reach are redrawn, which biases the "
                                    "clones towards easy targets); at most attempts_per_target")
    exhausted_targets: Literal[EXHAUSTED_TARGETS] = Field(  # type: ignore[valid-type]
        "redraw", description="when all attempts_per_target attempts on one target set were rejected: 'redraw' new "
        "targets (the targets the chain reaches least often are then dropped, which biases the clones), or "
        "'keep_nearest': accept the attempt whose worst check error over its tolerance was smallest (needs "
        "attempts_per_target >= 2)")
    levelset_resolution: int = Field(45, ge=8, le=512, description="grid points per axis of each clone's level set")
    levelset_padding: int = Field(2, ge=1, le=16, description="empty cells between the clone and the grid border")
    store_meshes: bool = Field(True, description="store each clone's mesh beside its level set")
    measure_vectors: bool = Field(False, description="also measure vector descriptors (node radii) of clones")
    measure_parents_on_clone_grid: bool = Field(True, description="measure the parents on level sets at the clones' resolution, so both are measured alike")

    @model_validator(mode="after")
    def _patience_within_one_target_set(self) -> "CloneSection":
        problem = (unreached_patience_problem(self.unreached_patience, self.attempts_per_target)
                   or exhausted_targets_problem(self.exhausted_targets, self.attempts_per_target))
        if problem:
            raise ValueError(problem)
        return self


class ReportSection(_Strict):
    enabled: bool = True
    formats: list[Literal["png", "svg"]] = ["png", "svg"]
    gallery: int = Field(5, ge=0, le=50, description="parents and clones shown side by side")
    bootstrap: int = Field(2000, ge=100, description="bootstrap resamples for the parents' 95 % intervals")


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
    clone: CloneSection = CloneSection()
    report: ReportSection = ReportSection()
    simulate: SimulateSection | None = None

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
        raise ConfigError(f"no run configuration named {name!r} is registered (entry-point group shapeclone.runs; "
                          f"registered: {registered}); pass a YAML config file, e.g. `shapeclone run my.yaml`")
    path = Path(registry.create("runs", name).path())
    if not path.is_file():
        raise ConfigError(f"run configuration {name!r} of {runs[name].package} points at {path}, which is not a file; "
                          "reinstall that package")
    return path


def default_config_path() -> Path:
    """The run ``shapeclone run`` makes with no config: the one registered as ``default``."""
    return run_config_path("default")


def read_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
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
        value = yaml.safe_load(raw) if raw != "" else ""
        parts = key.strip().split(".")
        node: Any = data
        for i, p in enumerate(parts[:-1]):
            nxt = parts[i + 1]
            if isinstance(node, list):
                node = node[_index(node, p, key)]
            else:
                if p not in node or node[p] is None:
                    node[p] = [] if nxt.isdigit() else {}
                node = node[p]
        last = parts[-1]
        if isinstance(node, list):
            node[_index(node, last, key)] = value
        else:
            node[last] = value
    return data


def _index(node: list, p: str, key: str) -> int:
    if not p.isdigit() or int(p) >= len(node):
        raise ConfigError(f"--set {key}: {p!r} is not an index of a list of {len(node)} items")
    return int(p)


def validate(data: dict[str, Any]) -> "ValidatedRun":
    """Check the whole config, structure and every stage's parameters, collecting all errors."""
    try:
        cfg = RunConfig(**data)
    except ValidationError as exc:
        raise ConfigError.from_validation(exc) from None
    problems: list[str] = []
    stages: dict[str, Any] = {}

    def build(kind: str, section: dict[str, Any], path: str) -> Any:
        params = {k: v for k, v in section.items() if k != "name"}
        try:
            return registry.create(kind, str(section["name"]), params, path=path)
        except ConfigError as exc:
            problems.extend(exc.problems)
            return None

    stages["source"] = build("sources", cfg.parents, "parents")
    descs = []
    for i, d in enumerate(cfg.descriptors):
        section = {"name": d} if isinstance(d, str) else d
        if "name" not in section:
            problems.append(f"descriptors.{i}: needs a 'name:'")
            continue
        descs.append(build("descriptors", section, f"descriptors.{i}"))
    stages["descriptors"] = descs
    needs_cloner = "clone" in cfg.steps or ("simulate" in cfg.steps and cfg.simulate and "clones" in cfg.simulate.populations)
    for key, kind in (("sampler", "samplers"), ("embryo", "embryos"), ("polisher", "polishers")):
        section = getattr(cfg, key)
        if section is None:
            if needs_cloner and key != "polisher":
                problems.append(f"{key}: required when steps include 'clone'")
            stages[key] = None
        else:
            stages[key] = build(kind, section, key)
    qcs = []
    for i, q in enumerate(cfg.quality_control):
        if "name" not in q:
            problems.append(f"quality_control.{i}: needs a 'name:'")
            continue
        qcs.append(build("quality_controls", q, f"quality_control.{i}"))
    stages["quality_controls"] = qcs
    if "simulate" in cfg.steps:
        if cfg.simulate is None:
            problems.append("simulate: required when steps include 'simulate'")
            stages["simulator"] = None
        else:
            sec = cfg.simulate.simulator
            if "name" not in sec:
                problems.append("simulate.simulator: needs a 'name:'")
                stages["simulator"] = None
            else:
                stages["simulator"] = build("simulators", sec, "simulate.simulator")
    else:
        stages["simulator"] = None
    if problems:
        raise ConfigError("\n".join(problems), problems)
    return ValidatedRun(cfg, stages, data)


class ValidatedRun:
    """A validated config with its stage instances (constructed, not fitted)."""

    def __init__(self, config: RunConfig, stages: dict[str, Any], raw: dict[str, Any]) -> None:
        self.config = config
        self.stages = stages
        self.raw = raw

    @property
    def yaml_text(self) -> str:
        return yaml.safe_dump(self.raw, sort_keys=False)


def load(path: str | Path | None = None, overrides: list[str] | None = None) -> ValidatedRun:
    data = read_yaml(path or default_config_path())
    data = apply_overrides(data, overrides or [])
    return validate(data)
