"""Fuzzing the loaders: random and mutated YAML configs, --set items, CSV tables, TIFF scans, mesh files and HDF5 stores.

Each loader gets an equal share of ``--seconds``; hypothesis draws its inputs. An input a loader
refuses with a ShapeCloneError (a sentence naming the file, field or value) is a clear answer; any
other exception escaping it is a finding, printed with its input and kept in the JSON (each one
became a regression test in tests/test_bad_inputs.py and a fix).
Run: nice .venv/bin/python benchmarks/fuzz_loaders.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import signal
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from shapeclone import config, provenance
from shapeclone.errors import ShapeCloneError

RESULTS = Path(__file__).parent / "results" / "fuzz_loaders.json"
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True), st.text(max_size=12))
VALUES = st.recursive(
    SCALARS, lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=6), kids, max_size=3), max_leaves=6
)
YAML_PIECES = st.sampled_from(
    [
        "name: x\n",
        "clone:\n",
        "  count: ",
        "- ",
        "{",
        "}",
        "[",
        "]",
        ": ",
        "&a ",
        "*a ",
        "<<: ",
        "!!python/object ",
        "\t",
        "\n",
        "'",
        '"',
        "\xff",
        "\x00",
        "0x1F",
        "1e999",
        "~",
    ]
)


def default_data() -> dict[str, Any]:
    return yaml.safe_load(config.default_config_path().read_text())


def _paths(data: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _paths(v, (*prefix, i))
    return out


class Loaders:
    """One method per loader: ``NAME(draw)`` runs it on one input drawn with hypothesis's ``draw``."""

    def __init__(self, workdir: Path) -> None:
        self.work = workdir
        self.base = default_data()
        self.paths = _paths(self.base)[1:]
        self.store_bytes = self._tiny_store()

    def _tiny_store(self) -> bytes:
        from shapeclone.io.store import StoreWriter
        from shapeclone.testing import kit_shapes

        path = self.work / "tiny.h5"
        with StoreWriter(path, length_unit="mm", overwrite=True, attrs={"units": {"x": "L"}}) as w:
            for s in kit_shapes(2):
                w.append(s.on_grid(12, 1).with_meta(descriptors={"x": 1.0}))
        return path.read_bytes()

    def yaml_config(self, draw) -> None:
        """A random text or a default config with one value replaced, loaded and validated."""
        path = self.work / "fuzz.yaml"
        if draw(st.booleans()):
            path.write_bytes(
                "".join(draw(st.lists(YAML_PIECES | st.text(max_size=8), max_size=25))).encode("utf-8", "surrogatepass")
            )
        else:
            data = copy.deepcopy(self.base)
            where = draw(st.sampled_from(self.paths))
            node = data
            for p in where[:-1]:
                node = node[p]
            node[where[-1]] = draw(VALUES)
            path.write_text(yaml.safe_dump(data, allow_unicode=True))
        config.validate(config.read_yaml(path))

    def set_override(self, draw) -> None:
        """A random ``--set KEY=VALUE`` on the default config, then validated."""
        key = draw(st.sampled_from([".".join(map(str, p)) for p in self.paths]) | st.text(max_size=10))
        key = key + draw(st.sampled_from(["", ".x", ".0", "..", ".-1"]))
        value = draw(st.text(max_size=12) | YAML_PIECES | st.integers().map(str))
        config.validate(config.apply_overrides(self.base, [f"{key}={value}"]))

    def csv_table(self, draw) -> None:
        """A CSV of random headers (with and without units) and cells, read as compare reads a table."""
        from shapeclone.cli import _load_population_table

        cell = st.one_of(st.floats().map(repr), st.text(max_size=5), st.sampled_from(["", "nan", "inf", "-inf", "1e400", "0x10"]))
        header = draw(
            st.lists(st.text(max_size=8) | st.sampled_from(["id", "a [L]", "b [", "c]", "roundness [-]"]), min_size=0, max_size=5)
        )
        rows = draw(st.lists(st.lists(cell, max_size=6), max_size=6))
        text = "\n".join(",".join(r) for r in [header, *rows])
        path = self.work / "fuzz.csv"
        path.write_bytes(text.encode("utf-8", "surrogatepass") if draw(st.booleans()) else draw(st.binary(max_size=200)))
        _load_population_table(str(path))

    def tiff_scan(self, draw) -> None:
        """A random small array of a random dtype (NaN and inf among the floats) as a TIFF, segmented by the xrct source."""
        import tifffile

        from grains.sources.xrct import XRCTSource

        path = self.work / "fuzz.tif"
        if draw(st.integers(0, 4)) == 0:
            path.write_bytes(draw(st.binary(max_size=300)))
        else:
            shape = tuple(draw(st.lists(st.integers(1, 14), min_size=1, max_size=4)))
            dtype = draw(st.sampled_from([np.uint8, np.uint16, np.int16, np.float32, np.float64]))
            rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
            vol = (rng.random(shape) * 250).astype(dtype)
            if draw(st.booleans()):  # grains: bright balls inside a noisy 3-D volume
                shape = tuple(draw(st.lists(st.integers(12, 20), min_size=3, max_size=3)))
                vol = (rng.random(shape) * 60).astype(dtype)
                grid = np.indices(shape).transpose(1, 2, 3, 0)
                for _ in range(draw(st.integers(1, 3))):
                    radius = rng.uniform(2.0, 4.0)
                    centre = rng.uniform(radius + 1, np.array(shape) - radius - 2)
                    vol[np.linalg.norm(grid - centre, axis=-1) < radius] = dtype(200)
            if vol.dtype.kind == "f" and draw(st.booleans()):
                vol.flat[draw(st.integers(0, vol.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
            tifffile.imwrite(path, vol)
        XRCTSource(path=str(path), threshold=draw(st.sampled_from(["otsu", 100.0, -1.0, 1e30]))).load()

    def mesh_files(self, draw) -> None:
        """Random bytes or OBJ text with random vertices and faces, read by the mesh_folder source."""
        from grains.sources.meshes import MeshFolderSource

        folder = self.work / "meshes"
        folder.mkdir(exist_ok=True)
        for f in folder.iterdir():
            f.unlink()
        suffix = draw(st.sampled_from([".stl", ".obj", ".ply"]))
        if suffix == ".obj" and draw(st.booleans()):
            v = draw(st.lists(st.tuples(*[st.floats(-1e3, 1e3) | st.just(float("nan"))] * 3), max_size=8))
            faces = draw(st.lists(st.tuples(*[st.integers(-2, 10)] * 3), max_size=8))
            text = "".join(f"v {a} {b} {c}\n" for a, b, c in v) + "".join(f"f {a} {b} {c}\n" for a, b, c in faces)
            (folder / f"m{suffix}").write_text(text)
        else:
            (folder / f"m{suffix}").write_bytes(draw(st.binary(max_size=400)))
        MeshFolderSource(path=str(folder), skip_invalid=draw(st.booleans()), repair=False).load()

    def hdf5_store(self, draw) -> None:
        """A valid tiny store with bytes zeroed, flipped or cut, read as compare reads a store."""
        from shapeclone.io.store import read_population

        data = bytearray(self.store_bytes)
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, len(data) - 1))
            n = draw(st.integers(1, 4096))
            how = draw(st.sampled_from(["zero", "flip", "cut"]))
            if how == "cut":
                del data[at:]
                break
            data[at : at + n] = bytes(min(n, len(data) - at)) if how == "zero" else bytes(b ^ 0xFF for b in data[at : at + n])
        path = self.work / "fuzz.h5"
        path.write_bytes(bytes(data))
        in_child(lambda: read_population(path), INPUT_LIMIT_S / 2)  # libhdf5 can loop for ever in C, past any signal


def in_child(fn: Callable[[], Any], limit: float) -> None:
    """Run ``fn`` in a forked process; re-raise its exception here (as text), NoAnswer after ``limit`` seconds."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def run() -> None:
        try:
            fn()
            child.send(None)
        except ShapeCloneError as exc:
            child.send(("refused", str(exc)))
        except Exception as exc:
            where = traceback.extract_tb(exc.__traceback__)[-1]
            child.send((type(exc).__name__, f"{Path(where.filename).name}:{where.lineno}: {exc}"))

    proc = ctx.Process(target=run)
    proc.start()
    if not parent.poll(limit):
        proc.kill()
        proc.join()
        raise NoAnswer
    answer = parent.recv()
    proc.join()
    if answer is None:
        return
    if answer[0] == "refused":
        raise ShapeCloneError(answer[1])
    raise ChildError(f"{answer[0]} at {answer[1]}")


class ChildError(Exception):
    """An exception that escaped a loader in the forked process."""


class NoAnswer(BaseException):
    """An input the loader did not answer within INPUT_LIMIT_S (unbounded work is a finding too)."""


def _no_answer(signum: int, frame: Any) -> None:
    raise NoAnswer


#: the longest a loader may take on one input
INPUT_LIMIT_S = 10.0


def fuzz(name: str, loader: Callable, seconds: float) -> dict[str, Any]:
    """Run ``loader`` on hypothesis inputs for ``seconds``; count clear refusals, passes and findings."""
    tally = {"inputs": 0, "accepted": 0, "refused": 0, "findings": 0}
    findings: list[str] = []
    end = time.monotonic() + seconds

    @settings(max_examples=10, deadline=None, database=None, phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(st.data())
    def batch(data) -> None:
        tally["inputs"] += 1
        signal.setitimer(signal.ITIMER_REAL, INPUT_LIMIT_S)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                loader(data.draw)
            tally["accepted"] += 1
        except ShapeCloneError:
            tally["refused"] += 1
        except NoAnswer:
            tally["findings"] += 1
            findings.append(f"no answer within {INPUT_LIMIT_S:g} s (a loader looping or a libhdf5 read of a damaged file)")
        except Exception as exc:
            tally["findings"] += 1
            where = traceback.extract_tb(exc.__traceback__)[-1]
            key = f"{type(exc).__name__} at {Path(where.filename).name}:{where.lineno}"
            text = str(exc)
            if isinstance(exc, ChildError):  # "Type at file:line: message" from the forked process
                key, text = ":".join(text.split(":")[:2]), ":".join(text.split(":")[2:]).strip()
            if not any(f.startswith(key + ":") for f in findings):  # one example of each kind
                findings.append(f"{key}: {text[:160]}")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)

    while time.monotonic() < end:  # batches of inputs until the time is spent
        batch()
    tally["discarded"] = tally["inputs"] - tally["accepted"] - tally["refused"] - tally["findings"]  # hypothesis's overruns
    return {**tally, "finding_kinds": findings}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="total time, shared equally by the loaders")
    ap.add_argument("--output", default=str(RESULTS))
    ap.add_argument("--only", nargs="*", default=None, help="fuzz only these loaders")
    args = ap.parse_args()
    signal.signal(signal.SIGALRM, _no_answer)
    logging.disable(logging.WARNING)  # the sources' own warnings about skipped files
    names = args.only or ["yaml_config", "set_override", "csv_table", "tiff_scan", "mesh_files", "hdf5_store"]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        loaders = Loaders(Path(tmp))
        results = {n: fuzz(n, getattr(loaders, n), args.seconds / len(names)) for n in names}
    seconds = time.perf_counter() - t0
    print(f"{'loader':<14}{'inputs':>8}{'accepted':>10}{'refused':>9}{'findings':>10}")
    for n, r in results.items():
        print(f"{n:<14}{r['inputs']:>8}{r['accepted']:>10}{r['refused']:>9}{r['findings']:>10}")
        for f in r["finding_kinds"]:
            print(f"    {f}")
    record: dict[str, Any] = {
        "inputs_total": sum(r["inputs"] for r in results.values()),
        "findings_total": sum(r["findings"] for r in results.values()),
        "seconds": round(seconds, 1),
        "config_seconds_requested": args.seconds,
    }
    for n, r in results.items():
        for k in ("inputs", "accepted", "refused", "findings", "discarded"):
            record[f"{n}_{k}"] = r[k]
        record[f"{n}_finding_kinds"] = r["finding_kinds"]
    record.update({f"machine_{k}": v for k, v in {**provenance.machine(), **provenance.load()}.items()})
    record.update({f"version_{k}": v for k, v in provenance.versions().items()})
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(record, indent=1) + "\n")
    print(f"{record['inputs_total']} inputs, {record['findings_total']} findings in {seconds:.0f} s -> {args.output}")


if __name__ == "__main__":
    main()
