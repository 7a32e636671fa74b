"""The plan: every job a dataset implies, derived deterministically from its config.

A simulation job per variant (its record named by :func:`pourgen.variants.pour_id`, after
the containers that ``[sim] pourer_mesh`` and ``target_mesh`` put in; those meshes are
checked here, before any job), or none when ``[sim] from`` takes the simulations of an
existing dataset; a render job per sequence, depending on its simulation's job (if any).
``pourgen render SIM...`` plans its render jobs with the same :func:`plan_renders`, so a
sequence has the same id, negative flag, seed and files whichever command made it.
Each job carries everything it needs (its parameters and its own seed, derived from the
dataset seed and the job's key), so any job can be run alone, anywhere, and gives the
same record.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pourgen.config import DatasetConfig, RenderConfig, SimConfig, to_dict
from pourgen.errors import UserError
from pourgen.rng import derive_seed, generator
from pourgen.variants import pour_id, select_variants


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


@dataclass(frozen=True)
class SimSource:
    """A simulation to render: its id, its folder (relative to the dataset when the dataset
    simulates it, absolute when it is another's, only read) and the job that makes it."""

    sim_id: str
    sim_dir: str
    job: str | None = None


def render_id(sim_id: str, index: int, negative: bool) -> str:
    return f"{sim_id}-r{index:04d}{'-neg' if negative else ''}"


def _render_key(sim_id: str, index: int) -> tuple[str, str, int]:
    """The key of sequence ``index`` of simulation ``sim_id`` (:mod:`pourgen.rng`)."""
    return ("render", sim_id, index)


def render_generator(params: dict[str, Any]) -> np.random.Generator:
    """The generator a render job (its ``params``, as :func:`plan_renders` makes them)
    draws its variables from: the job's seed, derived by the plan from the dataset seed
    under the job's key, taken under that key once more. Both steps are here, the one
    place that seeds renders, and together they give every seed the variables it has
    always drawn."""
    return generator(params["seed"], *_render_key(params["sim_id"], params["index"]))


def plan_jobs(config: DatasetConfig) -> list[Job]:
    """All jobs of ``config``, simulations first, in a fixed order."""
    sim = config.sim
    if sim.from_dataset:
        return plan_renders(config.seed, config.render, sims_from_dataset(Path(sim.from_dataset), config.variants))
    gpu = 1.0 if sim.arch in ("cuda", "vulkan") else 0.0
    check_own_meshes(sim)
    jobs: list[Job] = []
    sources: list[SimSource] = []
    for variant in select_variants(config.variants):
        sim_id = pour_id(variant, sim.pourer_mesh, sim.target_mesh)
        if any(s.sim_id == sim_id for s in sources):
            continue  # variants that differ only in a container the mesh replaces: one pour
        sim_key = f"simulate:{sim_id}"
        jobs.append(Job(
            key=sim_key, kind="simulate", record=f"sims/{sim_id}",
            params={"variant_id": variant.id, "config": to_dict(sim), "seed": config.seed},
            num_gpus=gpu,
        ))
        sources.append(SimSource(sim_id, f"sims/{sim_id}", sim_key))
    return jobs + plan_renders(config.seed, config.render, sources)


def check_own_meshes(sim: SimConfig) -> None:
    """A UserError now, before any job, when ``sim.pourer_mesh`` or ``sim.target_mesh``
    cannot be a container (missing, unreadable, not watertight, no opening, too big):
    each is loaded once as every simulation job will load it (reading only)."""
    if not (sim.pourer_mesh or sim.target_mesh):
        return
    from pourgen.geometry import load_container

    for role, path, scale in (("pourer", sim.pourer_mesh, sim.pourer_mesh_scale),
                              ("target", sim.target_mesh, sim.target_mesh_scale)):
        if path:
            try:
                load_container(path, role, scale)
            except UserError as exc:
                raise UserError(f"sim.{role}_mesh: {exc}") from None


def plan_renders(seed: int, render: RenderConfig, sims: list[SimSource]) -> list[Job]:
    """The render jobs of ``sims`` under ``render`` and the dataset ``seed``: per
    simulation ``renders_per_sim`` sequences (or ``total_sequences`` spread evenly), a
    ``negative_share`` of them, drawn per simulation, without liquid."""
    ids = [s.sim_id for s in sims]
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise UserError(f"two simulations named {twice[0]!r}: render ids would collide (render them apart)")
    config = to_dict(render)
    specs = render.variable_specs()
    jobs: list[Job] = []
    for number, source in enumerate(sims):
        n = render.renders_per_sim
        if render.total_sequences:
            share, extra = divmod(render.total_sequences, len(sims))
            n = share + (1 if number < extra else 0)
        negatives = set(generator(seed, "negatives", source.sim_id).permutation(n)[
            : round(n * render.negative_share)].tolist())
        for k in range(n):
            negative = k in negatives
            rid = render_id(source.sim_id, k, negative)
            jobs.append(Job(
                key=f"render:{rid}", kind="render", record=f"renders/{rid}",
                params={"render_id": rid, "sim_id": source.sim_id, "sim_dir": source.sim_dir, "index": k,
                        "negative": negative, "seed": derive_seed(seed, *_render_key(source.sim_id, k)),
                        "render": config, "variables": specs},
                deps=(source.job,) if source.job else (),
            ))
    return jobs


def sims_from_dataset(dataset: Path, variants: tuple[str, ...] = ("all",)) -> list[SimSource]:
    """The complete simulations of the dataset folder ``dataset`` (only read) whose ids
    match ``variants`` (patterns; "all": every one), sorted by id."""
    from pourgen.records import DATASET_NAME, SimulationRecord, inside, is_complete

    dataset = Path(dataset).expanduser().resolve()
    if not (dataset / DATASET_NAME).is_file() or not (dataset / "sims").is_dir():
        raise UserError(f"sim.from = {str(dataset)!r}: not a dataset folder (no {DATASET_NAME} and sims/)")
    found = {}
    for folder in sorted((dataset / "sims").iterdir()):
        inside(dataset, folder.relative_to(dataset), "simulation folder")  # (no symlink out of it)
        if is_complete(folder):
            found[SimulationRecord.open(folder).sim_id] = str(folder)
    if "all" in variants:
        chosen = sorted(found)
    else:
        chosen = []
        for pattern in variants:
            hits = fnmatch.filter(sorted(found), pattern)
            if not hits:
                raise UserError(f"variants: {pattern!r} matches no complete simulation in {dataset}/sims")
            chosen += [h for h in hits if h not in chosen]
        chosen.sort()
    if not chosen:
        raise UserError(f"sim.from = {str(dataset)!r}: it holds no complete simulation")
    return [SimSource(sim_id, found[sim_id]) for sim_id in chosen]


def sims_from_records(sim_dirs: list[Path]) -> list[SimSource]:
    """SimSources of SimulationRecord folders named on the command line (only read)."""
    from pourgen.records import SimulationRecord

    out = []
    for sim_dir in sim_dirs:
        record = SimulationRecord.open(Path(sim_dir).expanduser())
        out.append(SimSource(record.sim_id, str(record.path.resolve())))
    return out


def is_done(dataset_dir: Path, job: Job) -> bool:
    from pourgen.records import is_complete

    return is_complete(Path(dataset_dir) / job.record)
