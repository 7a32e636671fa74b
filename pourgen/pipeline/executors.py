"""Executors: run a plan's jobs in dependency order with bounded retries.

:class:`LocalExecutor` starts a fresh worker process per job (memory cannot creep over a
long run), at most ``workers`` at once, each with its own log file; a worker dies with
its parent (``PR_SET_PDEATHSIG``) so a killed run leaves nothing writing behind it.
:class:`RayExecutor` runs the same jobs as Ray tasks (``max_calls=1``: a fresh process
per task) with their CPU/GPU needs declared, each task's output in its own log file too.
:class:`InlineExecutor` runs them one after another in this process (one GL context for
all renders: for small runs and tests). All report each finished job to the same
callbacks, and each failure as the worker's structured result (its kind and message), so
the dataset index, the progress and the exit code are the same whichever runs them.
"""

from __future__ import annotations

import ctypes
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pourgen.errors import KIND_BY_WORKER_EXIT, NO_RETRY_KINDS, FailureKind
from pourgen.pipeline.plan import Job, is_done


@dataclass
class Failure:
    """A job that did not complete: its error message, log, attempts, and the kind of
    failure (:func:`pourgen.errors.failure_kind`, or NOT_RUN when a job it depends on
    failed)."""

    key: str
    error: str
    log: str | None
    attempts: int
    kind: FailureKind = FailureKind.ERROR


@dataclass
class Outcome:
    """The jobs of a run that did not complete, by key (the completed ones reached
    ``on_done`` as they finished)."""

    failed: dict[str, Failure] = field(default_factory=dict)


OnDone = Callable[[Job, float], None]


def log_name(key: str, suffix: str = ".log") -> str:
    """The file name of job ``key``'s log (or its result, suffix ".result.json")."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key) + suffix


def _read_result(path: Path) -> dict | None:
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return result if isinstance(result, dict) else None


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _tail(path: Path, offset: int, lines: int = 1) -> str:
    """The last ``lines`` lines a job wrote to its log after byte ``offset`` (this attempt)."""
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            text = f.read().decode(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(line.strip() for line in text[-lines:])


class _Scheduler:
    """Dependency and retry bookkeeping shared by the executors."""

    def __init__(self, dataset_dir: Path, jobs: list[Job], retries: int):
        self.dataset_dir = dataset_dir
        self.jobs = {j.key: j for j in jobs}
        self.order = [j.key for j in jobs]
        self.retries = retries
        self.attempts: dict[str, int] = {}
        self.outcome = Outcome()
        self.finished: set[str] = set()
        self.waiting = list(self.order)

    def ready(self, limit: int | None = None) -> list[Job]:
        """Up to ``limit`` waiting jobs whose dependencies have all finished (taken off the
        queue); a job with a failed dependency fails without running."""
        out: list[Job] = []
        for key in list(self.waiting):
            if limit is not None and len(out) >= limit:
                break
            job = self.jobs[key]
            bad = [d for d in job.deps if d in self.outcome.failed]
            if bad:
                self.waiting.remove(key)
                self.outcome.failed[key] = Failure(key, f"not run: {bad[0]} failed", None, 0,
                                                    FailureKind.NOT_RUN)
            elif all(d in self.finished or d not in self.jobs for d in job.deps):
                self.waiting.remove(key)
                out.append(job)
        return out

    def succeeded(self, job: Job) -> None:
        self.finished.add(job.key)

    def errored(self, job: Job, error: str, log: str | None, kind: FailureKind | str = FailureKind.ERROR) -> bool:
        """Record a failed attempt of this kind (a :class:`FailureKind` or its value, as a
        result file holds it); True when the job should be tried again (never for a
        failure that a retry would repeat)."""
        kind = FailureKind(kind)
        n = self.attempts[job.key] = self.attempts.get(job.key, 0) + 1
        if kind not in NO_RETRY_KINDS and n <= self.retries:
            self.waiting.insert(0, job.key)
            return True
        self.outcome.failed[job.key] = Failure(job.key, error, log, n, kind)
        return False

    @property
    def busy(self) -> bool:
        return bool(self.waiting)


class LocalExecutor:
    """Fresh worker processes on this machine, ``workers`` at a time."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)

    def run(self, dataset_dir: Path, jobs: list[Job], retries: int, on_done: OnDone) -> Outcome:
        logs = Path(dataset_dir) / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        sched = _Scheduler(Path(dataset_dir), jobs, retries)
        running: dict[str, tuple[subprocess.Popen, Job, Path, Path, int, float]] = {}
        try:
            while sched.busy or running:
                for job in sched.ready(self.workers - len(running)):
                    running[job.key] = self._start(dataset_dir, job, logs)
                for key, (proc, job, log, result_path, offset, started) in list(running.items()):
                    if proc.poll() is None:
                        continue
                    del running[key]
                    result = _read_result(result_path)
                    result_path.unlink(missing_ok=True)
                    if proc.returncode == 0 and result and result["ok"] and is_done(dataset_dir, job):
                        sched.succeeded(job)
                        on_done(job, time.perf_counter() - started)
                    elif result and not result["ok"]:
                        sched.errored(job, result["message"], str(log), result["kind"])
                    else:  # no result: the worker crashed, was killed, or could not write it
                        kind = KIND_BY_WORKER_EXIT.get(proc.returncode, FailureKind.ERROR)
                        if proc.returncode < 0:
                            why = f"worker killed by signal {-proc.returncode}"
                        elif kind != FailureKind.ERROR:  # it knew the kind but could not write its result
                            why = f"{kind.replace('-', ' ')} (worker exit code {proc.returncode}, no result written)"
                        else:
                            why = f"worker exited with code {proc.returncode}"
                        tail = _tail(log, offset)
                        sched.errored(job, f"{why}; {tail}" if tail else why, str(log), kind)
                time.sleep(0.02)
        finally:
            for proc, *_ in running.values():
                proc.kill()
        return sched.outcome

    def _start(self, dataset_dir: Path, job: Job, logs: Path):
        log = logs / log_name(job.key)
        result = logs / log_name(job.key, ".result.json")
        result.unlink(missing_ok=True)
        with open(log, "ab") as out:
            offset = out.tell()
            proc = subprocess.Popen(
                [sys.executable, "-m", "pourgen.pipeline.worker", str(dataset_dir), str(result)],
                stdin=subprocess.PIPE, stdout=out, stderr=subprocess.STDOUT,
                preexec_fn=_die_with_parent, env={**os.environ, "OMP_NUM_THREADS": "1"},
            )
        proc.stdin.write(json.dumps(job.as_dict()).encode())
        proc.stdin.close()
        return proc, job, log, result, offset, time.perf_counter()


class RayExecutor:
    """The same jobs as Ray tasks; GPU jobs declare one GPU each."""

    def __init__(self, address: str | None = None, workers: int | None = None):
        self.address = address
        self.workers = workers

    def run(self, dataset_dir: Path, jobs: list[Job], retries: int, on_done: OnDone) -> Outcome:
        from pourgen.pipeline.ray_tasks import connect, submit, wait_one

        connect(self.address, self.workers)
        logs = Path(dataset_dir) / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        sched = _Scheduler(Path(dataset_dir), jobs, retries)
        running: dict[object, tuple[Job, float]] = {}
        while sched.busy or running:
            for job in sched.ready():
                running[submit(dataset_dir, job, logs / log_name(job.key))] = (job, time.perf_counter())
            if not running:
                continue
            ref, result = wait_one(list(running))
            job, started = running.pop(ref)
            log = str(logs / log_name(job.key))
            if result["ok"] and is_done(dataset_dir, job):
                sched.succeeded(job)
                on_done(job, time.perf_counter() - started)
            elif result["ok"]:
                sched.errored(job, "task returned without a complete record", log, FailureKind.ERROR)
            else:
                sched.errored(job, result["message"], log, result["kind"])
        return sched.outcome


class InlineExecutor:
    """The jobs one after another in this process, sharing one GL context per image size
    (no isolation: for small runs and tests). Failures are caught and classified as a
    worker classifies them; their output goes to stderr."""

    def run(self, dataset_dir: Path, jobs: list[Job], retries: int, on_done: OnDone) -> Outcome:
        from pourgen.pipeline.worker import run

        sched = _Scheduler(Path(dataset_dir), jobs, retries)
        renderers: dict = {}
        try:
            while sched.busy:
                for job in sched.ready(1):
                    started = time.perf_counter()
                    result = run(dataset_dir, job.as_dict(), renderers)
                    if result["ok"] and is_done(dataset_dir, job):
                        sched.succeeded(job)
                        on_done(job, time.perf_counter() - started)
                    else:
                        sched.errored(job, result["message"] or "no complete record", None,
                                      result["kind"] or FailureKind.ERROR)
        finally:
            for renderer in renderers.values():
                renderer.release()
        return sched.outcome


EXECUTORS = ("local", "ray", "inline")


def make_executor(name: str, workers: int | None, address: str | None):
    if name == "local":
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(address, workers)
    if name == "inline":
        return InlineExecutor()
    raise ValueError(name)
