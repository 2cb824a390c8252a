"""What the driving process spends per clone, and what a clone takes on disk: the bounds of scale-out.

The driving process of a clone run receives every clone from the workers and commits it
(`StoreWriter.append`: one HDF5 shard, the level set gzipped, fsynced, renamed), and at the end
compacts the shards into one file. Its time per clone bounds the run at workers x (worker ms per
clone) / (driver ms per clone). Measured here on the clones of a finished run's store: median ms
per append with and without meshes, per clone of compaction, of unpickling a clone as it arrives,
the level set's gzip at levels 0 / 1 / 4 (the store's), one fsync, a shard built where the clone
is made; bytes per clone in the compacted store with and without meshes, and the bytes the driver
holds per clone until the run ends. Medians over the store's clones, each appended `--repeat` times.
Run: nice .venv/bin/shapeclone run --set clone.count=40 --set output=runs/c40 --no-progress
     nice .venv/bin/python benchmarks/clone_commit.py runs/c40/clones.h5
"""

from __future__ import annotations

import argparse
import io
import json
import os
import pickle
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from shapeclone import provenance
from shapeclone.io.store import StoreWriter, _write_shape, read_shapes


def _ms(samples: list[float]) -> float:
    return 1e3 * float(np.median(samples))


def commit_costs(shapes: list, folder: Path, with_mesh: bool, repeat: int) -> dict[str, float]:
    """Median ms per append and per clone of compaction, and the compacted store's bytes per clone."""
    appends, closes, sizes = [], [], []
    for r in range(repeat):
        path = folder / f"store-{with_mesh}-{r}.h5"
        w = StoreWriter(path, with_mesh=with_mesh)
        for i, s in enumerate(shapes):
            t0 = time.perf_counter()
            w.append(s, index=i)
            appends.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        w.close()
        closes.append((time.perf_counter() - t0) / len(shapes))
        sizes.append(path.stat().st_size / len(shapes))
        path.unlink()
    tag = "mesh" if with_mesh else "nomesh"
    return {
        f"append_{tag}_ms_median": _ms(appends),
        f"compact_{tag}_ms_per_clone": _ms(closes),
        f"store_{tag}_bytes_per_clone": float(np.median(sizes)),
    }


def levelset_costs(shapes: list, folder: Path) -> dict[str, float]:
    """The level set alone: ms and bytes of gzip at levels 0, 1, 4 (shuffled, as the store does), one fsync."""
    out: dict[str, float] = {}
    for level in (0, 1, 4):
        times, sizes = [], []
        with h5py.File(folder / f"ls{level}.h5", "w") as f:
            for i, s in enumerate(shapes):
                kw = {"compression": "gzip", "compression_opts": level, "shuffle": True} if level else {}
                t0 = time.perf_counter()
                d = f.create_dataset(f"ls{i}", data=s.levelset.values, **kw)
                f.flush()
                times.append(time.perf_counter() - t0)
                sizes.append(d.id.get_storage_size())
        out[f"levelset_gzip{level}_ms_median"] = _ms(times)
        out[f"levelset_gzip{level}_bytes_median"] = float(np.median(sizes))
    fsyncs = []
    for i in range(len(shapes)):
        p = folder / f"sync{i}"
        with open(p, "wb") as fh:
            fh.write(os.urandom(300_000))
            t0 = time.perf_counter()
            os.fsync(fh.fileno())
            fsyncs.append(time.perf_counter() - t0)
        p.unlink()
    out["fsync_300kB_ms_median"] = _ms(fsyncs)
    unpickle = []
    for s in shapes:
        blob = pickle.dumps(s)
        t0 = time.perf_counter()
        pickle.loads(blob)
        unpickle.append(time.perf_counter() - t0)
    out["unpickle_clone_ms_median"] = _ms(unpickle)
    return out


def worker_built_shards(shapes: list, folder: Path) -> dict[str, float]:
    """The shard made where the clone is (an HDF5 file image in memory, the store's own code), so the
    driving process only writes its bytes, fsyncs and renames: ms of each side, and the shard read back equal."""
    w = StoreWriter(folder / "image.h5")
    build, commit = [], []
    for i, s in enumerate(shapes):
        t0 = time.perf_counter()
        buf = io.BytesIO()
        with h5py.File(buf, "w") as f:
            w._header(f)
            _write_shape(f.create_group("shapes").create_group(str(s.meta["id"])), s, i, True)
        image = buf.getvalue()
        t1 = time.perf_counter()
        final = w.parts / f"{i:09d}.h5"
        tmp = final.with_suffix(".h5.tmp")
        with open(tmp, "wb") as fh:
            fh.write(image)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        commit.append(time.perf_counter() - t0 - (t1 - t0))
        build.append(t1 - t0)
    back = read_shapes(folder / "image.h5")
    same = all(np.array_equal(a.levelset.values, b.levelset.values) and a.meta == b.meta for a, b in zip(shapes, back))
    w.close()
    return {"image_build_ms_median": _ms(build), "image_commit_ms_median": _ms(commit), "image_reads_back_equal": bool(same)}


def driver_memory(shapes: list, copies: int = 25) -> dict[str, float]:
    """Bytes the driving process keeps per clone until the run ends: its DNA row and its accepted target row."""
    import tracemalloc

    from shapeclone.cloning import _DNARow

    blobs = [pickle.dumps({k: v for k, v in s.meta.items() if k != "vectors"}) for s in shapes] * copies
    tracemalloc.start()
    rows, accepted = [], []
    for i, b in enumerate(blobs):  # as a clone's record arrives: unpickled, then only the row kept
        rows.append(_DNARow(pickle.loads(b)))
        accepted.append({"clone": i, "attempt": rows[-1].attempts, "outcome": "accepted", **rows[-1].targets})
    held = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    return {"driver_row_bytes_per_clone": held / len(blobs)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("store", help="a finished run's clones.h5")
    ap.add_argument("--repeat", type=int, default=3, help="times each clone is appended")
    ap.add_argument("--output", default=str(Path(__file__).parent / "results" / "clone_commit.json"))
    args = ap.parse_args()
    shapes = read_shapes(args.store)
    res: dict = {"config_store": str(args.store), "config_clones": len(shapes), "config_repeat": args.repeat}
    res["config_levelset_shape"] = "x".join(map(str, shapes[0].levelset.values.shape))
    with tempfile.TemporaryDirectory(prefix="clone_commit-", dir=Path(args.store).parent) as tmp:
        for with_mesh in (True, False):
            res.update(commit_costs(shapes, Path(tmp), with_mesh, args.repeat))
        res.update(levelset_costs(shapes, Path(tmp)))
        res.update(worker_built_shards(shapes, Path(tmp)))
    res.update(driver_memory(shapes))
    res |= {f"machine_{k}": v for k, v in (provenance.machine() | provenance.load()).items()}
    res |= {f"version_{k}": v for k, v in provenance.versions().items()}
    print(f"{len(shapes)} clones of {args.store}, level sets {res['config_levelset_shape']}")
    for k, v in res.items():
        if k.endswith(("_ms_median", "_ms_per_clone", "_bytes_per_clone", "_bytes_median", "_equal")):
            print(f"  {k:36s} {v:12.2f}")
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(res, indent=1, sort_keys=True))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
