"""One writer per dataset folder: ``pourgen generate`` and ``pourgen render`` hold a lock
on ``DATASET/.pourgen-lock`` while they plan, run and index.

The lock is a POSIX record lock (``fcntl.lockf``) on that file: the kernel drops it when
the holding process ends, however it ends (kill -9 included), so a crashed run never
leaves a folder locked and the next run simply takes it. Record locks belong to the one
process that took them: the holder's local workers (separate processes started by
``subprocess``) and Ray tasks write their records into the folder without taking it, and
a second ``pourgen`` process is refused while the holder lives. While held, the file
says who holds it (pid, host, command, start time, UTC), which the refusal repeats in
one line; the holder empties it on release, so a finished folder's bytes do not depend on
who wrote it. The file itself stays (removing it would let two processes lock two files).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

from pourgen.errors import UserError, disk_error

LOCK_NAME = ".pourgen-lock"


class DatasetLock:
    """``with DatasetLock(folder, "pourgen generate"):`` the folder's one writer, or a UserError
    naming the process that is."""

    def __init__(self, dataset_dir: Path, command: str):
        self.dataset_dir = Path(dataset_dir)
        self.path = self.dataset_dir / LOCK_NAME
        self.command = command
        self._fd: int | None = None

    def __enter__(self) -> DatasetLock:
        try:
            self.dataset_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by workers (O_CLOEXEC)
        except OSError as exc:
            raise disk_error(self.path, exc) from None
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read_holder(fd)
            os.close(fd)
            raise UserError(f"{self.dataset_dir} is in use by {holder}: wait for it to end, or stop it "
                            "(a stopped run leaves the folder free)") from None
        self._fd = fd
        self._write_holder()
        return self

    def __exit__(self, *exc_info) -> None:
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)
        except OSError:
            pass  # a full disk cannot refuse a truncation in practice; the lock goes anyway
        os.close(self._fd)  # closing the only descriptor releases the lock
        self._fd = None

    def _write_holder(self) -> None:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        data = (json.dumps(info, sort_keys=True) + "\n").encode()
        try:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, data, 0)
        except OSError as exc:  # the lock holds without the note; only the refusal's detail is lost
            print(f"pourgen: warning: cannot note the lock holder in {self.path}: {exc.strerror}", file=sys.stderr)


def _read_holder(fd: int) -> str:
    """Who holds the lock, from the lock file, as words; "another process" when it has not said."""
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "null")
        return (f"{info['command']} (pid {info['pid']} on {info['host']}, since {info['since']})")
    except (OSError, ValueError, TypeError, KeyError):
        return "another process"
