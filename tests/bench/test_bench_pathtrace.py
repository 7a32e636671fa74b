"""bench/bench_pathtrace.py without Mitsuba (a fresh `make setup`): skipped in one line with
the runner's SKIP code, so `make bench` passes and the old path-tracer figures stay marked
as not remeasured."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
from results_io import SKIP  # noqa: E402


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is not None, reason="Mitsuba is installed here")
def test_without_mitsuba_the_program_skips_in_one_line(tmp_path):
    results = tmp_path / "results.json"
    proc = subprocess.run([sys.executable, str(BENCH / "bench_pathtrace.py"), "--results", str(results)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == SKIP, proc.stderr
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert lines == ["bench_pathtrace.py: skipped: Mitsuba 3 is not installed (make pathtrace installs it)"]
    assert not results.exists()  # nothing measured, nothing written
