"""The tiny dataset of the pipeline tests: one real pour at the test preset, three
sequences, made by `pourgen generate` in a fresh process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# The [render] section, shared by the configs that render the tiny dataset's simulation again.
TINY_RENDER = """[render]
width = 96
height = 72
renders_per_sim = 3
negative_share = 0.34
viewpoints = "paper"
frame_stride = 1
"""
TINY = """
name = "tiny"
seed = 5
variants = ["cup-bowl-f60-slow"]
[sim]
preset = "test"
duration_s = 0.4
fps = 10
checkpoint_every = 2
""" + TINY_RENDER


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
