"""Whole-dataset generation on real (tiny) simulations and renders: determinism, resume
after kill -9, retries and failure reports, the Ray executor, a full disk."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_dataset import TINY_RENDER, generate, tiny_config  # tests/pipeline; the `reference` fixture is in conftest.py

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def tree(folder: Path) -> dict[str, bytes]:
    """Every file of a dataset but the per-job logs, by relative path; meta.json files
    without their wall-clock timings (the only bytes two runs may differ in)."""
    from pourgen.records import comparable_meta

    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder)
        if not p.is_file() or "logs" in rel.parts:
            continue
        data = p.read_bytes()
        if p.name == "meta.json":
            data = json.dumps(comparable_meta(json.loads(data)), sort_keys=True).encode()
        out[rel.as_posix()] = data
    return out


def test_generate_writes_a_complete_indexed_dataset(reference):
    entries = [json.loads(line) for line in (reference / "index.jsonl").read_text().splitlines()]
    assert [e["render_id"] for e in entries] == sorted(e["render_id"] for e in entries)
    assert len(entries) == 3 and sum(e["negative"] for e in entries) == 1
    for e in entries:
        assert {"render_id", "sim_id", "frames", "path"} <= set(e)
        assert (reference / e["path"] / "meta.json").is_file()
        assert len(list((reference / e["path"] / "rgb").glob("*.png"))) == e["frames"]
    info = json.loads((reference / "dataset.json").read_text())
    assert info["complete"] and info["counts"]["sequences"] == 3 and info["counts"]["simulations"] == 1
    assert (reference / "sims" / "cup-bowl-f60-slow" / "meta.json").is_file()


def test_rerun_is_a_no_op(reference, tmp_path):
    before = tree(reference)
    result = generate(tiny_config(tmp_path), reference)
    assert result.returncode == 0, result.stderr
    assert "4 jobs already done" in result.stdout
    assert tree(reference) == before


def test_kill_9_then_resume_gives_identical_files(reference, tmp_path):
    out = tmp_path / "ds"
    config = tiny_config(tmp_path)
    for delay in (4.0, 9.0):  # once during simulation, once later
        proc = generate(config, out, wait=False)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    result = generate(config, out)
    assert result.returncode == 0, result.stdout + result.stderr
    assert tree(out) == tree(reference)
    assert not [p for p in out.rglob("*.tmp")], "nothing half-written survives"


def seeded(reference: Path, out: Path) -> Path:
    """A dataset folder that already holds the reference's complete simulation, so a test
    of rendering and executors need not simulate again (complete records are skipped)."""
    shutil.copytree(reference / "sims", out / "sims")
    return out


def test_failing_job_is_retried_then_reported(reference, tmp_path):
    """A real failure of one job (its record folder is taken by a file: NotADirectoryError)
    is retried, then reported with its log; the other jobs complete; fixed, a rerun finishes."""
    out = seeded(reference, tmp_path / "ds")
    bad = "render:cup-bowl-f60-slow-r0001"
    blocker = out / "renders" / "cup-bowl-f60-slow-r0001"
    blocker.parent.mkdir(parents=True)
    blocker.write_text("not a record folder")
    result = generate(tiny_config(tmp_path), out, "--retries", "1")
    assert result.returncode == 1, result.stdout + result.stderr
    line = next(line for line in result.stdout.splitlines() if line.startswith("FAILED"))
    assert bad in line and "after 2 attempt(s)" in line and "log:" in line and "NotADirectoryError" in line, line
    log = (out / "logs" / "render_cup-bowl-f60-slow-r0001.log").read_text()
    assert log.count("Traceback") == 2, "an unexpected error keeps its traceback, per attempt"
    ids = [json.loads(x)["render_id"] for x in (out / "index.jsonl").read_text().splitlines()]
    assert len(ids) == 2 and "cup-bowl-f60-slow-r0001" not in ids, "the rest completed"
    blocker.unlink()
    result = generate(tiny_config(tmp_path), out)
    assert result.returncode == 0 and len((out / "index.jsonl").read_text().splitlines()) == 3


def test_worker_results_are_typed(reference, tmp_path):
    """The worker's structured result names the kind of a real failure; no log is parsed."""
    from pourgen.config import DatasetConfig, load_config
    from pourgen.pipeline.plan import plan_jobs
    from pourgen.pipeline.worker import run

    cfg = load_config(DatasetConfig, tiny_config(tmp_path))
    job = next(j for j in plan_jobs(cfg) if j.kind == "render").as_dict()
    result = run(tmp_path / "empty", job)  # its simulation is missing: bad input
    assert result == {"key": job["key"], "ok": False, "kind": "bad-input", "message": result["message"]}
    assert "no record" in result["message"]
    out = seeded(reference, tmp_path / "ds")
    assert run(out, job) == {"key": job["key"], "ok": True, "kind": None, "message": None}
    assert (out / job["record"] / "meta.json").is_file()


RERENDER = """
name = "tiny-ior"
seed = 5
[sim]
from = "{source}"
""" + TINY_RENDER + "ior = 1.45\n"


@pytest.fixture(scope="module")
def rerendered(reference, tmp_path_factory) -> tuple[Path, dict[str, bytes]]:
    """A second dataset taking its simulations from the reference, the IOR fixed at 1.45;
    and the reference's files before it ran."""
    tmp = tmp_path_factory.mktemp("rerender")
    before = {p.relative_to(reference).as_posix(): p.read_bytes() for p in reference.rglob("*") if p.is_file()}
    result = generate(tiny_config(tmp, RERENDER.format(source=os.path.relpath(reference, tmp))), tmp / "new")
    assert result.returncode == 0, result.stdout + result.stderr
    return tmp / "new", before


def test_rerender_from_a_dataset_simulates_nothing_and_trains(reference, rerendered, tmp_path):
    out, before = rerendered
    after = {p.relative_to(reference).as_posix(): p.read_bytes() for p in reference.rglob("*") if p.is_file()}
    assert after == before, "the source dataset is only read"
    assert not (out / "sims").exists() and not list((out / "logs").glob("simulate*")), "nothing simulated"
    info = json.loads((out / "dataset.json").read_text())
    assert info["planned"] == {"simulations": 0, "sequences": 3} and info["sims_from"] == str(reference.resolve())
    entries = [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines()]
    assert sorted(e["path"] for e in entries) == sorted(f"renders/{p.name}" for p in (out / "renders").iterdir())
    assert len(entries) == 3 and sum(e["negative"] for e in entries) == 1
    old = {e["render_id"]: json.loads((reference / e["path"] / "meta.json").read_text())["variables"]
           for e in map(json.loads, (reference / "index.jsonl").read_text().splitlines())}
    for e in entries:
        meta = json.loads((out / e["path"] / "meta.json").read_text())
        assert meta["variables"]["ior"] == 1.45 and meta["config"]["ior"] == 1.45
        assert meta["variable_specs"] == {"ior": {"fixed": 1.45}}
        assert (out / e["path"] / meta["sim_path"]).resolve() == (reference / "sims" / e["sim_id"]).resolve()
        # the other variables are drawn as before: fixing one leaves the rest
        assert {k: v for k, v in meta["variables"].items() if not k.startswith("ior")} == \
            {k: v for k, v in old[e["render_id"]].items() if not k.startswith("ior")}
    config = tmp_path / "train.toml"
    config.write_text(TRAIN_TINY)
    run = subprocess.run([sys.executable, "-m", "pourgen", "train", "--dataset", str(out), "--model", "cnn",
                          "--task", "detection", "--config", str(config), "-o", str(tmp_path / "run")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (tmp_path / "run" / "final.pt").is_file()


TRAIN_TINY = """
threads = 1
[data]
size = [64, 48]
crop_size = [32, 32]
workers = 0
split_by = "render"  # one simulation, rendered 3 times
test_fraction = 0.34
[model]
fc_channels = 8
[optim]
crop_steps = 2
full_steps = 2
crop_batch = 2
batch = 2
unroll = 2
checkpoint_every = 2
log_every = 1
[detection.model]
conv_channels = [4, 4, 8, 8, 8]
"""


def test_render_command_gives_the_same_files_as_generate(reference, rerendered, tmp_path):
    """`pourgen render` of the reference's simulation with the same settings: the same
    render ids, negatives, seeds and files as the generated re-render (its sibling)."""
    out, _ = rerendered
    other = out.parent / "by-render"
    cmd = [sys.executable, "-m", "pourgen", "render", str(reference / "sims" / "cup-bowl-f60-slow"), "-o", str(other),
           "-n", "3", "--seed", "5", "--width", "96", "--height", "72", "--negative-share", "0.34",
           "--viewpoints", "paper", "--set", "render.ior=1.45", "--workers", "2"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert tree(other / "renders") == tree(out / "renders")
    assert (other / "index.jsonl").read_bytes() == (out / "index.jsonl").read_bytes()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "3 jobs already done" in again.stdout, "resumable: nothing redone"
    refused = subprocess.run(cmd[:-4] + ["--seed", "6"], capture_output=True, text=True, timeout=600)
    assert refused.returncode == 2 and refused.stderr.strip().startswith("pourgen: error: ")
    assert len(refused.stderr.strip().splitlines()) == 1 and "another config" in refused.stderr


def test_ray_executor_gives_the_same_index(reference, tmp_path):
    pytest.importorskip("ray")
    out = seeded(reference, tmp_path / "ds")
    result = generate(tiny_config(tmp_path), out, "--executor", "ray",
                      env={"RAY_TMPDIR": "/tmp", "RAY_USAGE_STATS_ENABLED": "0"})
    assert result.returncode == 0, result.stdout + result.stderr
    assert (out / "index.jsonl").read_bytes() == (reference / "index.jsonl").read_bytes()
    assert tree(out) == tree(reference)
    ids = [json.loads(line)["render_id"] for line in (out / "index.jsonl").read_text().splitlines()]
    logs = sorted(p.name for p in (out / "logs").glob("*.log"))
    assert logs == sorted(f"render_{rid}.log" for rid in ids), "a log per Ray task, as per local worker"


def test_full_disk_is_a_clear_error_and_keeps_complete_records(reference, tmp_path):
    mount = tmp_path / "small"
    mount.mkdir()
    sim_bytes = sum(p.stat().st_size for p in (reference / "sims").rglob("*") if p.is_file())
    size_kb = int(sim_bytes * 1.3 / 1024) + 64
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mount)]).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        out = mount / "ds"
        result = generate(tiny_config(tmp_path), out, "--retries", "2")
        assert result.returncode == 2, result.stdout + result.stderr
        lines = result.stderr.strip().splitlines()
        assert lines[-1].startswith("pourgen: error: disk full: ") and "Traceback" not in result.stderr, lines
        ran = [line for line in result.stdout.splitlines() if line.startswith("FAILED") and "not run" not in line]
        assert ran and all("after 1 attempt(s)" in line for line in ran), "a full disk is not retried"
        assert any("disk full while writing" in line for line in ran), ran
        from pourgen.records import RenderRecord, SimulationRecord, is_complete

        for rec in out.glob("renders/*"):
            if is_complete(rec):
                RenderRecord.open(rec)
        if is_complete(out / "sims" / "cup-bowl-f60-slow"):
            SimulationRecord.open(out / "sims" / "cup-bowl-f60-slow")
    finally:
        subprocess.run(["umount", "-l", str(mount)])
