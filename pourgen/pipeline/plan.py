"""The plan: every job a dataset config implies, derived deterministically from it.

A simulation job per variant; a render job per sequence, depending on its simulation.
Each job carries everything it needs (its parameters and its own seed, derived from
the dataset seed and the job's key), so any job can be run alone, anywhere, and gives
the same record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pourgen.config import DatasetConfig, to_dict
from pourgen.rng import derive_seed, generator
from pourgen.variants import select_variants


@dataclass(frozen=True)
class Job:
    """One unit of work: ``kind`` is "simulate" or "render"; ``record`` is the folder it
    writes, relative to the dataset; ``deps`` are the keys of jobs that must finish first."""

    key: str
    kind: str
    record: str
    params: dict[str, Any] = field(hash=False)
    deps: tuple[str, ...] = ()
    num_cpus: float = 1.0
    num_gpus: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"key": self.key, "kind": self.kind, "record": self.record, "params": self.params,
                "deps": list(self.deps)}


def render_id(sim_id: str, index: int, negative: bool) -> str:
    return f"{sim_id}-r{index:04d}{'-neg' if negative else ''}"


def plan_jobs(config: DatasetConfig) -> list[Job]:
    """All jobs of ``config``, simulations first, in a fixed order."""
    sim, render = config.sim, config.render
    gpu = 1.0 if sim.arch in ("cuda", "vulkan") else 0.0
    jobs: list[Job] = []
    render_jobs: list[Job] = []
    variants = select_variants(config.variants)
    for number, variant in enumerate(variants):
        sim_key = f"simulate:{variant.id}"
        jobs.append(Job(
            key=sim_key, kind="simulate", record=f"sims/{variant.id}",
            params={"variant_id": variant.id, "config": to_dict(sim), "seed": config.seed},
            num_gpus=gpu,
        ))
        n = render.renders_per_sim
        if render.total_sequences:
            share, extra = divmod(render.total_sequences, len(variants))
            n = share + (1 if number < extra else 0)
        negatives = set(generator(config.seed, "negatives", variant.id).permutation(n)[
            : round(n * render.negative_share)].tolist())
        for k in range(n):
            negative = k in negatives
            rid = render_id(variant.id, k, negative)
            render_jobs.append(Job(
                key=f"render:{rid}", kind="render", record=f"renders/{rid}",
                params={"render_id": rid, "sim_id": variant.id, "index": k, "negative": negative,
                        "seed": derive_seed(config.seed, "render", variant.id, k),
                        "width": render.width, "height": render.height,
                        "viewpoints": render.viewpoints, "frame_stride": render.frame_stride},
                deps=(sim_key,),
            ))
    return jobs + render_jobs


def is_done(dataset_dir: Path, job: Job) -> bool:
    from pourgen.records import is_complete

    return is_complete(Path(dataset_dir) / job.record)
