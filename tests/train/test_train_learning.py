"""A short CPU training run learns: on held-out synthetic sequences the networks beat
the trivial baselines (always background; the per-pixel prior of the training split)."""

import pytest

from train.evaluate import evaluate
from train.loop import train

CONFIG = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0, "test_fraction": 0.25},
    "model": {"conv_channels": [16, 32, 32], "fc_channels": 32, "rec_channels": [8, 16, 16]},
    "optim": {"lr": 2e-3, "crop_steps": 40, "full_steps": 120, "crop_batch": 8, "batch": 4,
              "unroll": 12},
}


@pytest.mark.slow
def test_tracking_networks_beat_trivial_baselines(synthetic_dataset, tmp_path):
    cnn = train(CONFIG, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", {}, False)
    lstm = train(CONFIG, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking",
                 {"optim.init_from": str(tmp_path / "cnn" / "crop.pt"),
                  "optim.full_steps": 80}, False)
    task = evaluate([cnn, lstm], synthetic_dataset, tmp_path / "eval", slack_max=1)["tasks"]["tracking"]
    prior = task["baselines"]["prior"]["slack_0"]
    for name in ("cnn", "lstm"):
        got = task["models"][name]["slack_0"]
        assert got["best_f1"] > 0.0  # always-background: F1 0
        assert got["ap"] > prior["ap"] + 0.05, (name, got, prior)
        assert got["best_f1"] > prior["best_f1"] + 0.05, (name, got, prior)
