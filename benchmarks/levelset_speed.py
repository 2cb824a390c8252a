"""Time per 45³ grid of the mesh -> signed distance kernels on real snow grains, and their accuracy.

shapeclone's compiled kernel (method "exact" and "banded", shapeclone.geometry.distance) against
open3d's RaycastingScene.compute_signed_distance (float32; skipped where open3d cannot be
imported: pip install ".[open3d]") and trimesh's exact proximity.signed_distance (timed on
``--trimesh-points`` nodes per grain and scaled to the grid, it takes minutes per grid).
Max abs differences are in grid spacings, against trimesh on those nodes.
Run: nice .venv/bin/python benchmarks/levelset_speed.py [--grains 10] [--trimesh-points 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import trimesh

from grains.sources.xrct import XRCTSource
from shapeclone import provenance
from shapeclone.geometry.levelset import banded_signed_distance, fit_grid, grid_points


def _median_ms(fn, repeat: int = 3) -> tuple[float, np.ndarray]:
    out = fn()  # compile / warm
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times)), out


def _open3d():
    try:
        import open3d

        return open3d
    except Exception:  # ImportError, or OSError for a missing libusb
        return None


def measure(mesh: trimesh.Trimesh, o3d, n_ref: int, rng: np.random.Generator) -> dict:
    origin, spacing, shape = fit_grid(mesh.bounds, 45, 2)
    pts = grid_points(origin, spacing, shape)
    row = {}
    row["kernel_exact_ms"], exact = _median_ms(
        lambda: banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape, exact=True)
    )
    row["kernel_banded_ms"], banded = _median_ms(
        lambda: banded_signed_distance(mesh.vertices, mesh.faces, origin, spacing, shape)
    )
    flat = rng.choice(pts.shape[0], n_ref, replace=False)
    t = time.perf_counter()
    ref = -trimesh.proximity.signed_distance(mesh, pts[flat])  # trimesh: positive inside
    row["trimesh_ms"] = 1e3 * (time.perf_counter() - t) * pts.shape[0] / n_ref
    near = np.abs(ref) < 1.5 * spacing
    row["kernel_exact_vs_trimesh_max_abs_diff_spacings"] = float(np.abs(exact.ravel()[flat] - ref).max() / spacing)
    row["kernel_banded_vs_trimesh_near_max_abs_diff_spacings"] = float(np.abs(banded.ravel()[flat] - ref)[near].max() / spacing)
    if o3d is not None:

        def o3d_sdf():
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
            )
            return scene.compute_signed_distance(o3d.core.Tensor(pts.astype(np.float32)), nsamples=3).numpy().reshape(shape)

        row["open3d_ms"], phi3 = _median_ms(o3d_sdf)
        row["open3d_vs_trimesh_max_abs_diff_spacings"] = float(np.abs(phi3.ravel()[flat] - ref).max() / spacing)
        row["kernel_exact_vs_open3d_max_abs_diff_spacings"] = float(np.abs(exact - phi3).max() / spacing)
        row["kernel_exact_vs_open3d_sign_differences"] = int(np.sum((exact < 0) != (phi3 < 0)))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=10)
    ap.add_argument("--trimesh-points", type=int, default=2000)
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    o3d = _open3d()
    rng = np.random.default_rng(0)
    shapes = XRCTSource().load().shapes[: args.grains]
    rows = [measure(s.mesh, o3d, args.trimesh_points, rng) for s in shapes]
    keys = rows[0].keys()
    flat = {
        f"median_{k}" if k.endswith("_ms") else f"max_{k}": (
            float(np.median([r[k] for r in rows])) if k.endswith("_ms") else float(np.max([r[k] for r in rows]))
        )
        for k in keys
    }
    flat = {k.replace("_ms", "_ms_per_grid"): v for k, v in flat.items()}
    if o3d is not None:
        flat["ratio_open3d_to_kernel_exact"] = flat["median_open3d_ms_per_grid"] / flat["median_kernel_exact_ms_per_grid"]
    flat["ratio_trimesh_to_kernel_exact"] = flat["median_trimesh_ms_per_grid"] / flat["median_kernel_exact_ms_per_grid"]
    flat.update(
        {
            "config_grains": len(rows),
            "config_grid": "45^3",
            "config_trimesh_points_per_grain": args.trimesh_points,
            "config_open3d": o3d.__version__ if o3d is not None else "not importable",
            **{f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()},
            **{f"version_{k}": v for k, v in provenance.versions().items()},
        }
    )
    print(f"{'measure':58s} value")
    for k, v in flat.items():
        print(f"{k:58s} {v:.4g}" if isinstance(v, float) else f"{k:58s} {v}")
    out = Path(__file__).parent / "results" / "levelset_speed.json"
    out.write_text(json.dumps(flat, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
