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

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow

TINY = """
name = "tiny"
seed = 5
variants = ["cup-bowl-f60-slow"]
[sim]
preset = "test"
duration_s = 0.4
fps = 10
checkpoint_every = 2
[render]
width = 96
height = 72
renders_per_sim = 3
negative_share = 0.34
viewpoints = "paper"
frame_stride = 1
"""


def tiny_config(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def generate(config: Path, out: Path, *extra: str, env: dict | None = None, wait: bool = True):
    cmd = [sys.executable, "-m", "pourgen", "generate", str(config), "-o", str(out), "--workers", "2", *extra]
    full_env = {**os.environ, **(env or {})}
    if not wait:
        return subprocess.Popen(cmd, env=full_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True)
    return subprocess.run(cmd, env=full_env, capture_output=True, text=True, timeout=900)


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


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """One uninterrupted run of the tiny dataset."""
    tmp = tmp_path_factory.mktemp("reference")
    out = tmp / "ds"
    result = generate(tiny_config(tmp), out)
    assert result.returncode == 0, result.stdout + result.stderr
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
    out = seeded(reference, tmp_path / "ds")
    bad = "render:cup-bowl-f60-slow-r0001"
    for mode, attempts, words, code in (("raise", 2, "injected failure", 1), ("crash", 2, "exited with code 9", 1),
                                        ("user", 1, "injected bad input", 2)):
        result = generate(tiny_config(tmp_path), out, "--retries", "1",
                          env={"POURGEN_FAIL_JOB": bad, "POURGEN_FAIL_MODE": mode})
        assert result.returncode == code, result.stdout + result.stderr
        if code == 2:  # bad input inside a job: a one-line error naming the job and the problem
            last = result.stderr.strip().splitlines()[-1]
            assert last.startswith("pourgen: error: 1 job(s) refused") and bad in last and words in last, last
        line = next(line for line in result.stdout.splitlines() if line.startswith("FAILED"))
        # A retry that would repeat the failure (bad input) is not made.
        assert bad in line and f"after {attempts} attempt(s)" in line and "log:" in line
        assert words in line
        ids = [json.loads(x)["render_id"] for x in (out / "index.jsonl").read_text().splitlines()]
        assert len(ids) == 2 and "cup-bowl-f60-slow-r0001" not in ids, "the rest completed"
    result = generate(tiny_config(tmp_path), out)
    assert result.returncode == 0 and len((out / "index.jsonl").read_text().splitlines()) == 3


def test_ray_executor_gives_the_same_index(reference, tmp_path):
    pytest.importorskip("ray")
    out = seeded(reference, tmp_path / "ds")
    result = generate(tiny_config(tmp_path), out, "--executor", "ray",
                      env={"RAY_TMPDIR": "/tmp", "RAY_USAGE_STATS_ENABLED": "0"})
    assert result.returncode == 0, result.stdout + result.stderr
    assert (out / "index.jsonl").read_bytes() == (reference / "index.jsonl").read_bytes()
    assert tree(out) == tree(reference)


def test_full_disk_is_a_clear_error_and_keeps_complete_records(reference, tmp_path):
    mount = tmp_path / "small"
    mount.mkdir()
    sim_bytes = sum(p.stat().st_size for p in (reference / "sims").rglob("*") if p.is_file())
    size_kb = int(sim_bytes * 1.3 / 1024) + 64
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(mount)]).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        out = mount / "ds"
        result = generate(tiny_config(tmp_path), out, "--retries", "0")
        assert result.returncode == 2, result.stdout + result.stderr
        assert "disk full" in result.stderr and "Traceback" not in result.stderr.splitlines()[-1]
        from pourgen.records import RenderRecord, SimulationRecord, is_complete

        for rec in out.glob("renders/*"):
            if is_complete(rec):
                RenderRecord.open(rec)
        if is_complete(out / "sims" / "cup-bowl-f60-slow"):
            SimulationRecord.open(out / "sims" / "cup-bowl-f60-slow")
    finally:
        subprocess.run(["umount", "-l", str(mount)])
