"""Clone throughput of YAML chains on the bundled scan's grains: wall ms per accepted clone with 1 and 2 workers.

Per chain (a run config plus --set overrides): wall ms per accepted clone (the whole run, and steady:
after the first batch of outcomes arrived, so without the cluster's start), the acceptance rate with
each worker count (shapeclone.cloning.Cloner; Dask local processes for 2), peak resident memory, and
a per-stage breakdown (median ms per attempt of sample / grow / polish / QC, and per accepted clone of
the level set and descriptors) from the same steps driven in this process. The parents are loaded
and measured once, by the first chain's pipeline stages; every chain must measure them alike.
Targets (docs/cloning.md): <= 50 ms per accepted clone on one core, <= 25 ms with two workers.
Run: nice .venv/bin/python benchmarks/clone_throughput.py [--clones 40] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from shapeclone import config, provenance
from shapeclone.cloning import Cloner
from shapeclone.pipeline import Pipeline, RunContext, fit_cloner, load_parents, measure_parents, resolve_clone_grid

HERE = Path(__file__).parent / "configs"
CHAINS = {  # name -> (run config, overrides)
    "copula": (HERE / "snow-default.yaml", []),
    # the default chain without the polisher's detail gain towards the target V/A (the V/A check alone selects)
    "copula_unmatched": (HERE / "snow-default.yaml", ["polisher.match_volume_surface=false"]),
    "thesis": (HERE / "snow-thesis.yaml", []),
}


def stage_breakdown(cl: Cloner, n_accept: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {k: [] for k in ("sample", "grow", "polish", "qc", "levelset", "descriptors")}
    accepted = attempts = 0
    s = cl.settings
    while accepted < n_accept and attempts < 50 * n_accept:
        attempts += 1
        t0 = time.perf_counter()
        t = {k: float(v[0]) for k, v in cl.sampler.sample(1, rng).items()}
        t1 = time.perf_counter()
        try:  # as Cloner._attempt: the grown shape on the clone's output grid, which the polisher measures on
            shape = cl.embryo.grow(t, rng).on_grid(cl.levelset_resolution_, s.levelset_padding)
        except Exception:
            continue
        t2 = time.perf_counter()
        shape = cl.polisher.polish(shape, t, rng).shape
        t3 = time.perf_counter()
        ok = all(q.check(shape, t, rng).accepted for q in cl.quality_controls)
        t4 = time.perf_counter()
        for k, a, b in (("sample", t0, t1), ("grow", t1, t2), ("polish", t2, t3), ("qc", t3, t4)):
            times[k].append(b - a)
        if ok:
            accepted += 1
            t5 = time.perf_counter()
            shape = shape.on_grid(cl.levelset_resolution_, s.levelset_padding)  # the clone loop's own grid step
            shape.levelset  # noqa: B018
            t6 = time.perf_counter()
            for d in cl.descriptors:
                if not d.vectors:
                    d.compute(shape)
            times["levelset"].append(t6 - t5)
            times["descriptors"].append(time.perf_counter() - t6)
    out = {f"{k}_ms_median": 1e3 * float(np.median(v)) if v else float("nan") for k, v in times.items()}
    return out | {"breakdown_attempts": attempts, "breakdown_accepted": accepted}


def timed_run(cl: Cloner, n: int, seed: int, workers: int) -> dict[str, float]:
    """Whole-run and steady wall ms per clone (as a user sees it: with 2 workers the first includes the cluster's start)."""
    t0 = time.perf_counter()
    arrivals, attempts = [], 0
    for outcome in cl.iter_clones(n, seed=seed, workers=workers):
        arrivals.append(time.perf_counter() - t0)
        attempts += outcome.attempts
    first = int(np.searchsorted(arrivals, arrivals[0], side="right"))
    return {
        "ms_per_clone": 1e3 * arrivals[-1] / n,
        "steady_ms_per_clone": 1e3 * (arrivals[-1] - arrivals[first - 1]) / max(n - first, 1),
        "acceptance_rate": n / attempts,
        "peak_rss_mib": provenance.peak_rss_mib(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clones", type=int, default=40, help="accepted clones per run")
    ap.add_argument("--chains", nargs="+", default=list(CHAINS), choices=list(CHAINS))
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE", help="override every chain's config")
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "clone_throughput.json"))
    args = ap.parse_args()
    runs = {name: config.load(CHAINS[name][0], CHAINS[name][1] + args.sets) for name in args.chains}
    with tempfile.TemporaryDirectory(prefix="clone_throughput-") as tmp:
        ctx = RunContext(Pipeline.from_config(runs[args.chains[0]], progress=False), Path(tmp))
        load_parents(ctx)
        resolve_clone_grid(ctx)
        measure_parents(ctx)
        fit_cloner(ctx)  # the measured parents, with their DNA, for every chain's fit
    parents = ctx.measured_parents
    out: dict = {
        "config_clones": args.clones,
        "config_seed": args.seed,
        "config_parents": f"{runs[args.chains[0]].config.parents['name']} ({len(parents)} shapes)",
        **{f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()},
        **{f"version_{k}": v for k, v in provenance.versions().items()},
    }
    print(
        f"{'chain':16s} {'workers':>7s} {'ms/accepted clone':>18s} {'steady ms/clone':>15s} {'acceptance':>10s} {'peak MiB':>9s}"
    )
    for name, run in runs.items():
        out[f"config_{name}_yaml"] = run.yaml_text
        for w in args.workers:
            s = config.validate(run.raw).stages  # fresh, unfitted stages for each run
            cl = Cloner(s["sampler"], s["embryo"], s["polisher"], s["quality_controls"], s["descriptors"], run.config.clone).fit(
                parents
            )
            r = timed_run(cl, args.clones, args.seed, w)
            out.update({f"{name}_w{w}_{k}": v for k, v in r.items()})
            print(
                f"{name:16s} {w:7d} {r['ms_per_clone']:18.0f} {r['steady_ms_per_clone']:15.0f} {r['acceptance_rate']:10.1%} {r['peak_rss_mib']:9.0f}"
            )
        br = stage_breakdown(cl, max(5, args.clones // 4), args.seed)
        out.update({f"{name}_{k}": v for k, v in br.items()})
        print(
            "   stages (median ms): "
            + ", ".join(f"{k.replace('_ms_median', '')} {v:.1f}" for k, v in br.items() if k.endswith("median"))
        )
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1, sort_keys=True))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
