"""Running one job: the library call behind each kind of job.

Used alike by the local executor's worker processes and by Ray tasks. A job writes its
record through the stage's own writer (meta.json last), so a job killed at any moment
leaves either a complete record or an incomplete one that the next run replaces.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pourgen.errors import UserError
from pourgen.records import read_meta


def run_job(dataset_dir: str | Path, job: dict[str, Any]) -> dict[str, Any]:
    """Run ``job`` (a :meth:`Job.as_dict`) for the dataset at ``dataset_dir``; return the record's meta."""
    dataset_dir = Path(dataset_dir)
    fail = os.environ.get("POURGEN_FAIL_JOB")  # fault injection for the executor's tests
    if fail and fail == job["key"]:
        mode = os.environ.get("POURGEN_FAIL_MODE", "raise")
        if mode == "crash":
            os._exit(9)
        if mode == "user":
            raise UserError(f"injected bad input in {job['key']}")
        raise RuntimeError(f"injected failure in {job['key']}")
    params = job["params"]
    if job["kind"] == "simulate":
        from pourgen.config import SimConfig, from_mapping
        from pourgen.sim.pour import simulate_variant

        config = from_mapping(SimConfig, params["config"], "sim")
        path = simulate_variant(params["variant_id"], dataset_dir / "sims", config, seed=params["seed"],
                                progress=False)
    elif job["kind"] == "render":
        path = _render(dataset_dir, job["record"], params)
    else:
        raise ValueError(f"unknown job kind {job['kind']!r}")
    return read_meta(path)


def _render(dataset_dir: Path, record: str, params: dict[str, Any]) -> Path:
    """One sequence: variables drawn from the job's seed, the plan's negative flag fixed."""
    from pourgen.render.renderer import Renderer
    from pourgen.render.scene import SimulationScene
    from pourgen.render.sequence import render_record
    from pourgen.render.variables import apply_overrides, sample_render_variables
    from pourgen.rng import generator

    scene = SimulationScene(dataset_dir / "sims" / params["sim_id"])
    rng = generator(params["seed"], "render", params["sim_id"], params["index"])
    variables = apply_overrides(sample_render_variables(rng, 0.0, params["viewpoints"]),
                                {"negative": params["negative"]})
    renderer = Renderer(params["width"], params["height"])
    try:
        return render_record(renderer, scene, dataset_dir / record, variables, seed=params["seed"],
                             index=params["index"], frame_stride=params["frame_stride"],
                             extra_meta={"viewpoints": params["viewpoints"]})
    finally:
        renderer.release()
