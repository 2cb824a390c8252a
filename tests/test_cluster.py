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

    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


@pytest.mark.slow
def test_local_cluster_leaves_the_mmap_threshold_alone_and_this_process_numba_as_it_was():
    """The workers have Dask's MALLOC_TRIM_THRESHOLD_ unset (docs/architecture.md); the nanny
    writes its workers' variables into this process's environment too, so numba's thread count
    is not one of them: numba would then refuse to compile here after the cluster started."""
    import os

    from dask.distributed import Client

    before = os.environ.get("NUMBA_NUM_THREADS")
    cluster = local_cluster(2)
    try:
        with Client(cluster) as client:
            seen = client.run(_worker_environment)
    finally:
        cluster.close()
    assert len(seen) == 2 and set(seen.values()) == {None}
    assert os.environ.get("NUMBA_NUM_THREADS") == before


def test_one_numba_thread_in_the_block_and_the_count_restored_after():
    import numba

    from shapeclone.cloning import one_numba_thread

    before = numba.get_num_threads()
    with one_numba_thread():
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
