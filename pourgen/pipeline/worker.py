"""A worker process for one job: ``python -m pourgen.pipeline.worker DATASET RESULT`` with
the job's JSON on stdin. Its output is the job's log; its result, a JSON object, goes to
the file RESULT (atomically) and says whether the record is complete and, if not, the kind
of failure (:func:`pourgen.errors.failure_kind`) and its one-line message.

The exit code says the same (:data:`pourgen.errors.WORKER_EXIT`) for a person reading a
log; the executor reads the result file. A worker that leaves no result crashed or was
killed: a failure of kind ``FailureKind.ERROR`` (retried: it may be transient).
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path
from typing import Any

from pourgen.errors import WORKER_EXIT, FailureKind, disk_error, failure_kind


def run(dataset_dir: str | Path, job: dict[str, Any], renderers: dict | None = None) -> dict[str, Any]:
    """Run ``job``; its structured result: ``{"key", "ok", "kind", "message"}`` (kind and
    message None when ok). Bad input, a blow-up and a full disk print one line to stderr;
    any other failure its traceback."""
    from pourgen.pipeline.jobs import run_job

    try:
        run_job(dataset_dir, job, renderers)
    except Exception as exc:
        kind = failure_kind(exc)
        if kind == FailureKind.ERROR:
            lines = str(exc).strip().splitlines()
            message = f"{type(exc).__name__}: {lines[-1] if lines else ''}".rstrip(": ")
            _log(traceback.format_exc())
        else:
            if isinstance(exc, OSError):  # a full disk below our writers (a mesh, a video)
                exc = disk_error(exc.filename or dataset_dir, exc)
            message = " ".join(str(exc).split())
            _log(f"pourgen: error: {message}\n")
        return {"key": job["key"], "ok": False, "kind": kind, "message": message}
    return {"key": job["key"], "ok": True, "kind": None, "message": None}


def _log(text: str) -> None:
    """``text`` to stderr (the job's log); on a full disk the log may take nothing more,
    and the result (or the exit code) still says what happened."""
    try:
        sys.stderr.write(text)
        sys.stderr.flush()
    except OSError:
        pass


def main() -> int:
    dataset_dir, result_path = sys.argv[1], Path(sys.argv[2])
    job = json.loads(sys.stdin.read())
    result = run(dataset_dir, job)
    try:
        from pourgen.records import write_json

        write_json(result_path, result)
    except Exception:  # the disk is full even for the result: the exit code still says why
        _log(traceback.format_exc())
    return 0 if result["ok"] else WORKER_EXIT[FailureKind(result["kind"])]


if __name__ == "__main__":
    sys.exit(main())
