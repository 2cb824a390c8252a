"""Morphological matching of clones to parents, thesis-style (GSC 2.0 section 4, Tables 4-5).

For (i) the real snow.tif parents and (ii) a synthetic spherical-harmonic population (not grown
by the embryo, so the test is not circular), it clones, then per descriptor reports parents' and
clones' mean and std, their errors in %, the two-sample KS statistic and p-value
(scipy.stats.ks_2samp) and the largest change of any Pearson correlation between descriptors.
Each figure comes with two 95 % sampling-noise bands from ``--resamples`` bootstrap draws:
``noise95_*``, the same figure between the parents and a bootstrap sample of the parents of the
clones' size (a perfect cloner of *this sample*, drawing parents themselves), and
``noise95_2s_*``, between two independent bootstrap samples of the parents' and the clones'
sizes (two samples of the same *population*: the band the issue states, ~±1.0 % for means and
~±3.4 % for stds at 2000 vs 10 000 and a CV of 0.2).

Parents are measured on the clones' 45³ grid (see at_clone_resolution).
Run (full): nice .venv/bin/python benchmarks/clone_accuracy.py --synthetic-parents 2000 --clones 10000
Run (small): nice .venv/bin/python benchmarks/clone_accuracy.py --snow-clones 90 --synthetic-parents 200 --clones 200
In ranges (a population too large for one sitting): the same switches with ``--clones N --first-clone K
--save-clones benchmarks/results/ranges`` per range (clones K .. K+N-1 are those of one run of K+N),
then ``--merge benchmarks/results/ranges/synthetic_clones_*.csv`` for the figures of them all.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from shapeclone import registry
from shapeclone.cloning import Cloner, CloneSettings, dna_from_meta
from shapeclone.population import Population
from shapeclone.report.gradation import gradation
from shapeclone.report.stats import error_pct, gradation_noise
from shapeclone.report.thesis import THESIS_GRADATION

THESIS = {  # GSC 2.0 (thesis section 4): |error| in % of mean and std, clones vs parents
    "aspect_ratio": (5.64, 10.17), "roundness": (5.16, 13.35), "equivalent_diameter": (10.41, 38.69),
    "volume_surface_ratio": (2.42, 30.12)}


# -- shared with clone_throughput.py -------------------------------------------------------
PARENT_DESCRIPTORS = ["principal_lengths", "volume_surface", "diameters", "roundness", "convexity", "node_radii"]
CLONE_DESCRIPTORS = ["principal_lengths", "volume_surface", "diameters", "roundness", "convexity"]
COMPARED = ["a", "b", "c", "aspect_ratio", "elongation", "flatness", "roundness", "volume_surface_ratio",
            "equivalent_diameter", "sphericity", "convexity"]


def at_clone_resolution(parents: Population, resolution: int = 45, padding: int = 2) -> Population:
    """The parents with their level set recomputed on the clones' grid (45³), so parents and clones
    are measured the same way (roundness depends strongly on the grid: on the snow grains at their
    native 1-voxel spacing it reads ~0.1 higher than at 45³). The pipeline does the same."""
    return parents.on_grid(resolution, padding)


def snow_parents() -> Population:
    return registry.create("sources", "xrct", {}).load()


def synthetic_parents(n: int, seed: int) -> Population:
    from grains.synthetic import SphericalHarmonicParticles

    return SphericalHarmonicParticles().population(n, np.random.default_rng(seed))


def measure(parents: Population, names=PARENT_DESCRIPTORS, mesh: tuple[int, int] = (28, 18)) -> None:
    """The parents' DNA; their node radii on the ``mesh`` (azimuthal x polar) the embryo uses."""
    zones = {"azimuthal_zones": mesh[0], "polar_zones": mesh[1]}
    parents.measure([registry.create("descriptors", n, zones if n == "node_radii" else {}) for n in names])


def chain(sampler: str = "gaussian_copula", qc_mode: str = "target", tolerance: float = 0.01, count: int = 100,
          radii_mode: str = "gaussian", candidates: int = 64, prune: bool = False, baseline: bool = False,
          condition_bandwidth: float | None = None, condition_on: list[str] | None = None,
          attempts_per_target: int = 1, require_polish_target: bool = False, copula_columns: list[str] | None = None,
          condition_draw: str | None = None, condition_prior_parents: float | None = None,
          condition_min_parents: float | None = None, condition_bandwidth_select: str | None = None,
          match_volume_surface: bool = True, max_detail_gain: float | None = None, detail_modes: int | None = None,
          polish_params: dict | None = None, radius_frame: str | None = None, sampler_params: dict | None = None,
          embryo_params: dict | None = None, checks: list[tuple[str, float]] | None = None,
          max_attempts_per_clone: int = 1000, unreached_patience: int = 0, mesh: tuple[int, int] = (28, 18),
          exhausted_targets: str = "redraw") -> Cloner:
    """The embryo on ``mesh`` (default 28 x (18 + 2)), 45³ level sets, V/A QC at ``tolerance`` (thesis: 1 %). With ``prune``
    (off, as the polisher's default) and the QC in mode='target' the polisher stops clones whose
    V/A cannot pass that QC (``volume_surface_tolerance``; rare verdict changes, see
    tests/test_polish_qc.py). ``baseline``:
    the chain before the embryo's conditioning and the polisher's length keeping (both off)."""
    polish = {"prune": True, "volume_surface_tolerance": tolerance} if prune and qc_mode == "target" else {"prune": False}
    polish["match_volume_surface"] = match_volume_surface
    if max_detail_gain is not None:
        polish["max_detail_gain"] = max_detail_gain
    if detail_modes is not None:
        polish["detail_modes"] = detail_modes
    polish.update(polish_params or {})
    embryo_extra = {} if condition_bandwidth is None else {"condition_bandwidth": condition_bandwidth}
    if condition_on is not None:
        embryo_extra["condition_on"] = condition_on
    if condition_draw is not None:
        embryo_extra["condition_draw"] = condition_draw
    if condition_prior_parents is not None:
        embryo_extra["condition_prior_parents"] = condition_prior_parents
    if condition_min_parents is not None:
        embryo_extra["condition_min_parents"] = condition_min_parents
    if condition_bandwidth_select is not None:
        embryo_extra["condition_bandwidth_select"] = condition_bandwidth_select
    if radius_frame is not None:
        embryo_extra["radius_frame"] = radius_frame
    embryo_extra.update(embryo_params or {})
    if baseline:
        polish["keep_lengths"] = False
        embryo_extra["condition_on"] = []
    # the default run's sampler (shapeclone/configs/default.yaml): the copula smoothed to bandwidth 0.5
    s_params = {"bandwidth": 0.5} if sampler == "gaussian_copula" else {"columns": ["aspect_ratio", "c", "roundness", "volume_surface_ratio"]}
    if copula_columns and sampler == "gaussian_copula":
        s_params["columns"] = list(copula_columns)
    s_params.update(sampler_params or {})
    return Cloner(
        registry.create("samplers", sampler, s_params),
        registry.create("embryos", "spherical_mesh", {"azimuthal_zones": mesh[0], "polar_zones": mesh[1], "radii_mode": radii_mode,
                                                      "candidates": candidates, **embryo_extra}),
        registry.create("polishers", "laplacian", polish),
        [registry.create("quality_controls", "volume_surface", {"tolerance": tolerance, "mode": qc_mode})] +
        [registry.create("quality_controls", "descriptor", {"descriptor": d, "tolerance": tol}) for d, tol in checks or ()],
        [registry.create("descriptors", n, {}) for n in CLONE_DESCRIPTORS],
        CloneSettings(count=count, max_attempts_per_clone=max_attempts_per_clone, levelset_resolution=45, levelset_padding=2,
                      attempts_per_target=attempts_per_target, require_polish_target=require_polish_target,
                      unreached_patience=unreached_patience, exhausted_targets=exhausted_targets),
    )


def machine() -> dict:
    return {"machine_python": sys.version.split()[0], "machine_platform": platform.platform(), "machine_cpu_count": os.cpu_count(),
            "machine_processor": platform.processor() or platform.machine(),
            "machine_load_1min": os.getloadavg()[0]}


def peak_rss_mib() -> float:
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(self_kb, child_kb) / 1024.0


# -- accuracy figures ----------------------------------------------------------------------
def figures(p: np.ndarray, c: np.ndarray) -> dict[str, float]:
    mp, mc, sp, sc = p.mean(), c.mean(), p.std(ddof=1), c.std(ddof=1)
    ks = stats.ks_2samp(p, c)
    return {"mean_err_pct": 100 * abs(mc - mp) / abs(mp), "std_err_pct": 100 * abs(sc - sp) / sp if sp > 0 else 0.0,
            "ks": float(ks.statistic), "ks_p": float(ks.pvalue)}


CORR_LIMIT = 0.05  # the issue's "every correlation within 0.05 of the parents'"


def corr_diff(P: np.ndarray, C: np.ndarray) -> float:
    return float(np.nanmax(np.abs(np.corrcoef(P, rowvar=False) - np.corrcoef(C, rowvar=False))))


def corr_over_limit(P: np.ndarray, C: np.ndarray, limit: float = CORR_LIMIT) -> int:
    """How many descriptor pairs' Pearson correlation changed by more than ``limit``."""
    D = np.abs(np.corrcoef(P, rowvar=False) - np.corrcoef(C, rowvar=False))
    return int(np.sum(np.triu(D, 1) > limit))


def sampling_bands(P: np.ndarray, n_clones: int, resamples: int, rng: np.random.Generator) -> tuple[list, list]:
    """95th percentiles of each column's figures (mean/std error %, KS) and, last, of the largest
    correlation change, (1) between the parents P and bootstrap samples of n_clones rows of P,
    (2) between two independent bootstrap samples of len(P) and n_clones rows."""
    keys = ("mean_err_pct", "std_err_pct", "ks")
    one, two = [], []
    for _ in range(resamples):
        B = P[rng.integers(0, len(P), n_clones)]
        A = P[rng.integers(0, len(P), len(P))]
        one.append([figures(P[:, j], B[:, j]) for j in range(P.shape[1])] + [corr_diff(P, B), corr_over_limit(P, B)])
        two.append([figures(A[:, j], B[:, j]) for j in range(P.shape[1])] + [corr_diff(A, B), corr_over_limit(A, B)])

    def bands(boot):
        # last two: the largest correlation change, and how many pairs changed by more than CORR_LIMIT
        cols = [{k: float(np.percentile([b[j][k] for b in boot], 95)) for k in keys} for j in range(P.shape[1])]
        return cols + [float(np.percentile([b[-2] for b in boot], 95)), float(np.percentile([b[-1] for b in boot], 95))]

    return bands(one), bands(two)


def gradation_figures(p: np.ndarray, c: np.ndarray, resamples: int, rng: np.random.Generator) -> dict:
    """D10, D30, D60, Cu and Cc of the count-weighted gradation curves (thesis Fig. 12), the clones'
    |error| in % of the parents' value, and its two-sample noise band (the report's own)."""
    gp, gc = gradation(p).summary(), gradation(c).summary()
    band = gradation_noise(p, None, len(c), "equivalent_diameter", "count", resamples, rng)
    return {k: {"parents": gp[k], "clones": gc[k], "err_pct": abs(error_pct(gc[k], gp[k])),
                "noise95_2s_err_pct": band[k]} for k in gp}


def compare(parents_dna, clones_dna, columns, resamples: int, rng: np.random.Generator) -> dict:
    cols = [c for c in columns if c in parents_dna.columns and c in clones_dna.columns]
    P = parents_dna.matrix(cols)
    C = clones_dna.matrix(cols)
    out = {"columns": cols, "rows": {}}
    one, two = sampling_bands(P, len(C), resamples, rng)
    for j, c in enumerate(cols):
        f = figures(P[:, j], C[:, j])
        out["rows"][c] = {"parents_mean": float(P[:, j].mean()), "parents_std": float(P[:, j].std(ddof=1)),
                          "clones_mean": float(C[:, j].mean()), "clones_std": float(C[:, j].std(ddof=1)), **f,
                          **{f"noise95_{k}": v for k, v in one[j].items()}, **{f"noise95_2s_{k}": v for k, v in two[j].items()}}
    out["max_corr_diff"] = corr_diff(P, C)
    D = np.abs(np.corrcoef(P, rowvar=False) - np.corrcoef(C, rowvar=False))
    out["noise95_max_corr_diff"] = one[-2]
    out["noise95_2s_max_corr_diff"] = two[-2]
    out["corr_pairs_over_limit"] = corr_over_limit(P, C)
    over = np.argwhere(np.triu(D, 1) > CORR_LIMIT)
    out["corr_pairs_over_limit_names"] = [f"{cols[a]}~{cols[b]} {np.corrcoef(P, rowvar=False)[a, b]:+.3f} -> "
                                          f"{np.corrcoef(C, rowvar=False)[a, b]:+.3f}" for a, b in over]
    out["noise95_corr_pairs_over_limit"] = one[-1]
    out["noise95_2s_corr_pairs_over_limit"] = two[-1]
    i, j = np.unravel_index(int(np.nanargmax(D)), D.shape)
    out["max_corr_pair"] = f"{cols[i]}~{cols[j]}"
    out["max_corr_parents"] = float(np.corrcoef(P, rowvar=False)[i, j])
    out["max_corr_clones"] = float(np.corrcoef(C, rowvar=False)[i, j])
    if "equivalent_diameter" in cols:  # on a child generator: the figures above keep their stream
        j = cols.index("equivalent_diameter")
        out["gradation"] = gradation_figures(P[:, j], C[:, j], resamples, rng.spawn(1)[0])
    return out


def print_table(title: str, res: dict) -> None:
    print(f"\n== {title} ==")
    print("(noise95 bands in brackets: perfect cloner of this sample / two samples of one population)")
    print(f"{'descriptor':22s} {'parents':>17s} {'clones':>17s} {'mean err %':>20s} {'std err %':>20s} {'KS':>20s} {'KS p':>8s}  thesis mean/std %")
    for c, r in res["rows"].items():
        th = THESIS.get(c)
        print(f"{c:22s} {r['parents_mean']:8.4f}±{r['parents_std']:<8.4f} {r['clones_mean']:8.4f}±{r['clones_std']:<8.4f} "
              f"{r['mean_err_pct']:6.2f} ({r['noise95_mean_err_pct']:5.2f}/{r['noise95_2s_mean_err_pct']:5.2f}) "
              f"{r['std_err_pct']:6.2f} ({r['noise95_std_err_pct']:5.2f}/{r['noise95_2s_std_err_pct']:5.2f}) "
              f"{r['ks']:6.3f} ({r['noise95_ks']:5.3f}/{r['noise95_2s_ks']:5.3f}) {r['ks_p']:8.3g}  {'' if th is None else f'{th[0]:.2f} / {th[1]:.2f}'}")
    print(f"max |corr(clones) - corr(parents)| = {res['max_corr_diff']:.3f}  (noise95 {res['noise95_max_corr_diff']:.3f}"
          f" / {res['noise95_2s_max_corr_diff']:.3f})"
          + (f", at {res['max_corr_pair']}: parents {res['max_corr_parents']:+.2f}, clones {res['max_corr_clones']:+.2f}"
             if "max_corr_pair" in res else ""))
    print(f"pairs whose correlation changed by more than {CORR_LIMIT}: {res['corr_pairs_over_limit']} of "
          f"{len(res['rows']) * (len(res['rows']) - 1) // 2} (noise95 {res['noise95_corr_pairs_over_limit']:.0f} / "
          f"{res['noise95_2s_corr_pairs_over_limit']:.0f})" + (": " + "; ".join(res["corr_pairs_over_limit_names"])
                                                                if res["corr_pairs_over_limit_names"] else ""))
    if res.get("gradation"):
        print("gradation of equivalent_diameter by count, parents / clones (|error| %, two-sample noise95 %; thesis "
              f"Cu {THESIS_GRADATION['error_pct']['Cu']:.2f} %, Cc {THESIS_GRADATION['error_pct']['Cc']:.2f} %): " +
              ", ".join(f"{k} {g['parents']:.4g} / {g['clones']:.4g} ({g['err_pct']:.2f}, {g['noise95_2s_err_pct']:.2f})"
                        for k, g in res["gradation"].items()))
    print(f"clones {res['n_clones']}, acceptance {res['acceptance_rate']:.1%}, {res['ms_per_clone']:.0f} ms/clone wall with {res['workers']} worker(s)")
    if res.get("selection"):
        print("selection of targets by the checks (accepted vs all sampled): " + ", ".join(
            f"{c} {r['mean_shift_pct']:+.2f} % (acceptance q1 {r['acceptance_q1']:.0%} .. q4 {r['acceptance_q4']:.0%})"
            for c, r in res["selection"].items() if c in ("a", "c", "roundness", "volume_surface_ratio", "equivalent_diameter")))


def acceptance_by_target(cl: Cloner, attempts: int, seed: int) -> dict[str, float]:
    """Single attempts (sample targets -> grow -> polish -> quality controls, as Cloner.clone_one
    does, whose loop keeps no rejected targets) and the fraction accepted per quartile of each
    target principal length: a flat profile means the quality controls do not select by size.
    Also the accepted targets' mean and std over all targets' (a biased acceptance shows here)."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(seed)
    rows, ok = [], []
    with threadpool_limits(limits=1):
        for _ in range(attempts):
            t = {k: float(np.asarray(v).ravel()[0]) for k, v in cl.sampler.sample(1, rng).items()}
            shape = cl.embryo.grow(t, rng)
            shape = cl.polisher.polish(shape, t, rng).shape
            ok.append(all(qc.check(shape, t, rng).accepted for qc in cl.quality_controls))
            rows.append([t["a"], t["b"], t["c"]])
    T, ok = np.array(rows), np.array(ok)
    out = {"attempts": attempts, "acceptance_rate": float(ok.mean())}
    for j, col in enumerate("abc"):
        q = np.quantile(T[:, j], [0.25, 0.5, 0.75])
        bin_ = np.searchsorted(q, T[:, j])
        for k in range(4):
            out[f"{col}_quartile{k + 1}_acceptance"] = float(ok[bin_ == k].mean())
        out[f"{col}_accepted_over_all_mean"] = float(T[ok, j].mean() / T[:, j].mean()) if ok.any() else float("nan")
        out[f"{col}_accepted_over_all_std"] = float(T[ok, j].std() / T[:, j].std()) if ok.any() else float("nan")
    return out


def rebuilt_parents(parents: Population, cl: Cloner, limit: int = 500) -> Population:
    """The representation's floor: (up to ``limit``) parents rebuilt from their own size-free
    fields on the embryo's mesh at their own lengths (what a cloner that reproduced every parent's
    field exactly would give), measured as clones are: on the clone level set (45³)."""
    emb = cl.embryo
    L = parents.dna.matrix(["a", "b", "c"])[:limit]
    rows = []
    for rho, lengths in zip(emb.rho_[:limit], L):
        shape = emb.field_shape(rho, lengths, levelset_resolution=cl.settings.levelset_resolution,
                                levelset_padding=cl.settings.levelset_padding)
        shape.levelset  # noqa: B018 - measured on its level set, as the clones are
        measured = {}
        for desc in cl.descriptors:
            if not desc.vectors:
                measured.update({c: float(v) for c, v in desc.compute(shape).items() if c in desc.columns})
        rows.append(shape.with_meta(descriptors=measured))
    return Population(shapes=[], dna=dna_from_meta(rows), name="rebuilt parents")


def floor_table(parents: Population, rebuilt: Population) -> dict:
    """Per descriptor: mean and std error (%) of the rebuilt parents against the same parents, and
    the median of the paired relative difference."""
    out = {}
    n = len(rebuilt.dna)
    print(f"floor of the representation: {n} parents rebuilt from their own fields on the embryo mesh, measured as clones")
    print(f"{'descriptor':22s} {'parents':>17s} {'rebuilt':>17s} {'mean err %':>10s} {'std err %':>9s} {'paired median %':>15s}")
    for c in COMPARED:
        if c not in rebuilt.dna.columns or c not in parents.dna.columns:
            continue
        p, r = np.asarray(parents.dna[c], float)[:n], np.asarray(rebuilt.dna[c], float)
        f = {"mean_err_pct": 100 * abs(r.mean() / p.mean() - 1), "std_err_pct": 100 * abs(r.std(ddof=1) / p.std(ddof=1) - 1),
             "paired_median_pct": 100 * float(np.median(r / p - 1))}
        out[c] = f
        print(f"{c:22s} {p.mean():8.4f}±{p.std(ddof=1):<8.4f} {r.mean():8.4f}±{r.std(ddof=1):<8.4f} {f['mean_err_pct']:10.2f} "
              f"{f['std_err_pct']:9.2f} {f['paired_median_pct']:+15.2f}")
    return out


def signed_check_errors(clones: Population) -> dict[str, dict[str, float]]:
    """Per descriptor check, the accepted clones' signed relative error (value / target - 1) in %:
    mean (a check window the attempts fill unevenly biases the clones by it), its standard error,
    and its correlation with each clone's roundness (it adds to that correlation)."""
    out: dict[str, dict[str, float]] = {}
    names = {k for s in clones.shapes for k in s.meta.get("checks", {}) if k.startswith("descriptor:")}
    for name in sorted(names):
        col = name.split(":", 1)[1]
        rows = [(s.meta["checks"][name][col], s.meta["checks"][name]["ref_" + col], s.meta["descriptors"].get("roundness", np.nan))
                for s in clones.shapes if name in s.meta.get("checks", {})]
        v, ref, rnd = np.array(rows).T
        e = 100.0 * (v / ref - 1.0)
        out[col] = {"signed_error_mean_pct": float(e.mean()), "signed_error_se_pct": float(e.std(ddof=1) / np.sqrt(len(e))),
                    "signed_error_corr_roundness": float(np.corrcoef(e, rnd)[0, 1]) if np.all(np.isfinite(rnd)) else float("nan")}
        print(f"check {name}: clones' signed error {out[col]['signed_error_mean_pct']:+.4f} % "
              f"(se {out[col]['signed_error_se_pct']:.4f}), its correlation with roundness "
              f"{out[col]['signed_error_corr_roundness']:+.3f}")
    return out


def polish_misses(targets_dna, clones_dna, column: str = "roundness") -> dict[str, float]:
    """The clones' miss of their polish target (measured - target, absolute), its spread, the
    share of clones beyond the polisher's reach (|miss| > 0.0051: unreached at tolerance 0.005),
    and its correlation with the targets of the column itself and of elongation: a miss that
    grows with a column moves that column's correlation with ``column`` (measured on 2000
    synthetic parents: corr -0.18 with elongation moved elongation~roundness -0.16 -> -0.22).
    Rows: one clone each, in one order (as :func:`correlations_against_targets`)."""
    if column not in targets_dna.columns or column not in clones_dna.columns or len(clones_dna) < 3:
        return {}
    v, t = np.asarray(clones_dna[column], float), np.asarray(targets_dna[column], float)
    e = np.asarray(targets_dna["elongation"], float) if "elongation" in targets_dna.columns else np.full(len(t), np.nan)
    m = v - t
    out = {"miss_mean": float(m.mean()), "miss_sd": float(m.std(ddof=1)), "beyond_0.0051_share": float(np.mean(np.abs(m) > 0.0051)),
           "miss_corr_target": float(np.corrcoef(m, t)[0, 1])}
    if np.all(np.isfinite(e)):
        out["miss_corr_elongation_target"] = float(np.corrcoef(m, e)[0, 1])
    print(f"polish {column}: clones' miss {out['miss_mean']:+.5f} (sd {out['miss_sd']:.5f}), beyond 0.0051 "
          f"{out['beyond_0.0051_share']:.1%}; its correlation with the target {out['miss_corr_target']:+.2f}"
          + (f", with the elongation target {out['miss_corr_elongation_target']:+.2f}" if "miss_corr_elongation_target" in out else ""))
    return out


def correlations_against_targets(parents_dna, targets_dna, clones_dna, columns=COMPARED) -> dict:
    """A correlation change split in two: the clones' sampled targets against the parents (the
    sampler, and the noise of drawing that many targets) and the clones against their own targets
    (the chain: embryo, polish and checks; paired, so nearly free of that noise). Over the columns
    that the parents, the targets and the clones all hold (rows: one clone each, in one order)."""
    cols = [c for c in columns if c in parents_dna.columns and c in targets_dna.columns and c in clones_dna.columns]
    T, C = targets_dna.matrix(cols), clones_dna.matrix(cols)
    keep = np.all(np.isfinite(T), axis=1) & np.all(np.isfinite(C), axis=1)
    if len(cols) < 2 or keep.sum() < 3:
        return {}
    rp, rt, rc = (np.corrcoef(M, rowvar=False) for M in (parents_dna.matrix(cols), T[keep], C[keep]))
    iu = np.triu_indices(len(cols), 1)
    out = {"columns": cols, "targets_max_corr_diff": float(np.abs(rt - rp)[iu].max()),
           "chain_max_corr_diff": float(np.abs(rc - rt)[iu].max()),
           "targets_corr_pairs_over_limit": int(np.sum(np.abs(rt - rp)[iu] > CORR_LIMIT)),
           "chain_corr_pairs_over_limit": int(np.sum(np.abs(rc - rt)[iu] > CORR_LIMIT))}
    worst = np.argsort(-np.abs(rc - rt)[iu])[:3]
    out["chain_worst_pairs"] = [f"{cols[iu[0][k]]}~{cols[iu[1][k]]} {rp[iu][k]:+.3f} / {rt[iu][k]:+.3f} / {rc[iu][k]:+.3f}"
                                for k in worst]
    print(f"correlations over {len(cols)} targeted columns: targets against parents max change {out['targets_max_corr_diff']:.3f} "
          f"({out['targets_corr_pairs_over_limit']} pairs > {CORR_LIMIT}), clones against their targets "
          f"{out['chain_max_corr_diff']:.3f} ({out['chain_corr_pairs_over_limit']} pairs); the chain's largest (parents / "
          f"targets / clones): " + "; ".join(out["chain_worst_pairs"]))
    return out


# -- clones in ranges: a population too large for one session, grown range by range ---------
def package_versions() -> dict[str, str]:
    from importlib.metadata import version

    return {p: version(p) for p in ("numpy", "scipy", "trimesh", "numba", "manifold3d", "open3d")}


def targets_path(clones_csv: Path) -> Path:
    """The targets' table of a saved range: ``synthetic_targets_...`` beside ``synthetic_clones_...``."""
    return clones_csv.with_name(clones_csv.name.replace("_clones_", "_targets_", 1))


def save_clone_range(path_stem: Path, run, cl: Cloner, args) -> Path:
    """The range's clones as a DNA table (``STEM.csv``, exact floats) beside ``STEM.json``: the
    chain's configuration, the range, the timing, the package versions and the DNA of clone 0 (the
    sentinel: cloned again when the range does not start there), by which :func:`merge_clone_ranges`
    knows that every range came from the same fitted chain."""
    dna = run.population.dna
    first = run.population.shapes[0] if args.first_clone == 0 else cl.clone(1, seed=args.seed, progress=False).population.shapes[0]
    sentinel = {k: first.meta["descriptors"][k] for k in sorted(first.meta["descriptors"])}
    csv_path = dna.to_csv(path_stem.with_suffix(".csv"))
    # each clone's targets, for the correlation split of merged ranges (another prefix: a glob of the clones' tables misses it)
    dna_from_meta(run.population.shapes, "targets", units=dna.units).to_csv(targets_path(csv_path))
    s = run.summary()
    info = {"config": args.chain_config, "first_clone": args.first_clone, "clones": len(dna), "ids": [dna.ids[0], dna.ids[-1]],
            "seconds": s["seconds"], "attempts": s["attempts"], "workers": args.workers, "kept_nearest": s["kept_nearest"],
            "polish_target_unreached": s["polish_target_unreached"], "sentinel_clone_0": sentinel,
            "packages": package_versions(), **machine()}
    path_stem.with_suffix(".json").write_text(json.dumps(info, indent=1, sort_keys=True))
    print(f"wrote clones {args.first_clone}..{args.first_clone + len(dna) - 1} to {csv_path}")
    return csv_path


def merge_clone_ranges(paths: list[str], chain_config: dict):
    """(DNA of all the ranges' clones in index order, summary): refuses ranges whose chain
    configuration differs from this run's, whose sentinel clone 0 differs (another fitted chain:
    other code or packages), or whose clone indices overlap, naming the file."""
    from shapeclone.errors import InputError
    from shapeclone.population import DNA

    parts, seen, ref = [], set(), None
    for p in paths:
        stem = Path(p).with_suffix("")
        meta_path = stem.with_suffix(".json")
        if not meta_path.exists():
            raise InputError(f"{p}: no {meta_path.name} beside it (written with the range by --save-clones)")
        info = json.loads(meta_path.read_text())
        diff = sorted(k for k in set(info["config"]) | set(chain_config) if info["config"].get(k) != chain_config.get(k))
        if diff:
            raise InputError(f"{meta_path}: made by another chain; differing settings: " +
                             ", ".join(f"{k} = {info['config'].get(k)!r} (this run: {chain_config.get(k)!r})" for k in diff))
        if ref is None:
            ref = (meta_path, info["sentinel_clone_0"])
        elif info["sentinel_clone_0"] != ref[1]:
            raise InputError(f"{meta_path}: its clone 0 differs from that of {ref[0]} (packages {info['packages']}): not the "
                             f"same fitted chain, so its clones are not those of one run")
        dna = DNA.from_csv(Path(p))
        overlap = seen & set(dna.ids)
        if overlap:
            raise InputError(f"{p}: clones {sorted(overlap)[:3]} are in an earlier range too")
        seen |= set(dna.ids)
        parts.append((dna, dict(info, path=str(p))))
    parts.sort(key=lambda x: x[1]["first_clone"])
    def concatenated(tables: list) -> DNA:  # the columns all tables hold, rows one after another
        names = [n for n in tables[0].names if all(n in t.names for t in tables)]
        return DNA({n: np.concatenate([t[n] for t in tables]) for n in names}, tables[0].units,
                   ids=[i for t in tables for i in t.ids])

    merged = concatenated([d for d, _ in parts])
    # the targets, when every range has its table (ranges saved before 2026-12-15 have none)
    tables = [targets_path(Path(i["path"])) for _, i in parts]
    targets = None
    if all(t.exists() for t in tables):
        tds = [DNA.from_csv(t) for t in tables]
        for t, td, (d, info) in zip(tables, tds, parts):
            if list(td.ids) != list(d.ids):
                raise InputError(f"{t}: its clones are not those of {info['path']}")
        targets = concatenated(tds)
    n, attempts = len(merged), sum(i["attempts"] for _, i in parts)
    workers = sorted({i["workers"] for _, i in parts})
    summary = {"ranges": [f"{i['ids'][0]}..{i['ids'][1]}" for _, i in parts], "acceptance_rate": n / attempts,
               "ms_per_clone": 1000.0 * sum(i["seconds"] for _, i in parts) / n,  # wall, the ranges one after another
               "workers": workers[0] if len(workers) == 1 else workers, "kept_nearest": sum(i["kept_nearest"] for _, i in parts),
               "polish_target_unreached": sum(i["polish_target_unreached"] for _, i in parts), "targets": targets}
    return merged, summary


def run_case(name: str, parents, n_clones: int, args, rng) -> dict:
    t = time.perf_counter()
    parents = at_clone_resolution(parents)
    # (merging compares DNA only: the node radii, which only the embryo's fit needs, are skipped)
    measure(parents, [n for n in PARENT_DESCRIPTORS if n != "node_radii" or not args.merge], mesh=args.mesh)
    t_measure = time.perf_counter() - t
    if args.merge:  # the figures of ranges cloned earlier (--save-clones), nothing cloned now
        dna, summary = merge_clone_ranges(args.merge, args.chain_config)
        res = compare(parents.dna, dna, COMPARED, args.resamples, rng)
        res.update({"n_parents": len(parents), "n_clones": len(dna), "acceptance_rate": summary["acceptance_rate"],
                    "ms_per_clone": summary["ms_per_clone"], "workers": summary["workers"],
                    "measure_parents_s": t_measure, "polish_target_unreached": summary["polish_target_unreached"],
                    "kept_nearest": summary["kept_nearest"], "rejections": {}, "merged_ranges": summary["ranges"],
                    "sampler_bandwidth": None})
        if summary["targets"] is not None:
            res["polish_misses"] = polish_misses(summary["targets"], dna)
            res["correlation_split"] = correlations_against_targets(parents.dna, summary["targets"], dna)
        print_table(name + f" (merged ranges {', '.join(summary['ranges'])})", res)
        return res
    cl = chain(args.sampler, args.qc_mode, args.tolerance, n_clones, prune=args.prune, baseline=args.baseline,
               candidates=args.candidates, condition_bandwidth=args.condition_bandwidth,
               condition_on=args.condition_on, attempts_per_target=args.attempts_per_target,
               require_polish_target=args.require_polish_target, copula_columns=args.copula_columns,
               condition_draw=args.condition_draw, condition_prior_parents=args.condition_prior_parents,
               condition_min_parents=args.condition_min_parents,
               condition_bandwidth_select=args.condition_bandwidth_select,
               match_volume_surface=not args.no_match_volume_surface, max_detail_gain=args.max_detail_gain,
               detail_modes=args.detail_modes, polish_params=dict(args.polish_param),
               radius_frame=args.radius_frame, sampler_params=dict(args.sampler_param),
               embryo_params=dict(args.embryo_param), checks=args.check,
               max_attempts_per_clone=args.max_attempts_per_clone,
               unreached_patience=args.unreached_patience, mesh=args.mesh,
               exhausted_targets=args.exhausted_targets).fit(parents)
    if args.acceptance_attempts:
        acc = acceptance_by_target(cl, args.acceptance_attempts, args.seed)
        print(f"\n== {name}: acceptance by target quartile ({args.acceptance_attempts} attempts) ==")
        for col in "abc":
            print(f"{col}: " + " ".join(f"{acc[f'{col}_quartile{k}_acceptance']:.1%}" for k in range(1, 5)) +
                  f"   accepted/all targets: mean {acc[f'{col}_accepted_over_all_mean']:.3f}, std {acc[f'{col}_accepted_over_all_std']:.3f}")
        if not n_clones:
            return {"acceptance_by_target": acc}
    run = cl.clone(n_clones, seed=args.seed, workers=args.workers, progress=not args.quiet, start=args.first_clone)
    if args.save_clones:
        case = "snow" if name.startswith("real") else "synthetic"
        last = args.first_clone + len(run.population) - 1
        save_clone_range(Path(args.save_clones) / f"{case}_clones_{args.first_clone:06d}-{last:06d}", run, cl, args)
    res = compare(parents.dna, run.population.dna, COMPARED, args.resamples, rng)
    s = run.summary()
    res["selection"] = {r["target"]: r for r in run.selection()}
    res["check_errors"] = signed_check_errors(run.population)
    targets = dna_from_meta(run.population.shapes, "targets")  # rows in the clones' order
    res["polish_misses"] = polish_misses(targets, run.population.dna)
    res["correlation_split"] = correlations_against_targets(parents.dna, targets, run.population.dna)
    res.update({"n_parents": len(parents), "n_clones": len(run.population), "acceptance_rate": s["acceptance_rate"],
                "ms_per_clone": s["ms_per_clone"], "workers": args.workers, "measure_parents_s": t_measure,
                "polish_target_unreached": s["polish_target_unreached"], "kept_nearest": s["kept_nearest"],
                "rejections": s["rejections"],
                "sampler_bandwidth": getattr(cl.sampler.params, "bandwidth", None)})
    if args.acceptance_attempts:
        res["acceptance_by_target"] = acc
    if getattr(cl.embryo.params, "condition_bandwidth_select", "fixed") == "cross_validated":
        cols = tuple(c for c in cl.embryo.condition_features_ if c in cl.sampler.sample(1, np.random.default_rng(0)))
        res["condition_bandwidth_cv"] = cl.embryo.bandwidth_for(cols)  # inf: no conditioning
        print(f"cross-validated conditioning bandwidth on {', '.join(cols)}: {res['condition_bandwidth_cv']}")
    print_table(name, res)
    if not args.no_floor:
        res["floor"] = floor_table(parents, rebuilt_parents(parents, cl))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--snow-clones", type=int, default=300, help="clones of the real snow.tif parents (0: skip)")
    ap.add_argument("--synthetic-parents", type=int, default=2000, help="synthetic parents (0: skip the synthetic case)")
    ap.add_argument("--clones", type=int, default=10000, help="clones of the synthetic parents")
    ap.add_argument("--sampler", default="gaussian_copula", choices=["gaussian_copula", "gsc_histogram"])
    ap.add_argument("--qc-mode", default="target", choices=["target", "conditional"])
    ap.add_argument("--tolerance", type=float, default=0.01)
    ap.add_argument("--prune", action="store_true", help="the polisher's V/A pruning (off by default since the level set "
                    "became cheap)")
    ap.add_argument("--no-match-volume-surface", action="store_true", help="the polisher without its detail gain to the "
                    "target V/A (the V/A check alone selects, as before 2026-12-15)")
    ap.add_argument("--max-detail-gain", type=float, default=None, help="the polisher's max_detail_gain (default: the polisher's)")
    ap.add_argument("--polish-param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                    type=str, help="any other polisher parameter (repeatable; the value as YAML, e.g. sharper_siblings 0)")
    ap.add_argument("--sampler-param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                    type=str, help="any other sampler parameter (repeatable; the value as YAML, e.g. bandwidth 0.5)")
    ap.add_argument("--embryo-param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                    type=str, help="any other embryo parameter (repeatable; the value as YAML, e.g. condition_roundness on_mesh)")
    ap.add_argument("--detail-modes", type=int, default=None, help="the polisher's detail_modes (default: the polisher's)")
    ap.add_argument("--baseline", action="store_true", help="the chain before target-conditioned radius fields and "
                    "post-polish length keeping (embryo condition_on=[], polisher keep_lengths=False)")
    ap.add_argument("--acceptance-attempts", type=int, default=0, help="before cloning, this many single attempts to "
                    "report acceptance per quartile of the target a, b, c (0: skip)")
    ap.add_argument("--candidates", type=int, default=64, help="embryo radius fields drawn per attempt")
    ap.add_argument("--condition-bandwidth", type=float, default=None, help="embryo condition_bandwidth (default: the embryo's)")
    ap.add_argument("--condition-on", nargs="*", default=None, help="embryo condition_on columns (default: the embryo's)")
    ap.add_argument("--condition-draw", default=None, choices=["kernel", "banded"], help="embryo condition_draw (default: the "
                    "embryo's)")
    ap.add_argument("--condition-bandwidth-select", default=None, choices=["fixed", "cross_validated"],
                    help="embryo condition_bandwidth_select (default: the embryo's)")
    ap.add_argument("--condition-min-parents", type=float, default=None, help="embryo condition_min_parents (default: the "
                    "embryo's)")
    ap.add_argument("--condition-prior-parents", type=float, default=None, help="embryo condition_prior_parents (default: the "
                    "embryo's)")
    ap.add_argument("--radius-frame", choices=["affine", "radial"], default=None, help="embryo radius_frame (default: the "
                    "embryo's, affine)")
    ap.add_argument("--attempts-per-target", type=int, default=1, help="candidates grown per sampled target set before "
                    "new targets are drawn (clone.attempts_per_target; 1 = the thesis)")
    ap.add_argument("--require-polish-target", action="store_true", help="reject clones whose polish missed its target "
                    "(clone.require_polish_target)")
    ap.add_argument("--mesh", type=lambda v: tuple(int(x) for x in v.lower().split("x")), default=(28, 18), metavar="AxP",
                    help="the embryo's spherical mesh, azimuthal x polar zones (default 28x18, the thesis's); the parents' node "
                    "radii are measured on it")
    ap.add_argument("--unreached-patience", type=int, default=0, help="with --require-polish-target: after this many misses "
                    "on one target set keep the nearest that passed the checks (clone.unreached_patience; 0 = off)")
    ap.add_argument("--exhausted-targets", default="redraw", choices=["redraw", "keep_nearest"],
                    help="clone.exhausted_targets: after attempts_per_target rejections of one target set, draw new "
                         "targets or keep its nearest attempt")
    ap.add_argument("--copula-columns", nargs="+", default=None, help="gaussian_copula columns (default: the sampler's)")
    ap.add_argument("--check", nargs=2, action="append", default=[], metavar=("DESCRIPTOR", "TOLERANCE"),
                    help="a descriptor quality control on the clone's own target (relative tolerance; the sampler must "
                         "draw its column, see --copula-columns); repeatable")
    ap.add_argument("--max-attempts-per-clone", type=int, default=1000, help="clone.max_attempts_per_clone")
    ap.add_argument("--first-clone", type=int, default=0, help="index of the first clone: clones K .. K+n-1 are those of "
                    "a run of K+n clones (with --save-clones, a large population is made range by range)")
    ap.add_argument("--save-clones", default=None, metavar="DIR", help="write the clones' DNA table and the range's record "
                    "to DIR (CASE_clones_FIRST-LAST.csv / .json)")
    ap.add_argument("--merge", nargs="+", default=None, metavar="CSV", help="clone nothing: the figures of these saved "
                    "ranges together (the chain's switches must be those they were made with)")
    ap.add_argument("--no-floor", action="store_true", help="skip the floor of the representation (500 parents rebuilt "
                    "from their own fields; the same for every range of one chain)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--resamples", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2018)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "clone_accuracy.json"))
    args = ap.parse_args()
    import yaml

    args.polish_param = [(k, yaml.safe_load(v)) for k, v in args.polish_param]
    args.sampler_param = [(k, yaml.safe_load(v)) for k, v in args.sampler_param]
    args.embryo_param = [(k, yaml.safe_load(v)) for k, v in args.embryo_param]
    args.check = [(d, float(t)) for d, t in args.check]
    rng = np.random.default_rng(args.seed)
    out: dict = {"config_sampler": args.sampler, "config_qc_mode": args.qc_mode, "config_qc_tolerance": args.tolerance,
                 "config_mesh": f"{args.mesh[0]}x({args.mesh[1]}+2)", "config_levelset_resolution": 45, "config_seed": args.seed,
                 "config_resamples": args.resamples, "config_workers": args.workers,
                 "config_polisher_prune": args.prune, "config_polisher_match_volume_surface": not args.no_match_volume_surface,
                 "config_polisher_max_detail_gain": args.max_detail_gain, "config_polisher_params": dict(args.polish_param), "config_sampler_params": dict(args.sampler_param), "config_embryo_params": dict(args.embryo_param), "config_polisher_detail_modes": args.detail_modes, "config_baseline": args.baseline,
                 "config_candidates": args.candidates, "config_condition_bandwidth": args.condition_bandwidth,
                 "config_condition_on": args.condition_on, "config_condition_draw": args.condition_draw,
                 "config_condition_prior_parents": args.condition_prior_parents,
                 "config_condition_min_parents": args.condition_min_parents,
                 "config_condition_bandwidth_select": args.condition_bandwidth_select, "config_attempts_per_target": args.attempts_per_target,
                 "config_require_polish_target": args.require_polish_target,
                 "config_unreached_patience": args.unreached_patience, "config_exhausted_targets": args.exhausted_targets, "config_copula_columns": args.copula_columns,
                 "config_checks": [f"{d} {t:g}" for d, t in args.check], "config_max_attempts_per_clone": args.max_attempts_per_clone,
                 **machine()}
    # the settings that make the clones (not how many, which ones, or how fast): saved ranges must share them
    args.chain_config = {k: v for k, v in out.items() if k.startswith("config_") and k not in (
        "config_workers", "config_resamples")} | {"config_synthetic_parents": args.synthetic_parents}
    if args.merge and args.snow_clones and args.synthetic_parents:
        ap.error("--merge: choose one case (--snow-clones 0 or --synthetic-parents 0)")
    cases = {}
    if args.snow_clones or args.acceptance_attempts:
        cases["snow"] = run_case("real parents: snow.tif", snow_parents(), args.snow_clones, args, rng)
    if args.synthetic_parents:
        cases["synthetic"] = run_case(f"synthetic spherical-harmonic parents ({args.synthetic_parents})",
                                      synthetic_parents(args.synthetic_parents, args.seed), args.clones, args, rng)
    for case, res in cases.items():  # flat keys with units
        for k, v in res.get("acceptance_by_target", {}).items():
            out[f"{case}_attempts_{k}"] = v
        if "rows" not in res:
            continue
        out[f"{case}_n_parents"] = res["n_parents"]
        out[f"{case}_n_clones"] = res["n_clones"]
        out[f"{case}_acceptance_rate"] = res["acceptance_rate"]
        out[f"{case}_ms_per_clone"] = res["ms_per_clone"]
        out[f"{case}_max_corr_diff"] = res["max_corr_diff"]
        out[f"{case}_noise95_max_corr_diff"] = res["noise95_max_corr_diff"]
        out[f"{case}_noise95_2s_max_corr_diff"] = res["noise95_2s_max_corr_diff"]
        out[f"{case}_max_corr_pair"] = res.get("max_corr_pair")
        for k in ("corr_pairs_over_limit", "corr_pairs_over_limit_names", "noise95_corr_pairs_over_limit",
                  "noise95_2s_corr_pairs_over_limit"):
            out[f"{case}_{k}"] = res[k]
        out[f"{case}_polish_target_unreached"] = res["polish_target_unreached"]
        out[f"{case}_kept_nearest"] = res["kept_nearest"]
        if "merged_ranges" in res:
            out[f"{case}_merged_ranges"] = res["merged_ranges"]
        out[f"config_{case}_sampler_bandwidth"] = res["sampler_bandwidth"]
        for c, r in res["rows"].items():
            for k, v in r.items():
                out[f"{case}_{c}_{k}"] = v
        for k, g in res.get("gradation", {}).items():  # D10 ... Cc of equivalent_diameter, by count
            for kind, v in g.items():
                out[f"{case}_gradation_{k}_{kind}"] = v
        for c, r in res.get("floor", {}).items():  # parents rebuilt from their own fields
            for k, v in r.items():
                out[f"{case}_floor_{c}_{k}"] = v
        for c, r in res.get("check_errors", {}).items():  # where in the checks' windows the clones sit
            for k, v in r.items():
                out[f"{case}_check_{c}_{k}"] = v
        for k, v in res.get("correlation_split", {}).items():  # the correlation change: sampler vs chain
            if k != "columns":
                out[f"{case}_correlation_{k}"] = v
        for k, v in res.get("polish_misses", {}).items():  # the clones' miss of their roundness target
            out[f"{case}_polish_roundness_{k}"] = v
        for c, r in res.get("selection", {}).items():  # the checks' selection of targets
            for k in ("mean_shift_pct", "std_ratio", "acceptance_q1", "acceptance_q4"):
                out[f"{case}_target_{c}_{k}"] = r[k]
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1, sort_keys=True))
    print(f"\nwrote {args.output}")


if __name__ == "__main__":
    from shapeclone.errors import InputError

    try:
        main()
    except InputError as exc:  # e.g. --merge of ranges made by another chain
        sys.exit(f"clone_accuracy.py: {exc}")
