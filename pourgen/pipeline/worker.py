"""A worker process for one job: ``python -m pourgen.pipeline.worker DATASET`` with the
job's JSON on stdin. Exit 0 when the job's record is complete; its log is the output.

The exit code names the kind of failure (:data:`EXIT_CODES`), which tells the executor
whether a retry can help: an unexpected error (1) or a crash may be transient and is
retried; bad input (2), a simulation that blew up (3, it does so again with the same
inputs) and a full disk (4) are not. ``pourgen generate`` reports bad input and a full
disk, the user's to fix, as a one-line error with exit code 2.
"""

from __future__ import annotations

import errno
import json
import sys
import traceback

from pourgen.errors import SimulationBlowUp, UserError
from pourgen.pipeline.jobs import run_job

#: worker exit code per failure kind
EXIT_CODES = {"error": 1, "bad-input": 2, "blow-up": 3, "disk-full": 4}
KIND_BY_EXIT = {code: kind for kind, code in EXIT_CODES.items()}
#: failures that the same job would repeat
NO_RETRY_KINDS = ("bad-input", "blow-up", "disk-full")


def main() -> int:
    dataset_dir = sys.argv[1]
    job = json.loads(sys.stdin.read())
    try:
        run_job(dataset_dir, job)
    except Exception as exc:
        kind = failure_kind(exc)
        if kind == "bad-input":
            print(f"pourgen: error: {exc}", file=sys.stderr)
        elif kind == "disk-full":
            print(f"pourgen: error: disk full while writing {exc.filename or dataset_dir}", file=sys.stderr)
        else:
            traceback.print_exc()
        return EXIT_CODES[kind]
    return 0


def failure_kind(exc: BaseException) -> str:
    """"bad-input", "disk-full", "blow-up" (a solver blow-up) or "error" (anything else)."""
    if isinstance(exc, UserError):
        return "bad-input"
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        return "disk-full"
    if isinstance(exc, SimulationBlowUp):
        return "blow-up"
    return "error"


if __name__ == "__main__":
    sys.exit(main())
