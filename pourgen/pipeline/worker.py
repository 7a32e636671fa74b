"""A worker process for one job: ``python -m pourgen.pipeline.worker DATASET`` with the
job's JSON on stdin. Exit 0 when the job's record is complete; its log is the output.

Exit codes tell the executor whether a retry can help: 1 (an unexpected error) or a
crash may be transient and is retried; 2 (bad input, a full disk) and 3 (a simulation
that blew up, which does so again with the same inputs) are not.
"""

from __future__ import annotations

import errno
import json
import sys
import traceback

from pourgen.errors import UserError
from pourgen.pipeline.jobs import run_job


def main() -> int:
    dataset_dir = sys.argv[1]
    job = json.loads(sys.stdin.read())
    try:
        run_job(dataset_dir, job)
    except UserError as exc:
        print(f"pourgen: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno == errno.ENOSPC:
            print(f"pourgen: error: disk full while writing {exc.filename or dataset_dir}", file=sys.stderr)
            return 2
        traceback.print_exc()
        return 1
    except Exception as exc:
        traceback.print_exc()
        return 3 if is_deterministic_failure(exc) else 1
    return 0


def is_deterministic_failure(exc: BaseException) -> bool:
    """True for failures that the same job would repeat: bad input or a solver blow-up."""
    if isinstance(exc, UserError):
        return True
    solver = sys.modules.get("pourgen.sim.solver")
    return solver is not None and isinstance(exc, solver.SimulationBlowUp)


if __name__ == "__main__":
    sys.exit(main())
