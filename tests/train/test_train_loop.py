"""Training runs: checkpoints with the resolved config, exact resume, errors, evaluation."""

import json

import pytest
import torch

from pourgen.errors import UserError
from train.config import load_train_config
from train.evaluate import evaluate
from train.loop import load_checkpoint, train

TINY = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0, "stat_frames": 32,
             "test_fraction": 0.25},
    "model": {"fc_channels": 8, "frames": 3, "rec_channels": [4, 4, 4]},
    "optim": {"crop_steps": 2, "full_steps": 4, "crop_batch": 2, "batch": 2, "unroll": 4,
              "checkpoint_every": 2, "log_every": 1},
    "detection": {"model": {"conv_channels": [4, 4, 8, 8, 8]}},
    "tracking": {"model": {"conv_channels": [4, 8, 8]}},
}


def test_config_layers_and_errors(tmp_path):
    cfg = load_train_config(TINY, "tracking", {"optim.lr": 1e-4})
    assert cfg.model.conv_channels == (4, 8, 8) and cfg.optim.lr == 1e-4
    assert load_train_config(None, "tracking").data.size == (130, 100)  # the paper's sizes
    assert load_train_config(None, "detection").optim.unroll == 32
    assert load_train_config(None, "tracking").optim.unroll == 180
    with pytest.raises(UserError, match="unknown config key 'optim.learning_rate'"):
        load_train_config(TINY, "tracking", {"optim.learning_rate": 1})
    with pytest.raises(UserError, match="unknown task"):
        load_train_config(TINY, "segmentation")
    bad = tmp_path / "bad.toml"
    bad.write_text("[data]\nsize = [1, 2, 3]\n")
    with pytest.raises(UserError, match="bad.toml"):
        load_train_config(bad, "detection")


def test_shipped_configs_load():
    for name in ("paper_detection", "paper_tracking", "smoke"):
        for task in ("detection", "tracking"):
            load_train_config(name, task)


def _weights(path):
    return load_checkpoint(path)["state_dict"]


def test_resume_continues_exactly(synthetic_dataset, tmp_path):
    whole = train(TINY, synthetic_dataset, tmp_path / "whole", "mfcnn", "detection", {}, False)
    part = train(TINY, synthetic_dataset, tmp_path / "part", "mfcnn", "detection",
                 {"optim.full_steps": 1}, False)
    assert load_checkpoint(part)["step"] == 1
    (tmp_path / "part" / "final.pt").unlink()  # as if it had stopped after step 1
    resumed = train(TINY, synthetic_dataset, tmp_path / "part", "mfcnn", "detection", {}, True)
    a, b = _weights(whole), _weights(resumed)
    assert all(torch.equal(a[k], b[k]) for k in a)
    ckpt = load_checkpoint(whole)
    assert ckpt["config"]["model"]["conv_channels"] == [4, 4, 8, 8, 8]
    assert ckpt["model"] == "mfcnn" and ckpt["task"] == "detection" and ckpt["done"]
    assert set(ckpt["split"]["test"]).isdisjoint(ckpt["split"]["train"])
    assert (tmp_path / "whole" / "crop.pt").is_file() and any((tmp_path / "whole" / "tb").iterdir())
    with pytest.raises(UserError, match="already holds a training run"):
        train(TINY, synthetic_dataset, tmp_path / "whole", "mfcnn", "detection", {}, False)
    with pytest.raises(UserError, match="cannot resume"):
        (tmp_path / "whole" / "final.pt").unlink()
        train(TINY, synthetic_dataset, tmp_path / "whole", "mfcnn", "detection",
              {"optim.lr": 0.5}, True)


def test_bad_inputs(synthetic_dataset, tmp_path):
    with pytest.raises(UserError, match="unknown model"):
        train(TINY, synthetic_dataset, tmp_path / "x", "unet", "detection", {}, False)
    with pytest.raises(UserError, match="no dataset"):
        train(TINY, tmp_path / "nowhere", tmp_path / "y", "cnn", "detection", {}, False)
    with pytest.raises(UserError, match="checkpoint not found"):
        evaluate([tmp_path / "none.pt"], synthetic_dataset, tmp_path / "e", 1)


def test_lstm_from_crop_cnn_and_evaluation_outputs(synthetic_dataset, tmp_path):
    cnn = train(TINY, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", {}, False)
    lstm = train(TINY, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking", {}, False)
    assert (tmp_path / "lstm" / "cnn_crop" / "crop.pt").is_file()  # trained itself first
    assert load_checkpoint(lstm)["init_from"].endswith("crop.pt")
    metrics = evaluate([cnn, lstm], synthetic_dataset, tmp_path / "eval", slack_max=2, bins=50)
    out = tmp_path / "eval"
    for name in ("pr_tracking.csv", "pr_tracking.png", "qualitative_tracking.png", "metrics.json"):
        assert (out / name).stat().st_size > 0
    task = json.loads((out / "metrics.json").read_text())["tasks"]["tracking"]
    assert task == json.loads(json.dumps(metrics["tasks"]["tracking"]))
    assert set(task["models"]) == {"cnn", "lstm"}
    assert set(task["models"]["lstm"]) >= {"slack_0", "slack_1", "slack_2", "checkpoint"}
    rows = (out / "pr_tracking.csv").read_text().splitlines()
    assert rows[0] == "task,model,slack_px,threshold,precision,recall"
    assert len(rows) == 1 + 3 * 3 * 50  # (cnn, lstm, prior) x 3 slacks x 50 thresholds
