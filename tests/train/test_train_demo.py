"""`make demo`'s training settings (train/configs/smoke.toml cut by pourgen.demo) hold a
split the comparison can score: the demo's four renders of one pour give training,
validation and test sequences, with the snapshots a validation set chooses between."""

from pathlib import Path

from train_synthetic import write_synthetic_dataset

from pourgen.demo import DEMO_TRAINING
from train.config import load_train_config
from train.data import read_sequences
from train.loop import split_of

SMOKE = Path(__file__).resolve().parents[2] / "train" / "configs" / "smoke.toml"


def test_the_demo_config_splits_four_renders_into_train_validation_and_test(tmp_path):
    seqs = read_sequences(write_synthetic_dataset(tmp_path / "ds", sequences=4, frames=4, width=32,
                                                  height=24, seed=2))
    for task in ("detection", "tracking"):
        cfg = load_train_config(SMOKE, task, DEMO_TRAINING)
        train_seqs, val_seqs, test_seqs = split_of(cfg, seqs)
        assert len(train_seqs) >= 1 and len(val_seqs) >= 1 and len(test_seqs) >= 1
        ids = [s.render_id for s in train_seqs + val_seqs + test_seqs]
        assert sorted(ids) == sorted(s.render_id for s in seqs)
        assert cfg.optim.snapshot_every > 0
