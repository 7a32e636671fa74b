"""Failures by kind, and the one mapping from a kind to exit codes and retries.

- :class:`UserError` (``FailureKind.BAD_INPUT``): a wrong config key, a missing file, an impossible
  parameter, a corrupt record. The CLI prints it as one line ``pourgen: error: ...``
  and exits with code 2, without a traceback.
- :class:`DiskFull` (``DISK_FULL``, a UserError): a write that found no space. One line,
  exit code 2 at the CLI; complete records are kept, rerunning finishes the work.
- :class:`SimulationBlowUp` (``BLOW_UP``): a simulation that became unstable. One line,
  exit code 3 (rerunning the same inputs repeats it).
- Anything else (``ERROR``) is a bug, or a transient failure of a machine: its traceback
  is kept (in the job's log under ``pourgen generate``), exit code 1.

Every stage raises these types; a pipeline worker turns the exception into a
structured result (:func:`failure_kind`, its message), and the executors, the CLI and
the retry policy read the kind from it: nothing parses log text. A kind is a
:class:`FailureKind`, a string enum: its values ("bad-input", ...) are what result files
and reports hold.
"""

from __future__ import annotations

import errno
from enum import StrEnum


class FailureKind(StrEnum):
    """Why a job or a command failed; the value is the word written to result files."""

    BAD_INPUT = "bad-input"
    DISK_FULL = "disk-full"
    BLOW_UP = "blow-up"
    ERROR = "error"  # a bug, or a transient failure of a machine
    NOT_RUN = "not-run"  # a job whose dependency failed (never started)


class UserError(Exception):
    """Bad input, reported to the user as one line (exit code 2)."""

    exit_code = 2
    kind = FailureKind.BAD_INPUT


class StageUnavailable(UserError):
    """A stage whose optional dependencies are not installed."""


class DiskFull(UserError):
    """No space left to write a record (exit code 2; a worker exits with 4)."""

    kind = FailureKind.DISK_FULL


class SimulationBlowUp(RuntimeError):
    """The simulation produced NaN, an impossible density, or runaway mass (exit code 3)."""

    exit_code = 3
    kind = FailureKind.BLOW_UP


#: exit code of a pipeline worker per failure kind (0: the job's record is complete)
WORKER_EXIT = {FailureKind.ERROR: 1, FailureKind.BAD_INPUT: 2, FailureKind.BLOW_UP: 3, FailureKind.DISK_FULL: 4}
KIND_BY_WORKER_EXIT = {code: kind for kind, code in WORKER_EXIT.items()}
#: exit code of the CLI per failure kind
CLI_EXIT = {FailureKind.ERROR: 1, FailureKind.BAD_INPUT: 2, FailureKind.DISK_FULL: 2, FailureKind.BLOW_UP: 3}
#: failures that the same job would repeat: never retried
NO_RETRY_KINDS = frozenset({FailureKind.BAD_INPUT, FailureKind.BLOW_UP, FailureKind.DISK_FULL})


def failure_kind(exc: BaseException) -> FailureKind:
    """BAD_INPUT, DISK_FULL, BLOW_UP, or ERROR (anything else) for ``exc``."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return FailureKind.DISK_FULL
    return exc.kind if isinstance(exc, (UserError, SimulationBlowUp)) else FailureKind.ERROR


def disk_error(path: object, exc: OSError) -> UserError:
    """The UserError for an OSError while writing ``path``: :class:`DiskFull` when the disk
    (or the quota) is full, else one naming the path and the reason."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return DiskFull(f"disk full while writing {path}: free space and rerun (complete records are kept)")
    return UserError(f"cannot write {path}: {exc.strerror or exc}")
