"""Time to turn the bundled real scan into parents, and to store and read them back.

Stages timed (median of N repetitions, one process): reading + segmenting the scan (XRCTSource,
its own timers), meshing + native signed distance per grain, re-gridding the parents on the
clones' 45³ grid (what the pipeline measures), and writing / reading the HDF5 store.
Run: nice .venv/bin/python benchmarks/sources_load.py [repetitions]
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from grains.sources.xrct import XRCTSource
from shapeclone.io.store import StoreWriter, read_shapes
from shapeclone.pipeline import machine, versions

OUT = Path(__file__).resolve().parent / "results" / "sources_load.json"


def main(reps: int = 3) -> dict:
    load, seg, mesh, grid, write, read = [], [], [], [], [], []
    n = 0
    for _ in range(reps):
        t0 = time.perf_counter()
        pop = XRCTSource().load()
        load.append(time.perf_counter() - t0)
        seg.append(pop.report["seconds_segmentation"])
        mesh.append(pop.report["seconds_meshing"])
        n = len(pop.shapes)
        t0 = time.perf_counter()
        pop.on_grid(45, 2)
        grid.append(time.perf_counter() - t0)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "parents.h5"
            t0 = time.perf_counter()
            with StoreWriter(path) as w:
                for s in pop.shapes:
                    w.append(s)
            write.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            read_shapes(path)
            read.append(time.perf_counter() - t0)
    med = statistics.median
    result = {
        "grains": n,
        "repetitions": reps,
        "s_load_snow": med(load),
        "s_segmentation_snow": med(seg),
        "s_meshing_and_native_sdf_snow": med(mesh),
        "ms_per_grain_mesh_and_native_sdf": 1000 * med(mesh) / n,
        "ms_per_grain_regrid_45": 1000 * med(grid) / n,
        "ms_per_grain_store_write": 1000 * med(write) / n,
        "ms_per_grain_store_read": 1000 * med(read) / n,
        "config_source": "xrct defaults on the bundled snow.tif",
        "machine": machine(),
        "versions": versions(),
    }
    print(f"{'stage':<40}{'median':>12}")
    for k, v in result.items():
        if k.startswith(("s_", "ms_")):
            print(f"{k:<40}{v:>12.2f}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
