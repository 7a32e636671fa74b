"""`pourgen generate` and `pourgen render`: plan, simulate what is missing, render what is
missing, index every complete sequence.

Both run their plan (:mod:`pourgen.pipeline.plan`) through the same executors, index and
``dataset.json``. Rerunning the same command after a crash (even kill -9) finishes the
same dataset: complete records are skipped, incomplete ones are replaced, interrupted
simulations resume from their checkpoints, and the index is reconciled with the records
on disk. ``pourgen render`` into a folder it made before extends its index with the new
simulations' sequences (the same seed and render config, or it refuses). One process
writes a folder at a time (:mod:`pourgen.pipeline.lock`): a second is refused in one line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from pourgen import __version__
from pourgen.config import DatasetConfig, RenderConfig, from_mapping, to_dict
from pourgen.errors import DiskFull, FailureKind, UserError
from pourgen.pipeline.executors import Failure, make_executor
from pourgen.pipeline.lock import DatasetLock
from pourgen.pipeline.plan import Job, is_done, plan_jobs, plan_renders, sims_from_records
from pourgen.records import DATASET_NAME, DatasetIndex, read_json, read_meta, write_json


@dataclass
class Summary:
    dataset_dir: Path
    simulations: int = 0
    sequences: int = 0
    frames: int = 0
    disk_bytes: int = 0
    skipped: int = 0
    stage_seconds: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    failed: list[Failure] = field(default_factory=list)

    def report(self) -> str:
        lines = [
            f"dataset {self.dataset_dir}: {self.simulations} simulations, {self.sequences} sequences, "
            f"{self.frames} frames, {self.disk_bytes / 1e6:.1f} MB on disk; {self.skipped} jobs already done",
            "time per stage (job seconds): "
            + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(self.stage_seconds.items()))
            + f"; wall {self.wall_s:.1f} s",
        ]
        for f in self.failed:
            where = f" (log: {f.log})" if f.log else ""
            lines.append(f"FAILED {f.key} after {f.attempts} attempt(s): {f.error}{where}")
        return "\n".join(lines)


def _index_entry(dataset_dir: Path, job: Job) -> dict:
    meta = read_meta(dataset_dir / job.record)
    return {"render_id": job.params["render_id"], "sim_id": job.params["sim_id"],
            "frames": int(meta["frames"]), "path": job.record, "negative": bool(job.params["negative"])}


def _earlier(dataset_dir: Path) -> dict | None:
    path = dataset_dir / DATASET_NAME
    return read_json(path) if path.is_file() else None


def _check_same(dataset_dir: Path, earlier: dict | None, config: dict, canonical) -> None:
    """A UserError unless the dataset in ``dataset_dir`` (if any) was made with ``config``.
    Both go through ``canonical`` (config dict -> config dict, through the dataclass), so a
    config key added since, at its default, does not count as a change."""
    if earlier is None:
        return
    try:
        same = canonical(earlier.get("config") or {}) == canonical(config)
    except (UserError, KeyError, TypeError):  # not a config this version reads
        same = False
    if not same:
        raise UserError(f"{dataset_dir} holds a dataset made with another config: "
                        "use a new folder, or the same config to resume it")


def _canonical_dataset(config: dict) -> dict:
    return to_dict(from_mapping(DatasetConfig, config))


def _canonical_render(config: dict) -> dict:
    return {**config, "render": to_dict(from_mapping(RenderConfig, config["render"], "render"))}


def _disk_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def generate_dataset(config: DatasetConfig, dataset_dir: Path, executor: str = "local",
                     address: str | None = None, workers: int | None = None, retries: int = 2,
                     progress: bool = True) -> Summary:
    """Generate (or finish) the dataset of ``config`` in ``dataset_dir``."""
    dataset_dir = Path(dataset_dir)
    jobs = plan_jobs(config)
    if config.sim.from_dataset and Path(config.sim.from_dataset).resolve() == dataset_dir.resolve():
        raise UserError(f"sim.from is the output folder {dataset_dir}: write the new dataset elsewhere")
    info = {"config": to_dict(config)}
    if config.sim.from_dataset:
        info["sims_from"] = config.sim.from_dataset
    with DatasetLock(dataset_dir, "pourgen generate"):
        _check_same(dataset_dir, _earlier(dataset_dir), to_dict(config), _canonical_dataset)
        return _run_plan(dataset_dir, jobs, info, executor, address, workers, retries, progress)


def render_dataset(sim_dirs: list[Path], dataset_dir: Path, render: RenderConfig, seed: int = 0,
                   executor: str = "local", address: str | None = None, workers: int | None = None,
                   retries: int = 2, progress: bool = True) -> Summary:
    """Render the SimulationRecords ``sim_dirs`` (only read) into the dataset folder
    ``dataset_dir``: the render jobs ``pourgen generate`` would plan for them under this
    ``render`` config and ``seed``, indexed. A folder it rendered before with the same
    config and seed is extended (its earlier simulations stay listed)."""
    dataset_dir = Path(dataset_dir)
    sources = sims_from_records(sim_dirs)
    jobs = plan_renders(seed, render, sources)
    config = {"name": "render", "seed": seed, "render": to_dict(render)}
    with DatasetLock(dataset_dir, "pourgen render"):
        earlier = _earlier(dataset_dir)
        _check_same(dataset_dir, earlier, config, _canonical_render)
        sims = sorted({*(earlier or {}).get("sims", []), *(s.sim_dir for s in sources)})
        return _run_plan(dataset_dir, jobs, {"config": config, "sims": sims}, executor, address, workers,
                         retries, progress)


def _run_plan(dataset_dir: Path, jobs: list[Job], info: dict, executor: str, address: str | None,
              workers: int | None, retries: int, progress: bool) -> Summary:
    from tqdm import tqdm

    start = time.perf_counter()
    dataset_dir.mkdir(parents=True, exist_ok=True)
    write_json(dataset_dir / DATASET_NAME, _dataset_json(info, jobs, False, {}))
    index = DatasetIndex(dataset_dir)
    indexed = index.render_ids()
    todo = []
    for job in jobs:
        if not is_done(dataset_dir, job):
            todo.append(job)
        elif job.kind == "render" and job.params["render_id"] not in indexed:
            index.append(_index_entry(dataset_dir, job))  # completed just before a crash
    summary = Summary(dataset_dir, skipped=len(jobs) - len(todo))
    counts = {"simulate": 0, "render": 0}
    bar = tqdm(total=len(todo), unit="job", desc="generate", disable=not progress, dynamic_ncols=True)

    def on_done(job: Job, seconds: float) -> None:
        counts[job.kind] += 1
        summary.stage_seconds[job.kind] = summary.stage_seconds.get(job.kind, 0.0) + seconds
        if job.kind == "render":
            entry = _index_entry(dataset_dir, job)
            index.append(entry)
            summary.frames += entry["frames"]
        bar.set_postfix(sims=counts["simulate"], renders=counts["render"], frames=summary.frames)
        bar.update(1)

    try:
        outcome = make_executor(executor, workers, address).run(dataset_dir, todo, retries, on_done)
    finally:
        bar.close()
    index.finalize()
    entries = index.entries()
    summary.failed = list(outcome.failed.values())
    summary.simulations = sum(1 for j in jobs if j.kind == "simulate" and is_done(dataset_dir, j))
    summary.sequences = len(entries)
    summary.frames = sum(e["frames"] for e in entries)
    final_counts = {"simulations": summary.simulations, "sequences": summary.sequences,
                    "frames": summary.frames,
                    "negatives": sum(1 for e in entries if e.get("negative"))}
    try:
        write_json(dataset_dir / DATASET_NAME, _dataset_json(info, jobs, not summary.failed, final_counts))
    except DiskFull as exc:  # the earlier dataset.json (complete: false) stays; report the jobs first
        summary.failed.append(Failure(DATASET_NAME, str(exc), None, 1, FailureKind.DISK_FULL))
    summary.disk_bytes = _disk_bytes(dataset_dir)
    summary.wall_s = time.perf_counter() - start
    return summary


def _dataset_json(info: dict, jobs: list[Job], complete: bool, counts: dict) -> dict:
    return {**info, "complete": complete, "counts": counts,
            "planned": {"simulations": sum(j.kind == "simulate" for j in jobs),
                        "sequences": sum(j.kind == "render" for j in jobs)},
            "versions": {"pourgen": __version__}}
