"""Clone throughput at the thesis settings: 28 x (18 + 2) embryo, 45³ level sets, 1 % V/A QC.

Per chain: wall ms per accepted clone (whole run, and steady: after the first batch of outcomes
arrived, so without the cluster's start) and acceptance rate with 1 and 2 workers
(shapeclone.cloning.Cloner, Dask local processes for 2), peak resident memory, and a per-stage
breakdown (median ms per attempt of sample / grow / polish / QC, and per accepted clone of the
level set and descriptors) from the same steps driven in this process.
Targets (docs/cloning.md): <= 50 ms per accepted clone on one core, <= 25 ms with two workers.
Run: nice .venv/bin/python benchmarks/clone_throughput.py [--clones 40]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import clone_accuracy as cb

CHAINS = {
    # the default chain (64 candidates, polisher matching V/A by its detail gain, no V/A pruning)
    "copula": dict(sampler="gaussian_copula", qc_mode="target", radii_mode="gaussian", candidates=64),
    # the default chain before the detail gain (2026-12-14): V/A left to the check alone
    "copula_unmatched": dict(sampler="gaussian_copula", qc_mode="target", radii_mode="gaussian", candidates=64,
                             match_volume_surface=False),
    "copula_pruned": dict(sampler="gaussian_copula", qc_mode="target", radii_mode="gaussian", candidates=64, prune=True,
                          match_volume_surface=False),
    # the chain this benchmark ran before 2026-12-14 (32 candidates, pruned), for the figures in docs/cloning.md
    "copula32": dict(sampler="gaussian_copula", qc_mode="target", radii_mode="gaussian", candidates=32, prune=True,
                     match_volume_surface=False),
    "copula32_unpruned": dict(sampler="gaussian_copula", qc_mode="target", radii_mode="gaussian", candidates=32,
                              match_volume_surface=False),
    "thesis": dict(sampler="gsc_histogram", qc_mode="conditional", radii_mode="thesis", candidates=1, radius_frame="radial",
                   match_volume_surface=False),
}


def stage_breakdown(cl, n_accept: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {k: [] for k in ("sample", "grow", "polish", "qc", "levelset", "descriptors")}
    accepted = attempts = 0
    while accepted < n_accept and attempts < 50 * n_accept:
        attempts += 1
        t0 = time.perf_counter()
        t = {k: float(v[0]) for k, v in cl.sampler.sample(1, rng).items()}
        t1 = time.perf_counter()
        try:
            shape = cl.embryo.grow(t, rng)
        except Exception:
            continue
        t2 = time.perf_counter()
        shape = cl.polisher.polish(shape, t, rng).shape
        t3 = time.perf_counter()
        ok = all(q.check(shape, t, rng).accepted for q in cl.quality_controls)
        t4 = time.perf_counter()
        times["sample"].append(t1 - t0)
        times["grow"].append(t2 - t1)
        times["polish"].append(t3 - t2)
        times["qc"].append(t4 - t3)
        if ok:
            accepted += 1
            shape = shape.on_grid(45, 2)
            t5 = time.perf_counter()
            shape.levelset  # noqa: B018
            t6 = time.perf_counter()
            for d in cl.descriptors:
                if not d.vectors:
                    d.compute(shape)
            t7 = time.perf_counter()
            times["levelset"].append(t6 - t5)
            times["descriptors"].append(t7 - t6)
    out = {f"{k}_ms_median": 1e3 * float(np.median(v)) if v else float("nan") for k, v in times.items()}
    out["breakdown_attempts"] = attempts
    out["breakdown_accepted"] = accepted
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clones", type=int, default=40, help="accepted clones per run")
    ap.add_argument("--chains", nargs="+", default=["copula", "copula_unmatched", "thesis"], choices=list(CHAINS))
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "clone_throughput.json"))
    args = ap.parse_args()
    parents = cb.at_clone_resolution(cb.snow_parents())
    cb.measure(parents)
    out: dict = {"config_mesh": "28x(18+2)", "config_levelset_resolution": 45, "config_qc_tolerance": 0.01,
                 "config_clones": args.clones, "config_parents": "snow.tif (%d grains)" % len(parents), **cb.machine()}
    print(f"{'chain':8s} {'workers':>7s} {'ms/accepted clone':>18s} {'steady ms/clone':>15s} {'acceptance':>10s} {'peak MiB':>9s}")
    for name in args.chains:
        for w in args.workers:
            cl = cb.chain(count=args.clones, **CHAINS[name]).fit(parents)
            # the whole run's wall time (as a user sees it: with two workers it includes starting
            # the Dask cluster, shipping the fitted chain and loading numba's cache in each
            # worker, ~2-3 s), and the steady rate after the first batch of outcomes arrived
            t0 = time.perf_counter()
            arrivals, attempts = [], 0
            for outcome in cl.iter_clones(args.clones, seed=args.seed, workers=w):
                arrivals.append(time.perf_counter() - t0)
                attempts += outcome.attempts
            wall_ms = 1e3 * arrivals[-1] / args.clones
            first = int(np.searchsorted(arrivals, arrivals[0], side="right"))
            steady_ms = 1e3 * (arrivals[-1] - arrivals[first - 1]) / max(args.clones - first, 1)
            rate = args.clones / attempts
            out[f"{name}_w{w}_ms_per_clone"] = wall_ms
            out[f"{name}_w{w}_steady_ms_per_clone"] = steady_ms
            out[f"{name}_w{w}_acceptance_rate"] = rate
            out[f"{name}_w{w}_peak_rss_mib"] = cb.peak_rss_mib()
            print(f"{name:8s} {w:7d} {wall_ms:18.0f} {steady_ms:15.0f} {rate:10.1%} {cb.peak_rss_mib():9.0f}")
        cl = cb.chain(count=args.clones, **CHAINS[name]).fit(parents)
        br = stage_breakdown(cl, max(5, args.clones // 4), args.seed)
        for k, v in br.items():
            out[f"{name}_{k}"] = v
        print("   stages (median ms): " + ", ".join(f"{k.replace('_ms_median', '')} {v:.1f}" for k, v in br.items() if k.endswith("median")))
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1, sort_keys=True))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
