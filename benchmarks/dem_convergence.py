"""Convergence pilot of the yade_triaxial grain models on the snow grains.

Each rung (a fidelity and its resolution: spheres per clump, or level-set grid) runs the same
packing seeds of the same grains at the simulator's defaults: peak and critical-state friction
angle, porosity after consolidation, dilatancy angle and the wall time per run. ``--quasi-static``
adds paired checks of the default rung: per seed the simulator's settings and one change each (half
the inertial number, ``--low-damping`` while shearing, two threads), the peak's shift per seed and a
paired TOST of the shifts at ``--qs-margin``. Prints a table, writes benchmarks/results/dem_convergence.json:

    nice -n 10 .venv/bin/python benchmarks/dem_convergence.py --grains 125 --seeds 0 --rungs spheres:1 clumps_inflated:5 clumps:10 clumps:50
    nice -n 10 .venv/bin/python benchmarks/dem_convergence.py --quasi-static-only --default clumps:10 --grains 125 \\
        --seeds 0 1 2 3 4 5 6 7 --qs-strain 0.2   # merged in
    nice -n 10 .venv/bin/python benchmarks/dem_convergence.py --fit   # clump fit of all 89 grains only, merged in
    nice -n 10 .venv/bin/python benchmarks/dem_convergence.py --rungs spheres:1 clumps:10 clumps:50 levelset:25

A pilot: one or a few packings of a few hundred grains scatter by 1-3 deg in the peak, so rung
differences below that are not resolved; the quasi-static checks pair each change with its own seed's
base run, so the packing noise cancels where the change keeps the packing.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from grains.dem.triaxial import YadeTriaxial

RESULTS = Path(__file__).resolve().parent / "results"
DEFAULT_RUNGS = ["spheres:1", "clumps_inflated:5", "clumps:10", "clumps:20", "clumps:50"]


def rung_params(rung: str) -> tuple[str, int, dict]:
    """'clumps:20' -> ('clumps', 20, {'clump_spheres': 20}); the resolution of each fidelity."""
    fidelity, _, res = rung.partition(":")
    n = int(res or 0)
    key = {"clumps": "clump_spheres", "clumps_inflated": "inflated_clump_spheres", "levelset": "levelset_resolution"}.get(
        fidelity
    )
    return fidelity, n, ({key: n} if key else {})


def run_rung(pop, fidelity: str, extra: dict, args, work: Path, tag: str) -> dict:
    """The rung's runs over --seeds; medians of the figures and of the wall time."""
    rows = []
    for seed in args.seeds:
        sim = YadeTriaxial(
            n_grains=args.grains, fidelity=fidelity, max_axial_strain=args.strain, niceness=10, **{**extra, **args.overrides}
        )
        t0 = time.perf_counter()
        s = sim.run(pop, np.random.default_rng(seed), str(work / f"{tag}_seed{seed}")).scalars
        rows.append(
            {
                "peak_phi_deg": s["peak_friction_angle_deg"],
                "critical_phi_deg": s["critical_friction_angle_deg"],
                "dilatancy_deg": s["dilatancy_angle_deg"],
                "porosity": s["hydro_porosity"],
                "critical_dilatancy_rate": s["critical_dilatancy_rate"],
                "mean_spheres": s.get("clump_mean_spheres", 1.0),  # a sphere rung: one sphere per grain
                "dt_s": s["dt_s"],
                "s_per_run": time.perf_counter() - t0,
            }
        )
        print(f"  {tag} seed {seed}: " + ", ".join(f"{k} {v:.4g}" for k, v in rows[-1].items()), flush=True)
    return {k: float(np.median([r[k] for r in rows])) for k in rows[0]} | {"per_seed": rows}


def main(argv=None) -> dict:
    from dem_fidelity import load_population, machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=216)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--strain", type=float, default=0.40)
    ap.add_argument("--rungs", nargs="+", default=DEFAULT_RUNGS, help="FIDELITY:RESOLUTION, coarse to fine")
    ap.add_argument("--default", default="clumps:50", help="the default rung (the simulator's clumps)")
    ap.add_argument("--quasi-static", action="store_true", help="also the default rung at I/2, --low-damping, 2 threads")
    ap.add_argument(
        "--quasi-static-only",
        action="store_true",
        help="only the paired quasi-static runs (--default rung, --grains, --seeds, --qs-strain), merged into --out",
    )
    ap.add_argument("--low-damping", type=float, default=0.0)
    ap.add_argument("--qs-strain", type=float, default=None, help="axial strain of the quasi-static runs (default: --strain)")
    ap.add_argument("--qs-margin", type=float, default=0.5, help="TOST margin of the quasi-static peak shifts [deg]")
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--out", default=str(RESULTS / "dem_convergence.json"), help="the rungs' JSON")
    ap.add_argument(
        "--fit", action="store_true", help="only the clump fit of every grain per clump rung (key clump_fit, merged in)"
    )
    args = ap.parse_args(argv)
    if args.fit:
        return clump_fit(args, load_population("snow"))
    if args.quasi_static_only:
        return quasi_static_only(args, load_population("snow"))
    args.overrides = {}
    pop = load_population("snow")
    work = Path(args.workdir or tempfile.mkdtemp(prefix="dem_convergence_"))
    rungs = []
    for rung in args.rungs:
        fidelity, res, extra = rung_params(rung)
        r = run_rung(pop, fidelity, extra, args, work, rung.replace(":", "_"))
        rungs.append({"fidelity": fidelity, "resolution": res, **r})
    by_name = {f"{r['fidelity']}:{r['resolution']}": r for r in rungs}
    out = {
        "rungs": rungs,
        "default_peak_phi_deg": by_name[args.default]["peak_phi_deg"] if args.default in by_name else None,
        "finest_peak_phi_deg": rungs[-1]["peak_phi_deg"],
        "finest_rung": args.rungs[-1],
        "default_rung": args.default,
        "quasi_static": quasi_static(pop, args, work),
    }
    out["config"] = {
        "grains": args.grains,
        "seeds": args.seeds,
        "max_axial_strain": args.strain,
        "population": "snow (bundled scan, 89 grains)",
        "simulator": YadeTriaxial().get_params(),
        "note": "a pilot: one packing per rung unless --seeds lists more; medians over seeds",
        "command": "nice -n 10 .venv/bin/python benchmarks/dem_convergence.py "
        + " ".join(
            f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
            for k, v in vars(args).items()
            if k in ("grains", "seeds", "strain", "rungs")
        ),
    }
    out["machine"] = machine()
    path = Path(args.out)
    if path.exists() and "clump_fit" in (old := json.loads(path.read_text())):
        out["clump_fit"] = old["clump_fit"]  # written by --fit
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))
    print(f"\n{'rung':22s} {'peak':>7s} {'crit':>7s} {'psi':>6s} {'poro':>7s} {'spheres':>8s} {'s/run':>7s}")
    for name, r in by_name.items():
        print(
            f"{name:22s} {r['peak_phi_deg']:7.2f} {r['critical_phi_deg']:7.2f} {r['dilatancy_deg']:6.2f} {r['porosity']:7.4f} "
            f"{r['mean_spheres']:8.1f} {r['s_per_run']:7.0f}"
        )
    return out


def clump_fit(args, pop) -> dict:
    """Fit measures of every grain's clump (the simulator's clump_resolution) per clump rung: medians
    and extremes of coverage, union/grain volume, RMS surface distances (equivalent radii), spheres."""
    from grains.dem.triaxial import clump_geometry

    P = YadeTriaxial().params
    fits = {}
    for rung in args.rungs:
        fidelity, res, extra = rung_params(rung)
        if not fidelity.startswith("clumps"):
            continue
        t0 = time.perf_counter()
        g = [clump_geometry(s.in_principal_frame(), P.model_copy(update=extra), fidelity) for s in pop.shapes]
        rows = {
            "spheres": [len(x["clump_radii"]) for x in g],
            "coverage": [x["clump_coverage"] for x in g],
            "union_volume_ratio": [x["clump_union_volume_ratio"] for x in g],
            "surface_rms_req": [x["clump_surface_rms"] for x in g],
            "union_surface_rms_req": [x["clump_union_surface_rms"] for x in g],
        }
        fits[rung] = {
            f"{k}_{q}": float(f(v)) for k, v in rows.items() for q, f in (("median", np.median), ("min", np.min), ("max", np.max))
        }
        fits[rung]["fit_s_per_grain"] = (time.perf_counter() - t0) / len(g)
        print(f"{rung:20s} " + ", ".join(f"{k} {v:.3g}" for k, v in fits[rung].items() if k.endswith("median")), flush=True)
    path = RESULTS / "dem_convergence.json"
    out = json.loads(path.read_text()) if path.exists() else {}
    out["clump_fit"] = fits | {
        "grains": len(pop.shapes),
        "clump_resolution": P.clump_resolution,
        "command": "benchmarks/dem_convergence.py --fit",
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))
    return out


def quasi_static_only(args, pop) -> dict:
    """The paired quasi-static checks alone (--default rung, --grains, --seeds, --qs-strain), merged into --out."""
    path = Path(args.out)
    out = json.loads(path.read_text()) if path.exists() else {}
    args.quasi_static = True
    work = Path(args.workdir or tempfile.mkdtemp(prefix="dem_quasi_static_"))
    out["quasi_static"] = quasi_static(pop, args, work)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))
    qs = out["quasi_static"]
    print(f"\n{'change':16s} {'mean shift':>10s} {'90 % CI':>18s} {'TOST':>6s}  per seed")
    for key in QS_CHANGES:
        t = qs[key]["tost"]
        shifts = " ".join(f"{r['peak_shift_deg']:+.2f}" for r in qs[key]["per_seed"])
        ci = f"[{t['ci_low']:+.2f}, {t['ci_high']:+.2f}]"
        print(f"{key:16s} {t['difference']:+10.2f} {ci:>18s} {'yes' if t['equivalent'] else 'no':>6s}  {shifts}")
    return out


#: each change from the simulator's defaults; damping changes the shearing only, so each seed's packing is the base's
QS_CHANGES = ("inertial_number", "damping", "threads")


def quasi_static(pop, args, work: Path) -> dict:
    """Paired checks of the --default rung: on each of --seeds the simulator's settings and one change
    each (inertial number halved, --low-damping while shearing, two threads), sheared to --qs-strain;
    per seed the peak's shift, and a paired TOST of the shifts at ±--qs-margin deg. Two runs at a time."""
    from concurrent.futures import ProcessPoolExecutor

    from shapeclone.mechanics import paired_equivalence_test

    if not args.quasi_static:
        return {key: None for key in QS_CHANGES} | {"note": "not measured (run with --quasi-static)"}
    fidelity, _, extra = rung_params(args.default)
    default = YadeTriaxial().params
    strain = args.qs_strain or args.strain
    changes = {
        "base": {},
        "inertial_number": {"inertial_number": 0.5 * default.inertial_number},
        "damping": {"damping": args.low_damping, "compaction_damping": default.damping},
        "threads": {"threads": 2},
    }
    jobs = [
        (pop, fidelity, {**extra, **change, "max_axial_strain": strain}, args.grains, seed, str(work / f"qs_{key}_seed{seed}"))
        for key, change in changes.items()
        for seed in args.seeds
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as ex:
        runs = list(ex.map(_qs_run, jobs))
    by = {key: runs[k * len(args.seeds) : (k + 1) * len(args.seeds)] for k, key in enumerate(changes)}
    out = {
        "rung": args.default,
        "grains": args.grains,
        "seeds": args.seeds,
        "max_axial_strain": strain,
        "margin_deg": args.qs_margin,
        "wall_s": time.perf_counter() - t0,
        "base_per_seed": by["base"],
    }
    good = [b["peak_phi_deg"] for b in by["base"] if b["peak_phi_deg"] is not None]
    out["base_peak_phi_deg"] = float(np.mean(good)) if good else None
    for key in QS_CHANGES:
        pairs = [
            (seed, r, b)
            for seed, r, b in zip(args.seeds, by[key], by["base"])
            if r["peak_phi_deg"] is not None and b["peak_phi_deg"] is not None
        ]
        rows = [{"seed": seed, **r, "peak_shift_deg": r["peak_phi_deg"] - b["peak_phi_deg"]} for seed, r, b in pairs]
        tost = paired_equivalence_test(
            [b["peak_phi_deg"] for _, _, b in pairs], [r["peak_phi_deg"] for _, r, _ in pairs], args.qs_margin
        )
        out[key] = {
            "change": changes[key],
            "failed": [{"seed": seed, **r} for seed, r in zip(args.seeds, by[key]) if "failed" in r],
            "peak_phi_deg": float(np.mean([r["peak_phi_deg"] for _, r, _ in pairs])) if pairs else None,
            "peak_shift_deg": tost["difference"] if pairs else None,
            "tost": tost,
            "per_seed": rows,
        }
    return out


def _qs_run(job) -> dict:
    """One run's figures; a failed run is kept as its sentence (its pair then drops out of the TOST)."""
    from shapeclone.errors import SimulationError

    pop, fidelity, params, grains, seed, workdir = job
    sim = YadeTriaxial(n_grains=grains, fidelity=fidelity, niceness=10, **params)
    t0 = time.perf_counter()
    try:
        s = sim.run(pop, np.random.default_rng(seed), workdir).scalars
    except SimulationError as e:
        return {"peak_phi_deg": None, "failed": str(e), "s_per_run": time.perf_counter() - t0}
    return {
        "peak_phi_deg": s["peak_friction_angle_deg"],
        "critical_phi_deg": s["critical_friction_angle_deg"],
        "porosity": s["hydro_porosity"],
        "s_per_run": time.perf_counter() - t0,
    }


if __name__ == "__main__":
    main()
