"""The clone grid against accuracy: the default chain at fixed level-set resolutions and at ``parents``.

For each population (the bundled scan, the synthetic parents of benchmarks/configs/synthetic-default.yaml)
and each grid, the parents are re-measured on that grid and the default chain makes --clones clones on one
worker; printed and written: ms per accepted clone, worst band ratio and its figure, roundness's and
star-shapedness's mean ratio, the lowest KS p (speed_accuracy's accuracy figures, the same bands).
Run: nice .venv/bin/python benchmarks/clone_grid.py [--clones 200] [--grids 28 32 36 40 45]
"""

from __future__ import annotations

import argparse
import json
import time
import zlib
from pathlib import Path

import numpy as np
import speed_accuracy as sa

from shapeclone import config, provenance
from shapeclone.calibrate import band_ratios, measured_parents
from shapeclone.cloning import parents_resolution
from shapeclone.report import compare

OUT = Path(__file__).resolve().parent / "results" / "clone_grid.json"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clones", type=int, default=200)
    ap.add_argument("--grids", type=int, nargs="+", default=[28, 32, 36, 40, 45])
    ap.add_argument("--populations", nargs="+", default=["snow", "synthetic"], choices=["snow", "synthetic"])
    ap.add_argument("--synthetic-grids", type=int, nargs="+", default=[32, 45])
    ap.add_argument("--synthetic-parents", type=int, default=2000)
    ap.add_argument("--resamples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=2018)
    ap.add_argument("--output", type=Path, default=OUT)
    args = ap.parse_args(argv)
    out: dict = {"config_clones": args.clones, "config_resamples": args.resamples, "config_seed": args.seed, "config_workers": 1}
    out |= {f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()}
    print(
        f"{'population':10s} {'grid':>8s} {'ms/clone':>9s} {'worst/band':>10s} {'figure':>24s} {'roundness':>9s} {'star':>6s} {'KS min p':>9s}"
    )
    for pop in args.populations:
        base = sa.base_configs()[pop]
        if pop == "synthetic":
            base = config.apply_overrides(base, [f"parents.count={args.synthetic_parents}"])
        parents = sa.load_parents(config.validate(base))
        auto = parents_resolution(parents, config.validate(base).config.clone.levelset_padding)
        out[f"{pop}_parents_resolution"] = auto
        cache: dict = {}
        rng = np.random.default_rng([args.seed, zlib.crc32(pop.encode())])
        grids = args.grids if pop == "snow" else args.synthetic_grids
        warm = config.validate(sa.patch_config(base, {"clone": {"levelset_resolution": auto}}))
        sa.cloner(warm, measured_parents(parents, warm, cache)).clone(2, seed=0, progress=False)  # compile before timing
        for grid in sorted({*grids, auto}):
            run = config.validate(sa.patch_config(base, {"clone": {"levelset_resolution": grid}}))
            measured = measured_parents(parents, run, cache)
            t0 = time.perf_counter()
            made = sa.cloner(run, measured).clone(args.clones, seed=args.seed, workers=1, progress=False, keep_shapes=0)
            ms = 1e3 * (time.perf_counter() - t0) / args.clones
            cols = [c for c in sa.COMPARED if c in measured.dna.columns and c in made.population.dna.columns]
            comp = compare(measured.dna, made.population.dna, columns=cols, n_boot=args.resamples, rng=rng.spawn(1)[0])
            acc, ratios = sa.accuracy(comp), band_ratios(comp)
            key = f"{pop}_grid{grid}"
            row = {
                "ms_per_clone": ms,
                "worst_band_ratio": acc["worst_band_ratio"],
                "worst_figure": acc["worst_figure"],
                "roundness_mean_band_ratio": ratios.get("roundness mean", float("nan")),
                "star_shapedness_mean_band_ratio": ratios.get("star_shapedness mean", float("nan")),
                "ks_min_p": acc["ks_min_p"],
                "acceptance": made.acceptance_rate,
            }
            out |= {f"{key}_{k}": (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in row.items()}
            tag = f"{grid}{' (parents)' if grid == auto else ''}"
            print(
                f"{pop:10s} {tag:>8s} {ms:9.1f} {row['worst_band_ratio']:10.2f} {row['worst_figure']:>24s} "
                f"{row['roundness_mean_band_ratio']:9.2f} {row['star_shapedness_mean_band_ratio']:6.2f} {row['ks_min_p']:9.2g}",
                flush=True,
            )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
