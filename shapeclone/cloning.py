"""The clone loop: fitted stages -> accepted clones, reproducibly, on one or many workers.

One child seed per clone (``numpy.random.SeedSequence(seed).spawn(n)``): clone ``i`` is made from
its own generator by repeating *sample targets -> grow embryo -> polish -> quality control* until
every check accepts it, so the result is the same bit for bit whatever the number of workers or
the order in which workers finish. Scale-out uses Dask distributed (a local cluster of processes,
or an existing scheduler given by address).
"""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from .errors import SamplingError, ShapeError
from .interfaces import Descriptor, Embryo, Polisher, QualityControl, Sampler
from .population import DNA, Population
from .shape import Shape


@dataclass(frozen=True)
class CloneSettings:
    count: int = 300
    max_attempts_per_clone: int = 200
    levelset_resolution: int = 45
    levelset_padding: int = 2
    measure_vectors: bool = False


@dataclass
class CloneOutcome:
    """One finished clone (``shape`` is None when the attempt bound was hit)."""

    index: int
    shape: Shape | None
    attempts: int
    rejections: dict[str, int]
    seconds: float
    polish_reached: bool = True


@dataclass
class CloneRun:
    population: Population
    attempts: int
    rejections: dict[str, int]
    seconds: float
    acceptance_rate: float
    sampler_acceptance: dict[str, float] = field(default_factory=dict)
    polish_unreached: int = 0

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
        }


class Cloner:
    """The fitted chain sampler -> embryo -> polisher -> quality controls (+ descriptors).

    ``Cloner(...).fit(parents)`` measures the parents (if their DNA is missing) and fits every
    stage; ``clone(n, seed, workers)`` returns a :class:`CloneRun`.
    """

    def __init__(self, sampler: Sampler, embryo: Embryo, polisher: Polisher | None, quality_controls: Sequence[QualityControl],
                 descriptors: Sequence[Descriptor], settings: CloneSettings = CloneSettings()) -> None:
        self.sampler = sampler
        self.embryo = embryo
        self.polisher = polisher
        self.quality_controls = list(quality_controls)
        self.descriptors = list(descriptors)
        self.settings = settings
        self.fitted = False

    def fit(self, parents: Population) -> "Cloner":
        if len(parents) == 0:
            raise SamplingError("cannot fit a cloner on an empty population of parents")
        if parents.dna is None:
            parents.measure(self.descriptors)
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
        if not self.fitted:
            raise SamplingError("Cloner is not fitted: call .fit(parents) first")
        t0 = time.perf_counter()
        rng = np.random.default_rng(seed)
        rejections: Counter[str] = Counter()
        for attempt in range(1, self.settings.max_attempts_per_clone + 1):
            targets = {k: float(np.asarray(v).ravel()[0]) for k, v in self.sampler.sample(1, rng).items()}
            try:
                shape = self.embryo.grow(targets, rng)
                reached = True
                if self.polisher is not None:
                    res = self.polisher.polish(shape, targets, rng)
                    shape, reached = res.shape, res.reached
            except ShapeError as exc:  # a degenerate embryo is a rejected candidate, not a crash
                rejections[f"invalid shape: {type(exc).__name__}"] += 1
                continue
            verdicts = [qc.check(shape, targets, rng) for qc in self.quality_controls]
            failed = [v for v in verdicts if not v.accepted]
            if failed:
                for v in failed:
                    rejections[v.check] += 1
                continue
            shape.levelset_resolution = self.settings.levelset_resolution
            shape.levelset_padding = self.settings.levelset_padding
            shape.levelset  # noqa: B018 - compute the output level set now, in the worker
            measured: dict[str, float] = {}
            vectors: dict[str, np.ndarray] = {}
            for d in self.descriptors:
                if d.vectors and not self.settings.measure_vectors:
                    continue
                row = d.compute(shape)
                measured.update({c: float(row[c]) for c in d.columns})
                vectors.update({v: np.asarray(row[v]) for v in d.vectors})
            shape.meta.update({
                "id": f"clone-{index:06d}",
                "seed": {"entropy": seed.entropy, "spawn_key": list(seed.spawn_key)},
                "targets": targets,
                "descriptors": measured,
                "vectors": vectors,
                "attempts": attempt,
                "polish_reached": bool(reached),
                "checks": {v.check: v.measured | {"ref_" + k: r for k, r in v.reference.items()} for v in verdicts},
            })
            return CloneOutcome(index, shape, attempt, dict(rejections), time.perf_counter() - t0, bool(reached))
        return CloneOutcome(index, None, self.settings.max_attempts_per_clone, dict(rejections), time.perf_counter() - t0)

    def _batch(self, indices: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> list[CloneOutcome]:
        # One BLAS thread everywhere: multi-threaded BLAS reductions round differently from
        # single-threaded ones (Dask workers run single-threaded), which would break the
        # bit-for-bit equality of clones across worker counts.
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            return [self.clone_one(i, s) for i, s in zip(indices, seeds)]

    # -- many clones ------------------------------------------------------------------------
    def iter_clones(self, n: int, seed: int | np.random.SeedSequence = 0, workers: int = 1, scheduler: str | None = None,
                    batch_size: int = 8) -> Iterator[CloneOutcome]:
        """Yield outcomes as they finish (order may differ between worker counts; each clone's
        content does not)."""
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
        seeds = root.spawn(n)
        batches = [list(range(i, min(i + batch_size, n))) for i in range(0, n, batch_size)]
        if workers <= 1 and scheduler is None:
            for b in batches:
                yield from self._batch(b, [seeds[i] for i in b])
            return
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            remote_self = client.scatter(self, broadcast=True)
            futures = [client.submit(_run_batch, remote_self, b, [seeds[i] for i in b], pure=False) for b in batches]
            pending = as_completed(futures)
            del futures  # hold each result only until it is yielded: memory stays flat in n
            for fut in pending:
                batch = fut.result()
                fut.release()
                yield from batch
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    def clone(self, n: int | None = None, seed: int = 0, workers: int = 1, scheduler: str | None = None,
              on_clone: Callable[[Shape], None] | None = None, progress: bool = True, keep_shapes: int | None = None) -> CloneRun:
        """Make ``n`` accepted clones. ``on_clone`` receives each clone as it is accepted (e.g. a
        store writer). ``keep_shapes``: None keeps every clone's Shape in the returned population;
        an integer k keeps only clones 0..k-1 (the DNA table always has every clone), so memory
        stays flat when the clones go to a store. Raises SamplingError when a clone hits the
        attempt bound."""
        n = self.settings.count if n is None else int(n)
        t0 = time.perf_counter()
        results: dict[int, Shape] = {}
        rows: dict[int, Shape] = {}  # every clone's DNA row, as a light Shape-free record
        attempts = 0
        unreached = 0
        rejections: Counter[str] = Counter()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n, desc="cloning", unit="clone")
        try:
            for out in self.iter_clones(n, seed, workers, scheduler):
                attempts += out.attempts
                rejections.update(out.rejections)
                if out.shape is None:
                    rate = len(rows) / max(attempts, 1)
                    raise SamplingError(
                        f"clone {out.index} was rejected {out.attempts} times (clone.max_attempts_per_clone); overall acceptance rate so far "
                        f"{rate:.2%}; rejections by check: {dict(rejections)}. Loosen the quality-control tolerance or raise the bound.")
                unreached += 0 if out.polish_reached else 1
                rows[out.index] = _DNARow(out.shape.meta)
                if keep_shapes is None or out.index < keep_shapes:
                    results[out.index] = out.shape
                if on_clone is not None:
                    on_clone(out.shape)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(accept=f"{len(rows) / max(attempts, 1):.1%}")
        finally:
            if bar is not None:
                bar.close()
        shapes = [results[i] for i in sorted(results)]
        units = {c: u for d in self.descriptors for c, u in d.columns.items()}
        dna = dna_from_meta([rows[i] for i in sorted(rows)], units=units)
        pop = Population(shapes=shapes, dna=dna, name="clones", length_unit=getattr(self, "length_unit", ""))
        seconds = time.perf_counter() - t0
        return CloneRun(pop, attempts, dict(rejections), seconds, n / max(attempts, 1), dict(self.sampler.acceptance_rates), unreached)


class _DNARow:
    """What the DNA table needs of an accepted clone (its id and measured descriptors)."""

    def __init__(self, meta: dict[str, Any]) -> None:
        self.meta = {"id": meta.get("id"), "descriptors": meta.get("descriptors", {})}


def _run_batch(cloner: Cloner, indices: Sequence[int], seeds: Sequence[np.random.SeedSequence]) -> list[CloneOutcome]:
    return cloner._batch(indices, seeds)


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
