"""One sweep per folder: ``DIR/sweep.lock``.

The lock is an exclusive ``flock`` on ``DIR/sweep.lock``, which also holds
who took it (pid, host, start time, command). The kernel drops the lock when
its holder dies, however it dies (kill -9 included), so a dead sweep never
blocks the next one: the file left behind only says who held it last, and the
next sweep reports that stale lock and takes over. A second sweep started
while the first runs is refused at once, naming the holder.
"""
from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

__all__ = ["SweepLocked", "SweepLock", "LOCK_FILE"]

LOCK_FILE = "sweep.lock"


class SweepLocked(RuntimeError):
    """Another sweep holds the folder."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


def _describe(info: dict) -> str:
    started = info.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)) if started else "?"
    return (f"pid {info.get('pid', '?')} on host {info.get('host', '?')}, started {when}"
            + (f" ({info['command']})" if info.get("command") else ""))


class SweepLock:
    """Context manager: hold ``DIR/sweep.lock`` for the length of a sweep.

    Raises :class:`SweepLocked` on entry when another live process holds it.
    ``stale`` is the description of a dead holder's lock taken over, if any.
    """

    def __init__(self, out, log=print):
        self.path = Path(out) / LOCK_FILE
        self.log = log
        self.fd: int | None = None
        self.stale: str | None = None

    def _read(self, fd: int) -> dict:
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            text = os.read(fd, 1 << 16).decode(errors="replace")
            return json.loads(text) if text.strip() else {}
        except (OSError, ValueError):
            return {}

    def __enter__(self) -> "SweepLock":
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            info = self._read(fd)
            os.close(fd)
            holder = _describe(info) if info else "another process"
            same_host = info.get("host") == socket.gethostname()
            hint = ("" if not same_host or _pid_alive(int(info.get("pid", -1)))
                    else "; that pid is gone but the lock is held (by a child it left?)")
            raise SweepLocked(f"{self.path.parent} is in use by another sweep: {holder}{hint}. "
                              "Wait for it to finish, or use another --out") from None
        except OSError:
            os.close(fd)
            raise
        info = self._read(fd)
        if info:  # a lock file nobody holds: its writer died
            self.stale = _describe(info)
            self.log(f"{self.path}: taking over the stale lock of a dead sweep ({self.stale})")
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(),
                "command": " ".join(sys.argv[:1] + sys.argv[1:])[:500]}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(mine).encode())
        os.fsync(fd)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is None:
            return
        try:  # an empty file, still ours: nobody reads a stale holder from it
            os.ftruncate(self.fd, 0)
        except OSError:
            pass
        os.close(self.fd)  # drops the flock
        self.fd = None
