"""Morphological matching of clones to parents, thesis-style (GSC 2.0 section 4, Tables 4-5), on YAML chains.

Each CONFIG (a run config, benchmarks/configs/*.yaml) is one case, named by its file name up to the
first '-' (snow, synthetic). The chain runs (extract, clone) in a temporary folder, or a finished
run folder is read instead (``--from-run CASE=DIR``, e.g. ranges joined by ``shapeclone merge``).
``--set KEY=VALUE`` overrides every case's config, ``--set CASE:KEY=VALUE`` one case's.
The statistics are shapeclone.report.compare's: per descriptor the mean and std |error| (%) with
their two-sample 95 % noise bands (two samples of the parents' population, of the parents' and the
clones' sizes), the KS statistic and p-value; the largest Pearson correlation change (and its noise
band), split into the clones' targets against the parents (the sampler) and the clones against
their own targets (the chain); the clones' miss of their roundness target; the gradation of
equivalent_diameter by count when the report gives it.
Run (small): nice .venv/bin/python benchmarks/clone_accuracy.py --set snow:clone.count=30 --set synthetic:parents.count=200 --set synthetic:clone.count=100
Run (headline): see benchmarks/configs/synthetic-accurate.yaml
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np
import yaml

from shapeclone import config, provenance
from shapeclone.errors import ShapeCloneError
from shapeclone.population import DNA
from shapeclone.report import compare
from shapeclone.report.stats import correlation_matrix

HERE = Path(__file__).parent
DEFAULT_CONFIGS = [HERE / "configs" / "snow-default.yaml", HERE / "configs" / "synthetic-default.yaml"]
COMPARED = [
    "a",
    "b",
    "c",
    "aspect_ratio",
    "elongation",
    "flatness",
    "roundness",
    "volume_surface_ratio",
    "equivalent_diameter",
    "sphericity",
    "convexity",
]
CORR_LIMIT = 0.05  # "every correlation within 0.05 of the parents'"
POLISH_REACH = 0.0051  # a roundness miss beyond the polisher's reach (unreached at tolerance 0.005)


def thesis_errors() -> dict:
    """GSC 2.0's |errors| per descriptor, wherever the grain tables live (printed beside ours only)."""
    for module in ("grains.report.thesis",):
        try:
            return importlib.import_module(module).THESIS_ERRORS
        except (ImportError, AttributeError):
            continue
    return {}


# -- the run -----------------------------------------------------------------------------------
def case_name(path: Path) -> str:
    return path.stem.split("-", 1)[0]


def case_overrides(sets: list[str], case: str) -> list[str]:
    """The --set items for this case: those without a case prefix, and those of ``CASE:KEY=VALUE``."""
    out = []
    for item in sets:
        key = item.split("=", 1)[0]
        if ":" in key:
            prefix, rest = item.split(":", 1)
            if prefix == case:
                out.append(rest)
        else:
            out.append(item)
    return out


def run_chain(path: Path, overrides: list[str], out: Path, progress: bool) -> Path:
    """The chain of ``path`` (plus ``overrides``) run into ``out``: extract and clone."""
    from shapeclone.pipeline import Pipeline

    run = config.load(path, overrides + [f"output={out}", "overwrite=true", "steps=[extract, clone]"])
    Pipeline.from_config(run, progress=progress).run(["extract", "clone"])
    return out


def read_run(folder: Path) -> dict:
    """A run folder's parents' and clones' DNA, each clone's targets (rows in the clones' order), its records."""
    clones = DNA.from_csv(folder / "clones_dna.csv")
    with open(folder / "targets.csv", newline="") as fh:
        accepted = {f"clone-{int(r['clone']):06d}": r for r in csv.DictReader(fh) if r["outcome"] == "accepted"}
    skip = {"clone", "attempt", "outcome"}
    names = [k for k in next(iter(accepted.values()), {}) if k not in skip]
    targets = DNA({k: np.array([float(accepted[i][k] or "nan") for i in clones.ids]) for k in names}, ids=list(clones.ids))
    run = json.loads((folder / "run.json").read_text())
    return {
        "parents": DNA.from_csv(folder / "parents_dna.csv"),
        "clones": clones,
        "targets": targets,
        "record": json.loads((folder / "clone_run.json").read_text()),
        "config": run.get("config", {}),
    }


# -- the figures -------------------------------------------------------------------------------
def descriptor_figures(comp) -> dict:
    out = {}
    for c, r in comp.descriptors.items():
        out[c] = {
            "parents_mean": r["mean_a"],
            "parents_std": r["std_a"],
            "clones_mean": r["mean_b"],
            "clones_std": r["std_b"],
            "mean_err_pct": abs(r["mean_error_pct"]),
            "std_err_pct": abs(r["std_error_pct"]),
            "noise95_2s_mean_err_pct": r["mean_error_noise_abs_pct"],
            "noise95_2s_std_err_pct": r["std_error_noise_abs_pct"],
            "ks": r["ks_statistic"],
            "ks_p": r["ks_pvalue"],
        }
    return out


def correlation_figures(comp) -> dict:
    """The largest Pearson correlation change and the pairs that changed by more than CORR_LIMIT."""
    cols, m = comp.correlation_columns, comp.correlation["pearson"]
    iu = np.triu_indices(len(cols), 1)
    D = np.abs(m["difference"])[iu]
    k = int(np.nanargmax(D))
    i, j = iu[0][k], iu[1][k]
    over = [n for n in range(len(D)) if D[n] > CORR_LIMIT]
    return {
        "max_corr_diff": float(D[k]),
        "max_corr_pair": f"{cols[i]}~{cols[j]}",
        "max_corr_parents": float(m["a"][i, j]),
        "max_corr_clones": float(m["b"][i, j]),
        "corr_pairs_over_limit": len(over),
        "corr_pairs_over_limit_names": [
            f"{cols[iu[0][n]]}~{cols[iu[1][n]]} {m['a'][iu[0][n], iu[1][n]]:+.3f} -> {m['b'][iu[0][n], iu[1][n]]:+.3f}"
            for n in over
        ],
    }


def correlation_noise(X: np.ndarray, n_new: int, resamples: int, rng: np.random.Generator) -> dict:
    """95th percentiles of the largest correlation change, and of the pairs changed by more than CORR_LIMIT,
    between two bootstrap samples of the parents' rows X of sizes len(X) and n_new (one population twice)."""
    iu = np.triu_indices(X.shape[1], 1)
    largest, over = [], []
    for _ in range(resamples):
        A, B = X[rng.integers(0, len(X), len(X))], X[rng.integers(0, len(X), n_new)]
        D = np.abs(correlation_matrix(A, "pearson") - correlation_matrix(B, "pearson"))[iu]
        largest.append(np.nanmax(D))
        over.append(np.sum(D > CORR_LIMIT))
    return {
        "noise95_2s_max_corr_diff": float(np.percentile(largest, 95)),
        "noise95_2s_corr_pairs_over_limit": float(np.percentile(over, 95)),
    }


def correlation_split(parents: DNA, targets: DNA, clones: DNA) -> dict:
    """A correlation change split in two: the clones' targets against the parents (the sampler, and the noise
    of drawing that many targets) and the clones against their own targets (the chain; paired)."""
    cols = [c for c in COMPARED if c in parents.columns and c in targets.columns and c in clones.columns]
    T, C = targets.matrix(cols), clones.matrix(cols)
    keep = np.all(np.isfinite(T), axis=1) & np.all(np.isfinite(C), axis=1)
    if len(cols) < 2 or keep.sum() < 3:
        return {}
    rp, rt, rc = (correlation_matrix(M, "pearson") for M in (parents.matrix(cols), T[keep], C[keep]))
    iu = np.triu_indices(len(cols), 1)
    worst = np.argsort(-np.abs(rc - rt)[iu])[:3]
    return {
        "targets_max_corr_diff": float(np.abs(rt - rp)[iu].max()),
        "chain_max_corr_diff": float(np.abs(rc - rt)[iu].max()),
        "targets_corr_pairs_over_limit": int(np.sum(np.abs(rt - rp)[iu] > CORR_LIMIT)),
        "chain_corr_pairs_over_limit": int(np.sum(np.abs(rc - rt)[iu] > CORR_LIMIT)),
        "chain_worst_pairs": [
            f"{cols[iu[0][k]]}~{cols[iu[1][k]]} {rp[iu][k]:+.3f} / {rt[iu][k]:+.3f} / {rc[iu][k]:+.3f}" for k in worst
        ],
    }


def polish_misses(targets: DNA, clones: DNA, column: str = "roundness") -> dict:
    """The clones' miss of their polish target (measured - target): mean, sd, share beyond the polisher's reach,
    and its correlation with the target itself and with the elongation target."""
    if column not in targets.columns or column not in clones.columns or len(clones) < 3:
        return {}
    t = np.asarray(targets[column], float)
    m = np.asarray(clones[column], float) - t
    out = {
        "miss_mean": float(m.mean()),
        "miss_sd": float(m.std(ddof=1)),
        f"beyond_{POLISH_REACH}_share": float(np.mean(np.abs(m) > POLISH_REACH)),
        "miss_corr_target": float(np.corrcoef(m, t)[0, 1]),
    }
    if "elongation" in targets.columns and np.all(np.isfinite(targets["elongation"])):
        out["miss_corr_elongation_target"] = float(np.corrcoef(m, targets["elongation"])[0, 1])
    return out


def gradation_figures(comp) -> dict:
    """D10 ... Cc of equivalent_diameter by count, from the report's gradation section (when registered)."""
    contribution = getattr(comp, "contributions", {}).get("gradation")
    g = contribution.data.get("columns", {}).get("equivalent_diameter") if contribution else None
    if not g:
        return {}
    return {
        k: {
            "parents": g["a"][k],
            "clones": g["b"][k],
            "err_pct": abs(g["errors_pct"][k]),
            "noise95_2s_err_pct": g["noise_abs_pct"].get(k),
        }
        for k in g["errors_pct"]
    }


def case_figures(data: dict, resamples: int, rng: np.random.Generator) -> dict:
    parents, clones, targets, rec = data["parents"], data["clones"], data["targets"], data["record"]
    cols = [c for c in COMPARED if c in parents.columns and c in clones.columns]
    comp = compare(parents, clones, columns=cols, n_boot=resamples, rng=rng)
    Xa = comp.correlated_values[0]
    res = {
        "rows": descriptor_figures(comp),
        **correlation_figures(comp),
        **correlation_noise(Xa, len(clones), resamples, rng.spawn(1)[0]),
        "correlation_split": correlation_split(parents, targets, clones),
        "polish_misses": polish_misses(targets, clones),
        "gradation": gradation_figures(comp),
        "selection": {r["target"]: r for r in rec.get("selection", [])},
    }
    res.update(
        {
            "n_parents": len(parents),
            "n_clones": len(clones),
            "acceptance_rate": rec["acceptance_rate"],
            "ms_per_clone": rec["ms_per_clone"],
            "workers": data["config"].get("clone", {}).get("workers"),
            "polish_target_unreached": rec["polish_target_unreached"],
            "kept_nearest": rec["kept_nearest"],
            "rejections": rec["rejections"],
            "ranges": [f"{r['first_clone']}..{r['first_clone'] + r['clones'] - 1}" for r in rec.get("ranges", [])],
        }
    )
    return res


# -- output ------------------------------------------------------------------------------------
def print_table(title: str, res: dict) -> None:
    thesis = thesis_errors()
    print(f"\n== {title} ==  (|error| %, two-sample noise95 in brackets)")
    print(
        f"{'descriptor':22s} {'parents':>17s} {'clones':>17s} {'mean err %':>15s} {'std err %':>15s} {'KS':>6s} {'KS p':>8s}  thesis mean/std %"
    )
    for c, r in res["rows"].items():
        th = thesis.get(c)
        print(
            f"{c:22s} {r['parents_mean']:8.4f}±{r['parents_std']:<8.4f} {r['clones_mean']:8.4f}±{r['clones_std']:<8.4f} "
            f"{r['mean_err_pct']:6.2f} ({r['noise95_2s_mean_err_pct']:5.2f}) {r['std_err_pct']:6.2f} ({r['noise95_2s_std_err_pct']:5.2f}) "
            f"{r['ks']:6.3f} {r['ks_p']:8.3g}  {'' if th is None else f'{th[1]:.2f} / {th[2]:.2f}'}"
        )
    print(
        f"max |corr(clones) - corr(parents)| = {res['max_corr_diff']:.3f} (noise95 {res['noise95_2s_max_corr_diff']:.3f}) at "
        f"{res['max_corr_pair']}: parents {res['max_corr_parents']:+.2f}, clones {res['max_corr_clones']:+.2f}; pairs beyond "
        f"{CORR_LIMIT}: {res['corr_pairs_over_limit']} (noise95 {res['noise95_2s_corr_pairs_over_limit']:.0f})"
        + "".join(f"; {n}" for n in res["corr_pairs_over_limit_names"][:5])
        + ("; ..." if res["corr_pairs_over_limit"] > 5 else "")
    )
    split = res["correlation_split"]
    if split:
        print(
            f"split: targets vs parents {split['targets_max_corr_diff']:.3f}, clones vs their targets {split['chain_max_corr_diff']:.3f} "
            f"(worst, parents / targets / clones: {'; '.join(split['chain_worst_pairs'])})"
        )
    if res["polish_misses"]:
        pm = res["polish_misses"]
        print(
            f"roundness miss {pm['miss_mean']:+.5f} (sd {pm['miss_sd']:.5f}), beyond {POLISH_REACH}: {pm[f'beyond_{POLISH_REACH}_share']:.1%}"
        )
    if res["gradation"]:
        print(
            "gradation by count, parents / clones (|error| %, noise95 %): "
            + ", ".join(
                f"{k} {g['parents']:.4g} / {g['clones']:.4g} ({g['err_pct']:.2f}, {g['noise95_2s_err_pct']:.2f})"
                for k, g in res["gradation"].items()
            )
        )
    print(f"clones {res['n_clones']}, acceptance {res['acceptance_rate']:.1%}, {res['ms_per_clone']:.0f} ms/clone wall")


def flat(case: str, res: dict) -> dict:
    """The case's figures as flat, unit-suffixed keys ``CASE_...``."""
    out = {
        f"{case}_{k}": res[k]
        for k in (
            "n_parents",
            "n_clones",
            "acceptance_rate",
            "ms_per_clone",
            "workers",
            "max_corr_diff",
            "noise95_2s_max_corr_diff",
            "max_corr_pair",
            "max_corr_parents",
            "max_corr_clones",
            "corr_pairs_over_limit",
            "corr_pairs_over_limit_names",
            "noise95_2s_corr_pairs_over_limit",
            "polish_target_unreached",
            "kept_nearest",
            "ranges",
        )
    }
    groups = {
        "": res["rows"],
        "gradation_": res["gradation"],
        "correlation_": {"": res["correlation_split"]},
        "polish_roundness_": {"": res["polish_misses"]},
    }
    for prefix, table in groups.items():
        for name, row in table.items():
            for k, v in row.items():
                out[f"{case}_{prefix}{name + '_' if name else ''}{k}"] = v
    for c, r in res["selection"].items():
        for k in ("mean_shift_pct", "std_ratio", "acceptance_q1", "acceptance_q4"):
            out[f"{case}_target_{c}_{k}"] = r[k]
    return out


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "configs",
        nargs="*",
        type=Path,
        help="run configs, one per case (default, without --from-run: "
        "benchmarks/configs/snow-default.yaml and synthetic-default.yaml)",
    )
    ap.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="[CASE:]KEY=VALUE",
        help="override a config value, for every case or for CASE only (e.g. --set synthetic:parents.count=200)",
    )
    ap.add_argument(
        "--from-run",
        action="append",
        default=[],
        metavar="CASE=DIR",
        help="read this finished run folder for CASE instead of running its chain (e.g. ranges joined by `shapeclone merge`)",
    )
    ap.add_argument("--runs-dir", type=Path, default=None, help="keep the run folders here (default: a temporary folder)")
    ap.add_argument("--resamples", type=int, default=300, help="bootstrap resamples of the noise bands")
    ap.add_argument("--seed", type=int, default=2018, help="seed of the noise bands' resampling")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--output", type=Path, default=HERE / "results" / "clone_accuracy.json")
    return ap.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    from_run = dict(item.split("=", 1) for item in args.from_run)
    out: dict = {
        "config_resamples": args.resamples,
        "config_seed": args.seed,
        **{f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()},
        **{f"version_{k}": v for k, v in provenance.versions().items()},
    }
    with tempfile.TemporaryDirectory(prefix="clone_accuracy-") as tmp:
        runs = args.runs_dir or Path(tmp)
        configs = (args.configs or ([] if from_run else DEFAULT_CONFIGS)) + [
            Path(f"{case}-from-run") for case in from_run if case not in map(case_name, args.configs)
        ]
        for path in configs:
            case = case_name(path)
            folder = (
                Path(from_run[case])
                if case in from_run
                else run_chain(path, case_overrides(args.sets, case), runs / case, not args.quiet)
            )
            data = read_run(folder)
            rng = np.random.default_rng([args.seed, zlib.crc32(case.encode())])  # a case's figures whatever the other cases
            res = case_figures(data, args.resamples, rng)
            print_table(f"{case}: {data['config'].get('name')} ({folder})", res)
            out.update(flat(case, res))
            out[f"config_{case}_yaml"] = yaml.safe_dump(data["config"], sort_keys=False)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1, sort_keys=True, default=float))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    try:
        main()
    except ShapeCloneError as exc:  # e.g. a config error: a sentence, not a traceback
        sys.exit(f"clone_accuracy.py: {exc}")
