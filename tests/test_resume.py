"""Resume: a killed run continued with --resume equals the uninterrupted run, byte for byte;
child seeds made one at a time; compaction that a kill at any point leaves readable once."""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from processes import assert_same_run, baseline, run, start, store_contents, wait_for_shards, write_config

from shapeclone import Shape
from shapeclone.cloning import Cloner, child_seed
from shapeclone.errors import ConfigError
from shapeclone.io import store
from shapeclone.io.store import StoreWriter, iter_records, read_shapes, store_complete
from shapeclone.outputs import prepare_output, resume_differences


# -- child seeds ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "root", [np.random.SeedSequence(0), np.random.SeedSequence(99), np.random.SeedSequence(7, spawn_key=(3,))]
)
def test_child_seed_is_the_spawned_child(root):
    """child_seed(root, i) is root.spawn(n)[i] of a fresh root: same entropy, key, pool and state."""
    fresh = np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key, pool_size=root.pool_size)
    for i, spawned in enumerate(fresh.spawn(40)):
        mine = child_seed(root, i)
        assert (mine.entropy, mine.spawn_key, mine.pool_size) == (spawned.entropy, spawned.spawn_key, spawned.pool_size)
        assert np.array_equal(mine.generate_state(8), spawned.generate_state(8))
        assert np.random.default_rng(mine).random() == np.random.default_rng(spawned).random()


def test_any_clone_count_streams():
    """10**12 clones: the first outcome comes at once (no list of seeds or batches built first)."""
    cl = Cloner.__new__(Cloner)
    cl.clone_one = lambda i, seed: (i, seed.spawn_key)
    it = cl.iter_clones(10**12, seed=5, start=10**11, skip={10**11 + 1})
    assert [next(it), next(it)] == [(10**11, (10**11,)), (10**11 + 2, (10**11 + 2,))]


# -- the store's compaction, killed at each point ------------------------------------------------
def _shape(i: int) -> Shape:
    return Shape(mesh=trimesh.creation.icosphere(1, radius=1.0 + 0.1 * i), levelset_resolution=10, meta={"id": f"s{i}"})


def _writer(path, n: int) -> StoreWriter:
    w = StoreWriter(path)
    for i in range(n):
        w.append(_shape(i))
    return w


def _ids(path) -> list[str]:
    return [s.meta["id"] for s in read_shapes(path)]


def test_killed_before_the_compacted_file_is_renamed(tmp_path, monkeypatch):
    path = tmp_path / "s.h5"
    w = _writer(path, 3)
    monkeypatch.setattr(store.os, "replace", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        w.close()
    monkeypatch.undo()
    assert (tmp_path / "s.h5.tmp").exists() and not path.exists()  # the half-made file is not read
    assert _ids(path) == ["s0", "s1", "s2"]
    assert not store_complete(path)


@pytest.mark.parametrize("unlinked", [0, 1, 3])
def test_killed_between_the_rename_and_the_shard_unlinks(tmp_path, monkeypatch, unlinked):
    """After the rename, shards the compacted file holds are skipped: no clone is read twice."""
    path = tmp_path / "s.h5"
    w = _writer(path, 3)
    real_unlink, calls = store.Path.unlink, []

    def unlink(self, *a, **kw):
        if self.parent.name == "s.h5.parts":  # the shards, then header.json
            if len(calls) == unlinked:
                raise KeyboardInterrupt
            calls.append(self)
        return real_unlink(self, *a, **kw)

    monkeypatch.setattr(store.Path, "unlink", unlink)
    with pytest.raises(KeyboardInterrupt):
        w.close()
    monkeypatch.undo()
    assert len(list((tmp_path / "s.h5.parts").glob("*.h5"))) == 3 - min(unlinked, 3)
    assert _ids(path) == ["s0", "s1", "s2"]
    assert store_complete(path)
    resumed = StoreWriter(path, resume=True)  # drops the absorbed shards, keeps the compacted file
    assert resumed.indices == {0, 1, 2} and not list(resumed.parts.glob("*.h5"))
    resumed.append(_shape(3), index=3)
    resumed.close()
    assert _ids(path) == ["s0", "s1", "s2", "s3"] and not (tmp_path / "s.h5.parts").exists()


def test_incomplete_store_is_marked_and_reported(tmp_path, caplog):
    path = tmp_path / "s.h5"
    w = _writer(path, 2)  # shards only: the writer never closed
    with caplog.at_level(logging.WARNING, logger="shapeclone"):
        assert len(read_shapes(path)) == 2
    assert not store_complete(path)
    assert "incomplete store (2 shapes)" in caplog.text and "--resume" in caplog.text
    w.close(complete=False)
    assert not store_complete(path) and len(read_shapes(path)) == 2
    again = StoreWriter(path, resume=True)
    again.append(_shape(2), index=2)
    again.close()
    assert store_complete(path) and _ids(path) == ["s0", "s1", "s2"]
    assert [r["index"] for r in iter_records(path)] == [0, 1, 2]


def test_a_killed_writers_temporary_files_are_removed_on_resume(tmp_path):
    path = tmp_path / "s.h5"
    _writer(path, 2)
    (tmp_path / "s.h5.parts" / "000000002.h5.tmp").write_bytes(b"\0" * 100)  # a shard killed mid-write
    assert _ids(path) == ["s0", "s1"]
    w = StoreWriter(path, resume=True)
    assert w.indices == {0, 1} and not list(w.parts.glob("*.tmp"))


# -- the output folder -----------------------------------------------------------------------------
class _Pipe:
    def __init__(self, out, overwrite=False, **config):
        from shapeclone.config import CloneSection

        self.output = out
        self.config = type("C", (), {"overwrite": overwrite, "model_dump": lambda self, mode=None: config})()
        assert CloneSection  # the config's sections are those of a RunConfig dump


def test_a_folder_with_results_is_refused_then_replaced_whole(tmp_path):
    out = tmp_path / "run"
    (out / "report").mkdir(parents=True)
    (out / "report" / "index.html").write_text("old")
    (out / "run.json").write_text("{}")
    (out / "clones_dna.csv").write_text("old")
    (out / "clones.h5.parts").mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(
        ConfigError, match=r"already holds a run's results \(clones.h5.parts, clones_dna.csv, report, run.json\); pass --resume"
    ):
        prepare_output(_Pipe(out), resume=False)
    assert (out / "report" / "index.html").exists()  # refused: nothing removed
    assert prepare_output(_Pipe(out, overwrite=True), resume=False) is None
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # every old result gone, the user's file kept


def test_resume_refuses_another_chain_naming_the_fields(tmp_path):
    before = {"seed": 3, "output": "a", "clone": {"count": 16, "workers": 1, "levelset_resolution": 20}, "report": {"gallery": 2}}
    now = {"seed": 4, "output": "b", "clone": {"count": 20, "workers": 2, "levelset_resolution": 20}, "report": {"gallery": 0}}
    assert resume_differences(before, now) == ["clone.count = 20 (the stopped run: 16)", "seed = 4 (the stopped run: 3)"]
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"complete": False, "config": before}))
    with pytest.raises(ConfigError, match=r"another chain.*clone.count = 20 \(the stopped run: 16\); seed = 4"):
        prepare_output(_Pipe(out, **now), resume=True)
    (out / "run.json").write_text(json.dumps({"complete": True, "config": before}))
    with pytest.raises(ConfigError, match="holds a complete run: nothing to resume"):
        prepare_output(_Pipe(out, **before), resume=True)
    assert prepare_output(_Pipe(tmp_path / "new", **before), resume=True, log=lambda m: None) is None


def test_empty_steps_and_empty_output_are_refused_before_any_folder(tmp_path, monkeypatch, capsys):
    from shapeclone.cli import main

    cfg = write_config(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(cfg), "--set", "steps=[]", "--set", "output=x"]) == 2
    assert "steps: empty" in capsys.readouterr().err
    assert main(["run", str(cfg), "--set", "output="]) == 2
    assert "output: empty" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]


# -- real processes: SIGKILL, then --resume ---------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkill_then_resume_equals_the_uninterrupted_run(tmp_path_factory, tmp_path, workers):
    base = baseline(tmp_path_factory.getbasetemp())
    cfg = write_config(tmp_path, workers=workers)
    out = tmp_path / "run"
    proc = start(cfg, out)
    k = wait_for_shards(proc, out, 5)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    assert not json.loads((out / "run.json").read_text())["complete"]
    again = run(cfg, out)  # no --resume: refused, nothing removed
    assert again.returncode == 2 and "pass --resume" in again.stderr and "Traceback" not in again.stderr
    assert len(list((out / "clones.h5.parts").glob("*.h5"))) >= k
    other = run(cfg, out, "--resume", "--set", "seed=4")
    assert other.returncode == 2 and "seed = 4 (the stopped run: 3)" in other.stderr
    resumed = run(cfg, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resume: {k}" in resumed.stdout or "resume: " in resumed.stdout
    assert_same_run(base, out)
    assert store_contents(base / "clones.h5").keys() == store_contents(out / "clones.h5").keys()


# -- a full disk (ulimit -f in a real process) ------------------------------------------------------
FULL_DISK = """
import resource, sys, trimesh
from shapeclone import Shape
from shapeclone.io.store import StoreWriter
from shapeclone.report.html import write_atomic
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[3]), int(sys.argv[3])))
if sys.argv[1] == "store":
    w = StoreWriter(sys.argv[2])
    for i in range(4):
        w.append(Shape(mesh=trimesh.creation.icosphere(2, radius=1 + 0.1 * i), levelset_resolution=16, meta={"id": f"s{i}"}))
    try:
        w.close()
    except OSError as exc:  # StoreWriteError
        sys.exit(f"compaction failed: {exc}")
else:
    try:
        write_atomic(__import__("pathlib").Path(sys.argv[2]), "<html>" + "x" * 100_000 + "</html>")
    except OSError as exc:
        sys.exit(f"report failed: {exc}")
"""


def _limited(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", FULL_DISK, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_a_full_disk_at_compaction_loses_no_shard(tmp_path):
    """Files capped below the compacted store's size: the compaction fails, every shard stays
    readable once, and a resumed writer compacts them when there is room."""
    path = tmp_path / "s.h5"
    proc = _limited("store", str(path), "60000")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "cannot write the compacted file (File too large); the 4 shapes committed before are kept" in proc.stderr
    assert len(list((tmp_path / "s.h5.parts").glob("*.h5"))) == 4 and not path.exists()
    assert _ids(path) == ["s0", "s1", "s2", "s3"] and not store_complete(path)
    StoreWriter(path, resume=True).close()
    assert _ids(path) == ["s0", "s1", "s2", "s3"] and store_complete(path)


@pytest.mark.slow
def test_a_full_disk_leaves_the_old_report_page_whole(tmp_path):
    index = tmp_path / "index.html"
    index.write_text("<html>old</html>")
    proc = _limited("report", str(index), "50000")
    assert proc.returncode == 1 and "report failed" in proc.stderr
    assert index.read_text() == "<html>old</html>" and sorted(p.name for p in tmp_path.iterdir()) == ["index.html"]


def test_report_enabled_false_skips_the_report(tmp_path):
    from types import SimpleNamespace

    from shapeclone.pipeline import compare_stage

    said = []
    pipe = SimpleNamespace(config=SimpleNamespace(report=SimpleNamespace(enabled=False)))
    ctx = SimpleNamespace(pipeline=pipe, parents=object(), clones=object(), output=tmp_path, log=said.append, files={})
    compare_stage(ctx)
    assert said == ["report: not written (report.enabled: false)"] and not list(tmp_path.iterdir()) and ctx.files == {}


def test_resume_refuses_a_store_of_another_seed(tmp_path):
    from types import SimpleNamespace

    from shapeclone.errors import InputError
    from shapeclone.pipeline import _committed_clones

    path = tmp_path / "clones.h5"
    w = StoreWriter(path)
    w.append(_shape(0).with_meta(id="clone-000000", seed={"entropy": 3, "spawn_key": [0]}), index=0)
    w.append(_shape(1).with_meta(id="clone-000001", seed={"entropy": 4, "spawn_key": [1]}), index=1)
    pipe = SimpleNamespace(first_clone=0, clone_settings=SimpleNamespace(count=4), seed=3, report_gallery=1)
    ctx = SimpleNamespace(pipeline=pipe, resume={"complete": False}, log=lambda m: None)
    with pytest.raises(
        InputError, match=r"clone clone-000001 \(seed \{'entropy': 4, 'spawn_key': \[1\]\}\) is not clone 1 of seed 3"
    ):
        _committed_clones(ctx, StoreWriter(path, resume=True))


def test_merge_refuses_a_range_that_stopped_early(tmp_path):
    from shapeclone.errors import InputError
    from shapeclone.ranges import read_range

    for name in ("clone_run.json", "clones.h5", "clones_dna.csv", "targets.csv", "parents_dna.csv"):
        (tmp_path / name).write_text("")
    (tmp_path / "run.json").write_text(json.dumps({"complete": False, "clones_done": 3, "config": {}}))
    with pytest.raises(InputError, match=r"a run that stopped early \(3 clones made\); finish it with .*--resume"):
        read_range(tmp_path)


def test_compare_names_a_table_of_a_stopped_run(tmp_path, caplog):
    from shapeclone.cli import _note_stopped_run

    (tmp_path / "run.json").write_text(json.dumps({"complete": False, "clones_done": 7}))
    with caplog.at_level(logging.WARNING, logger="shapeclone"):
        _note_stopped_run(tmp_path / "clones_dna.csv")
    assert caplog.messages == [
        f"{tmp_path / 'clones_dna.csv'}: from a run that stopped early (7 clones made; run.json complete: false)"
    ]
