"""A short CPU training run learns: on held-out synthetic sequences the networks beat
the trivial baselines (always background; the per-pixel prior of the training split),
and the lstm, trained as it is tested, beats the prior on the memory frames too, and
uses its memory there: with every frame seen alone its AP on the frames after the pour
falls by at least a tenth (0.61 -> 0.48 in this run; the issue's third is asked of the
full comparison). The same check fails for the cnn, which has no memory (beating
the prior on memory frames alone, a cnn can do: the bowl's place and the scene's phase
are in view)."""

import numpy as np
import pytest
import torch

from train.checkpoint import load_checkpoint, model_from_checkpoint
from train.data import FrameStore, read_sequences
from train.evaluate import evaluate, memory_use
from train.loop import train
from train.models import build_model

CONFIG = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0, "test_fraction": 0.25},
    "model": {"conv_channels": [16, 32, 32], "fc_channels": 32, "rec_channels": [8, 16, 16]},
    "optim": {"lr": 2e-3, "crop_steps": 40, "full_steps": 120, "crop_batch": 8, "batch": 4,
              "unroll": 12},
}
NET = {"conv_channels": (16, 32, 32), "fc_channels": 32}


def assert_uses_memory(checkpoint, dataset, test_ids):
    """The memory test: the network's AP on the memory frames after the pour drops by
    at least a tenth when every frame is seen alone."""
    seqs = {s.render_id: s for s in read_sequences(dataset)}
    store = FrameStore.for_dataset(dataset, "tracking", (64, 48))
    got = memory_use(model_from_checkpoint(load_checkpoint(checkpoint)), [seqs[i] for i in test_ids], store)
    assert got["drop"] >= 0.1, got
    return got


def _first_frame_agreement(crop_ckpt, dataset, frames=12):
    """Correlation of the crop-trained cnn's probabilities with those of an lstm
    initialised from it, on real frames, the lstm shown each frame ``frames`` times
    from a zero state (its cell settles at the cnn's features)."""
    state = load_checkpoint(crop_ckpt)["state_dict"]
    cnn = build_model("cnn", "tracking", **NET)
    cnn.load_state_dict(state)
    lstm = build_model("lstm", "tracking", rec_channels=(8, 16, 16), **NET)
    lstm.init_from(state)
    store = FrameStore.for_dataset(dataset, "tracking", (64, 48))
    x = torch.from_numpy(np.stack([store.frames(s, [12])[0][0] for s in read_sequences(dataset)]))
    with torch.no_grad():
        a = torch.sigmoid(cnn.eval()(x)).flatten()
        b = torch.sigmoid(lstm.eval()(x[:, None].repeat(1, frames, 1, 1, 1))[:, -1]).flatten()
    return float(torch.corrcoef(torch.stack([a, b]))[0, 1])


@pytest.mark.slow
def test_tracking_networks_beat_trivial_baselines(synthetic_dataset, tmp_path):
    cnn = train(CONFIG, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", {}, False)
    assert _first_frame_agreement(tmp_path / "cnn" / "crop.pt", synthetic_dataset) > 0.9
    lstm = train(CONFIG, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking",
                 {"optim.init_from": str(tmp_path / "cnn" / "crop.pt"),
                  "optim.full_steps": 80}, False)
    task = evaluate([cnn, lstm], synthetic_dataset, tmp_path / "eval", slack_max=1)["tasks"]["tracking"]
    prior = task["baselines"]["prior"]
    for name in ("cnn", "lstm"):
        got = task["models"][name]["slack_0"]
        assert got["best_f1"] > 0.0  # always-background: F1 0
        assert got["ap"] > prior["slack_0"]["ap"] + 0.05, (name, got, prior)
        assert got["best_f1"] > prior["slack_0"]["best_f1"] + 0.05, (name, got, prior)
    memory = task["models"]["lstm"]["memory"]["slack_0"]["ap"]
    assert memory > prior["memory"]["slack_0"]["ap"] + 0.02, (memory, prior["memory"])
    used = assert_uses_memory(lstm, synthetic_dataset, task["test_sequences"])
    print("lstm memory use", used)
    with pytest.raises(AssertionError):  # the test fails for a network without memory
        assert_uses_memory(cnn, synthetic_dataset, task["test_sequences"])
    ablation = task["models"]["lstm"]["ablation"]["reset_both"]["memory_after"]["slack_0"]["ap"]
    assert ablation == pytest.approx(used["ap_alone"], abs=1e-6)
