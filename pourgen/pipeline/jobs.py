"""Running one job: the library call behind each kind of job.

Used alike by the local executor's worker processes and by Ray tasks. A job writes its
record through the stage's own writer (meta.json last), so a job killed at any moment
leaves either a complete record or an incomplete one that the next run replaces.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pourgen.records import read_meta


def run_job(dataset_dir: str | Path, job: dict[str, Any]) -> dict[str, Any]:
    """Run ``job`` (a :meth:`Job.as_dict`) for the dataset at ``dataset_dir``; return the record's meta."""
    dataset_dir = Path(dataset_dir)
    fail = os.environ.get("POURGEN_FAIL_JOB")  # fault injection for the executor's tests
    if fail and fail == job["key"]:
        mode = os.environ.get("POURGEN_FAIL_MODE", "raise")
        if mode == "crash":
            os._exit(9)
        raise RuntimeError(f"injected failure in {job['key']}")
    params = job["params"]
    if job["kind"] == "simulate":
        from pourgen.sim.pour import simulate_variant

        path = simulate_variant(params["variant_id"], dataset_dir / "sims", preset=params["preset"],
                                duration_s=params["duration_s"], arch=params["arch"],
                                checkpoint_every=params["checkpoint_every"], progress=False)
    elif job["kind"] == "render":
        from pourgen.render.sequence import render_sequence

        path = render_sequence(dataset_dir / "sims" / params["sim_id"], dataset_dir / job["record"], params)
    else:
        raise ValueError(f"unknown job kind {job['kind']!r}")
    return read_meta(path)
