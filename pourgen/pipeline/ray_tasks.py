"""Ray tasks for the executor (imported only with ``--executor ray``).

Each task runs its job through :func:`pourgen.pipeline.worker.run` with its output
(stdout, stderr, tracebacks) appended to the job's own log file under the dataset's
``logs/``, as a local worker's, and returns the worker's structured result.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

from pourgen.errors import FailureKind, StageUnavailable
from pourgen.pipeline.plan import Job

try:
    import ray
except ImportError:  # pragma: no cover
    raise StageUnavailable("the Ray executor needs ray: pip install 'pourgen[ray]'") from None


@ray.remote(max_calls=1, max_retries=0)
def _run(dataset_dir: str, job: dict, log: str) -> dict:
    from pourgen.pipeline.worker import run

    with _output_to(Path(log)):
        return run(dataset_dir, job)


@contextlib.contextmanager
def _output_to(log: Path):
    """File descriptors 1 and 2 (Python's output and the C libraries') appended to ``log``."""
    log.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush(), sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.dup2(fd, 1), os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(saved[0], 1), os.dup2(saved[1], 2)
        for f in (fd, *saved):
            os.close(f)


def connect(address: str | None, workers: int | None) -> None:
    """Join the cluster at ``address``, or start a local Ray with ``workers`` CPUs."""
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False)


def submit(dataset_dir: Path, job: Job, log: Path):
    return _run.options(num_cpus=job.num_cpus, num_gpus=job.num_gpus).remote(str(dataset_dir), job.as_dict(),
                                                                             str(log))


def wait_one(refs: list) -> tuple[object, dict]:
    """The first finished task and its structured result; a task whose worker process was
    lost (killed, out of memory) is a failure of kind ``FailureKind.ERROR`` (retried)."""
    (ref,), _ = ray.wait(refs, num_returns=1)
    try:
        return ref, ray.get(ref)
    except ray.exceptions.RayError as exc:
        return ref, {"ok": False, "kind": FailureKind.ERROR, "message": f"{type(exc).__name__}: worker lost"}
