"""One run per output folder: a lock file naming its holder (pid, host, start time, command).

``with folder_lock(out, "run"):`` creates ``out/.shapeclone.lock`` atomically (written to a temporary
file, then hard-linked into place, so the lock never exists half-written) and removes it on exit,
also on an exception. A second holder is refused with :class:`~shapeclone.errors.LockedError`; the
lock of a process that died on this host (SIGKILL, power loss) is taken over with one log line.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import LockedError

LOCK_NAME = ".shapeclone.lock"
log = logging.getLogger("shapeclone")


def lock_path(folder: str | Path) -> Path:
    return Path(folder) / LOCK_NAME


def read_lock(folder: str | Path) -> dict[str, Any] | None:
    """The holder recorded in ``folder``'s lock, {} for an unreadable lock, None when unlocked."""
    try:
        return dict(json.loads(lock_path(folder).read_text()))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, TypeError):
        return {}


def holder_alive(holder: dict[str, Any]) -> bool:
    """False only when the holder is known dead: a process of this host that no longer exists."""
    if holder.get("host") != socket.gethostname() or not isinstance(holder.get("pid"), int):
        return True
    try:
        os.kill(holder["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        return True
    return True


def _describe(folder: Path, holder: dict[str, Any]) -> str:
    if not holder:
        return f"{folder} is locked by {lock_path(folder)}, which cannot be read"
    return (
        f"{folder} is in use by pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')} "
        f"({holder.get('command')})"
    )


def _write_new(path: Path, holder: dict[str, Any]) -> bool:
    """Create the lock with its content in one step; False when it exists already."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(holder))
    try:
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    finally:
        tmp.unlink(missing_ok=True)


def acquire(folder: str | Path, command: str = "") -> dict[str, Any]:
    """Lock ``folder`` (created if missing) for this process; returns the holder record written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    me = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": command or " ".join(sys.argv),
    }
    path = lock_path(folder)
    for _ in range(3):  # a stale lock is removed and the creation tried again
        if _write_new(path, me):
            return me
        holder = read_lock(folder)
        if holder is None:
            continue
        if holder.get("pid") == me["pid"] and holder.get("host") == me["host"]:
            raise LockedError(f"{folder} is already locked by this process ({holder.get('command')})")
        if holder and holder_alive(holder):
            raise LockedError(
                _describe(folder, holder) + "; wait for it to finish, choose another output, or delete "
                f"{path} if that process is gone"
            )
        if not holder:
            raise LockedError(_describe(folder, holder) + f"; delete {path} if no run uses this folder")
        log.info(
            f"{folder}: taking over the stale lock of pid {holder.get('pid')} (no such process since {holder.get('started')})"
        )
        path.unlink(missing_ok=True)
    raise LockedError(f"{folder}: could not take its lock {path} (another run keeps taking it)")


def release(folder: str | Path) -> None:
    """Remove ``folder``'s lock if this process holds it."""
    holder = read_lock(folder)
    if holder and holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
        lock_path(folder).unlink(missing_ok=True)


def check_free(folder: str | Path) -> None:
    """Refuse ``folder`` while a live process holds its lock (e.g. writing into a running run's folder)."""
    holder = read_lock(folder)
    if holder is not None and (not holder or holder_alive(holder)):
        raise LockedError(_describe(Path(folder), holder) + "; wait for it to finish or choose another output")


@contextmanager
def folder_lock(folder: str | Path, command: str = "") -> Iterator[dict[str, Any]]:
    """Hold ``folder``'s lock for the ``with`` block; released on exit, exceptions included (a
    folder the lock created and nothing else filled is removed again)."""
    created = not Path(folder).exists()
    holder = acquire(folder, command)
    try:
        yield holder
    finally:
        release(folder)
        if created and Path(folder).is_dir() and not any(Path(folder).iterdir()):
            Path(folder).rmdir()
