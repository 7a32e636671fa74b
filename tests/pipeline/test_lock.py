"""One writer per dataset folder, with real processes: while `pourgen render` writes a
folder, a second `pourgen render` or `pourgen generate` into it exits 2 in one line naming
the holder; after a kill -9 of the holder the next run takes the folder and finishes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pourgen.errors import UserError
from pourgen.pipeline.lock import LOCK_NAME, DatasetLock
from pourgen.render.synthetic import write_synthetic_simulation

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def _pourgen(*args, wait: bool = True):
    cmd = [sys.executable, "-m", "pourgen", *map(str, args)]
    if not wait:
        return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


def _wait_for_holder(lock: Path, proc: subprocess.Popen, timeout_s: float = 120.0) -> dict:
    """The holder's note in the lock file, once the process has taken the lock."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        if lock.is_file() and lock.stat().st_size:
            return json.loads(lock.read_text())
        time.sleep(0.1)
    raise AssertionError("the first run never took the lock")


def test_second_writer_is_refused_and_a_killed_holder_frees_the_folder(tmp_path):
    sim = write_synthetic_simulation(tmp_path / "sims" / "syn", frames=60, sim_id="syn")
    out = tmp_path / "ds"
    render = ("render", sim, "-o", out, "-n", "4", "--width", "160", "--height", "120", "--workers", "2")
    config = tmp_path / "tiny.toml"
    config.write_text('name = "tiny"\nseed = 1\nvariants = ["cup-bowl-f60-slow"]\n[sim]\npreset = "test"\n')

    holder = _pourgen(*render, wait=False)
    try:
        note = _wait_for_holder(out / LOCK_NAME, holder)
        assert note["pid"] == holder.pid and note["command"] == "pourgen render"
        for second in (render, ("generate", config, "-o", out)):
            refused = _pourgen(*second)
            assert holder.poll() is None, "the holder was still writing while the second was refused"
            assert refused.returncode == 2, refused.stdout + refused.stderr
            lines = refused.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("pourgen: error: ") and "in use by pourgen render" \
                in lines[0] and f"pid {holder.pid} on " in lines[0], lines
        os.killpg(holder.pid, signal.SIGKILL)
        holder.wait()
    finally:
        if holder.poll() is None:
            os.killpg(holder.pid, signal.SIGKILL)
            holder.wait()
    assert (out / LOCK_NAME).stat().st_size, "kill -9 leaves the note behind, and no lock"

    resumed = _pourgen(*render)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    entries = (out / "index.jsonl").read_text().splitlines()
    assert len(entries) == 4 and json.loads((out / "dataset.json").read_text())["complete"]
    assert (out / LOCK_NAME).stat().st_size == 0, "released: the note is gone"


def test_lock_is_one_holder_across_processes_and_free_after_release(tmp_path):
    """In this process: a folder locked by another process is refused; once it exits, taken."""
    code = (f"import sys, time; from pourgen.pipeline.lock import DatasetLock\n"
            f"with DatasetLock({str(tmp_path)!r}, 'holder'):\n    print('held', flush=True); sys.stdin.read()\n")
    other = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True)
    try:
        assert other.stdout.readline().strip() == "held"
        with pytest.raises(UserError, match=rf"in use by holder \(pid {other.pid} on "):
            with DatasetLock(tmp_path, "second"):
                pass
    finally:
        other.stdin.close()
        other.wait(timeout=30)
    with DatasetLock(tmp_path, "second") as lock:
        assert json.loads(lock.path.read_text())["command"] == "second"
    assert lock.path.read_text() == ""
