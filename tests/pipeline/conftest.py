"""Fixtures of the pipeline tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from tiny_dataset import generate, tiny_config


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """One uninterrupted run of the tiny dataset (shared by the tests that only read it)."""
    tmp = tmp_path_factory.mktemp("reference")
    out = tmp / "ds"
    result = generate(tiny_config(tmp), out)
    assert result.returncode == 0, result.stdout + result.stderr
    return out
