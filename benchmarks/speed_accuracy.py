"""Speed against accuracy of clone chains: ms per accepted clone (one and two workers) against the worst band ratio.

Each chain is a patch of a population's base config (shapeclone.calibrate.patch_config): the embryo family
(spherical_mesh, sdf_modes), the surface (embryo mesh) and level-set resolution, the polish tolerance and
sharper siblings, the QC tolerance and the sampler (gaussian_copula, gsc_histogram). Populations: the
bundled scan (snow, the default run) and the 2000 synthetic parents (benchmarks/configs/synthetic-default.yaml).
Per point: wall ms per accepted clone with one worker (this process) and two (one Dask local cluster started
once for the whole sweep, so its start is not in the figure), the acceptance, and the clones' accuracy
against the parents (shapeclone.report.compare, the verdict's two-sample 95 % bands; shapeclone.calibrate.accuracy):
worst_band_ratio = the largest |error| / band half-width over every descriptor's mean and std (<= 1: inside),
the lowest KS p, the largest change of a Pearson correlation. The noise limit is the worst_band_ratio of
draws of as many rows from the parents' own DNA (median of --noise-draws). The thesis's point: 300 s per clone,
its published errors divided by the bands two samples of its sizes (2400 / 2400) drawn from each population have.
Slow chains make --slow-clones clones instead of --clones (stated per point, key clones).
Run: nice .venv/bin/python benchmarks/speed_accuracy.py [--quick] [--write-front grains/runs/calibration.yaml]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np
import yaml

from shapeclone import config, provenance
from shapeclone.calibrate import accuracy, measured_parents, patch_config
from shapeclone.cloning import CLONE_BATCH, Cloner, local_cluster
from shapeclone.errors import ShapeCloneError
from shapeclone.report import compare
from shapeclone.report.stats import noise_band, noise_errors

HERE = Path(__file__).parent
OUT = HERE / "results" / "speed_accuracy.json"
COMPARED = [
    "a", "b", "c", "aspect_ratio", "elongation", "flatness", "roundness", "volume_surface_ratio",
    "equivalent_diameter", "sphericity", "convexity", "star_shapedness",
]  # fmt: skip
THESIS_MS = 300_000.0  # GSC 2.0 section 4.2: "the average time taken to generate each cloned grain was 5 minutes"
THESIS_SIZES = (2400, 2400)  # its Tables 4-5: 2400 clones against 2400 sampled parents
WARM_CLONES_2W = 2 * CLONE_BATCH * 2  # the two-worker warm-up: two batches for each of the 2 workers


def mesh(az: int, pol: int) -> dict:
    """The embryo's mesh and the parents' node radii on it."""
    zones = {"azimuthal_zones": az, "polar_zones": pol}
    return {"embryo": dict(zones), "descriptors": {"node_radii": dict(zones)}}


ACCURATE = {  # benchmarks/configs/synthetic-accurate.yaml's chain
    **mesh(40, 26),
    "sampler": {"bandwidth": 0.3, "columns": ["c", "elongation", "flatness", "roundness", "volume_surface_ratio", "equivalent_diameter", "convexity"]},
    "polisher": {"tolerance": 0.005, "max_evaluations": 10, "sharper_siblings": 32, "sharpen_above": 0},
    "quality_control": [{"name": "volume_surface", "tolerance": 0.01}, {"name": "descriptor", "descriptor": "convexity", "tolerance": 0.001}],
    "clone": {"attempts_per_target": 200, "max_attempts_per_clone": 2000, "require_polish_target": True, "unreached_patience": 60, "exhausted_targets": "keep_nearest", "levelset_resolution": 45},
}  # fmt: skip
SNOW_ACCURATE = {  # examples/snow-accurate.yaml's chain
    **ACCURATE,
    "sampler": {**ACCURATE["sampler"], "bandwidth": 0.5},
    "polisher": {**ACCURATE["polisher"], "sharper_siblings": 8},
    "quality_control": [{"name": "volume_surface", "tolerance": 0.01}, {"name": "descriptor", "descriptor": "convexity", "tolerance": 0.01}],
    "clone": {**ACCURATE["clone"], "unreached_patience": 20},
}  # fmt: skip
THESIS_CHAIN = {  # benchmarks/configs/snow-thesis.yaml's chain
    "sampler": {"name": "gsc_histogram", "columns": ["aspect_ratio", "c", "roundness", "volume_surface_ratio"]},
    "embryo": {"radii_mode": "thesis", "candidates": 1, "radius_frame": "radial"},
    "polisher": {"match_volume_surface": False, "tolerance": 0.02},
    "quality_control": [{"name": "volume_surface", "tolerance": 0.01, "mode": "conditional"}],
    "clone": {"levelset_resolution": 45},
}
SDF_MODES_CHAIN = {  # examples/snow-any-shape.yaml's chain
    "embryo": {"name": "sdf_modes"},
    "polisher": {"name": "levelset_smoothing"},
    "clone": {"attempts_per_target": 8, "exhausted_targets": "keep_nearest", "levelset_resolution": 45},
}
SNOW = ("snow",)  # re-measuring the 2000 synthetic parents on another grid costs minutes of this machine per grid
BOTH = ("snow", "synthetic")
#: name -> (embryo family, patch or {population: patch}, slow (or the populations where it is), populations)
CHAINS: dict[str, tuple[str, dict, bool | tuple[str, ...], tuple[str, ...]]] = {
    "default": ("spherical_mesh", {}, False, BOTH),
    "mesh_20x12": ("spherical_mesh", mesh(20, 12), False, BOTH),
    "mesh_40x26": ("spherical_mesh", mesh(40, 26), False, BOTH),
    "levelset_45": ("spherical_mesh", {"clone": {"levelset_resolution": 45}}, False, SNOW),
    "levelset_64": ("spherical_mesh", {"clone": {"levelset_resolution": 64}}, False, SNOW),
    "polish_tol_0.02": ("spherical_mesh", {"polisher": {"tolerance": 0.02}}, False, BOTH),
    "polish_tol_0.005": ("spherical_mesh", {"polisher": {"tolerance": 0.005, "max_evaluations": 10}}, False, BOTH),
    "siblings_16": ("spherical_mesh", {"polisher": {"sharper_siblings": 16, "sharpen_above": 0}}, False, BOTH),
    "qc_0.03": ("spherical_mesh", {"quality_control": [{"name": "volume_surface", "tolerance": 0.03}]}, False, BOTH),
    "qc_0.003": ("spherical_mesh", {"quality_control": [{"name": "volume_surface", "tolerance": 0.003}]}, False, BOTH),
    "histogram": ("spherical_mesh", {"sampler": {"name": "gsc_histogram", "columns": ["aspect_ratio", "c", "roundness", "volume_surface_ratio", "convexity"]}}, False, BOTH),
    "thesis": ("spherical_mesh", THESIS_CHAIN, True, BOTH),
    "sdf_modes": ("sdf_modes", SDF_MODES_CHAIN, ("synthetic",), BOTH),  # ~6 s per clone on the synthetic parents
    "accurate": ("spherical_mesh", {"snow": SNOW_ACCURATE, "synthetic": ACCURATE}, True, BOTH),
}  # fmt: skip
QUICK = ["default", "polish_tol_0.02"]


def base_configs() -> dict[str, dict]:
    """Each population's base run config (raw), set to extract and clone."""
    bases = {"snow": config.default_config_path(), "synthetic": HERE / "configs" / "synthetic-default.yaml"}
    return {p: config.apply_overrides(config.read_yaml(path), ["steps=[extract, clone]"]) for p, path in bases.items()}


def chain_run(base: dict, chain: str, population: str) -> config.ValidatedRun:
    patch = CHAINS[chain][1]
    if set(patch) <= {"snow", "synthetic"} and patch:
        patch = patch[population]
    return config.validate(patch_config(base, patch))


def load_parents(run: config.ValidatedRun):
    from shapeclone.pipeline import Pipeline, RunContext
    from shapeclone.pipeline import load_parents as load

    with tempfile.TemporaryDirectory(prefix="speed_accuracy-") as tmp:
        ctx = RunContext(Pipeline.from_config(run, progress=False), Path(tmp), log=lambda _: None)
        load(ctx)
    return ctx.parents


def cloner(run: config.ValidatedRun, parents) -> Cloner:
    s = run.stages
    return Cloner(s["sampler"], s["embryo"], s["polisher"], s["quality_controls"], s["descriptors"], run.config.clone).fit(
        parents
    )


def figures(parents_dna, clones_dna, resamples: int, rng: np.random.Generator) -> dict:
    cols = [c for c in COMPARED if c in parents_dna.columns and c in clones_dna.columns]
    return accuracy(compare(parents_dna, clones_dna, columns=cols, n_boot=resamples, rng=rng))


def measure_point(run, parents, n: int, seed: int, scheduler: str | None, resamples: int, rng) -> dict:
    """One chain on one population: both worker counts' ms per accepted clone, the acceptance, the accuracy."""
    one = cloner(run, parents).clone(n, seed=seed, workers=1, progress=False, keep_shapes=0)
    out = {"ms_per_clone_1w": 1e3 * one.seconds / n, "acceptance": one.acceptance_rate, "clones": n, "attempts": one.attempts}
    if scheduler:
        two = cloner(run, parents).clone(n, seed=seed, scheduler=scheduler, progress=False, keep_shapes=0)
        out["ms_per_clone_2w"] = 1e3 * two.seconds / n
        out["dna_identical_1w_2w"] = bool(
            np.array_equal(one.population.dna.matrix(), two.population.dna.matrix(), equal_nan=True)
        )
    else:
        out["ms_per_clone_2w"] = None
    out |= figures(parents.dna, one.population.dna, resamples, rng)
    out["polish_target_unreached"] = one.polish_unreached
    out["clones_sha256"] = hashlib.sha256(np.ascontiguousarray(one.population.dna.matrix()).tobytes()).hexdigest()[:16]
    return out


def noise_limit(parents_dna, n: int, draws: int, resamples: int, rng) -> dict:
    """worst_band_ratio of ``draws`` samples of ``n`` rows drawn from the parents' own DNA (a perfect chain)."""
    w = [
        figures(parents_dna, parents_dna.subset(rng.integers(0, len(parents_dna), n)), resamples, rng)["worst_band_ratio"]
        for _ in range(draws)
    ]
    return {
        "clones": n,
        "draws": draws,
        "worst_band_ratio_median": float(np.median(w)),
        "worst_band_ratio_p95": float(np.percentile(w, 95)),
    }


def thesis_point(parents_dna, resamples: int, rng) -> dict:
    """The thesis's published |errors| over the bands of two samples of its sizes drawn from these parents."""
    from grains.report.thesis import THESIS_ERRORS

    ratios = {}
    for column, (_, mean_err, std_err) in THESIS_ERRORS.items():
        noise = noise_errors(np.asarray(parents_dna[column], float), *THESIS_SIZES, resamples, rng)
        ratios[f"{column} mean"] = mean_err / noise_band(noise["mean"])[2]
        ratios[f"{column} std"] = std_err / noise_band(noise["std"])[2]
    worst = max(ratios, key=ratios.get)
    return {"ms_per_clone": THESIS_MS, "worst_band_ratio": ratios[worst], "worst_figure": worst, "ratios": ratios}


def pareto(points: list[dict], key: str, noise: dict | None = None) -> set[str]:
    """Chains no other point beats: q beats p when it is at least as fast and as accurate and, with
    ``noise`` (seed_noise), faster by more than ``ms_resolution_rel`` of p's ms or more accurate by more
    than ``worst_band_ratio_resolution`` (differences below what another clone seed moves are ties).
    Chains that made the same clones (``clones_sha256``: a setting that changed nothing on this
    population) are one point, at their median ms."""
    ok = [p for p in points if p.get(key) is not None and math.isfinite(p["worst_band_ratio"])]
    groups: dict[str, list[dict]] = {}
    for p in ok:
        groups.setdefault(p.get("clones_sha256") or p["chain"], []).append(p)
    merged = [
        {"chains": [p["chain"] for p in g], key: float(np.median([p[key] for p in g])), "worst_band_ratio": max(p["worst_band_ratio"] for p in g)}
        for g in groups.values()
    ]  # fmt: skip
    rel = noise["ms_resolution_rel"] if noise else 0.0
    dw = noise["worst_band_ratio_resolution"] if noise else 0.0
    front = set()
    for p in merged:
        beaten = any(
            q[key] <= p[key]
            and q["worst_band_ratio"] <= p["worst_band_ratio"]
            and (p[key] - q[key] > rel * p[key] or p["worst_band_ratio"] - q["worst_band_ratio"] > dw)
            and (q[key] < p[key] or q["worst_band_ratio"] < p["worst_band_ratio"])
            for q in merged
        )
        if not beaten:
            front.update(p["chains"])
    return front


def seed_noise(run, parents, args, pop: str) -> dict:
    """The default chain again from ``--seed-repeats`` other clone seeds (one worker): how far ms per
    clone and the worst band ratio move with the seed alone. A difference between two chains is
    resolved when it exceeds twice the standard deviation of such a difference (2·sqrt(2)·sd)."""
    bands = np.random.default_rng([args.seed, zlib.crc32(pop.encode()), 1])
    rows = [
        measure_point(run, parents, args.clones, args.seed + k, None, args.resamples, bands)
        for k in range(1, args.seed_repeats + 1)
    ]
    ms = np.array([r["ms_per_clone_1w"] for r in rows])
    w = np.array([r["worst_band_ratio"] for r in rows])
    return {
        "seeds": [args.seed + k for k in range(1, args.seed_repeats + 1)],
        "clones": args.clones,
        "ms_per_clone_1w": ms.tolist(),
        "worst_band_ratio": w.tolist(),
        "worst_figure": [r["worst_figure"] for r in rows],
        "ms_rel_sd": float(np.std(ms, ddof=1) / np.mean(ms)),
        "worst_band_ratio_sd": float(np.std(w, ddof=1)),
        "ms_resolution_rel": float(2 * math.sqrt(2) * np.std(ms, ddof=1) / np.mean(ms)),
        "worst_band_ratio_resolution": float(2 * math.sqrt(2) * np.std(w, ddof=1)),
    }  # fmt: skip


def same_clones(points: list[dict]) -> None:
    """Each point's ``same_clones_as``: the other chains of its population that made identical clones."""
    for p in points:
        p["same_clones_as"] = [
            q["chain"]
            for q in points
            if q is not p and q["population"] == p["population"] and q.get("clones_sha256") and q.get("clones_sha256") == p.get("clones_sha256")
        ]  # fmt: skip


# -- output -------------------------------------------------------------------------------------
def print_table(points: list[dict]) -> None:
    print(
        f"\n{'population':10s} {'chain':18s} {'embryo':15s} {'clones':>6s} {'ms 1w':>8s} {'ms 2w':>8s} {'worst/band':>10s} {'figure':>24s} {'KS min p':>9s} {'max dcorr':>9s} {'accept':>7s} front"
    )
    for p in points:
        ms2 = "-" if p["ms_per_clone_2w"] is None else f"{p['ms_per_clone_2w']:.0f}"
        front = "/".join(w for w in ("1w", "2w") if p.get(f"on_front_{w}"))
        print(
            f"{p['population']:10s} {p['chain']:18s} {p['embryo']:15s} {p['clones']:6d} {p['ms_per_clone_1w']:8.0f} {ms2:>8s} {p['worst_band_ratio']:10.2f} "
            f"{str(p['worst_figure']):>24s} {p['ks_min_p']:9.2g} {p['max_corr_change']:9.3f} {p['acceptance']:7.1%} {front}"
        )  # fmt: skip


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pops = list(result["noise_limit"])
    fig, axes = plt.subplots(1, len(pops), figsize=(6.5 * len(pops), 6.6), squeeze=False)
    colours = {"spherical_mesh": "tab:blue", "sdf_modes": "tab:orange"}
    for ax, pop in zip(axes[0], pops):
        pts = [p for p in result["points"] if p["population"] == pop]
        for w, marker, style in (("1w", "o", "-"), ("2w", "^", "--")):
            key = f"ms_per_clone_{w}"
            have = [p for p in pts if p[key] is not None]
            for p in have:
                ax.scatter(p[key], p["worst_band_ratio"], marker=marker, color=colours.get(p["embryo"], "grey"), s=36, zorder=3)
            front = sorted((p for p in have if p.get(f"on_front_{w}")), key=lambda p: p[key])
            if front:
                xs = [p[key] for p in front]
                ys = [p["worst_band_ratio"] for p in front]
                ax.step(
                    xs,
                    ys,
                    where="post",
                    color="k",
                    ls=style,
                    lw=1,
                    label=f"Pareto front, {w[0]} worker{'s' if w == '2w' else ''}",
                )
        for p in pts:
            ax.annotate(
                p["chain"], (p["ms_per_clone_1w"], p["worst_band_ratio"]), fontsize=7, xytext=(4, 3), textcoords="offset points"
            )
            if p["chain"] == result["default"]:  # where the default stands, ringed at both worker counts
                for w in ("1w", "2w"):
                    if p[f"ms_per_clone_{w}"] is not None:
                        ax.scatter(
                            p[f"ms_per_clone_{w}"], p["worst_band_ratio"], s=150, facecolors="none", edgecolors="k", zorder=4
                        )
        nl = result["noise_limit"][pop]
        ax.axhline(
            nl["worst_band_ratio_median"],
            color="tab:green",
            ls=":",
            label=f"noise limit (fresh draws of {nl['clones']} parents' rows, median)",
        )
        ax.axhline(1.0, color="grey", ls="-.", lw=0.8, label="1 = the noise band")
        th = result["thesis"][pop]
        ax.scatter(
            th["ms_per_clone"],
            th["worst_band_ratio"],
            marker="*",
            s=160,
            color="tab:red",
            label="thesis (300 s, its published errors)",
            zorder=4,
        )
        ax.scatter([], [], s=150, facecolors="none", edgecolors="k", label=f"the default ({result['default']})")
        ax.scatter([], [], marker="o", color="grey", label="1 worker")
        ax.scatter([], [], marker="^", color="grey", label="2 workers")
        for fam, c in colours.items():
            ax.scatter([], [], marker="s", color=c, label=f"embryo {fam}")
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="ms per accepted clone",
            ylabel="worst |error| / noise band (mean and std)",
            title=pop,
        )
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_front(result: dict, path: Path) -> None:
    """The chains on the bundled scan's strict one-worker front, cheapest first, as calibrate candidates
    (NamedRun.calibration): the cheapest chain at each accuracy, so a pilot is not spent on a tie."""
    pts = sorted(
        (p for p in result["points"] if p["population"] == "snow" and p.get("on_strict_front_1w")),
        key=lambda p: p["ms_per_clone_1w"],
    )
    cands = [
        {"name": p["chain"], "ms_per_clone": round(p["ms_per_clone_1w"], 1), "worst_band_ratio": round(p["worst_band_ratio"], 3), "patch": result["chains"][p["chain"]]["snow"]}
        for p in pts
    ]  # fmt: skip
    head = "# The bundled scan's strict speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.\n# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml\n"
    path.write_text(head + yaml.safe_dump({"candidates": cands}, sort_keys=False))


def merged(parts: list[dict]) -> dict:
    """Sweeps of other populations (e.g. run side by side) as one result: points, chains and per-population keys joined."""
    out = dict(parts[0])
    for part in parts[1:]:
        out["points"] = out["points"] + part["points"]
        for key in ("noise_limit", "thesis", "parents", "failed"):
            out[key] = {**out[key], **part[key]}
        for chain, pops in part["chains"].items():
            out["chains"][chain] = {**out["chains"].get(chain, {}), **pops}
    return out


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"smoke test: chains {', '.join(QUICK)}, 8 clones, 40 synthetic parents")
    ap.add_argument("--chains", nargs="+", choices=list(CHAINS), default=None)
    ap.add_argument("--populations", nargs="+", choices=["snow", "synthetic"], default=["snow", "synthetic"])
    ap.add_argument("--clones", type=int, default=80, help="accepted clones per point")
    ap.add_argument("--slow-clones", type=int, default=12, help="accepted clones per point of a slow chain")
    ap.add_argument("--synthetic-parents", type=int, default=2000)
    ap.add_argument("--resamples", type=int, default=300, help="resamples of the noise bands")
    ap.add_argument("--noise-draws", type=int, default=10)
    ap.add_argument("--no-two-workers", action="store_true")
    ap.add_argument(
        "--slow-two-workers",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="time the slow chains with two workers too",
    )
    ap.add_argument("--seed", type=int, default=2018)
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument(
        "--merge", nargs="+", type=Path, default=None, help="join these sweeps' JSON files (other populations) into --output"
    )
    ap.add_argument("--limits-only", action="store_true", help="only the noise limit and the thesis's point (no chain)")
    ap.add_argument(
        "--seed-repeats", type=int, default=3, help="other clone seeds of the default chain, for the front's resolution"
    )
    ap.add_argument(
        "--seed-noise-only", action="store_true", help="only the default chain's seed repeats, merged into --output's sweep"
    )
    ap.add_argument("--plot-only", action="store_true", help="redraw the PNG (and the front) from --output")
    ap.add_argument("--write-front", type=Path, default=None, help="write the snow front's chains as calibrate candidates here")
    args = ap.parse_args(argv)
    if args.quick:
        args.chains = args.chains or QUICK
        args.clones, args.slow_clones, args.synthetic_parents, args.resamples, args.noise_draws = 8, 4, 40, 100, 3
    args.chains = args.chains or list(CHAINS)
    return args


def sweep_population(pop: str, base: dict, args, scheduler: str | None, result: dict) -> None:
    if pop == "synthetic":
        base = config.apply_overrides(base, [f"parents.count={args.synthetic_parents}"])
    parents = load_parents(config.validate(base))
    cache: dict = {}
    rng = np.random.default_rng([args.seed, zlib.crc32(pop.encode())])
    warm = chain_run(base, "default", pop)  # this process (and the workers) import and compile once, before any timed run
    cloner(warm, measured_parents(parents, warm, cache)).clone(2, seed=0, progress=False)
    if scheduler and not result["points"]:
        # two batches for each worker, so that no worker is cold for the first timed chain
        cloner(warm, measured_parents(parents, warm, cache)).clone(WARM_CLONES_2W, seed=0, scheduler=scheduler, progress=False)
    dna = measured_parents(parents, warm, cache).dna
    result["noise_limit"][pop] = noise_limit(dna, args.clones, args.noise_draws, args.resamples, rng.spawn(1)[0])
    result["thesis"][pop] = thesis_point(dna, args.resamples, rng.spawn(1)[0])
    result["parents"][pop] = len(parents)
    for chain in [] if args.limits_only else args.chains:
        if pop not in CHAINS[chain][3]:
            continue
        run = chain_run(base, chain, pop)
        t0 = time.perf_counter()
        measured = measured_parents(parents, run, cache)
        slow = CHAINS[chain][2]
        slow = pop in slow if isinstance(slow, tuple) else slow
        n = args.slow_clones if slow else args.clones
        two = scheduler if (args.slow_two_workers or not slow) else None
        try:
            # one band seed per population: the same clones get the same bands, and chains are compared on the same resamples
            bands = np.random.default_rng([args.seed, zlib.crc32(pop.encode()), 1])
            point = measure_point(run, measured, n, args.seed, two, args.resamples, bands)
        except Exception as exc:  # e.g. a chain whose clones hit the attempt bound: the sweep goes on, and says so
            print(f"{pop} {chain}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            result["failed"][f"{pop}/{chain}"] = f"{type(exc).__name__}: {exc}"
            continue
        result["points"].append({"chain": chain, "population": pop, "embryo": CHAINS[chain][0], **point})
        result["chains"].setdefault(chain, {})[pop] = patch_of(chain, pop)
        print(
            f"{pop} {chain}: {n} clones, {point['ms_per_clone_1w']:.0f} ms/clone, worst/band {point['worst_band_ratio']:.2f} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        args.output.write_text(json.dumps(result, indent=1, default=float))  # what is done survives a stop
    if args.seed_repeats > 1 and not args.limits_only:
        run = chain_run(base, "default", pop)
        t0 = time.perf_counter()
        result.setdefault("seed_noise", {})[pop] = noise = seed_noise(run, measured_parents(parents, run, cache), args, pop)
        print(
            f"{pop} default, seeds {noise['seeds']}: ms/clone {', '.join(f'{v:.1f}' for v in noise['ms_per_clone_1w'])}, worst/band "
            f"{', '.join(f'{v:.2f}' for v in noise['worst_band_ratio'])} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        args.output.write_text(json.dumps(result, indent=1, default=float))


def patch_of(chain: str, pop: str) -> dict:
    patch = CHAINS[chain][1]
    return patch[pop] if patch and set(patch) <= {"snow", "synthetic"} else patch


def finish(result: dict, args) -> None:
    same_clones(result["points"])
    for pop in {p["population"] for p in result["points"]}:
        pts = [p for p in result["points"] if p["population"] == pop]
        for w in ("1w", "2w"):
            strict = pareto(pts, f"ms_per_clone_{w}")
            front = pareto(pts, f"ms_per_clone_{w}", result.get("seed_noise", {}).get(pop))
            for p in pts:
                p[f"on_front_{w}"] = p["chain"] in front
                p[f"on_strict_front_{w}"] = p["chain"] in strict
    result["default_on_front"] = {
        p["population"]: {w: p[f"on_front_{w}"] for w in ("1w", "2w")}
        for p in result["points"]
        if p["chain"] == result["default"]
    }
    args.output.write_text(json.dumps(result, indent=1, default=float))
    print_table(result["points"])
    for pop, nl in result["noise_limit"].items():
        th = result["thesis"][pop]
        print(
            f"{pop}: noise limit {nl['worst_band_ratio_median']:.2f} (median of {nl['draws']} draws of {nl['clones']} rows; p95 {nl['worst_band_ratio_p95']:.2f}); thesis {th['worst_band_ratio']:.1f} ({th['worst_figure']}) at 300 s"
        )
    plot(result, args.output.with_suffix(".png"))
    if args.write_front:
        write_front(result, args.write_front)
    print(f"wrote {args.output} and {args.output.with_suffix('.png')}")


def main(argv=None) -> None:
    args = parse_args(argv)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        finish(json.loads(args.output.read_text()), args)
        return
    if args.merge:
        finish(merged([json.loads(p.read_text()) for p in args.merge]), args)
        return
    if args.seed_noise_only:  # the sweep's own points stay; its noise limits are recomputed from the same seeds
        result = json.loads(args.output.read_text())
        result["config_seed_noise"] = f"measured by --seed-noise-only after the sweep (load {os.getloadavg()[0]:.2f})"
        args.chains = []
        bases = base_configs()
        for pop in args.populations:
            sweep_population(pop, bases[pop], args, None, result)
        finish(result, args)
        return
    result: dict = {
        "default": "default",
        "points": [],
        "chains": {},
        "noise_limit": {},
        "thesis": {},
        "parents": {},
        "failed": {},
        "config_clones": args.clones,
        "config_slow_clones": args.slow_clones,
        "config_slow_two_workers": args.slow_two_workers,
        "config_synthetic_parents": args.synthetic_parents,
        "config_slow_chains": [
            c if CHAINS[c][2] is True else f"{c} ({', '.join(CHAINS[c][2])} only)" for c in args.chains if CHAINS[c][2]
        ],
        "config_snow_only_chains": [c for c in args.chains if CHAINS[c][3] == SNOW],
        "config_resamples": args.resamples,
        "config_seed": args.seed,
        "config_two_workers": f"a Dask local cluster of 2 single-threaded processes started once for the sweep (its start and a warm-up of {WARM_CLONES_2W} clones, two batches per worker, not counted)",
        "config_bands": "two-sample 95 % bands of shapeclone.report.compare (the verdict's), parents against this many clones; one resampling seed per population for every chain",
        "config_front": "Pareto front per worker count (on_front_*): q beats p when at least as fast and accurate and faster or more accurate by more than seed_noise's resolution; on_strict_front_*: by any amount. Chains with identical clones (clones_sha256) count as one point at their median ms",
        "config_seed_repeats": args.seed_repeats,
        "config_thesis": "300 s per clone (GSC 2.0 4.2); its |errors| (Tables 4-5) over the 95 % bands of two samples of 2400 from these parents",
        **{f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()},
        **{f"version_{k}": v for k, v in provenance.versions().items()},
    }
    bases = base_configs()
    cluster = None if args.no_two_workers else local_cluster(2)
    try:
        for pop in args.populations:
            sweep_population(pop, bases[pop], args, cluster.scheduler_address if cluster else None, result)
    finally:
        if cluster is not None:
            cluster.close()
    finish(result, args)


if __name__ == "__main__":
    try:
        main()
    except ShapeCloneError as exc:
        sys.exit(f"speed_accuracy.py: {exc}")
