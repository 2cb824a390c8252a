"""The local Dask cluster the clone loop starts: quiet beside another cluster on the default port."""

import socket
import warnings

import pytest

from shapeclone.cloning import local_cluster


@pytest.mark.slow
def test_local_cluster_warns_nothing_when_port_8787_is_taken():
    holder = socket.socket()
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:
        pass  # another process holds it already: the same situation
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            cluster = local_cluster(1)
            try:
                assert len(cluster.workers) == 1
            finally:
                cluster.close()
    finally:
        holder.close()
    assert not [w for w in caught if "8787" in str(w.message) or "dashboard" in str(w.message).lower()]


def _worker_environment():
    import os

    import numba

    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), numba.config.NUMBA_NUM_THREADS


@pytest.mark.slow
def test_local_cluster_workers_run_one_numba_thread_and_leave_the_mmap_threshold_alone():
    """A worker is one core: the compiled kernels' parallel loops (e.g. the exact distance beyond
    the band) stay in it; Dask's MALLOC_TRIM_THRESHOLD_ is unset there (docs/architecture.md)."""
    from dask.distributed import Client

    cluster = local_cluster(2)
    try:
        with Client(cluster) as client:
            seen = client.run(_worker_environment)
    finally:
        cluster.close()
    assert len(seen) == 2 and set(seen.values()) == {(None, 1)}
