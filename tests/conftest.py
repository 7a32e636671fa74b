"""Shared test fixtures."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Tests build the solver's kernels for many small grid shapes and step each only briefly:
# skip Taichi's IR optimisation (7x cheaper builds, slower steps; see ensure_taichi). Set
# before any test imports the solver; CLI subprocesses inherit it.
os.environ.setdefault("POURGEN_FAST_BUILD", "1")


@pytest.fixture
def run_cli():
    """Run ``python -m pourgen ARGS`` in a fresh process; returns the CompletedProcess."""

    def run(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "pourgen", *map(str, args)],
            capture_output=True, text=True, cwd=cwd or ROOT, timeout=timeout,
        )

    return run
