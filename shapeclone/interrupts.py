"""Clean interrupts: the first SIGINT/SIGTERM stops the run where nothing is lost, a second exits at once.

``with graceful():`` (the CLI's run) installs the handlers. Inside ``deferred()`` (the clone loop)
the first signal only sets :data:`STOP`, which the loop reads between clones, so the clone in hand
is finished and committed; elsewhere it raises KeyboardInterrupt at once (nothing to commit yet).
The second signal kills this process's worker processes and exits with status 130.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

STOP = threading.Event()
SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"deferring": 0}
_TRACKER_QUIET = "ignore:resource_tracker:UserWarning"


def requested() -> bool:
    """True once a stop was asked for (a first SIGINT/SIGTERM under :func:`graceful`)."""
    return STOP.is_set()


def _exit_now() -> None:
    for child in multiprocessing.active_children():  # the local cluster's workers: started by this process
        if child.pid is not None:
            os.kill(child.pid, signal.SIGKILL)
    sys.stderr.write("\nshapeclone: second interrupt: exiting now; every committed clone is kept\n")
    sys.stderr.flush()
    os._exit(130)


def _handler(signum: int, frame: Any) -> None:
    if STOP.is_set():
        _exit_now()
    STOP.set()
    if not _state["deferring"]:
        raise KeyboardInterrupt


@contextmanager
def graceful() -> Iterator[None]:
    """Handle SIGINT and SIGTERM as above for the ``with`` block (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    STOP.clear()
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        STOP.clear()  # a later clone loop in this process (outside graceful) runs to its end


@contextmanager
def deferred() -> Iterator[None]:
    """A first signal inside this block only sets :data:`STOP` (the clone loop commits, then stops)."""
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1


@contextmanager
def ignored_by_children() -> Iterator[None]:
    """Processes started in this block ignore SIGINT (a terminal's Ctrl-C reaches the whole process
    group; the workers are stopped by this process instead, without a traceback each)."""
    # after a second signal's immediate exit multiprocessing's resource tracker (started in this block) frees the
    # semaphores the workers left, which it does silently with this filter (passed to it as a -W option)
    if _TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_QUIET)
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
