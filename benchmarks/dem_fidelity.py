"""Speed-accuracy chart of the yade_triaxial fidelity ladder.

For each level (spheres, clumps, level sets) one hydrostatic + triaxial run of the same grains in
the same packing seed: wall time vs the peak-friction-angle difference to the finest level.
Prints a table, writes benchmarks/results/dem_fidelity.json (flat unit-suffixed keys, config,
machine) and benchmarks/results/dem_fidelity.png.

    nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --grains 125
    nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --grains 64 --strain 0.1 --inertial 2.5e-3  # small

    nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --target   # 1000 clumps to 20 %, alone
    nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --levelset-125 --threads 2 --seeds 0 1   # 125 level-set grains, alone

    # parents vs clones (the twin test) from the stores of `shapeclone run examples/snow-triaxial.yaml`
    nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --twin shapeclone-results/snow-triaxial --packings 16

Targets (issue): 1000 grains hydrostatic+triaxial <= 2 min at clump fidelity on 2 cores;
125 level-set grains <= 10 min. ``--target`` times that 1000-grain clump case alone (with the
speed settings below, which it records) and merges its keys into the existing results JSON
instead of replacing the ladder's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from grains.dem.triaxial import FIDELITIES, LADDER, YadeTriaxial
from shapeclone import provenance

RESULTS = Path(__file__).resolve().parent / "results"


def load_population(kind: str):
    """The real snow grains (bundled micro-CT scan, 89 grains), or analytic ellipsoids."""
    if kind == "snow":
        from grains.sources.xrct import XRCTSource

        return XRCTSource().load()
    import trimesh

    from shapeclone.population import Population
    from shapeclone.shape import Shape

    shapes = []
    for axes in [(1.6, 1.0, 0.8), (1.3, 1.0, 0.9), (2.0, 1.0, 1.0), (1.2, 1.1, 0.7)]:
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        m.apply_scale(axes)
        shapes.append(Shape(mesh=m))
    return Population(shapes=shapes, name="ellipsoids")


def machine() -> dict:
    try:
        yade_version = (
            subprocess.run(["yade", "--version"], capture_output=True, text=True, timeout=60).stdout.strip().splitlines()[-1]
        )
    except Exception:  # yade missing: the run below fails with a clear SimulationError anyway
        yade_version = "unknown"
    return provenance.machine() | provenance.load() | provenance.versions() | {"yade": yade_version}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=125, help="grains per scene")
    ap.add_argument("--strain", type=float, default=0.20, help="final axial strain")
    ap.add_argument(
        "--inertial", type=float, default=None, help="inertial number of the triaxial loading (default: the simulator's)"
    )
    ap.add_argument("--clump-spheres", type=int, default=None, help="max spheres per clump (default: the simulator's)")
    ap.add_argument("--surface-nodes", type=int, default=200)
    ap.add_argument("--levels", nargs="+", default=list(LADDER), choices=list(FIDELITIES))
    ap.add_argument("--population", choices=["snow", "ellipsoids"], default="snow")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--target", action="store_true", help="time the 1000-grain clump case alone (20 %% strain); merge into --out")
    ap.add_argument("--threads", type=int, default=1, help="OpenMP threads of each Yade run")
    ap.add_argument(
        "--mass-floor",
        type=float,
        default=None,
        help="selective mass scaling: mass floor as a fraction of the mean grain mass (default: the simulator's)",
    )
    ap.add_argument(
        "--clump-coverage", type=float, default=None, help="stop adding clump spheres at this coverage (default: the simulator's)"
    )
    ap.add_argument(
        "--record-strain",
        type=float,
        default=None,
        help="axial strain between recorded samples (0: every 100 steps; default: the simulator's)",
    )
    ap.add_argument("--pressure-tol", type=float, default=0.02, help="relative tolerance of the hydrostatic pressure")
    ap.add_argument(
        "--compaction-friction", type=float, default=None, help="inter-grain friction during compaction [deg] (None: the default)"
    )
    ap.add_argument("--out", default=str(RESULTS / "dem_fidelity.json"))
    ap.add_argument("--sigma3-tol", type=float, default=None, help="sigma3 guard (default: the simulator's)")
    ap.add_argument(
        "--max-overlap",
        type=float,
        default=None,
        help="blow-up guard: largest overlap / smaller diameter (default: the simulator's)",
    )
    ap.add_argument(
        "--twin",
        default=None,
        help="folder with parents.h5 and clones.h5: run the parents-vs-clones comparison "
        "(--twin-grains at --twin-fidelity and --clump-spheres, --packings per population, --strain) "
        "and write results/{--twin-name}.{json,png}",
    )
    ap.add_argument("--packings", type=int, default=8, help="--twin: packings per population")
    ap.add_argument("--workers", type=int, default=2, help="--twin: Yade runs at a time")
    ap.add_argument("--twin-grains", type=int, default=1000, help="--twin: grains per packing")
    ap.add_argument("--twin-fidelity", default="clumps", choices=list(FIDELITIES), help="--twin: grain model")
    ap.add_argument("--twin-name", default="dem_twin", help="--twin: results/NAME.{json,png}")
    ap.add_argument(
        "--envelope-pressures", type=float, nargs="*", default=[], help="--twin: further confining pressures [Pa] (Mohr-Coulomb)"
    )
    ap.add_argument("--envelope-packings", type=int, default=2, help="--twin: packings per population at each further pressure")
    ap.add_argument(
        "--levelset-125",
        action="store_true",
        help="the level-set target: --grains (125) level-set grains at the "
        "simulator's level-set defaults, hydrostatic + triaxial to --strain, once per --seeds; writes results/dem_levelset_125.json",
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="--levelset-125: packing seeds")
    args = ap.parse_args(argv)
    if args.twin:
        return twin(args)
    if args.levelset_125:
        return levelset_target(args)
    if args.target:
        args.grains, args.levels, args.strain = 1000, ["clumps"], 0.20

    pop = load_population(args.population)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="dem_fidelity_"))
    rows = {}
    for level in args.levels:
        extra = {} if args.compaction_friction is None else {"compaction_friction_deg": args.compaction_friction}
        optional = {
            "inertial_number": args.inertial,
            "clump_spheres": args.clump_spheres,
            "clump_target_coverage": args.clump_coverage,
            "mass_floor_fraction": args.mass_floor,
            "record_every_strain": args.record_strain,
            "sigma3_tolerance": args.sigma3_tol,
            "max_overlap_fraction": args.max_overlap,
        }
        extra.update({k: v for k, v in optional.items() if v is not None})
        sim = YadeTriaxial(
            n_grains=args.grains,
            fidelity=level,
            max_axial_strain=args.strain,
            surface_nodes=args.surface_nodes,
            threads=args.threads,
            pressure_tol=args.pressure_tol,
            **extra,
        )
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = sim.run(pop, np.random.default_rng(args.seed), str(work / level))
        wall = time.perf_counter() - t0
        s = res.scalars
        rows[level] = {
            "wall_s": wall,
            "yade_s": s["wall_time_s"] - s["build_time_s"],
            "build_s": s["build_time_s"],
            "peak_friction_deg": s["peak_friction_angle_deg"],
            "strain_at_peak": s["axial_strain_at_peak"],
            "hydro_porosity": s["hydro_porosity"],
            "hydro_porosity_grain_volume": s["hydro_porosity_grain_volume"],
            "hydro_pressure_Pa": s["hydro_pressure_walls_Pa"],
            "mixing_s": s["mixing_wall_time_s"],
            "hydro_s": s["hydro_wall_time_s"],
            "triaxial_s": s["triaxial_wall_time_s"],
            "steps": s["total_steps"],
            "hydro_steps": s["hydro_steps"],
            "inertial_number": s["inertial_number"],
            "inertial_number_max": s["inertial_number_max"],
            "dt_s": s["dt_s"],
            "clump_mean_spheres": s.get("clump_mean_spheres", float("nan")),
            "load_avg_1min_before": load_before,
            "load_avg_1min_after": os.getloadavg()[0],
            **{
                k: s.get(k, float("nan"))
                for k in (
                    "loose_steps",
                    "compaction_steps",
                    "settling_steps",
                    "triaxial_steps",
                    "peak_friction_angle_deg",
                    "axial_strain_at_peak",
                    "hydro_coordination",
                    "sigma1_at_peak_Pa",
                    "sigma3_max_rel_error",
                    "sigma3_mean_rel_error",
                )
            },
        }
        print(
            f"   I = {s['inertial_number']:.2g} (max per grain {s['inertial_number_max']:.2g}), dt = {s['dt_s']:.3g} s, "
            f"{int(s['hydro_steps'])} hydrostatic steps, load {load_before:.1f} -> {os.getloadavg()[0]:.1f}",
            flush=True,
        )
        print(
            f"{level:9s} wall {wall:8.1f} s   peak phi {s['peak_friction_angle_deg']:6.2f} deg at {100 * s['axial_strain_at_peak']:5.2f} %"
            f"   porosity {s['hydro_porosity']:.3f}   steps {int(s['total_steps'])}",
            flush=True,
        )
    finest = args.levels[-1]
    out = {}
    for level, r in rows.items():
        r["peak_diff_to_finest_deg"] = abs(r["peak_friction_deg"] - rows[finest]["peak_friction_deg"])
        n = args.grains
        out[f"wall_s_{level}_{n}"] = r["wall_s"]
        out[f"yade_s_{level}_{n}"] = r["yade_s"]
        out[f"peak_friction_deg_{level}_{n}"] = r["peak_friction_deg"]
        out[f"peak_diff_to_{finest}_deg_{level}_{n}"] = r["peak_diff_to_finest_deg"]
        out[f"hydro_porosity_{level}_{n}"] = r["hydro_porosity"]
        out[f"speedup_vs_{finest}_{level}_{n}"] = rows[finest]["wall_s"] / r["wall_s"]
    print("\nlevel      wall [s]  speed-up  |d peak phi| to " + finest + " [deg]")
    for level, r in rows.items():
        print(f"{level:9s} {r['wall_s']:9.1f} {rows[finest]['wall_s'] / r['wall_s']:9.1f} {r['peak_diff_to_finest_deg']:12.2f}")
    config = {k: v for k, v in vars(args).items() if k not in ("out", "workdir")}
    if args.target:
        r = rows["clumps"]
        n = args.grains
        for key in (
            "inertial_number",
            "inertial_number_max",
            "dt_s",
            "clump_mean_spheres",
            "hydro_steps",
            "steps",
            "mixing_s",
            "hydro_s",
            "triaxial_s",
            "hydro_porosity_grain_volume",
            "hydro_pressure_Pa",
            "loose_steps",
            "compaction_steps",
            "settling_steps",
            "triaxial_steps",
            "axial_strain_at_peak",
            "hydro_coordination",
            "sigma1_at_peak_Pa",
            "sigma3_max_rel_error",
            "sigma3_mean_rel_error",
            "load_avg_1min_before",
            "load_avg_1min_after",
        ):
            out[f"{key}_clumps_{n}"] = r[key]
        out = {k: v for k, v in out.items() if not k.startswith(("peak_diff_to_", "speedup_vs_"))}
        report = json.loads(Path(args.out).read_text()) if Path(args.out).exists() else {}
        report.update(out)
        report["config_target_clumps_1000"] = config
        report["machine_target_clumps_1000"] = machine()
        Path(args.out).write_text(json.dumps(report, indent=1))
        return report
    report = dict(out)
    report["config"] = config
    report["config"]["note"] = "one run per level (same packing seed): differences include packing noise"
    report["machine"] = machine()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    for level, r in rows.items():
        ax.scatter(r["wall_s"], r["peak_diff_to_finest_deg"], s=40)
        ax.annotate(level, (r["wall_s"], r["peak_diff_to_finest_deg"]), textcoords="offset points", xytext=(5, 5))
    ax.set_xscale("log")
    ax.set_xlabel("wall time [s] (hydrostatic + triaxial)")
    ax.set_ylabel(f"|peak friction angle - {finest}| [deg]")
    ax.set_title(f"{args.grains} {args.population} grains, {100 * args.strain:.0f} % strain")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(args.out).with_suffix(".png"))
    return report


def levelset_target(args) -> dict:
    """125 level-set grains at the level-set defaults (LEVELSET_DEFAULTS), one run per seed, alone:
    wall time per phase, peak friction, sigma3 errors; flat keys suffixed _seedN."""
    from grains.dem.triaxial import LEVELSET_DEFAULTS

    pop = load_population(args.population)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="dem_levelset_"))
    out, failures = {}, {}
    for seed in args.seeds:
        sim = YadeTriaxial(
            n_grains=args.grains,
            fidelity="levelset",
            max_axial_strain=args.strain,
            surface_nodes=args.surface_nodes,
            threads=args.threads,
            niceness=10,
        )
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        try:
            res = sim.run(pop, np.random.default_rng(seed), str(work / f"seed{seed}"))
        except Exception as exc:  # a failed seed is a result too: record it and go on
            failures[f"seed{seed}"] = f"{type(exc).__name__}: {exc}"
            out[f"wall_s_seed{seed}"] = time.perf_counter() - t0
            print(f"seed {seed}: FAILED after {time.perf_counter() - t0:.0f} s: {exc}", flush=True)
            continue
        wall = time.perf_counter() - t0
        s = res.scalars
        row = {
            "wall_s": wall,
            "yade_s": s["wall_time_s"] - s["build_time_s"],
            "build_s": s["build_time_s"],
            "loose_s": s["loose_wall_time_s"],
            "hydro_s": s["hydro_wall_time_s"],
            "triaxial_s": s["triaxial_wall_time_s"],
            "hydro_steps": s["hydro_steps"],
            "triaxial_steps": s["triaxial_steps"],
            "dt_s": s["dt_s"],
            "peak_friction_deg": s["peak_friction_angle_deg"],
            "peak_friction_raw_deg": s.get("peak_friction_angle_raw_deg", float("nan")),
            "axial_strain_at_peak": s["axial_strain_at_peak"],
            "sigma1_at_peak_Pa": s["sigma1_at_peak_Pa"],
            "sigma3_max_rel_error": s["sigma3_max_rel_error"],
            "sigma3_mean_rel_error": s["sigma3_mean_rel_error"],
            "sigma3_max_rel_error_windowed": s["sigma3_max_rel_error_windowed"],
            "hydro_porosity": s["hydro_porosity"],
            "hydro_coordination": s["hydro_coordination"],
            "load_avg_1min_before": load_before,
            "load_avg_1min_after": os.getloadavg()[0],
        }
        out.update({f"{k}_seed{seed}": v for k, v in row.items()})
        print(
            f"seed {seed}: {wall:6.1f} s (hydrostatic {row['hydro_s']:.0f} s / {int(row['hydro_steps'])} steps, triaxial "
            f"{row['triaxial_s']:.0f} s / {int(row['triaxial_steps'])} steps)  peak {row['peak_friction_deg']:.1f} deg at "
            f"{100 * row['axial_strain_at_peak']:.1f} %  sigma3 error mean {100 * row['sigma3_mean_rel_error']:.1f} % "
            f"max {100 * row['sigma3_max_rel_error']:.1f} % (0.5 % window {100 * row['sigma3_max_rel_error_windowed']:.1f} %)",
            flush=True,
        )
    done = [s for s in args.seeds if f"peak_friction_deg_seed{s}" in out]
    if done:
        out["wall_s_max"] = max(out[f"wall_s_seed{s}"] for s in done)
        out["sigma3_max_rel_error_max"] = max(out[f"sigma3_max_rel_error_seed{s}"] for s in done)
        out["sigma3_mean_rel_error_max"] = max(out[f"sigma3_mean_rel_error_seed{s}"] for s in done)
        out["sigma3_max_rel_error_windowed_max"] = max(out[f"sigma3_max_rel_error_windowed_seed{s}"] for s in done)
    out["failures"] = failures
    out["config"] = {
        "grains": args.grains,
        "population": args.population,
        "seeds": args.seeds,
        "max_axial_strain": args.strain,
        "surface_nodes": args.surface_nodes,
        "threads": args.threads,
        "niceness": 10,
        "levelset_defaults": LEVELSET_DEFAULTS,
        "simulator": sim.level_params("levelset").model_dump(),
        "command": f"nice -n 10 .venv/bin/python benchmarks/dem_fidelity.py --levelset-125 --threads {args.threads} "
        f"--seeds {' '.join(map(str, args.seeds))}",
    }
    out["machine"] = machine()
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "dem_levelset_125.json").write_text(json.dumps(out, indent=1, default=float))
    return out


def twin(args) -> dict:
    """Parents vs clones: compare_mechanics on the two stores -> dem_twin.json: flat keys, the
    per-packing rows (``packings``) and the TOST verdicts (``equivalence``)."""
    import shutil

    from grains.dem.triaxial import compare_mechanics
    from shapeclone.io.store import read_population
    from shapeclone.population import Population

    pops = {}
    for name in ("parents", "clones"):
        dna, shapes = read_population(str(Path(args.twin) / f"{name}.h5"))
        pops[name] = Population(shapes=shapes, dna=dna, name=name)
    extra = {} if args.clump_spheres is None else {"clump_spheres": args.clump_spheres}
    if args.envelope_pressures:
        extra |= {"envelope_pressures_Pa": tuple(args.envelope_pressures), "envelope_packings": args.envelope_packings}
    sim = YadeTriaxial(
        n_grains=args.twin_grains, fidelity=args.twin_fidelity, max_axial_strain=args.strain, niceness=10, threads=1, **extra
    )
    work = Path(args.workdir or tempfile.mkdtemp(prefix="dem_twin_"))
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    rep = compare_mechanics(pops, sim, packings=args.packings, seed=args.seed, workers=args.workers, out_dir=work)
    wall = time.perf_counter() - t0
    out = {
        "wall_s_total": wall,
        "packings_per_population": args.packings,
        "n_grains": args.twin_grains,
        "n_parents": len(pops["parents"].shapes),
        "n_clones": len(pops["clones"].shapes),
    }
    for name, metrics in rep["table"].items():
        for m, t in metrics.items():
            for k in ("mean", "std", "ci_low", "ci_high"):
                out[f"{name}_{m}_{k}"] = t[k]
    for key, metrics in rep["differences"].items():
        tag = key.replace(" - ", "_minus_")
        for m, t in metrics.items():
            for k in ("difference", "ci_low", "ci_high", "relative_percent"):
                out[f"{tag}_{m}_{k}"] = t[k]
    runs = {}
    for d in sorted(work.glob("*_packing*")):
        r = json.loads((d / "result.json").read_text())
        if r.get("status") == "failed":  # in failed_packings
            continue
        runs[d.name] = {
            k: r[k] for k in ("wall_time_s", "sigma3_max_rel_error", "sigma3_mean_rel_error", "hydro_porosity", "total_steps")
        }
    out["sigma3_max_rel_error_all_runs"] = max(r["sigma3_max_rel_error"] for r in runs.values())
    out["sigma3_mean_rel_error_median"] = float(np.median([r["sigma3_mean_rel_error"] for r in runs.values()]))
    out["wall_s_per_run_median"] = float(np.median([r["wall_time_s"] for r in runs.values()]))
    out["runs"] = runs
    out["packings"] = rep["packings"]
    out["failed_packings"] = rep["failed_packings"]
    if "envelope" in rep:
        out["envelope"] = rep["envelope"]
        out["envelope_packings"] = rep["envelope_packings"]
        shutil.copy(rep["files"]["envelope"], RESULTS / f"{args.twin_name}_mohr_coulomb.png")
    out["equivalence"] = rep["equivalence"]["clones - parents"]
    out["config"] = {
        "simulator": sim.get_params(),
        "stores": str(args.twin),
        "seed": args.seed,
        "workers": args.workers,
        "load_avg_1min_before": load_before,
        "load_avg_1min_after": os.getloadavg()[0],
    }
    out["machine"] = machine()
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.twin_name}.json").write_text(json.dumps(out, indent=1, default=float))
    shutil.copy(rep["files"]["figure"], RESULTS / f"{args.twin_name}.png")
    print(f"{'metric':26s} {'parents':>28s} {'clones':>28s} {'clones - parents':>32s}")
    for m in (
        "peak_friction_angle_deg",
        "critical_friction_angle_deg",
        "dilatancy_angle_deg",
        "sigma1_at_peak_Pa",
        "axial_strain_at_peak",
        "hydro_porosity",
        "hydro_coordination",
    ):
        row = [
            f"{rep['table'][n][m]['mean']:.4g} [{rep['table'][n][m]['ci_low']:.4g}, {rep['table'][n][m]['ci_high']:.4g}]"
            for n in ("parents", "clones")
        ]
        d = rep["differences"]["clones - parents"][m]
        print(
            f"{m:26s} {row[0]:>28s} {row[1]:>28s} {d['difference']:+.4g} [{d['ci_low']:+.4g}, {d['ci_high']:+.4g}] ({d['relative_percent']:+.1f} %)"
        )
    for m, eq in out["equivalence"].items():
        verdict = "equivalent" if eq["equivalent"] else "not shown equivalent"
        print(
            f"TOST {m}: 90 % CI [{eq['ci_low']:+.4g}, {eq['ci_high']:+.4g}] vs ±{eq['margin']:.3g}, p = {eq['p']:.3g}: {verdict}"
        )
    print(rep["text"])
    print(
        f"wall {wall:.0f} s for {len(rep['packings']) + len(rep.get('envelope_packings', [])) + len(rep['failed_packings'])} runs; sigma3 max error over all runs {100 * out['sigma3_max_rel_error_all_runs']:.1f} %"
    )
    return out


if __name__ == "__main__":
    main()
