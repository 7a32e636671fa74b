"""Two processes under torchrun (gloo, CPU) train one DistributedDataParallel model."""

import json
import subprocess
import sys

import pytest
import torch

from train.checkpoint import load_checkpoint

SCRIPT = """
import json, sys
from pathlib import Path
from train.loop import train
train(json.loads(sys.argv[3]), Path(sys.argv[1]), Path(sys.argv[2]), "cnn", "tracking", {}, False)
"""

CONFIG = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0},
    "model": {"conv_channels": [4, 8, 8], "fc_channels": 8},
    "optim": {"crop_steps": 2, "full_steps": 3, "crop_batch": 2, "batch": 2},
}


@pytest.mark.slow
def test_torchrun_two_processes(synthetic_dataset, tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(script), str(synthetic_dataset), str(out), json.dumps(CONFIG)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    ckpt = load_checkpoint(out / "final.pt")  # written once, by rank 0
    assert ckpt["step"] == 3 and ckpt["done"]
    assert all(torch.isfinite(v).all() for v in ckpt["state_dict"].values())
