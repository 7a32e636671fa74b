"""Running one job: the library call behind each kind of job.

Used alike by the local executor's worker processes, by Ray tasks and by the in-process
executor. A job writes its record through the stage's own writer (meta.json last), so a
job killed at any moment leaves either a complete record or an incomplete one that the
next run replaces.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_job(dataset_dir: str | Path, job: dict[str, Any], renderers: dict | None = None) -> Path:
    """Run ``job`` (a :meth:`Job.as_dict`) for the dataset at ``dataset_dir``; return the
    record's folder. ``renderers``: a cache of GL renderers by image size, for a process
    that runs many render jobs (the caller releases them)."""
    dataset_dir = Path(dataset_dir)
    params = job["params"]
    if job["kind"] == "simulate":
        from pourgen.config import SimConfig, from_mapping
        from pourgen.sim.pour import simulate_variant

        config = from_mapping(SimConfig, params["config"], "sim")
        return simulate_variant(params["variant_id"], dataset_dir / "sims", config, seed=params["seed"],
                                progress=False)
    if job["kind"] == "render":
        return _render(dataset_dir, job["record"], params, renderers)
    raise ValueError(f"unknown job kind {job['kind']!r}")


def _render(dataset_dir: Path, record: str, params: dict[str, Any], renderers: dict | None) -> Path:
    """One sequence: variables drawn from the job's seed and specs, the plan's negative flag."""
    from pourgen.config import RenderConfig, from_mapping
    from pourgen.pipeline.plan import render_generator
    from pourgen.render.renderer import Renderer
    from pourgen.render.scene import SimulationScene
    from pourgen.render.sequence import render_record
    from pourgen.render.variables import sample_render_variables

    config = from_mapping(RenderConfig, params["render"], "render")
    scene = SimulationScene(dataset_dir / params["sim_dir"])
    variables = sample_render_variables(render_generator(params), config.viewpoints, params["variables"],
                                        bool(params["negative"]))
    size = (config.width, config.height)
    cached = renderers is not None and size in renderers
    renderer = renderers[size] if cached else Renderer(*size)
    if renderers is not None:
        renderers[size] = renderer
    try:
        return render_record(renderer, scene, dataset_dir / record, variables, seed=params["seed"],
                             index=params["index"], frame_stride=config.frame_stride,
                             extra_meta={"viewpoints": config.viewpoints, "config": params["render"],
                                         "variable_specs": params["variables"]})
    finally:
        if renderers is None:
            renderer.release()
