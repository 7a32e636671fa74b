"""Checkpoints from elsewhere are read as data: a pickle that would run a command is
refused, by the real CLI, before the command runs."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pourgen.errors import UserError
from train.checkpoint import load_checkpoint, save_checkpoint, upgrade_checkpoint

ROOT = Path(__file__).resolve().parents[2]
TINY_TOML = """threads = 1
[data]
size = [64, 48]
crop_size = [32, 32]
workers = 0
[model]
fc_channels = 8
frames = 3
rec_channels = [4, 4, 4]
conv_channels = [4, 4, 8, 8, 8]
[optim]
crop_steps = 1
full_steps = 1
crop_batch = 2
batch = 2
unroll = 4
"""


class _RunsCommand:
    """Unpickled in full, runs ``touch MARKER`` (what a hostile checkpoint could do)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch '{self.marker}'",))


def _hostile_checkpoint(path: Path, marker: Path) -> Path:
    """A file shaped like a pourgen checkpoint whose weights, unpickled, run a command."""
    torch.save({"format": 1, "model": "cnn", "task": "detection", "step": 1,
                "state_dict": _RunsCommand(marker)}, path)
    return path


def _pourgen(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pourgen", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def _assert_refused(run: subprocess.CompletedProcess, marker: Path, path: Path) -> None:
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, run.stderr
    assert len(lines) == 1 and lines[0].startswith("pourgen: error: refusing checkpoint"), run.stderr
    assert str(path) in lines[0] and "posix.system" in lines[0]
    assert not marker.exists(), "the command inside the checkpoint ran"


def test_the_hostile_checkpoint_runs_its_command_when_unpickled_in_full(tmp_path):
    """The payload of the tests below is live: a full unpickle (what torch.load did with
    weights_only=False) touches the marker."""
    marker = tmp_path / "ran"
    path = _hostile_checkpoint(tmp_path / "evil.pt", marker)
    subprocess.run([sys.executable, "-c", f"import torch; torch.load({str(path)!r}, weights_only=False)"],
                   cwd=ROOT, check=False, capture_output=True, timeout=120)
    assert marker.exists()


def test_evaluate_refuses_a_checkpoint_that_would_run_code(synthetic_dataset, tmp_path):
    marker = tmp_path / "ran"
    path = _hostile_checkpoint(tmp_path / "shared.pt", marker)
    run = _pourgen("evaluate", str(path), "--dataset", str(synthetic_dataset), "-o", str(tmp_path / "eval"))
    _assert_refused(run, marker, path)


def test_train_refuses_init_from_a_checkpoint_that_would_run_code(synthetic_dataset, tmp_path):
    marker = tmp_path / "ran"
    path = _hostile_checkpoint(tmp_path / "cnn.pt", marker)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    run = _pourgen("train", "--dataset", str(synthetic_dataset), "--model", "lstm", "--task", "detection",
                   "--config", str(tmp_path / "tiny.toml"), "-o", str(tmp_path / "run"),
                   "--set", f"optim.init_from={path}")
    _assert_refused(run, marker, path)
    assert not (tmp_path / "run" / "final.pt").exists()


def test_resume_refuses_a_last_checkpoint_that_would_run_code(synthetic_dataset, tmp_path):
    marker = tmp_path / "ran"
    (tmp_path / "run").mkdir()
    path = _hostile_checkpoint(tmp_path / "run" / "last.pt", marker)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    run = _pourgen("train", "--dataset", str(synthetic_dataset), "--model", "cnn", "--task", "detection",
                   "--config", str(tmp_path / "tiny.toml"), "-o", str(tmp_path / "run"), "--resume")
    _assert_refused(run, marker, path)
    assert path.read_bytes()  # the file is left as it was, nothing written beside it
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["last.pt"]


def test_an_older_checkpoint_with_numpy_values_says_how_to_convert_it(tmp_path):
    old = tmp_path / "old.pt"
    weights = {"w": torch.arange(3.0)}
    torch.save({"format": 1, "model": "cnn", "pos_weight": np.float64(3.5), "state_dict": weights,
                "dataset_dir": Path("data"), "prior": np.zeros((2, 2), np.float32)}, old)
    with pytest.raises(UserError, match=r"numpy.*python -m train.checkpoint upgrade"):
        load_checkpoint(old)
    new = upgrade_checkpoint(old, tmp_path / "new.pt")
    ckpt = load_checkpoint(new)
    assert type(ckpt["pos_weight"]) is float and ckpt["pos_weight"] == 3.5
    assert ckpt["dataset_dir"] == "data" and torch.equal(ckpt["prior"], torch.zeros(2, 2))
    assert torch.equal(ckpt["state_dict"]["w"], weights["w"])


def test_a_checkpoint_of_the_previous_format_loads_as_it_is(tmp_path):
    """Checkpoints written before this rule kept ``torch.__version__`` (a TorchVersion)."""
    path = tmp_path / "last.pt"
    torch.save({"format": 1, "torch": torch.__version__, "state_dict": {"w": torch.ones(2)}}, path)
    ckpt = load_checkpoint(path)
    assert type(ckpt["torch"]) is str and ckpt["torch"] == str(torch.__version__)
    save_checkpoint(tmp_path / "again.pt", ckpt)  # and can be written again as plain data


def test_save_refuses_what_would_not_load_as_data(tmp_path):
    with pytest.raises(TypeError, match=r"checkpoint\['pos_weight'\] is a numpy.float64"):
        save_checkpoint(tmp_path / "x.pt", {"format": 1, "pos_weight": np.float64(1.0)})
    assert not (tmp_path / "x.pt").exists()
