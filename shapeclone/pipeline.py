"""`Pipeline`: the whole run as a plain, readable list of stages, each doing one thing.

    load parents -> measure parents -> store parents -> fit -> clone -> compare -> simulate

Build it in Python from stage instances, or from YAML (`Pipeline.from_config`). Every stage reads
and writes the shared :class:`RunContext`; `Pipeline.run()` runs the stages of the chosen steps
in order and returns the context.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import interrupts
from .cloning import Cloner, CloneRun, check_scheduler
from .errors import ConfigError, InputError, Interrupted
from .interfaces import Descriptor, Embryo, Polisher, QualityControl, Sampler, Simulator, Source
from .io.lock import folder_lock
from .io.store import StoreWriter
from .population import DNA, Population
from .provenance import machine, versions  # noqa: F401 - run.json's provenance (and importable from here)

if TYPE_CHECKING:
    from .config import RunConfig


@dataclass
class RunContext:
    pipeline: Pipeline
    output: Path
    parents: Population | None = None
    measured_parents: Population | None = None  # the parents as measured (on the clones' grid)
    clone_run: CloneRun | None = None
    comparison: Any = None
    mechanics: dict[str, Any] | None = None
    files: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    log: Callable[[str], None] = print
    resume: dict[str, Any] | None = None  # the stopped run's run.json when resuming it
    calibration: dict[str, Any] | None = None  # calibrate's pilots and choice (shapeclone.calibrate)

    @property
    def clones(self) -> Population | None:
        return self.clone_run.population if self.clone_run else None


@dataclass
class Stage:
    name: str
    step: str
    run: Callable[[RunContext], None]


# -- the stages ------------------------------------------------------------------------------
def load_parents(ctx: RunContext) -> None:
    try:
        pop = ctx.pipeline.source.load()
    finally:  # what the source says about its input reaches the run folder, also when it refused it
        ctx.files.update(_source_outputs(ctx))
    ctx.parents = pop
    rep = pop.report
    ctx.log(
        f"parents: {len(pop)} shapes from {ctx.pipeline.source.name or type(ctx.pipeline.source).__name__}"
        + (f" ({_fmt_report(rep)})" if rep else "")
    )


def resolve_clone_grid(ctx: RunContext) -> None:
    """``clone.levelset_resolution: parents`` becomes the number these parents give, in the run's config from here on."""
    pipe, pop = ctx.pipeline, ctx.parents
    c = pipe.config.clone
    if c.levelset_resolution != "parents" or pop is None or len(pop) == 0:
        return
    n = c.resolved(pop).levelset_resolution
    pipe.config = pipe.config.model_copy(update={"clone": c.model_copy(update={"levelset_resolution": n})})
    pop.report["clone_levelset_resolution"] = n
    ctx.log(f"clone grid: {n} points per axis (clone.levelset_resolution: parents)")


def _source_outputs(ctx: RunContext) -> dict[str, str]:
    """The source's files about its last load in the run folder; failing to write them only warns."""
    try:
        return dict(ctx.pipeline.source.write_outputs(ctx.output))
    except Exception as exc:  # a report file must not hide the run's result or its real error
        ctx.log(f"warning: the source's files about its input were not written: {type(exc).__name__}: {exc}")
        return {}


def measure_parents(ctx: RunContext) -> None:
    """The parents' DNA, measured on level sets at the clones' resolution (``measure_grid``) so
    that parents and clones are measured the same way; the stored parents keep their native grid."""
    assert ctx.parents is not None
    pipe = ctx.pipeline
    if ctx.measured_parents is not None and ctx.measured_parents.dna is not None:  # measured already by calibrate's pilot
        measured, dna = ctx.measured_parents, ctx.measured_parents.dna
    else:
        grid = pipe.measure_grid
        measured = ctx.parents.on_grid(grid, pipe.clone_settings.levelset_padding) if grid else ctx.parents
        dna = measured.measure(pipe.descriptors, progress=pipe.progress)
    ctx.parents.dna = dna
    ctx.measured_parents = measured
    ctx.parents.report["measured_on_grid"] = pipe.measure_grid or "native"
    ctx.parents.shapes = [
        s.with_meta(
            descriptors={k: float(v[i]) for k, v in dna.columns.items()}, vectors={k: v[i] for k, v in dna.vectors.items()}
        )
        for s, i in zip(ctx.parents.shapes, range(len(dna)))
    ]


def store_parents(ctx: RunContext) -> None:
    """Parents to the store; their DNA table, correlations and summary beside it."""
    assert ctx.parents is not None and ctx.parents.dna is not None
    out = ctx.output
    pipe = ctx.pipeline
    with StoreWriter(
        out / "parents.h5",
        config_text=pipe.config_text,
        length_unit=ctx.parents.length_unit,
        overwrite=True,
        attrs={"population": "parents", "report": ctx.parents.report, "units": ctx.parents.dna.units},
    ) as w:
        for s in ctx.parents.shapes:
            w.append(s)
    ctx.files["parents_store"] = str(out / "parents.h5")
    dna = ctx.parents.dna
    new = dna.to_csv(out / "parents_dna.csv.tmp", ctx.parents.length_unit)
    if (
        ctx.resume is not None
        and (out / "parents_dna.csv").exists()
        and new.read_bytes() != (out / "parents_dna.csv").read_bytes()
    ):
        new.unlink()
        raise InputError(
            f"{out}: cannot resume: the parents' DNA measured now differs from {out / 'parents_dna.csv'} of the stopped run "
            f"(other parents, code or package versions); pass --set overwrite=true to start it again"
        )
    os.replace(new, out / "parents_dna.csv")
    ctx.files["parents_dna"] = str(out / "parents_dna.csv")
    summary = dna_summary(dna, ctx.parents, pipe.descriptors)
    (out / "parents_summary.json").write_text(json.dumps(summary, indent=2, default=float))
    ctx.files["parents_summary"] = str(out / "parents_summary.json")
    for method in ("pearson", "spearman"):
        path = out / f"parents_correlation_{method}.csv"
        write_matrix(path, dna.names, dna.correlation(method=method))
        ctx.files[f"parents_correlation_{method}"] = str(path)
    ctx.log(format_summary(summary, dna))


def calibrate(ctx: RunContext) -> None:
    """With a ``calibrate:`` section: the cheapest candidate chain that meets its budget on a pilot becomes the run's."""
    if ctx.pipeline.config.calibrate is not None:
        from .calibrate import calibrate_run

        calibrate_run(ctx)


def fit_cloner(ctx: RunContext) -> None:
    assert ctx.parents is not None
    pipe = ctx.pipeline
    if pipe.sampler is None or pipe.embryo is None:
        raise ConfigError("sampler and embryo are required to clone")
    pipe.cloner = Cloner(pipe.sampler, pipe.embryo, pipe.polisher, pipe.quality_controls, pipe.descriptors, pipe.clone_settings)
    measured = ctx.measured_parents or ctx.parents
    measured.dna = ctx.parents.dna
    pipe.cloner.fit(measured)


def clone(ctx: RunContext) -> None:
    """Clones to the store as they come (a resumed run: those missing), then the DNA and targets
    tables; a stop (interrupts) leaves the store's shards for ``--resume`` and the tables of what is done."""
    pipe = ctx.pipeline
    assert pipe.cloner is not None
    writer = StoreWriter(
        ctx.output / "clones.h5",
        config_text=pipe.config_text,
        length_unit=ctx.parents.length_unit if ctx.parents else "",
        with_mesh=pipe.store_meshes,
        overwrite=True,
        attrs={
            "population": "clones",
            "seed": pipe.seed,
            "units": {c: u for d in pipe.descriptors for c, u in d.columns.items()},
        },
        resume=ctx.resume is not None,
    )
    done, done_shapes = _committed_clones(ctx, writer)

    def commit(shape: Any) -> None:
        writer.append(shape, index=int(shape.meta["id"].rsplit("-", 1)[-1]))

    run = None
    try:
        # Only the gallery's clones stay in memory; the rest are in the store (memory flat in n).
        run = pipe.cloner.clone(
            pipe.clone_settings.count,
            seed=pipe.seed,
            workers=pipe.workers,
            scheduler=pipe.scheduler,
            on_clone=commit,
            progress=pipe.progress,
            keep_shapes=pipe.report_gallery,
            start=pipe.first_clone,
            done=done,
            done_shapes=done_shapes,
        )
    finally:
        if run is None or run.complete:  # a stopped run's shards stay as they are, for --resume
            writer.close(complete=run is not None)  # every committed clone stays readable even when the run fails
    ctx.clone_run = run
    ctx.files["clones_store"] = str(ctx.output / "clones.h5")
    summ = _write_clone_tables(ctx, run)
    if not run.complete:
        n = len(run.population.dna)
        raise Interrupted(f"{n} of {pipe.clone_settings.count} clones made", done=n, count=pipe.clone_settings.count)
    ctx.log(_clone_message(summ, pipe.workers))


def _write_clone_tables(ctx: RunContext, run: CloneRun) -> dict[str, Any]:
    pipe = ctx.pipeline
    ctx.files["clones_dna"] = str(
        run.population.dna.to_csv(ctx.output / "clones_dna.csv", ctx.parents.length_unit if ctx.parents else "")
    )
    summ = run.summary()
    summ["complete"] = run.complete
    summ["selection"] = run.selection()
    summ["first_clone"] = pipe.first_clone
    if run.complete:
        summ["sentinel_clone_0"] = sentinel_clone_0(pipe, run)
    (ctx.output / "clone_run.json").write_text(json.dumps(summ, indent=2, default=float))
    ctx.files["targets"] = str(write_targets(ctx.output / "targets.csv", run.targets_table()))
    return summ


def _committed_clones(ctx: RunContext, writer: StoreWriter) -> tuple[list[dict[str, Any]], dict[int, Any]]:
    """A resumed run's committed clones: their store records, and the shapes of those the gallery shows;
    refused when a clone's seed is not the child seed this run gives it (another seed or chain)."""
    if ctx.resume is None or not writer.indices:
        return [], {}
    from .io.store import iter_records, iter_shapes

    pipe = ctx.pipeline
    first, count = pipe.first_clone, pipe.clone_settings.count
    records = list(iter_records(writer.path))
    for rec in records:
        i = int(rec["index"])
        if not first <= i < first + count or rec.get("seed") != {"entropy": pipe.seed, "spawn_key": [i]}:
            raise InputError(
                f"{writer.path}: clone {rec.get('id')} (seed {rec.get('seed')}) is not clone {i} of seed {pipe.seed} in "
                f"{first}..{first + count - 1}: this store is of another run; pass --set overwrite=true to start again"
            )
    shown = {int(r["index"]) for r in records if int(r["index"]) - first < pipe.report_gallery}
    shapes = {int(s.meta["index"]): s for s in iter_shapes(writer.path, shown)} if shown else {}
    ctx.log(
        f"resume: {len(records)} of {count} clones committed already in {writer.path}; making the other {count - len(records)}"
    )
    return records, shapes


def sentinel_clone_0(pipe: Pipeline, run: CloneRun) -> dict[str, float]:
    """Clone 0's DNA row, by which ``shapeclone merge`` knows ranges came from one fitted chain
    (made again, one clone, when this range starts later)."""
    if pipe.first_clone == 0:
        dna = run.population.dna
    else:
        dna = pipe.cloner.clone(1, seed=pipe.seed, workers=1, progress=False, keep_shapes=0).population.dna
    return {k: float(dna[k][0]) for k in dna.names}


def _clone_message(summ: dict[str, Any], workers: int) -> str:
    return (
        f"clones: {summ['clones']} accepted of {summ['attempts']} candidates (acceptance {summ['acceptance_rate']:.1%}), "
        f"{summ['ms_per_clone']:.1f} ms per clone, {summ['clones_per_second']:.1f} clones/s with {workers} worker(s)"
        + (
            "; sampler acceptance " + ", ".join(f"{k} {v:.1%}" for k, v in summ["sampler_acceptance"].items())
            if summ["sampler_acceptance"]
            else ""
        )
        + (
            f"; {summ['polish_target_unreached']} kept with their polish target unreached"
            if summ["polish_target_unreached"]
            else ""
        )
        + (f"; {summ['kept_nearest']} kept at their target set's nearest miss" if summ["kept_nearest"] else "")
    )


def compare_stage(ctx: RunContext) -> None:
    from .config import report_section_plugins
    from .report import compare, write_report

    assert ctx.parents is not None and ctx.clones is not None
    pipe = ctx.pipeline
    if not pipe.config.report.enabled:
        ctx.log("report: not written (report.enabled: false)")
        return
    comp = compare(
        ctx.parents.dna,
        ctx.clones.dna,
        labels=("parents", "clones"),
        n_boot=pipe.report_bootstrap,
        rng=np.random.default_rng(pipe.seed),
        length_unit=ctx.parents.length_unit,
        sections=report_section_plugins(pipe.config.report.sections),
    )
    ctx.comparison = comp
    n = pipe.report_gallery
    # the run's output guard (run.json, `overwrite`) has decided already: replace any earlier report whole
    index = write_report(
        comp,
        ctx.output / "report",
        shapes_a=ctx.parents.shapes[:n] if n else None,
        shapes_b=ctx.clones.shapes[:n] if n else None,
        config=pipe.config_text or None,
        seed=pipe.seed,
        timings=ctx.timings,
        formats=tuple(pipe.report_formats),
        overwrite=True,
        extra_sections=_selection_section(ctx) + _mechanics_section(ctx),
    )
    ctx.files["report"] = str(index)
    from .report.verdict import verdict_line

    ctx.log(verdict_line(comp.verdict()))


def simulate_stage(ctx: RunContext) -> None:
    pipe = ctx.pipeline
    if pipe.simulator is None:
        raise ConfigError("simulate: no simulator configured")
    pops = {}
    for name in pipe.simulate_populations:
        pop = ctx.parents if name == "parents" else ctx.clones
        if pop is None:
            raise ConfigError(f"simulate.populations: {name!r} is not available in this run (add the step that makes it)")
        if name == "clones":  # the clone run keeps only a few shapes in memory: read them all back
            from .io.store import read_shapes

            pop = Population(
                shapes=read_shapes(ctx.files["clones_store"]), dna=pop.dna, name="clones", length_unit=pop.length_unit
            )
        pops[name] = pop
    result = pipe.simulator.run_many(
        pops,
        packings=pipe.simulate_packings,
        seed=pipe.seed,
        workers=pipe.simulate_workers,
        out_dir=str(ctx.output / "mechanics"),
    )
    ctx.mechanics = result
    ctx.files["mechanics"] = str(ctx.output / "mechanics")


STAGES: list[Stage] = [
    Stage("load parents", "extract", load_parents),
    Stage("clone grid", "extract", resolve_clone_grid),
    Stage("calibrate", "clone", calibrate),
    Stage("measure parents", "extract", measure_parents),
    Stage("store parents", "extract", store_parents),
    Stage("fit sampler, embryo, polisher, QC", "clone", fit_cloner),
    Stage("clone", "clone", clone),
    Stage("simulate", "simulate", simulate_stage),
    Stage("compare and report", "compare", compare_stage),
]


class Pipeline:
    """parents -> DNA -> fitted sampler/embryo -> clone -> polish -> QC -> store -> compare -> simulate.

    ``Pipeline(source, descriptors, sampler, embryo, ..., seed=5, clone=CloneSettings(count=20))``:
    the keywords are the run config's fields (``shapeclone.config.RunConfig``), validated as a
    YAML run is; or ``config=`` a validated RunConfig. ``Pipeline.from_config(config.load(path))``
    is the YAML route.
    """

    def __init__(
        self,
        source: Source,
        descriptors: Sequence[Descriptor],
        sampler: Sampler | None = None,
        embryo: Embryo | None = None,
        polisher: Polisher | None = None,
        quality_controls: Sequence[QualityControl] = (),
        simulator: Simulator | None = None,
        *,
        config: RunConfig | None = None,
        progress: bool = True,
        config_text: str | None = None,
        **settings: Any,
    ) -> None:
        from . import config as _config

        self.source = source
        self.descriptors = list(descriptors)
        self.sampler, self.embryo, self.polisher = sampler, embryo, polisher
        self.quality_controls = list(quality_controls)
        self.simulator = simulator
        if config is None:
            stages = {
                "source": source,
                "descriptors": self.descriptors,
                "sampler": sampler,
                "embryo": embryo,
                "polisher": polisher,
                "quality_controls": self.quality_controls,
                "simulator": simulator,
            }
            config = _config.run_config(stages, **settings)
        elif settings:
            raise ConfigError(f"Pipeline: pass either config= or keyword settings, not both (got {', '.join(settings)})")
        self.config = config
        self.config_text = config_text if config_text is not None else _config.yaml_text(config)
        self.progress = progress
        self.cloner: Cloner | None = None

    @classmethod
    def from_config(cls, run: Any, progress: bool = True) -> Pipeline:
        """From a :class:`shapeclone.config.ValidatedRun`."""
        return cls(**run.stages, config=run.config, config_text=run.yaml_text, progress=progress)

    # readable names over the config, for the stages
    clone_settings = property(lambda self: self.config.clone)
    seed = property(lambda self: self.config.seed)
    name = property(lambda self: self.config.name)
    output = property(lambda self: Path(self.config.output))
    workers = property(lambda self: self.config.clone.workers)
    scheduler = property(lambda self: self.config.clone.scheduler)
    store_meshes = property(lambda self: self.config.clone.store_meshes)
    first_clone = property(lambda self: self.config.clone.first_clone)
    report_gallery = property(lambda self: self.config.report.gallery)
    report_bootstrap = property(lambda self: self.config.report.bootstrap)
    report_formats = property(lambda self: list(self.config.report.formats))
    simulate_packings = property(lambda self: self.config.simulate.packings if self.config.simulate else 8)
    simulate_workers = property(lambda self: self.config.simulate.workers if self.config.simulate else 2)
    simulate_populations = property(
        lambda self: list(self.config.simulate.populations) if self.config.simulate else ["parents", "clones"]
    )

    @property
    def measure_grid(self) -> int | str | None:
        """The grid the parents are measured on (the clones' resolution; "parents" until they are loaded), None: their native grid."""
        c = self.config.clone
        return c.levelset_resolution if c.measure_parents_on_clone_grid else None

    def _run_stages(self, ctx: RunContext, steps: Sequence[str]) -> None:
        for stage in STAGES:
            if stage.step not in steps:
                continue
            if interrupts.requested():
                raise Interrupted(f"stopped before {stage.name}")
            t0 = time.perf_counter()
            try:
                stage.run(ctx)
            except KeyboardInterrupt:
                if not interrupts.requested():  # not under interrupts.graceful: the caller's Ctrl-C
                    raise
                raise Interrupted(f"stopped during {stage.name}") from None
            ctx.timings[stage.name] = time.perf_counter() - t0

    def _steps(self, steps: Sequence[str]) -> list[str]:
        steps = list(steps)
        if not steps:
            raise ConfigError("steps: empty; list at least one of extract, clone, compare, simulate")
        if ("clone" in steps or "compare" in steps or "simulate" in steps) and "extract" not in steps:
            steps.insert(0, "extract")  # the later steps need the parents and their DNA
        if "compare" in steps and "clone" not in steps:
            raise ConfigError(
                "steps: 'compare' needs 'clone' in the same run (or use `shapeclone compare A B` on stored results)"
            )
        if not str(self.config.output).strip():
            raise ConfigError("output: empty; name the folder for the run's results (e.g. --set output=results)")
        return steps

    def run(
        self,
        steps: Sequence[str] = ("extract", "clone", "compare"),
        log: Callable[[str], None] = print,
        resume: bool = False,
    ) -> RunContext:
        """Run the stages of ``steps`` into the output folder, which this run locks (io/lock.py).
        A folder holding an earlier run's results is refused unless ``overwrite`` (all of them
        replaced) or ``resume`` (a stopped run of the same chain continued: its committed clones
        kept, the rest made; the result is that of one uninterrupted run). Raises
        :class:`~shapeclone.errors.Interrupted` after a stop (interrupts.graceful), run.json
        recording ``complete: false``."""
        steps = self._steps(steps)
        from .resources import check_run

        check_run(self.config, steps)  # an unusable output or a run this machine cannot hold: refused before anything is written
        if "clone" in steps and self.scheduler:
            check_scheduler(self.scheduler)  # a sentence before the extraction, not a traceback after it
        created = not self.output.exists()
        try:
            with folder_lock(self.output, f"shapeclone run ({self.name})"):
                return self._run_locked(steps, log, resume)
        except BaseException:
            if created and self.output.is_dir() and not any(self.output.iterdir()):  # failed before writing: no empty folder
                self.output.rmdir()
            raise

    def _run_locked(self, steps: list[str], log: Callable[[str], None], resume: bool) -> RunContext:
        from .outputs import prepare_output

        ctx = RunContext(self, self.output, log=log, resume=prepare_output(self, resume, log))
        self._write_run_json(ctx, steps, complete=False)  # first: the folder holds this run from now on
        try:
            self._run_stages(ctx, steps)
        except Interrupted as exc:
            self._write_run_json(ctx, steps, complete=False, clones_done=exc.done)
            raise
        except BaseException:
            if set(os.listdir(self.output)) <= {"run.json", ".shapeclone.lock"}:  # nothing made: no run to resume
                (self.output / "run.json").unlink()
            raise
        self._write_run_json(ctx, steps, complete=True)
        ctx.files["run"] = str(self.output / "run.json")
        return ctx

    def _write_run_json(self, ctx: RunContext, steps: list[str], complete: bool, clones_done: int | None = None) -> None:
        meta = {
            "name": self.name,
            "seed": self.seed,
            "steps": steps,
            "complete": complete,
            "files": ctx.files,
            "timings_s": ctx.timings,
            "versions": versions(),
            "machine": machine(),
            "config": self.config.model_dump(mode="json"),
        }
        if ctx.calibration is not None:
            meta["calibration"] = ctx.calibration
        if clones_done is not None:
            meta["clones_done"] = clones_done
        tmp = self.output / "run.json.tmp"
        tmp.write_text(json.dumps(meta, indent=2, default=str))
        os.replace(tmp, self.output / "run.json")


# -- helpers ----------------------------------------------------------------------------------
def _mechanics_section(ctx: RunContext) -> list[dict[str, Any]]:
    """The simulation result as a report section, titled by the simulator (its result's "title")."""
    if not ctx.mechanics:
        return []
    sim = ctx.pipeline.simulator
    default = f"Simulation ({sim.name or type(sim).__name__})" if sim is not None else "Simulation"
    return [{**ctx.mechanics, "title": ctx.mechanics.get("title") or default}]


def _selection_section(ctx: RunContext) -> list[dict[str, Any]]:
    """How the quality controls selected the sampled targets (from this run's clone stage)."""
    run = ctx.clone_run
    if run is None or not run.rejected_targets:
        return []
    n = len(run.population)
    rows = [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in run.selection()]
    return [
        {
            "title": "Quality-control selection of targets",
            "text": f"{run.attempts} target sets were sampled for {n} clones ({len(run.rejected_targets)} rejected; "
            f"clone.attempts_per_target = {ctx.pipeline.clone_settings.attempts_per_target}). A check that rejects some "
            f"targets more often than others shifts the accepted clones away from the sampled distribution: "
            f"mean_shift_pct is 100·(accepted − sampled)/|sampled| and acceptance_q1..q4 the acceptance rate in each "
            f"quartile of the sampled values. Every attempt is in targets.csv.",
            "tables": {"target_selection": rows},
        }
    ]


def write_targets(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """Every sampled target set of a clone run as CSV (clone, attempt, outcome, targets...)."""
    import csv

    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, restval="")
        w.writeheader()
        w.writerows(rows)
    return path


def _fmt_report(rep: dict[str, Any]) -> str:
    keys = [k for k in ("labels_found", "kept", "dropped_border", "dropped_small", "dropped_invalid") if k in rep]
    return ", ".join(f"{k.replace('_', ' ')}: {len(rep[k]) if isinstance(rep[k], (list, dict)) else rep[k]}" for k in keys)


def dna_summary(dna: DNA, pop: Population, descriptors: Sequence[Descriptor]) -> dict[str, Any]:
    summary: dict[str, Any] = {"count": len(dna), "length_unit": pop.length_unit, "source_report": pop.report, "columns": {}}
    for name in dna.names:
        v = dna[name]
        summary["columns"][name] = {
            "unit": dna.units.get(name, "-"),
            "mean": float(np.nanmean(v)),
            "std": float(np.nanstd(v, ddof=1)) if len(v) > 1 else 0.0,
            "min": float(np.nanmin(v)),
            "median": float(np.nanmedian(v)),
            "max": float(np.nanmax(v)),
        }
    for d in descriptors:
        extra = d.summarize(dna)
        if extra:
            summary.setdefault("population", {}).update(extra)
    summary["notes"] = [note for d in descriptors for note in d.notes(dna)]
    # the columns the descriptors name as worth a correlation table, in descriptor order
    summary["correlation_columns"] = [c for c in dict.fromkeys(c for d in descriptors for c in d.summary_columns) if c in dna]
    return summary


def format_summary(summary: dict[str, Any], dna: DNA) -> str:
    lines = [
        f"DNA of {summary['count']} parents (lengths in {summary['length_unit'] or 'model units'}):",
        f"  {'descriptor':<24}{'mean':>11}{'std':>11}{'min':>11}{'max':>11}",
    ]
    for name, s in summary["columns"].items():
        lines.append(f"  {name:<24}{s['mean']:>11.4g}{s['std']:>11.4g}{s['min']:>11.4g}{s['max']:>11.4g}")
    if "population" in summary:
        lines.append(
            "  population: "
            + ", ".join(f"{k} = {v:.4g}" for k, v in summary["population"].items() if isinstance(v, (int, float)))
        )
    lines += [f"  {note}" for note in summary.get("notes", [])]
    cols = [c for c in summary.get("correlation_columns", []) if c in dna]
    if len(cols) >= 2 and len(dna) > 2:
        corr = dna.correlation(cols)
        w = max(len(c) for c in cols) + 2
        lines.append("  Pearson correlation:")
        lines.append("  " + " " * w + "".join(f"{c[:10]:>11}" for c in cols))
        for i, c in enumerate(cols):
            lines.append("  " + f"{c:<{w}}" + "".join(f"{corr[i, j]:>11.2f}" for j in range(len(cols))))
    return "\n".join(lines)


def write_matrix(path: Path, names: Sequence[str], M: np.ndarray) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([""] + list(names))
        for n, row in zip(names, np.atleast_2d(M)):
            w.writerow([n] + [f"{x:.6f}" for x in row])
