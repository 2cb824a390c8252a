"""The clone loop: fitted stages -> accepted clones, reproducibly, on one or many workers.

One child seed per clone (child ``i`` of ``numpy.random.SeedSequence(seed)``, made when needed): clone ``i`` is made from
its own generator by repeating *sample targets -> grow embryo -> polish -> quality control* until
every check accepts it, so the result is the same bit for bit whatever the number of workers or
the order in which workers finish. Scale-out uses Dask distributed (a local cluster of processes,
or an existing scheduler given by address).
"""

from __future__ import annotations

import socket
import time
import warnings
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from itertools import islice
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from . import interrupts
from .errors import ClusterError, ConfigError, InputError, SamplingError, ShapeError, format_pydantic_error
from .interfaces import Descriptor, Embryo, Polisher, QualityControl, Sampler
from .population import DNA, Population
from .shape import Shape

EXHAUSTED_TARGETS = ("redraw", "keep_nearest")
RESOLUTION_BOUNDS = (8, 512)
PARENTS_RESOLUTION_BOUNDS = (16, 64)  # 'parents': coarse enough to stay fast, fine enough for a closed surface
UNSCANNED_RESOLUTION = 45
CLONE_BATCH = 8  # clones per Dask task
NO_WORKER_TIMEOUT_S = 120.0  # a run whose cluster has had no worker this long stops with a sentence


class CloneSettings(BaseModel):
    """The clone loop's settings; the ``clone:`` section of a run config extends it (``config.CloneSection``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    count: int = Field(300, ge=1, description="number of accepted clones to make")
    max_attempts_per_clone: int = Field(200, ge=1, description="rejected candidates allowed per clone before the run stops")
    attempts_per_target: int = Field(
        1,
        ge=1,
        description="candidates grown for one sampled target set before new targets are "
        "drawn (1 = the thesis; larger keeps the sampled distribution: docs/cloning.md)",
    )
    require_polish_target: bool = Field(
        False, description="reject a clone whose polish could not reach its target instead of keeping it"
    )
    unreached_patience: int = Field(
        0,
        ge=0,
        description="with require_polish_target: after this many misses on one target set "
        "keep the nearest that passed every check (0 = off; at most attempts_per_target)",
    )
    exhausted_targets: Literal[EXHAUSTED_TARGETS] = Field(  # type: ignore[valid-type]
        "redraw",
        description="when every attempt on one target set was rejected: 'redraw' targets, or 'keep_nearest' "
        "attempt (needs attempts_per_target >= 2; docs/cloning.md)",
    )
    levelset_resolution: int | Literal["parents"] = Field(
        45,
        description="grid points per axis of each clone's level set, or 'parents': the parents' scan voxel across "
        "their median extent (parents_resolution; 45 for parents that were not scanned)",
    )
    levelset_padding: int = Field(2, ge=1, le=16, description="empty cells between the clone and the grid border")
    measure_vectors: bool = Field(False, description="also measure vector descriptors (node radii) of clones")

    @field_validator("levelset_resolution")
    @classmethod
    def _resolution_in_range(cls, value: int | str) -> int | str:
        if isinstance(value, int) and not RESOLUTION_BOUNDS[0] <= value <= RESOLUTION_BOUNDS[1]:
            raise ValueError(f"must be between {RESOLUTION_BOUNDS[0]} and {RESOLUTION_BOUNDS[1]}, or 'parents'")
        return value

    def resolved(self, parents: Population) -> CloneSettings:
        """These settings with ``levelset_resolution`` a number (``'parents'`` worked out from ``parents``)."""
        if self.levelset_resolution != "parents":
            return self
        return self.model_copy(update={"levelset_resolution": parents_resolution(parents, self.levelset_padding)})

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:  # Python use: the same sentences as a config error, as InputError
            raise InputError("\n".join(_settings_problem(e) for e in exc.errors())) from None

    # nested in a RunConfig, pydantic validates the section without this __init__, so its errors keep their config paths
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    @model_validator(mode="after")
    def _patience_within_one_target_set(self) -> CloneSettings:
        problem = unreached_patience_problem(self.unreached_patience, self.attempts_per_target) or exhausted_targets_problem(
            self.exhausted_targets, self.attempts_per_target
        )
        if problem:
            raise ValueError(problem)
        return self


def parents_resolution(parents: Population, padding: int = 2) -> int:
    """Grid points per axis that space a clone of the parents' median extent at their scan voxel.

    Parents that were scanned record their voxel edge as ``meta['voxel_size']``; finer than it, a
    grid resolves marching-cubes facets, not the object. Parents without it (meshes, analytic shapes)
    get the default 45. Bounded to 16–64 points.
    """
    voxel = [s.meta.get("voxel_size") for s in parents]
    if not voxel or any(v is None or not float(v) > 0 for v in voxel):
        return UNSCANNED_RESOLUTION
    extent = np.median([float(np.ptp(s.mesh.vertices, axis=0).max()) / float(v) for s, v in zip(parents, voxel)])
    lo, hi = PARENTS_RESOLUTION_BOUNDS
    return int(np.clip(np.ceil(extent) + 1 + 2 * padding, lo, hi))


def _settings_problem(err: dict) -> str:
    """One line of a CloneSettings error: a cross-field rule's own sentence, else the config's wording."""
    if err.get("type") == "value_error" and not err.get("loc"):
        return "clone." + err["msg"].removeprefix("Value error, ")
    return format_pydantic_error(err, "clone")


def unreached_patience_problem(patience: int, attempts_per_target: int) -> str | None:
    """What is wrong with ``unreached_patience`` for this ``attempts_per_target`` (None: nothing);
    the one rule behind CloneSettings and the config's clone section."""
    if 0 <= patience <= attempts_per_target:
        return None
    return (
        f"unreached_patience = {patience} must be between 0 (off) and attempts_per_target = {attempts_per_target}: "
        f"the misses it counts are those of one target set"
    )


def exhausted_targets_problem(mode: str, attempts_per_target: int) -> str | None:
    """What is wrong with ``exhausted_targets`` for this ``attempts_per_target`` (None: nothing);
    shared by CloneSettings and the config's clone section."""
    if mode not in EXHAUSTED_TARGETS:
        return f"exhausted_targets = {mode!r} must be one of {list(EXHAUSTED_TARGETS)}"
    if mode == "keep_nearest" and attempts_per_target < 2:
        return (
            f"exhausted_targets = 'keep_nearest' needs attempts_per_target >= 2 (it is {attempts_per_target}): with one "
            f"attempt per target set it would keep every rejected clone, i.e. switch the quality controls off"
        )
    return None


@dataclass
class CloneOutcome:
    """One finished clone (``shape`` is None when the attempt bound was hit)."""

    index: int
    shape: Shape | None
    attempts: int
    rejections: dict[str, int]
    seconds: float
    polish_reached: bool = True
    rejected: list[dict[str, Any]] = field(default_factory=list)  # one record per rejected attempt


@dataclass
class CloneRun:
    population: Population
    attempts: int
    rejections: dict[str, int]
    seconds: float
    acceptance_rate: float
    sampler_acceptance: dict[str, float] = field(default_factory=dict)
    polish_unreached: int = 0
    rejected_targets: list[dict[str, Any]] = field(default_factory=list)
    accepted_targets: list[dict[str, Any]] = field(default_factory=list)
    kept_nearest: int = 0  # clones kept at their target set's nearest rejected attempt (exhausted_targets)
    complete: bool = True  # False: stopped by an interrupt (interrupts.graceful) before every clone was made

    def targets_table(self) -> list[dict[str, Any]]:
        """Every sampled target set, one row per attempt: ``clone`` (index), ``attempt``,
        ``outcome`` ('accepted' or the name of the first check that rejected it) and the target
        columns."""
        return sorted(self.rejected_targets + self.accepted_targets, key=lambda r: (r["clone"], r["attempt"]))

    def selection(self) -> list[dict[str, Any]]:
        """The quality control's selection of targets, per target column: mean and std of all
        sampled targets and of the accepted ones, their relative difference, the two-sample KS
        statistic, and the acceptance rate per quartile of the sampled values
        (:func:`selection_bias`). A check that prefers some targets biases the clones."""
        return selection_bias(self.targets_table())

    def summary(self) -> dict[str, Any]:
        n = len(self.population)
        return {
            "clones": n,
            "attempts": self.attempts,
            "acceptance_rate": self.acceptance_rate,
            "rejections": dict(self.rejections),
            "seconds": self.seconds,
            "ms_per_clone": 1000.0 * self.seconds / max(n, 1),
            "clones_per_second": n / self.seconds if self.seconds > 0 else float("inf"),
            "sampler_acceptance": self.sampler_acceptance,
            "polish_target_unreached": self.polish_unreached,
            "kept_nearest": self.kept_nearest,
        }


@dataclass
class Candidate:
    """One attempt's clone: the shape, what the polisher measured and set, whether it reached its
    target (and by how much it missed, ``gap``), the quality controls' verdicts, and ``excess``:
    its worst failed check's error over that check's tolerance (nan when none failed)."""

    shape: Shape
    polish: dict[str, float] = field(default_factory=dict)
    reached: bool = True
    gap: float = float("nan")
    verdicts: list = field(default_factory=list)
    excess: float = float("nan")
    kept_nearest: bool = False  # accepted as its target set's nearest rejected attempt


class AttemptLog:
    """The rejections of one clone's attempts: counted per check, one record per rejected attempt
    (with the targets it was grown for)."""

    def __init__(self, index: int) -> None:
        self.index, self.t0 = index, time.perf_counter()
        self.rejections: Counter[str] = Counter()
        self.rejected: list[dict[str, Any]] = []
        self.targets: dict[str, float] = {}
        self.counted: list[str] = []  # the rejection reasons counted for the latest attempt

    def reject(self, reason: str, attempt: int, also: Sequence[str] = ()) -> None:
        self.counted[:] = [reason, *also]
        for r in self.counted:
            self.rejections[r] += 1
        self.rejected.append({"clone": self.index, "attempt": attempt, "outcome": reason, **self.targets})

    def unreject(self) -> None:
        """The latest attempt's rejection is replaced by the accepted clone (kept from this
        attempt or an earlier one of its target set): attempts - 1 rejections, as for any clone."""
        for r in self.counted:
            self.rejections[r] -= 1
            if not self.rejections[r]:
                del self.rejections[r]
        self.rejected.pop()


@dataclass
class TargetSetPolicy:
    """What follows a rejected attempt, within one target set of ``attempts_per_target`` attempts.

    ``patience`` (clone.unreached_patience with require_polish_target): after that many polishes
    that missed their target, accept the nearest of them that passed every check. ``keep_nearest``
    (clone.exhausted_targets): at the set's last attempt, none having passed, accept its nearest
    attempt (that kept polish miss first: it passed every check), never drop the target set. Why:
    redrawing drops the targets the chain reaches least often, and they are not random (on 2000
    synthetic parents with a 0.2 % convexity check, 5 % of the least convex quarter: the accepted
    targets' convexity mean moved +0.014 %, half its band)."""

    attempts_per_target: int = 1
    patience: int = 0
    keep_nearest: bool = False
    kept: Candidate | None = None  # the nearest polish miss that passed every check (ranked by gap)
    nearest: Candidate | None = None  # the attempt that missed its checks by the least (ranked by excess)
    unreached_tries: int = 0

    @classmethod
    def from_settings(cls, settings: CloneSettings) -> TargetSetPolicy:
        return cls(
            settings.attempts_per_target,
            settings.unreached_patience if settings.require_polish_target else 0,
            settings.exhausted_targets == "keep_nearest",
        )

    def new_set(self, attempt: int) -> bool:
        """True when ``attempt`` starts a new target set (its candidates forgotten)."""
        if (attempt - 1) % self.attempts_per_target:
            return False
        self.kept, self.nearest, self.unreached_tries = None, None, 0
        return True

    def unreached(self, cand: Candidate, check: Callable[[Shape], list]) -> Candidate | None:
        """A polish that missed its target: the kept miss to accept now, or None. ``check`` runs
        the quality controls, only on a miss nearer than the kept one."""
        if not self.patience:
            return None
        self.unreached_tries += 1
        if self.kept is None or cand.gap < self.kept.gap:
            verdicts = check(cand.shape)
            if all(v.accepted for v in verdicts):
                self.kept = replace(cand, verdicts=verdicts, reached=False)
        if self.unreached_tries < self.patience or self.kept is None:
            return None
        return self.kept

    def rejected(self, cand: Candidate, failed: Sequence) -> None:
        """An attempt some check rejected (``failed``: those verdicts), remembered when nearest;
        a check that does not report its excess (nan) never lets its clone be kept."""
        if not self.keep_nearest:
            return
        worst = max(float(v.excess) if np.isfinite(v.excess) else np.inf for v in failed)
        if np.isfinite(worst) and (self.nearest is None or worst < self.nearest.excess):
            self.nearest = replace(cand, excess=worst, reached=bool(cand.reached))

    def exhausted(self, attempt: int) -> Candidate | None:
        """At the last attempt of a target set none of whose attempts passed: with keep_nearest,
        its nearest candidate to accept (None otherwise)."""
        if not self.keep_nearest or attempt % self.attempts_per_target != 0 or (self.kept is None and self.nearest is None):
            return None
        return self.kept if self.kept is not None else replace(self.nearest, kept_nearest=True)


class Cloner:
    """The fitted chain sampler -> embryo -> polisher -> quality controls (+ descriptors).

    ``Cloner(...).fit(parents)`` measures the parents (if their DNA is missing) and fits every
    stage; ``clone(n, seed, workers)`` returns a :class:`CloneRun`.
    """

    def __init__(
        self,
        sampler: Sampler,
        embryo: Embryo,
        polisher: Polisher | None,
        quality_controls: Sequence[QualityControl],
        descriptors: Sequence[Descriptor],
        settings: CloneSettings | None = None,
    ) -> None:
        self.sampler = sampler
        self.embryo = embryo
        self.polisher = polisher
        self.quality_controls = list(quality_controls)
        self.descriptors = list(descriptors)
        self.settings = CloneSettings() if settings is None else settings
        self.fitted = False

    def fit(self, parents: Population) -> Cloner:
        if len(parents) == 0:
            raise SamplingError("cannot fit a cloner on an empty population of parents")
        if parents.dna is None:
            parents.measure(self.descriptors)
        self.levelset_resolution_ = self.settings.resolved(parents).levelset_resolution
        self.sampler.fit(parents.dna)
        self.embryo.fit(parents)
        if self.polisher is not None:
            self.polisher.fit(parents)
            self.polisher.bind_quality_controls(self.quality_controls)
        for qc in self.quality_controls:
            qc.fit(parents, self.sampler)
        self.length_unit = parents.length_unit
        self.fitted = True
        return self

    # -- one clone ------------------------------------------------------------------------
    def clone_one(self, index: int, seed: np.random.SeedSequence) -> CloneOutcome:
        """Clone ``index`` from its own seed: attempts (:meth:`_attempt`) until one is accepted, or
        the target-set policy keeps a candidate, or ``max_attempts_per_clone`` is spent."""
        if not self.fitted:
            raise SamplingError("Cloner is not fitted: call .fit(parents) first")
        log = AttemptLog(index)
        rng = np.random.default_rng(seed)
        policy = TargetSetPolicy.from_settings(self.settings)
        for attempt in range(1, self.settings.max_attempts_per_clone + 1):
            # new targets every ``attempts_per_target`` attempts: between draws a rejection only
            # replaces the shape, so the checks cannot favour targets that are easy to pass
            if policy.new_set(attempt):
                log.targets = {k: float(np.asarray(v).ravel()[0]) for k, v in self.sampler.sample(1, rng).items()}
            chosen = self._attempt(attempt, log, policy, rng)
            if chosen is None and (chosen := policy.exhausted(attempt)) is not None:
                log.unreject()
            if chosen is not None:
                return self._accepted(index, seed, chosen, log, attempt)
        return CloneOutcome(
            index,
            None,
            self.settings.max_attempts_per_clone,
            dict(log.rejections),
            time.perf_counter() - log.t0,
            rejected=log.rejected,
        )

    def _attempt(self, attempt: int, log: AttemptLog, policy: TargetSetPolicy, rng: np.random.Generator) -> Candidate | None:
        """One attempt for ``log.targets``: grow -> polish -> quality controls. The candidate to
        accept, or None (the rejection recorded in ``log``, the candidate offered to ``policy``)."""
        targets = log.targets
        try:
            # the clone's output grid from the start: the polisher measures on the grid the clone is measured on
            shape = self.embryo.grow(targets, rng).on_grid(self.levelset_resolution_, self.settings.levelset_padding)
            cand = Candidate(shape)
            if self.polisher is not None:
                res = self.polisher.polish(shape, targets, rng)
                cand = Candidate(res.shape, {k: float(v) for k, v in res.measured.items()}, res.reached, res.gap)
                if not cand.reached and self.settings.require_polish_target:
                    # e.g. a raw clone already rounder than its target: keeping it would bias the
                    # clones' roundness upwards; grow another one instead (or keep a near miss: policy)
                    log.reject("polish target unreached", attempt)
                    kept = policy.unreached(cand, lambda s: [qc.check(s, targets, rng) for qc in self.quality_controls])
                    if kept is not None:
                        log.unreject()
                    return kept
        except ShapeError as exc:  # a degenerate embryo is a rejected candidate, not a crash
            log.reject(f"invalid shape: {type(exc).__name__}", attempt)
            return None
        cand.verdicts = [qc.check(cand.shape, targets, rng) for qc in self.quality_controls]
        failed = [v for v in cand.verdicts if not v.accepted]
        if not failed:
            return cand
        # the record names the first failed check; every failed check is counted
        log.reject(failed[0].check, attempt, [v.check for v in failed[1:]])
        policy.rejected(cand, failed)
        return None

    def _accepted(self, index: int, seed: np.random.SeedSequence, cand: Candidate, log: AttemptLog, attempt: int) -> CloneOutcome:
        """The accepted clone on the output grid, its descriptors measured here (in the worker),
        its record in ``meta``."""
        shape = cand.shape.on_grid(self.levelset_resolution_, self.settings.levelset_padding)
        shape.levelset  # noqa: B018 - compute the output level set now, in the worker
        measured: dict[str, float] = {}
        vectors: dict[str, np.ndarray] = {}
        for d in self.descriptors:
            if d.vectors and not self.settings.measure_vectors:
                continue
            row = d.compute(shape)
            measured.update({c: float(row[c]) for c in d.columns})
            vectors.update({v: np.asarray(row[v]) for v in d.vectors})
        reached = bool(cand.reached)
        shape = shape.with_meta(
            id=f"clone-{index:06d}",
            seed={"entropy": seed.entropy, "spawn_key": list(seed.spawn_key)},
            targets=log.targets,
            descriptors=measured,
            vectors=vectors,
            attempts=attempt,
            polish_reached=reached,
            polish_gap=float(cand.gap),
            polish=cand.polish,  # what the polisher measured and set: e.g. roundness, diffusion_time, detail_gain
            checks={v.check: v.measured | {"ref_" + k: r for k, r in v.reference.items()} for v in cand.verdicts},
            # kept at its target set's nearest rejected attempt (clone.exhausted_targets = 'keep_nearest')
            kept_nearest=bool(cand.kept_nearest),
            # what a resumed run needs to rebuild this clone's rows of the DNA and targets tables, in their column order
            attempt_log={
                "descriptors": list(measured),
                "targets": list(log.targets),
                "rejections": dict(log.rejections),
                "rejected": log.rejected,
            },
        )
        return CloneOutcome(index, shape, attempt, dict(log.rejections), time.perf_counter() - log.t0, reached, log.rejected)

    def _batch(self, indices: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> list[CloneOutcome]:
        # One BLAS thread everywhere: multi-threaded BLAS reductions round differently from
        # single-threaded ones (Dask workers run single-threaded), which would break the
        # bit-for-bit equality of clones across worker counts.
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1), one_numba_thread():
            return [self.clone_one(i, s) for i, s in zip(indices, seeds)]

    # -- many clones ------------------------------------------------------------------------
    def iter_clones(
        self,
        n: int,
        seed: int | np.random.SeedSequence = 0,
        workers: int = 1,
        scheduler: str | None = None,
        batch_size: int = CLONE_BATCH,
        start: int = 0,
        no_worker_timeout: float = NO_WORKER_TIMEOUT_S,
        skip: Collection[int] = (),
    ) -> Iterator[CloneOutcome]:
        """Yield outcomes as they finish (order may differ between worker counts; each clone's
        content does not). Clones ``start`` .. ``start + n - 1`` but those in ``skip``: clone i is
        made from child i of the seed whatever ``start`` and ``n``, so runs of consecutive ranges
        add up to one run. Seeds and batches are made as needed (any ``n`` streams); a stop asked
        for (:mod:`shapeclone.interrupts`) ends the iteration between clones. A lost worker's clones
        are made again by another (tasks are pure in their child seeds); a cluster without a worker
        for ``no_worker_timeout`` s raises ClusterError."""
        if start < 0:
            raise InputError(f"start = {start}: the first clone's index must be >= 0")
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
        todo = (i for i in range(start, start + n) if i not in skip)
        if workers <= 1 and scheduler is None:
            yield from self._iter_here(todo, root)
            return
        from dask.distributed import Client, as_completed

        cluster = None
        if scheduler is None:
            cluster = local_cluster(workers)
            client = Client(cluster)
        else:
            check_scheduler(scheduler)  # a sentence, not Dask's wait without bound at a silent address
            client = Client(scheduler)
        try:
            # a task, not scattered data: Dask makes it again should every worker holding it die
            with warnings.catch_warnings():  # sent once on purpose, so Dask's large-graph advice does not apply
                warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
                remote_self = client.submit(_itself, self, pure=False)
            batches = _batches(todo, batch_size)

            def submit(b: list[int]) -> Any:
                return client.submit(_run_batch, remote_self, b, [child_seed(root, i) for i in b], pure=False)

            # a bounded number of batches in flight: memory flat in n, and a stop has little to cancel
            in_flight = 4 * max(workers, sum(client.nthreads().values()), 2)
            pending = as_completed([submit(b) for b in islice(batches, in_flight)])
            for batch in _results(pending, client, scheduler or cluster.scheduler_address, no_worker_timeout):
                yield from batch
                if interrupts.requested():
                    return
                nxt = next(batches, None)
                if nxt is not None:
                    pending.add(submit(nxt))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    def _iter_here(self, todo: Iterator[int], root: np.random.SeedSequence) -> Iterator[CloneOutcome]:
        """Clones of ``todo`` made in this process, one BLAS thread as in a Dask worker (see :meth:`_batch`)."""
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            for i in todo:
                if interrupts.requested():
                    return
                yield self.clone_one(i, child_seed(root, i))

    def clone(
        self,
        n: int | None = None,
        seed: int = 0,
        workers: int = 1,
        scheduler: str | None = None,
        on_clone: Callable[[Shape], None] | None = None,
        progress: bool = True,
        keep_shapes: int | None = None,
        start: int = 0,
        done: Iterable[Mapping[str, Any]] = (),
        done_shapes: Mapping[int, Shape] | None = None,
    ) -> CloneRun:
        """Make ``n`` accepted clones. ``on_clone`` receives each clone as it is accepted (e.g. a
        store writer). ``keep_shapes``: None keeps every clone's Shape in the returned population;
        an integer k keeps only the first k clones (the DNA table always has every clone), so memory
        stays flat when the clones go to a store. ``start``: the first clone's index; clones
        ``start`` .. ``start + n - 1`` are those a run of ``start + n`` clones makes last, so a
        population can be grown (or split over machines) in ranges. ``done``: the stored records
        (``io.store.iter_records``) of clones made already by a stopped run, counted and not made
        again (``done_shapes``: their shapes by index, for the kept ones); the run is then that of
        one uninterrupted call. Under ``interrupts.graceful`` a first SIGINT/SIGTERM ends the loop
        after the clone in hand: the run returned has ``complete=False``. Raises SamplingError when
        a clone hits the attempt bound."""
        n = self.settings.count if n is None else int(n)
        t0 = time.perf_counter()
        tally = _Tally(start, keep_shapes)
        for rec in done:
            tally.restore(rec, (done_shapes or {}).get(int(rec["index"])))
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n, initial=len(tally.rows), desc="cloning", unit="clone")
        try:
            with interrupts.deferred():
                for out in self.iter_clones(n, seed, workers, scheduler, start=start, skip=frozenset(tally.rows)):
                    tally.add(out)
                    if on_clone is not None:
                        on_clone(out.shape)
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(accept=f"{len(tally.rows) / max(tally.attempts, 1):.1%}")
                    if interrupts.requested():
                        break
        finally:
            if bar is not None:
                bar.close()
        return self._clone_run(tally, time.perf_counter() - t0, complete=len(tally.rows) >= n)

    def _clone_run(self, tally: _Tally, seconds: float, complete: bool = True) -> CloneRun:
        """The finished run: the kept shapes and every clone's DNA row as a Population, and the counts."""
        results, rows = tally.results, tally.rows
        shapes = [results[i] for i in sorted(results)]
        units = {c: u for d in self.descriptors for c, u in d.columns.items()}
        dna = dna_from_meta([rows[i] for i in sorted(rows)], units=units)
        pop = Population(shapes=shapes, dna=dna, name="clones", length_unit=getattr(self, "length_unit", ""))
        accepted = [{"clone": i, "attempt": rows[i].attempts, "outcome": "accepted", **rows[i].targets} for i in sorted(rows)]
        acceptance = dict(self.sampler.acceptance_rates)
        rate = len(rows) / max(tally.attempts, 1)
        counts = (tally.attempts, dict(tally.rejections), seconds, rate, acceptance, tally.unreached, tally.rejected, accepted)
        return CloneRun(pop, *counts, kept_nearest=tally.nearest, complete=complete)


def child_seed(root: np.random.SeedSequence, i: int) -> np.random.SeedSequence:
    """Child ``i`` of ``root``, equal to ``root.spawn(i + 1)[i]`` of a fresh root, made alone (no list of seeds)."""
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, int(i)), pool_size=root.pool_size)


def _batches(indices: Iterable[int], size: int) -> Iterator[list[int]]:
    it = iter(indices)
    while batch := list(islice(it, size)):
        yield batch


class _Tally:
    """What the clone loop counts: every clone's DNA row, the kept shapes, attempts and rejections."""

    def __init__(self, start: int, keep_shapes: int | None) -> None:
        self.start, self.keep_shapes = start, keep_shapes
        self.results: dict[int, Shape] = {}
        self.rows: dict[int, _DNARow] = {}  # every clone's DNA row, as a light Shape-free record
        self.attempts = self.unreached = self.nearest = 0
        self.rejections: Counter[str] = Counter()
        self.rejected: list[dict[str, Any]] = []

    def _count(self, index: int, meta: Mapping[str, Any], rejections: Mapping[str, int], rejected: list, shape: Any) -> None:
        self.rows[index] = _DNARow(meta)
        self.unreached += 0 if meta.get("polish_reached", True) else 1
        self.nearest += 1 if meta.get("kept_nearest") else 0
        self.rejections.update(rejections)
        self.rejected.extend(rejected)
        if shape is not None and (self.keep_shapes is None or index - self.start < self.keep_shapes):
            self.results[index] = shape

    def add(self, out: CloneOutcome) -> None:
        self.attempts += out.attempts
        if out.shape is None:
            self.rejections.update(out.rejections)
            raise _attempt_bound_error(out, len(self.rows) / max(self.attempts, 1), self.rejections)
        self._count(out.index, out.shape.meta, out.rejections, out.rejected, out.shape)

    def restore(self, record: Mapping[str, Any], shape: Shape | None = None) -> None:
        """A clone a stopped run committed (its store record): its rows as they were made."""
        log = record.get("attempt_log")
        if log is None:
            raise InputError(f"clone {record.get('id')}: its store record has no attempt log (an older shapeclone made it)")
        meta = dict(record)
        meta["descriptors"] = {k: record["descriptors"][k] for k in log["descriptors"]}
        meta["targets"] = {k: record["targets"][k] for k in log["targets"]}
        self.attempts += int(record.get("attempts", 0))
        self._count(int(record["index"]), meta, log["rejections"], list(log["rejected"]), shape)


def _attempt_bound_error(out: CloneOutcome, rate: float, rejections: Counter) -> SamplingError:
    return SamplingError(
        f"clone {out.index} was rejected {out.attempts} times (clone.max_attempts_per_clone); overall acceptance rate so far "
        f"{rate:.2%}; rejections by check: {dict(rejections)}. Loosen the quality-control tolerance or raise the bound."
    )


@contextmanager
def one_numba_thread() -> Iterator[None]:
    """The compiled kernels' parallel loops on one thread in this block (this thread's setting):
    a Dask worker is one core. Not NUMBA_NUM_THREADS in the workers' environment: Dask's nanny
    sets those variables in the calling process too, where numba then refuses to compile."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def local_cluster(workers: int):
    """A Dask local cluster of ``workers`` single-threaded processes, with no dashboard, its
    scheduler's HTTP routes on a free port (no "port 8787 in use" warning beside another cluster)
    and glibc's mmap threshold left alone in the workers (docs/architecture.md, "Scale-out")."""
    import dask
    from dask.distributed import LocalCluster

    # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which pins glibc's mmap
    # threshold: every 45³ grid is then a fresh mmap; None unsets it for the workers spawned here.
    # the workers ignore SIGINT: a Ctrl-C reaches the whole process group, and this process stops them
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}), interrupts.ignored_by_children():
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": ":0"},
            silence_logs=40,
        )


def _results(pending, client, address: str, patience: float) -> Iterator[list[CloneOutcome]]:
    """Each finished batch of ``pending`` (a Dask ``as_completed``), released once read; ClusterError
    when the cluster has had no worker for ``patience`` s or a batch cannot be made."""
    from dask.distributed import KilledWorker
    from distributed.client import FutureCancelledError

    alone_since, checked = None, 0.0
    while not pending.is_empty():
        if not pending.has_ready():
            now = time.monotonic()
            if now - checked >= 1.0:  # one scheduler round trip a second while waiting
                checked = now
                alone_since = None if client.nthreads() else alone_since or now
                if alone_since is not None and now - alone_since >= patience:
                    raise ClusterError(
                        f"{address}: no Dask worker has been connected for {patience:.0f} s and {pending.count()} batch(es) "
                        f"of clones are not made; start workers on it (`dask worker {address}`) and rerun"
                    )
            time.sleep(0.02)
            continue
        fut = next(pending)
        try:
            batch = fut.result()
        except KilledWorker as exc:  # the scheduler's allowed-failures: this batch's workers died, each time
            raise ClusterError(f"{address}: {exc}; a clone that kills its worker (memory?) stops the run") from None
        except FutureCancelledError as exc:  # e.g. the scheduler restarted or the connection to it was lost
            raise ClusterError(f"{address}: the scheduler dropped a batch of clones ({exc}); rerun the clones") from None
        fut.release()
        yield batch


def scheduler_address(address: str) -> tuple[str, str, int | None]:
    """``clone.scheduler`` as (protocol, host, port; None where the protocol has none), or ConfigError."""
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    fix = "give the scheduler's address, e.g. tcp://127.0.0.1:8786 (`dask scheduler` prints it), or remove it for a local cluster"
    scheme, loc = parse_address(str(address), strict=False)
    if scheme not in backends:
        raise ConfigError(f"clone.scheduler: {address!r} has protocol {scheme!r}, not one of Dask's {sorted(backends)}; {fix}")
    if scheme in ("inproc", "ucx"):
        return scheme, loc, None
    try:
        host, port = parse_host_port(loc)
    except ValueError as exc:
        raise ConfigError(f"clone.scheduler: {address!r} is not HOST:PORT ({exc}); {fix}") from None
    if not host or not 0 < int(port) < 65536:
        raise ConfigError(f"clone.scheduler: {address!r} needs a host and a port in 1..65535; {fix}")
    return scheme, host, int(port)


def check_scheduler(address: str, timeout: float = 10.0) -> int:
    """The number of workers of the Dask scheduler at ``address`` (``clone.scheduler``): ConfigError
    for a malformed address, ClusterError when no scheduler answers there within ``timeout`` s."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    _, host, port = scheduler_address(address)
    hint = f"start one (`dask scheduler --port {port or 8786}`) or fix clone.scheduler (remove it for a local cluster)"
    if port is not None:
        try:  # refused at once, where Dask's connect retries until its timeout
            socket.create_connection((host, port), timeout=timeout).close()
        except OSError as exc:
            raise ClusterError(f"clone.scheduler: nothing answers at {address} ({exc.strerror or exc}); {hint}") from None
    with ThreadPoolExecutor(1) as pool:  # its own event loop, also where one runs already (Jupyter)
        try:
            ident = pool.submit(asyncio.run, _identity(address, timeout)).result()
        except OSError as exc:  # a listener that does not speak Dask, or too slow to answer
            raise ClusterError(f"clone.scheduler: no Dask scheduler answered at {address} within {timeout:g} s; {hint}") from exc
    if ident.get("type") != "Scheduler":
        raise ClusterError(f"clone.scheduler: {address} is a Dask {ident.get('type')}, not a scheduler; {hint}")
    return len(ident.get("workers", {}))


async def _identity(address: str, timeout: float) -> dict[str, Any]:
    import asyncio

    from distributed.core import rpc

    remote = rpc(address, timeout=timeout)
    try:
        return await asyncio.wait_for(remote.identity(), timeout)  # Dask's own handshake waits without a bound
    finally:
        await remote.close_rpc()


class _DNARow:
    """What the DNA table and the targets table need of an accepted clone (id, measured
    descriptors, attempt number, sampled targets)."""

    def __init__(self, meta: dict[str, Any]) -> None:
        self.meta = {"id": meta.get("id"), "descriptors": meta.get("descriptors", {})}
        self.attempts = int(meta.get("attempts", 0))
        self.targets = dict(meta.get("targets", {}))


def _itself(obj: Any) -> Any:
    return obj


def _run_batch(cloner: Cloner, indices: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> list[CloneOutcome]:
    return cloner._batch(indices, seeds)


def selection_bias(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per target column of ``rows`` (:meth:`CloneRun.targets_table`), over the distinct drawn
    target sets: n, mean and std of all sampled values and of the accepted ones, ``mean_shift_pct`` = 100 (accepted - sampled) /
    |sampled| (the bias the checks add to that target), ``std_ratio``, the two-sample KS statistic
    of accepted vs rejected values (scipy; 0 when either is empty), and ``acceptance_q1..q4``:
    acceptance rate in each quartile of the sampled values."""
    from scipy.stats import ks_2samp

    skip = {"clone", "attempt", "outcome"}
    # one row per drawn target set: with attempts_per_target > 1 a set is tried several times
    # (accepted when any try was), and weighting it by its tries would count hard targets twice
    draws: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        key = (r["clone"], tuple(sorted((k, v) for k, v in r.items() if k not in skip)))
        if key not in draws or r["outcome"] == "accepted":
            draws[key] = r
    rows = list(draws.values())
    columns = [c for c in dict.fromkeys(k for r in rows for k in r) if c not in skip]
    accepted = np.array([r["outcome"] == "accepted" for r in rows], bool)
    out = []
    for c in columns:
        x = np.array([float(r.get(c, np.nan)) for r in rows])
        ok = np.isfinite(x)
        xs, acc = x[ok], accepted[ok]
        if len(xs) == 0:
            continue
        row: dict[str, Any] = {
            "target": c,
            "n_sampled": int(len(xs)),
            "n_accepted": int(acc.sum()),
            "sampled_mean": float(xs.mean()),
            "accepted_mean": float(xs[acc].mean()) if acc.any() else float("nan"),
            "sampled_std": float(xs.std(ddof=1)) if len(xs) > 1 else float("nan"),
            "accepted_std": float(xs[acc].std(ddof=1)) if acc.sum() > 1 else float("nan"),
        }
        row["mean_shift_pct"] = (
            100.0 * (row["accepted_mean"] - row["sampled_mean"]) / abs(row["sampled_mean"])
            if row["sampled_mean"]
            else float("nan")
        )
        row["std_ratio"] = row["accepted_std"] / row["sampled_std"] if row["sampled_std"] else float("nan")
        row["ks_accepted_vs_rejected"] = float(ks_2samp(xs[acc], xs[~acc]).statistic) if acc.any() and (~acc).any() else 0.0
        edges = np.quantile(xs, [0.25, 0.5, 0.75])
        quart = np.searchsorted(edges, xs, side="right")
        for q in range(4):
            m = quart == q
            row[f"acceptance_q{q + 1}"] = float(acc[m].mean()) if m.any() else float("nan")
        out.append(row)
    return out


def dna_from_meta(shapes: Iterable[Any], key: str = "descriptors", units: dict[str, str] | None = None) -> DNA:
    """The DNA table of shapes that carry their measured descriptors in ``meta[key]``."""
    shapes = list(shapes)
    names: list[str] = []
    for s in shapes:
        for k in s.meta.get(key, {}):
            if k not in names:
                names.append(k)
    cols = {k: [s.meta.get(key, {}).get(k, np.nan) for s in shapes] for k in names}
    return DNA(cols, units=units, ids=[str(s.meta.get("id", i)) for i, s in enumerate(shapes)])
