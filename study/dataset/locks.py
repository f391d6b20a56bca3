"""Run locks: ``flock``'ed files under ``.locks/`` that keep two runs from writing the
same parts."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import stat
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from gearsweep.errors import DatasetError
from gearsweep.study.dataset.layout import LOCKS


@dataclass
class RunLock:
    """An exclusive ``flock`` on ``.locks/<run>.lock``; released when the process ends."""

    path: Path
    fd: int | None = None
    info: dict = field(default_factory=dict)

    @property
    def token(self) -> str:
        """A random id of this holding of the lock (Dask workers check it before writing)."""
        return self.info.get("token", "")

    def mark_stopping(self) -> None:
        """Record in the lock file that this run stops: its Dask tasks then write nothing."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, 0)
                os.pwrite(self.fd, json.dumps({**self.info, "stopping": True}).encode(), 0)

    def release(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _try_flock(fd: int, kind: int) -> bool:
    for _ in range(5):
        try:
            fcntl.flock(fd, kind | fcntl.LOCK_NB)
            return True
        except OSError as err:
            if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            time.sleep(0.05)
    return False


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info["started"]))
        return f"pid {info['pid']} on {info['host']}, since {since}"
    except (OSError, ValueError, KeyError):
        return "unknown process"


def _open_regular(path: Path, flags: int, mode: int = 0o644) -> int | None:
    """A descriptor of ``path`` where it is a regular file, else None (a FIFO is opened
    without blocking and closed: nothing waits on it)."""
    fd = os.open(path, flags | os.O_NONBLOCK, mode)
    if stat.S_ISREG(os.fstat(fd).st_mode):
        return fd
    os.close(fd)
    return None


def running(root: Path) -> dict[str, str]:
    """Runs holding a lock on ``root`` now: run name -> who (a lock name that is not a
    regular file holds no lock and is skipped)."""
    out = {}
    lock_dir = Path(root) / LOCKS
    if not lock_dir.is_dir():
        return out
    for path in sorted(lock_dir.glob("*.lock")):
        fd = _open_regular(path, os.O_RDONLY)
        if fd is None:
            continue
        try:
            if not _try_flock(fd, fcntl.LOCK_SH):
                out[path.stem] = _holder(path)
        finally:
            os.close(fd)
    return out


def lock_live(root: str | Path, run: str, token: str) -> bool:
    """Whether the lock of ``run`` on ``root`` is still held by the holding ``token`` and not
    stopping: a Dask task asks between segments and before it writes a part, so no part is
    written after its client stopped or released the lock."""
    path = Path(root) / LOCKS / f"{run}.lock"
    try:
        fd = _open_regular(path, os.O_RDONLY)
    except OSError:
        return False
    if fd is None:
        return False
    try:
        info = json.loads(path.read_text())
        if not isinstance(info, dict) or info.get("token") != token or info.get("stopping"):
            return False
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)  # succeeds only where nobody holds it
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    except ValueError:
        return False
    except OSError as err:
        return err.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK)
    finally:
        os.close(fd)


def acquire(root: Path, run: str, conflicts) -> RunLock:
    """Lock ``run`` on ``root``; refuse where it or a conflicting run is running.

    ``conflicts(other_run_name) -> bool`` says whether another run overlaps this one.
    """
    lock_dir = Path(root) / LOCKS
    lock_dir.mkdir(parents=True, exist_ok=True)
    path = lock_dir / f"{run}.lock"
    fd = _open_regular(path, os.O_RDWR | os.O_CREAT)
    if fd is None:
        raise DatasetError(
            f"'{path}' is not a regular file (a FIFO, device or folder where the run's lock "
            "file belongs): remove it"
        )
    os.set_blocking(fd, True)
    if not _try_flock(fd, fcntl.LOCK_EX):
        who = _holder(path)
        os.close(fd)
        raise DatasetError(
            f"another gearsweep run ({who}) is writing {run} of '{root}': wait "
            "for it to finish (`gearsweep status` shows progress)"
        )
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.time(),
        "run": run,
        "token": uuid.uuid4().hex,
    }
    os.ftruncate(fd, 0)
    os.write(fd, json.dumps(info).encode())
    lock = RunLock(path, fd, info)
    for other, who in running(root).items():
        if other != run and conflicts(other):
            lock.release()
            raise DatasetError(
                f"another gearsweep run ({who}) is writing {other} of '{root}', "
                f"which overlaps {run}: wait for it to finish"
            )
    return lock
