"""A worker process for one job: ``python -m pourgen.pipeline.worker DATASET`` with the
job's JSON on stdin. Exit 0 when the job's record is complete; its log is the output."""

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
    except Exception:
        traceback.print_exc()
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
