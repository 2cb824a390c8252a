"""One run per output folder: the lock names its holder, refuses a second one, and a dead holder's lock is taken over."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys

import pytest
from processes import run, start, wait_for_shards, write_config

from shapeclone.errors import LockedError
from shapeclone.io.lock import LOCK_NAME, acquire, folder_lock, read_lock, release


def _lock_of(folder, pid, host=None):
    folder.mkdir(parents=True, exist_ok=True)
    holder = {
        "pid": pid,
        "host": host or socket.gethostname(),
        "started": "2026-12-21T05:00:00+0000",
        "command": "shapeclone run x",
    }
    (folder / LOCK_NAME).write_text(json.dumps(holder))


def test_lock_records_the_holder_and_is_released_on_an_exception(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), folder_lock(out, "shapeclone run test") as me:
        holder = read_lock(out)
        assert holder == me and holder["pid"] == os.getpid() and holder["host"] == socket.gethostname()
        assert holder["command"] == "shapeclone run test" and holder["started"][:2] == "20"
        with pytest.raises(LockedError, match="already locked by this process"):
            acquire(out)
        raise RuntimeError
    assert read_lock(tmp_path / "out") is None and not out.exists()  # released; the folder it made is gone


def test_a_live_holder_is_refused_naming_pid_host_and_time(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _lock_of(tmp_path, sleeper.pid)
        with pytest.raises(LockedError, match=rf"in use by pid {sleeper.pid} on {socket.gethostname()} since 2026-12-21T05:00"):
            acquire(tmp_path)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert read_lock(tmp_path)["pid"] == sleeper.pid  # the refused run left the lock alone


def test_a_dead_holders_lock_is_taken_over_with_one_line(tmp_path, caplog):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    _lock_of(tmp_path, gone.pid)
    with caplog.at_level(logging.INFO, logger="shapeclone"):
        me = acquire(tmp_path)
    assert me["pid"] == os.getpid() and read_lock(tmp_path) == me
    assert [r.getMessage() for r in caplog.records] == [
        f"{tmp_path}: taking over the stale lock of pid {gone.pid} (no such process since 2026-12-21T05:00:00+0000)"
    ]
    release(tmp_path)
    assert read_lock(tmp_path) is None


def test_another_hosts_lock_and_an_unreadable_lock_are_refused(tmp_path):
    _lock_of(tmp_path, 1, host="elsewhere")
    with pytest.raises(LockedError, match="pid 1 on elsewhere.*delete .*if that process is gone"):
        acquire(tmp_path)
    (tmp_path / LOCK_NAME).write_text("{not json")
    with pytest.raises(LockedError, match="cannot be read"):
        acquire(tmp_path)


@pytest.mark.slow
def test_a_second_run_into_a_running_runs_folder_is_refused(tmp_path):
    cfg, out = write_config(tmp_path, count=30), tmp_path / "run"
    first = start(cfg, out)
    wait_for_shards(first, out, 1)
    dna = str(out / "parents_dna.csv")
    compare = [sys.executable, "-m", "shapeclone.cli", "compare", dna, dna, "--labels", "a", "b", "-o", str(out / "report")]
    compare = subprocess.run(compare, capture_output=True, text=True, timeout=300)
    second = run(cfg, out, "--set", "overwrite=true")
    assert first.poll() is None, "the first run is still running while the others are refused"
    assert compare.returncode == 2 and f"{out} is in use by pid {first.pid}" in compare.stderr
    assert second.returncode == 2 and "Traceback" not in second.stderr
    assert f"{out} is in use by pid {first.pid} on {socket.gethostname()} since " in second.stderr
    assert first.wait(300) == 0, first.stderr.read()[-3000:]
    assert len((out / "clones_dna.csv").read_text().splitlines()) == 31  # the first run's clones, all of them
    assert not (out / LOCK_NAME).exists() and not (out / "report").exists()
    first.stdout.close()
    first.stderr.close()
