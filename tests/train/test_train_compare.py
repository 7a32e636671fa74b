"""The comparison over seeds: one run per seed and network, scored on the validation
pours, the curve from snapshots, the summary with spreads; an interrupted comparison
resumes."""

import json

import pytest

from train.compare import run_seeds

TINY = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0, "test_fraction": 0.25,
             "val_fraction": 0.25},
    "model": {"conv_channels": [4, 8, 8], "fc_channels": 8, "rec_channels": [4, 4, 4]},
    "optim": {"crop_steps": 2, "full_steps": 4, "crop_batch": 2, "batch": 2, "unroll": 4,
              "snapshot_every": 2, "checkpoint_every": 2},
}


@pytest.mark.slow
def test_seeds_curve_and_summary(synthetic_dataset, tmp_path):
    out = tmp_path / "cmp"
    models = ("cnn", "lstm", "cnn_frames")
    run_seeds(synthetic_dataset, out, TINY, seeds=(0,), tasks=("tracking",), models=models)
    summary = run_seeds(synthetic_dataset, out, TINY, seeds=(0, 1), tasks=("tracking",),
                        models=models)  # seed 0 reused, seed 1 added
    task = summary["tasks"]["tracking"]
    assert summary["seeds"] == [0, 1] and task["seeds"] == [0, 1] and task["scored_on"] == "val"
    # the equal-frames cnn: the lstm's batch x unroll labelled frames per update
    assert task["budgets"]["lstm"]["labelled_frames"] == [8, 8] == task["budgets"]["cnn_frames"]["labelled_frames"]
    assert task["budgets"]["cnn"]["labelled_frames"] == [2, 2]
    assert task["budgets"]["lstm"]["flops"][0] > task["budgets"]["cnn_frames"]["flops"][0] > 0
    assert {"reset_both_memory_ap_slack_0", "memory_after_ap_slack_0"} <= set(task["scores"]["lstm"])
    assert "lstm - cnn_frames ap_slack_0" in task["paired"]
    lstm = task["scores"]["lstm"]
    assert len(lstm["ap_slack_0"]["seeds"]) == 2 and lstm["ap_slack_0"]["std"] is not None
    assert {"memory_ap_slack_0", "fraction_ratio"} <= set(lstm)
    assert {"prior", "visible+prior"} <= set(task["scores"])
    assert set(task["curve"]["lstm"]) == {"2", "4"}  # a snapshot and the final weights
    assert task["curve"]["lstm"]["4"]["ap"]["seeds"] == lstm["ap_slack_0"]["seeds"]
    assert "lstm - cnn ap_slack_0" in task["paired"] and "lstm - prior memory_ap_slack_0" in task["paired"]
    assert task["test_sequences"]["0"] != task["test_sequences"]["1"]  # the seed picks the split
    # one lstm row in each table: scores, memory frames, memory ablated, budget per update
    assert (out / "summary.md").read_text().count("| lstm |") == 4 and (out / "ap_curve.png").is_file()
    metrics = json.loads((out / "seed0" / "eval" / "metrics.json").read_text())
    assert metrics["tasks"]["tracking"]["models"]["cnn"]["checkpoint"] == "../tracking/cnn/final.pt"


@pytest.mark.slow
def test_a_task_asked_for_later_is_run_for_a_scored_seed(synthetic_dataset, tmp_path):
    """A seed compared on tracking alone, then asked for detection as well: detection is
    trained and scored, tracking's runs and scores are kept."""
    out = tmp_path / "cmp"
    cfg = {**TINY, "detection": {"model": {"conv_channels": [4, 4, 8, 8, 8]}}}
    run_seeds(synthetic_dataset, out, cfg, seeds=(0,), tasks=("tracking",), models=("cnn",))
    kept = (out / "seed0" / "eval" / "metrics_tracking.json").read_text()
    summary = run_seeds(synthetic_dataset, out, cfg, seeds=(0,), tasks=("tracking", "detection"),
                        models=("cnn",))
    assert set(summary["tasks"]) == {"tracking", "detection"}
    assert (out / "seed0" / "detection" / "cnn" / "final.pt").is_file()
    assert (out / "seed0" / "eval" / "metrics_tracking.json").read_text() == kept


def test_set_is_parsed_once_into_key_paths(monkeypatch, tmp_path, capsys):
    """``--set`` texts are parsed once, into overrides keyed by their path, which the
    training config applies as they are (the same config as the texts or dotted keys)."""
    import train.compare as compare
    from train.config import load_train_config, parse_sets

    sets = parse_sets(["optim.lr=1e-4", "data.size=[32, 24]", "seed=3"])
    assert sets == {("optim", "lr"): 1e-4, ("data", "size"): [32, 24], ("seed",): 3}
    cfg = load_train_config(TINY, "tracking", sets)
    assert (cfg.optim.lr, cfg.data.size, cfg.seed) == (1e-4, (32, 24), 3)
    texts = ["optim.lr=1e-4", "data.size=[32, 24]", "seed=3"]
    assert cfg == load_train_config(TINY, "tracking", texts)
    assert cfg == load_train_config(TINY, "tracking", {"optim.lr": 1e-4, "data.size": [32, 24], "seed": 3})
    assert load_train_config(TINY, "tracking", {**sets, "seed": 5}).seed == 5  # later keys win

    given = []
    monkeypatch.setattr(compare, "run_seeds", lambda *args, **kw: given.append(args[3]))
    assert compare.main([str(tmp_path), str(tmp_path / "out"), "--set", "optim.lr=1e-4"]) == 0
    assert given == [{("optim", "lr"): 1e-4}]  # what training gets is the parse itself
    assert compare.main([str(tmp_path), str(tmp_path / "out"), "--set", "optim.lr"]) == 2
    assert "pourgen: error: override 'optim.lr' must look like section.key=value" in capsys.readouterr().err
