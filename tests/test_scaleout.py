"""Scale-out on a real Dask cluster: a `dask scheduler` and `dask worker` processes on loopback.

The workers run without a nanny, so a killed worker stays dead and the run must finish on the
survivor (with a nanny the worker would be restarted and the loss never tested).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from processes import tiny_chain

from shapeclone.cli import main
from shapeclone.io.store import read_shapes

TINY = tiny_chain(0.03, 40, 24)


class Cluster:
    """A scheduler and ``n`` single-threaded, nanny-less workers on 127.0.0.1, started in ``folder``."""

    def __init__(self, folder: Path, n: int) -> None:
        self.file = folder / "scheduler.json"
        self.procs: list[subprocess.Popen] = []
        self.logs = folder
        self.scheduler = self._start("scheduler", "dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard")
        deadline = time.monotonic() + 60
        while not self.file.exists() or not self.file.read_text().strip():
            assert self.scheduler.poll() is None and time.monotonic() < deadline, self.log("scheduler")
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]
        self.workers: list[subprocess.Popen] = []
        for _ in range(n):
            self.add_worker()
        self.wait_for_workers(n)

    def add_worker(self) -> subprocess.Popen:
        args = ("--nthreads", "1", "--nworkers", "1", "--no-nanny", "--no-dashboard")
        self.workers.append(self._start(f"worker{len(self.workers)}", "dask_worker", *args))
        return self.workers[-1]

    def _start(self, name: str, cli: str, *args: str) -> subprocess.Popen:
        cmd = [sys.executable, "-m", f"distributed.cli.{cli}", "--scheduler-file", str(self.file), *args]
        if cli == "dask_worker":
            cmd += ["--host", "127.0.0.1", "--death-timeout", "120"]
        log = open(self.logs / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        # started elsewhere than the worktree: the workers import shapeclone and grains as installed
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=self.logs)
        self.procs.append(proc)
        return proc

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(n, timeout=60)

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text()

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny synthetic chain's config and its local, one-process run: the reference."""
    d = tmp_path_factory.mktemp("scaleout")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    assert main(["run", str(cfg), "--no-progress", "--set", f"output={d / 'local'}"]) == 0
    return cfg, d / "local"


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path, 2)
    yield c
    c.close()


def _run(cfg: Path, out: Path, address: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "shapeclone", "run", str(cfg), "--no-progress", "--set", f"output={out}"]
    return subprocess.Popen(
        cmd + ["--set", f"clone.scheduler={address}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _same_clones(local: Path, remote: Path) -> None:
    for name in ("clones_dna.csv", "targets.csv", "parents_dna.csv"):
        assert (remote / name).read_bytes() == (local / name).read_bytes(), name
    a, b = read_shapes(local / "clones.h5"), read_shapes(remote / "clones.h5")
    assert [s.meta["id"] for s in b] == [f"clone-{i:06d}" for i in range(TINY["clone"]["count"])]
    for x, y in zip(a, b):
        assert np.array_equal(x.levelset.values, y.levelset.values) and np.array_equal(x.levelset.origin, y.levelset.origin)
        assert np.array_equal(x.mesh.vertices, y.mesh.vertices) and np.array_equal(x.mesh.faces, y.mesh.faces)
        assert x.meta == y.meta
    assert not (remote / "clones.h5.parts").exists()


@pytest.mark.slow
def test_external_cluster_makes_the_local_runs_clones(tiny, cluster, tmp_path):
    cfg, local = tiny
    proc = _run(cfg, tmp_path / "remote", cluster.address)
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, out
    _same_clones(local, tmp_path / "remote")


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_survived_with_the_same_clones(tiny, cluster, tmp_path):
    from distributed import Client

    cfg, local = tiny
    remote = tmp_path / "remote"
    proc = _run(cfg, remote, cluster.address)
    parts = remote / "clones.h5.parts"
    deadline = time.monotonic() + 300
    while not (parts.exists() and list(parts.glob("*.h5"))):  # the first clones are committed
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[0]
        time.sleep(0.05)
    with Client(cluster.address, timeout=30) as client:
        pids = client.run(os.getpid)  # worker address -> its pid
        busy = {pids[w] for w, keys in client.processing().items() if keys}  # workers with a batch in flight
    victim = next(p for p in cluster.workers if p.pid in busy)
    committed = len(list(parts.glob("*.h5")))
    os.kill(victim.pid, signal.SIGKILL)
    assert victim.wait(timeout=10) == -signal.SIGKILL
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, out
    assert committed < TINY["clone"]["count"]  # the kill came mid-run
    _same_clones(local, remote)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens on it once closed


def test_a_plugin_keeps_its_registered_name_in_a_worker_process(monkeypatch):
    """A worker unpickles the chain without the registry's discovery, which names the classes."""
    import pickle

    from shapeclone import registry

    check = registry.create("quality_controls", "volume_surface")
    data = pickle.dumps(check)
    monkeypatch.setattr(type(check), "name", "")  # the class as a fresh worker process imports it
    assert pickle.loads(data).name == "volume_surface"


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_sentence_naming_it():
    from shapeclone.cloning import check_scheduler
    from shapeclone.errors import ClusterError

    address = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.monotonic()
    with pytest.raises(ClusterError, match="nothing answers at " + address):
        check_scheduler(address, timeout=2)
    assert time.monotonic() - t0 < 2  # refused at once: no wait for the timeout
    with socket.socket() as mute:  # accepts connections and never speaks Dask
        mute.bind(("127.0.0.1", 0))
        mute.listen()
        address = f"tcp://127.0.0.1:{mute.getsockname()[1]}"
        with pytest.raises(ClusterError, match=f"no Dask scheduler answered at {address} within 1 s"):
            check_scheduler(address, timeout=1)


@pytest.mark.parametrize(
    ("address", "why"),
    [
        ("http://127.0.0.1:8787", "protocol 'http'"),
        ("tcp://127.0.0.1", "is not HOST:PORT"),
        ("tcp://127.0.0.1:x", "is not HOST:PORT"),
        ("tcp://127.0.0.1:99999", "port in 1..65535"),
        ("tcp://:8786", "needs a host"),
    ],
)
def test_a_malformed_scheduler_address_is_a_config_error(address, why):
    from shapeclone.cloning import check_scheduler
    from shapeclone.errors import ConfigError

    with pytest.raises(ConfigError, match=f"clone.scheduler: {address!r}.*{why}.*e.g. tcp://127.0.0.1:8786"):
        check_scheduler(address, timeout=1)


def test_the_cli_refuses_an_unusable_scheduler_before_extracting(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    for address, status, said in [
        (f"tcp://127.0.0.1:{_closed_port()}", 1, "nothing answers at"),
        ("tcp://127.0.0.1", 2, "HOST:PORT"),
    ]:
        out = tmp_path / "out"
        assert main(["run", str(cfg), "--no-progress", "--set", f"output={out}", "--set", f"clone.scheduler={address}"]) == status
        err = capsys.readouterr().err
        assert said in err and address in err and "Traceback" not in err, err
        assert not out.exists()  # nothing extracted, nothing written


@pytest.mark.slow
def test_a_cluster_that_lost_every_worker_waits_for_a_new_one_then_stops_with_a_sentence(tiny, tmp_path):
    from distributed import Client

    from shapeclone import config
    from shapeclone.cloning import check_scheduler
    from shapeclone.errors import ClusterError
    from shapeclone.pipeline import Pipeline, RunContext, fit_cloner, load_parents, measure_parents

    cfg, local = tiny
    expected = {s.meta["id"]: s.meta["descriptors"] for s in read_shapes(local / "clones.h5")}
    cluster = Cluster(tmp_path, 1)
    try:
        ctx = RunContext(Pipeline.from_config(config.load(cfg, []), progress=False), tmp_path)
        for stage in (load_parents, measure_parents, fit_cloner):
            stage(ctx)
        with Client(cluster.address, timeout=30) as client:
            (worker_address,) = client.nthreads()
        with pytest.raises(ClusterError, match=f"{worker_address} is a Dask Worker, not a scheduler"):
            check_scheduler(worker_address)
        made = {}
        # the only worker dies after the first batch; a new one joins and makes the rest
        for out in ctx.pipeline.cloner.iter_clones(40, seed=3, scheduler=cluster.address, no_worker_timeout=120):
            made[out.shape.meta["id"]] = out.shape.meta["descriptors"]
            if len(made) == 1:
                os.kill(cluster.workers[-1].pid, signal.SIGKILL)
                cluster.workers[-1].wait(timeout=10)
                cluster.add_worker()
        assert made == expected
        made.clear()
        with pytest.raises(ClusterError, match=f"{cluster.address}: no Dask worker has been connected for 3 s"):
            for out in ctx.pipeline.cloner.iter_clones(40, seed=3, scheduler=cluster.address, no_worker_timeout=3):
                made[out.index] = out
                if len(made) == 1:
                    os.kill(cluster.workers[-1].pid, signal.SIGKILL)
        assert 0 < len(made) < 40
    finally:
        cluster.close()
