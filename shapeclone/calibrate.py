"""`calibrate:`: pick the cheapest chain of a measured speed-accuracy front that meets an accuracy budget.

A *candidate* is a patch of the run config (``{"name", "patch"}``; a package ships its list through
``NamedRun.calibration()``, cheapest first). Each candidate is run on a pilot of the user's parents
and its clones are compared with them (``shapeclone.report.compare``, the report's noise bands); the
first candidate that meets the budget is the run's chain, and ``run.json`` records every pilot.
Accuracy figures (:func:`accuracy`) are also what ``benchmarks/speed_accuracy.py`` charts.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from .errors import ConfigError, SamplingError, ShapeError

if TYPE_CHECKING:
    from .pipeline import RunContext


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Tolerance(_Strict):
    mean: float = Field(gt=0, description="largest |error| of the clones' mean, % of the parents'")
    std: float = Field(gt=0, description="largest |error| of the clones' standard deviation, % of the parents'")


class Candidate(_Strict):
    name: str = Field(min_length=1, description="the chain's name (a point of the chart)")
    patch: dict[str, Any] = Field(default_factory=dict, description="the config sections the chain changes (patch_config)")
    ms_per_clone: float | None = Field(None, description="the chart's cost of the chain (ms per accepted clone), for the record")
    worst_band_ratio: float | None = Field(None, description="the chart's accuracy of the chain, for the record")


class CalibrateSection(_Strict):
    """The ``calibrate:`` section of a run."""

    budget: float | dict[str, float | Tolerance] = Field(
        description="a worst_band_ratio (largest |error| / noise band over every descriptor's mean and std; 1 = the band) "
        "or per-descriptor tolerances in % ({roundness: 2.0} for mean and std, or {roundness: {mean: 1.0, std: 5.0}})"
    )
    pilot: int = Field(40, ge=5, description="clones each candidate makes on the parents (one worker, the run's seed)")
    front: str = Field("default", min_length=1, description="the registered run (shapeclone.runs) whose candidates are tried")
    candidates: list[Candidate] | None = Field(
        None, description="candidates to try instead of the registered run's, cheapest first"
    )
    strict: bool = Field(False, description="stop with exit status 2 when no candidate meets the budget")
    resamples: int = Field(200, ge=50, description="resamples of the pilot comparison's noise bands")

    @field_validator("budget", mode="before")
    @classmethod
    def _budget(cls, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, (int, float, dict)):
            raise ValueError(
                "must be a worst_band_ratio > 0 (e.g. 1.0) or per-descriptor tolerances in % (e.g. {roundness: 2.0})"
            )
        if isinstance(v, (int, float)) and not (math.isfinite(v) and v > 0):
            raise ValueError("a worst_band_ratio must be a finite number > 0 (1.0 = every figure inside its band)")
        if isinstance(v, dict):
            if not v:
                raise ValueError("no tolerances given; name a descriptor column, e.g. {roundness: 2.0}")
            for k, t in v.items():
                if isinstance(t, (int, float)) and not isinstance(t, bool) and not (math.isfinite(t) and t > 0):
                    raise ValueError(f"{k}: a tolerance must be a finite number of percent > 0, got {t!r}")
        return v


# -- the config patch --------------------------------------------------------------------------
def patch_config(raw: Mapping[str, Any], patch: Mapping[str, Any]) -> dict[str, Any]:
    """``raw`` with ``patch`` applied: mappings merge key by key, except a stage section whose ``name``
    changes (it is replaced whole); lists are replaced; ``descriptors`` given as a mapping
    ``{name: params}`` merges into the list entry of that name (appended when absent)."""
    out = copy.deepcopy(dict(raw))
    for key, value in patch.items():
        if key == "descriptors" and isinstance(value, Mapping):
            out[key] = _patch_descriptors(out.get(key, []), value)
        else:
            out[key] = _merge(out.get(key), value)
    return out


def _merge(base: Any, value: Any) -> Any:
    if not isinstance(value, Mapping) or not isinstance(base, Mapping):
        return copy.deepcopy(value)
    if "name" in value and value["name"] != base.get("name"):
        return copy.deepcopy(dict(value))
    merged = dict(base)
    for k, v in value.items():
        merged[k] = _merge(base.get(k), v)
    return merged


def _patch_descriptors(entries: Sequence[Any], patch: Mapping[str, Any]) -> list[Any]:
    entries = [dict(e) if isinstance(e, Mapping) else {"name": e} for e in entries]
    for name, params in patch.items():
        hit = next((e for e in entries if e.get("name") == name), None)
        if hit is None:
            entries.append({"name": name, **(params or {})})
        else:
            hit.update(params or {})
    return [e["name"] if set(e) == {"name"} else e for e in entries]


# -- accuracy ----------------------------------------------------------------------------------
def band_ratios(comp: Any) -> dict[str, float]:
    """|error| / noise-band half-width of every descriptor's mean and std in a Comparison (the verdict's
    bands; <= 1 is inside)."""
    out = {}
    for c in comp.columns:
        r = comp.descriptors[c]
        for key in ("mean", "std"):
            err, band = abs(r[f"{key}_error_pct"]), r[f"{key}_error_noise_abs_pct"]
            if not math.isfinite(err):
                continue
            out[f"{c} {key}"] = 0.0 if err == 0 else (err / band if math.isfinite(band) and band > 0 else math.inf)
    return out


def accuracy(comp: Any) -> dict[str, Any]:
    """A Comparison's accuracy in four figures: worst_band_ratio (and the figure it comes from),
    the lowest KS p, the largest change of a Pearson correlation, and how many figures are outside."""
    ratios = band_ratios(comp)
    worst = max(ratios, key=ratios.get) if ratios else None
    ks = [comp.descriptors[c].get("ks_pvalue", math.nan) for c in comp.columns]
    ks = [p for p in ks if math.isfinite(p)]
    corr = comp.correlation.get("pearson")
    change = math.nan
    if corr is not None and len(comp.correlation_columns) > 1:
        d = np.abs(corr["difference"])[np.triu_indices(len(comp.correlation_columns), 1)]
        change = float(np.nanmax(d)) if np.isfinite(d).any() else math.nan
    return {
        "worst_band_ratio": ratios[worst] if worst else math.nan,
        "worst_figure": worst,
        "ks_min_p": min(ks) if ks else math.nan,
        "max_corr_change": change,
        "figures_outside": sum(v > 1 for v in ratios.values()),
        "figures": len(ratios),
    }


def budget_excess(comp: Any, budget: float | Mapping[str, Any]) -> tuple[float, str | None]:
    """How far a Comparison is from ``budget`` (<= 1 meets it) and the figure that decides it."""
    if not isinstance(budget, Mapping):
        acc = accuracy(comp)
        return acc["worst_band_ratio"] / float(budget), acc["worst_figure"]
    worst, figure = 0.0, None
    for column, tol in budget.items():
        if column not in comp.descriptors:
            have = ", ".join(comp.columns)
            raise ConfigError(f"calibrate.budget.{column}: the run measures no such descriptor column; name one of {have}")
        t = tol if isinstance(tol, Tolerance) else Tolerance(**tol) if isinstance(tol, Mapping) else Tolerance(mean=tol, std=tol)
        r = comp.descriptors[column]
        for key, limit in (("mean", t.mean), ("std", t.std)):
            e = abs(r[f"{key}_error_pct"]) / limit
            if not math.isfinite(e) or e > worst:
                worst, figure = (math.inf if not math.isfinite(e) else e), f"{column} {key}"
    return worst, figure


# -- the stage ----------------------------------------------------------------------------------
def candidates(section: CalibrateSection) -> list[Candidate]:
    """The candidates to try, cheapest first: the section's own, else those the ``front`` run registers."""
    if section.candidates is not None:
        found = section.candidates
    else:
        from . import registry

        runs = registry.available("runs")
        if section.front not in runs:
            raise ConfigError(
                f"calibrate.front: no run named {section.front!r} is registered (registered: {', '.join(sorted(runs)) or 'none'}); "
                "name one, or list calibrate.candidates"
            )
        try:
            found = [Candidate(**c) for c in registry.create("runs", section.front).calibration()]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"calibrate.front: the candidates of run {section.front!r} are malformed ({exc})") from None
    if not found:
        raise ConfigError(f"calibrate: run {section.front!r} registers no calibration candidates; list calibrate.candidates")
    return list(found)


def calibrate_run(ctx: RunContext) -> None:
    """Pilot the candidates cheapest first, make the first that meets the budget the run's chain
    (the most accurate when none does, or ConfigError with ``strict``); ``ctx.calibration`` records why."""
    pipe = ctx.pipeline
    section = pipe.config.calibrate
    raw = pipe.config.model_dump(mode="json", exclude={"calibrate"})
    measured: dict[str, Any] = {}
    records, runs = [], {}
    for cand in candidates(section):
        if any(r.get("meets") for r in records):
            records.append({**_chart(cand), "pilot": None, "why": "not piloted: a cheaper candidate met the budget"})
            continue
        run = _validated(raw, cand)
        runs[cand.name] = run
        record = {**_chart(cand), **pilot(ctx, run, section, measured)}
        records.append(record)
        ctx.log(f"calibrate: {cand.name}: {_line(record)}")
    chosen, met = _choose(records)
    reason = _reason(section, records, chosen, met)
    ctx.calibration = {"budget": _jsonable_budget(section.budget), "pilot_clones": section.pilot, "strict": section.strict}
    ctx.calibration |= {"candidates": records, "chosen": chosen, "met": met, "reason": reason}
    ctx.log(f"calibrate: {reason}")
    if not met and section.strict:
        raise ConfigError(f"calibrate.budget: {reason}; loosen the budget or pass strict: false")
    _use(ctx, runs[chosen], measured.get(_measure_key(_measure_grid(ctx.parents, runs[chosen]), runs[chosen])))


def _chart(cand: Candidate) -> dict[str, Any]:
    return {
        "name": cand.name,
        "patch": cand.patch,
        "chart_ms_per_clone": cand.ms_per_clone,
        "chart_worst_band_ratio": cand.worst_band_ratio,
    }


def _validated(raw: dict[str, Any], cand: Candidate) -> Any:
    from . import config

    try:
        return config.validate(patch_config(raw, cand.patch))
    except ConfigError as exc:
        raise ConfigError(f"calibrate: candidate {cand.name!r} does not fit this run: {exc}") from None


def _measure_grid(parents: Any, run: Any) -> tuple[int, int] | None:
    c = run.config.clone
    return (c.resolved(parents).levelset_resolution, c.levelset_padding) if c.measure_parents_on_clone_grid else None


def _measure_key(grid: tuple[int, int] | None, run: Any) -> str:
    return repr((grid, run.config.descriptors))


def measured_parents(parents: Any, run: Any, cache: dict[Any, Any], progress: bool = False) -> Any:
    """The parents measured as ``run`` measures them (its grid, its descriptors); the grids and each
    descriptor's columns are measured once per distinct setting and kept in ``cache``."""
    from .population import DNA

    grid = _measure_grid(parents, run)
    key = _measure_key(grid, run)
    if key in cache:
        return cache[key]
    if ("grid", grid) not in cache:
        cache["grid", grid] = parents.on_grid(*grid) if grid else parents
    pop = cache["grid", grid]
    columns, units, vectors, part = {}, {}, {}, None
    for entry, d in zip(run.config.descriptors, run.stages["descriptors"]):
        part_key = ("descriptor", grid, repr(entry))
        if part_key not in cache:
            cache[part_key] = pop.measure([d], progress=progress)
        part = cache[part_key]
        columns |= part.columns
        units |= part.units
        vectors |= part.vectors
    measured = type(pop)(shapes=pop.shapes, name=pop.name, length_unit=pop.length_unit, report=dict(pop.report))
    measured.dna = DNA(
        columns, units, vectors, ids=part.ids if part is not None else [s.meta.get("id", i) for i, s in enumerate(pop.shapes)]
    )
    cache[key] = measured
    return measured


def pilot(ctx: RunContext, run: Any, section: CalibrateSection, cache: dict[str, Any]) -> dict[str, Any]:
    """One candidate's pilot: its clones' cost, acceptance and accuracy against the parents, and whether it meets the budget."""
    from .cloning import Cloner
    from .report import compare

    parents = measured_parents(ctx.parents, run, cache, progress=ctx.pipeline.progress)
    s = run.stages
    try:
        cloner = Cloner(s["sampler"], s["embryo"], s["polisher"], s["quality_controls"], s["descriptors"], run.config.clone)
        made = cloner.fit(parents).clone(section.pilot, seed=run.config.seed, workers=1, progress=False, keep_shapes=0)
    except (SamplingError, ShapeError) as exc:
        return {"pilot": None, "meets": False, "why": f"the pilot failed: {exc}"}
    comp = compare(parents.dna, made.population.dna, n_boot=section.resamples, rng=np.random.default_rng(run.config.seed))
    excess, figure = budget_excess(comp, section.budget)
    figures = accuracy(comp) | {"ms_per_clone": made.summary()["ms_per_clone"], "acceptance": made.acceptance_rate}
    return {"pilot": figures, "budget_excess": excess, "deciding_figure": figure, "meets": bool(excess <= 1.0)}


def _line(record: dict[str, Any]) -> str:
    p = record.get("pilot")
    if p is None:
        return record["why"]
    verdict = (
        "meets the budget"
        if record["meets"]
        else f"misses the budget ({record['deciding_figure']}, {record['budget_excess']:.2f}x)"
    )
    return f"{p['ms_per_clone']:.0f} ms per clone, worst band ratio {p['worst_band_ratio']:.2f} ({p['worst_figure']}): {verdict}"


def _choose(records: list[dict[str, Any]]) -> tuple[str, bool]:
    """The first candidate that meets the budget, else the one nearest it."""
    for r in records:
        if r.get("meets"):
            return r["name"], True
    piloted = [r for r in records if r.get("pilot") is not None]
    if not piloted:
        raise ConfigError("calibrate: every candidate's pilot failed (see the log); fix the chains or drop calibrate")
    return min(piloted, key=lambda r: r["budget_excess"])["name"], False


def _reason(section: CalibrateSection, records: list[dict[str, Any]], chosen: str, met: bool) -> str:
    piloted = sum(r.get("pilot") is not None for r in records)
    budget = _jsonable_budget(section.budget)
    if met:
        return f"{chosen} is the cheapest of {len(records)} candidates that meets the budget {budget} on {section.pilot} pilot clones ({piloted} piloted)"
    return f"no candidate meets the budget {budget} on {section.pilot} pilot clones; {chosen}, the nearest to it, is used"


def _jsonable_budget(budget: Any) -> Any:
    if isinstance(budget, Mapping):
        return {k: (v.model_dump() if isinstance(v, Tolerance) else v) for k, v in budget.items()}
    return budget


def _use(ctx: RunContext, run: Any, measured: Any) -> None:
    """Make ``run``'s chain the pipeline's (stages, config), its measured parents the run's."""
    from . import config

    pipe = ctx.pipeline
    s = run.stages
    pipe.descriptors, pipe.sampler, pipe.embryo, pipe.polisher = s["descriptors"], s["sampler"], s["embryo"], s["polisher"]
    pipe.quality_controls = s["quality_controls"]
    pipe.config = run.config
    pipe.config_text = config.yaml_text(run.config)
    ctx.measured_parents = measured
