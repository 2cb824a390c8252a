"""Clean interrupts of real runs: the first SIGINT/SIGTERM commits and exits 130 with the resume
command (no traceback, from one process or a two-worker Dask cluster), a second exits at once."""

from __future__ import annotations

import json
import os
import shlex
import signal
import time

import pytest
from processes import assert_same_run, baseline, run, start, wait_for_shards, write_config

from shapeclone import interrupts
from shapeclone.io.store import read_shapes


def test_first_signal_sets_the_flag_in_the_clone_loop_and_raises_elsewhere():
    before = signal.getsignal(signal.SIGINT)
    with interrupts.graceful():
        with interrupts.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # the handler runs here
            assert interrupts.requested()  # no exception inside the clone loop: it commits, then stops
        interrupts.STOP.clear()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        assert interrupts.requested()
    assert not interrupts.requested() and signal.getsignal(signal.SIGINT) is before


def _interrupted(proc, out, sig, k=3, twice=False):
    wait_for_shards(proc, out, k)
    proc.send_signal(sig)
    t0 = time.monotonic()
    if twice:
        time.sleep(0.2)
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err, time.monotonic() - t0


@pytest.mark.slow  # real runs, half a minute to two each
@pytest.mark.parametrize(("workers", "sig"), [(1, signal.SIGINT), (2, signal.SIGINT), (1, signal.SIGTERM)])
def test_first_signal_commits_and_says_how_to_resume(tmp_path_factory, tmp_path, workers, sig):
    base = baseline(tmp_path_factory.getbasetemp())
    cfg, out = write_config(tmp_path, workers=workers), tmp_path / "run"
    rc, err, _ = _interrupted(start(cfg, out), out, sig)
    assert rc == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    line = [ln for ln in err.splitlines() if "interrupted" in ln]
    assert len(line) == 1 and "resume with: " in line[0]
    record = json.loads((out / "run.json").read_text())
    assert record["complete"] is False and record["clones_done"] >= 3
    assert len((out / "clones_dna.csv").read_text().splitlines()) == 1 + record["clones_done"]
    assert len(read_shapes(out / "clones.h5")) == record["clones_done"]
    cmd = shlex.split(line[0].split("resume with: ", 1)[1])
    assert cmd[:2] == ["shapeclone", "run"] and cmd[-1] == "--resume"
    resumed = run(cfg, out, *cmd[3:])  # the printed command, run with this interpreter
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert_same_run(base, out)


@pytest.mark.slow
def test_second_signal_exits_at_once(tmp_path):
    cfg, out = write_config(tmp_path, workers=2, count=40), tmp_path / "run"
    rc, err, seconds = _interrupted(start(cfg, out), out, signal.SIGINT, k=2, twice=True)
    assert rc == 130 and "second interrupt" in err and "Traceback" not in err
    assert seconds < 5
    assert not json.loads((out / "run.json").read_text())["complete"]
    assert len(read_shapes(out / "clones.h5")) >= 2  # what was committed stays
