"""Ray tasks for the executor (imported only with ``--executor ray``)."""

from __future__ import annotations

from pathlib import Path

from pourgen.errors import StageUnavailable
from pourgen.pipeline.jobs import run_job
from pourgen.pipeline.plan import Job

try:
    import ray
except ImportError:  # pragma: no cover
    raise StageUnavailable("the Ray executor needs ray: pip install 'pourgen[ray]'") from None


@ray.remote(max_calls=1, max_retries=0)
def _run(dataset_dir: str, job: dict) -> str:
    run_job(dataset_dir, job)
    return job["key"]


def connect(address: str | None, workers: int | None) -> None:
    """Join the cluster at ``address``, or start a local Ray with ``workers`` CPUs."""
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False)


def submit(dataset_dir: Path, job: Job):
    return _run.options(num_cpus=job.num_cpus, num_gpus=job.num_gpus).remote(str(dataset_dir), job.as_dict())


def wait_one(refs: list) -> tuple[object, str | None, str]:
    """The first finished task, its error message (None on success) and the failure's kind
    (:func:`pourgen.pipeline.worker.failure_kind`; "error" when the worker was lost)."""
    from pourgen.pipeline.worker import failure_kind

    (ref,), _ = ray.wait(refs, num_returns=1)
    try:
        ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = exc.cause if getattr(exc, "cause", None) else exc
        text = str(cause).strip()
        return ref, f"{type(cause).__name__}: {text.splitlines()[-1] if text else ''}", \
            failure_kind(cause)
    except ray.exceptions.RayError as exc:
        return ref, f"{type(exc).__name__}: worker lost", "error"
    return ref, None, "error"
