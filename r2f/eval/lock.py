"""A lock file that keeps two evaluations out of one output folder.

The lock is ``<out>/.r2f-lock``, a small JSON object ``{"pid", "host", "started"}``
created atomically (written to a private temporary file, then hard-linked to the
lock name, which fails when the name exists). Stale-lock rule: a lock written on
*this* host whose PID is no longer alive is stale and is taken over (a crashed or
SIGKILLed run leaves one behind); so is one whose PID now belongs to a process
started after the lock was written (the PID was reused, e.g. after a reboot). A
lock from another host cannot be checked from here and is never taken over: the
error names the host and PID and says how to remove it by hand once that run is
known to be gone.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Any

log = logging.getLogger(__name__)

__all__ = ["LOCK_FILE", "RunLock", "RunLockedError", "pid_alive"]

LOCK_FILE = ".r2f-lock"


class RunLockedError(RuntimeError):
    """The output folder is locked by another live run."""


PID_REUSE_SLACK_S = 1.0
"""A process that started this long after a lock was written cannot be the lock's writer (s);
the slack absorbs the clock granularity of process start times."""


def _started_after(pid: int, t: float) -> bool:
    """Whether process ``pid`` started after time ``t`` (its PID was reused since ``t``)."""
    import psutil

    try:
        return bool(psutil.Process(pid).create_time() > t + PID_REUSE_SLACK_S)
    except psutil.Error:
        return False


def pid_alive(pid: int) -> bool:
    """Whether a process with this PID exists on this host (zombies count as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    """Context manager holding ``<out_dir>/.r2f-lock`` for the duration of a run.

    Raises:
        RunLockedError: on enter, when a live run (or a run on another host) holds the folder.
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.path = Path(out_dir) / LOCK_FILE
        self.held = False

    def _read(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return {}
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def _try_create(self) -> bool:
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        # A fresh, unpredictable name (O_EXCL): a planted link cannot redirect the write.
        fd, name = tempfile.mkstemp(dir=self.path.parent, prefix=f".{LOCK_FILE}.", suffix=".tmp")
        tmp = Path(name)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(json.dumps(me) + "\n")
        try:
            os.link(tmp, self.path)
            return True
        except FileExistsError:
            return False
        finally:
            tmp.unlink(missing_ok=True)

    def acquire(self) -> None:
        """Take the lock, taking over a stale one (see the module docstring)."""
        for _ in range(3):  # a takeover can race with another run's takeover
            if self._try_create():
                self.held = True
                return
            owner = self._read()
            if owner == {}:
                continue  # released between our attempt and the read
            if owner is None:
                raise RunLockedError(
                    f"{self.path} exists but is unreadable; if no other r2f eval writes to "
                    f"{self.path.parent}, delete {self.path} and rerun"
                )
            host, pid = owner.get("host"), owner.get("pid")
            if host != socket.gethostname():
                raise RunLockedError(
                    f"{self.path.parent} is locked by PID {pid} on host {host!r}; wait for that run to "
                    f"end, or delete {self.path} if it is gone"
                )
            started = owner.get("started")
            reused = isinstance(pid, int) and isinstance(started, float) and _started_after(pid, started)
            if isinstance(pid, int) and pid_alive(pid) and pid != os.getpid() and not reused:
                raise RunLockedError(
                    f"{self.path.parent} is in use by another evaluation (PID {pid}); wait for it to end "
                    "or use another --out folder"
                )
            log.warning("taking over the stale lock %s of dead PID %s", self.path, pid)
            self.path.unlink(missing_ok=True)
        raise RunLockedError(f"could not take the lock {self.path}: another run keeps taking it")

    def release(self) -> None:
        """Remove the lock if this process holds it."""
        if self.held:
            owner = self._read()
            if owner and owner.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
