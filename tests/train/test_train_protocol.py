"""The sealed protocol: a split fixed by simulation in the config, choices scored on the
validation pours, the test pours scored once per configuration (the guard)."""

import json

import pytest
from train_synthetic import write_synthetic_dataset

from pourgen.errors import UserError
from train.checkpoint import load_checkpoint
from train.compare import main as compare_main
from train.data import read_sequences
from train.evaluate import LEDGER, evaluate, fingerprint, read_test_scorings
from train.loop import train

SEALED = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0,
             "val_sims": ["synsim00[01]"], "test_sims": ["synsim002", "synsim003"]},
    "model": {"conv_channels": [4, 8, 8], "fc_channels": 8, "rec_channels": [4, 4, 4]},
    "optim": {"crop_steps": 2, "full_steps": 4, "crop_batch": 2, "batch": 2, "unroll": 4,
              "snapshot_every": 2, "checkpoint_every": 2},
}


@pytest.fixture
def dataset(tmp_path):
    """A dataset of its own: the guard writes its ledger into the dataset folder."""
    return write_synthetic_dataset(tmp_path / "ds", sequences=8, frames=12, width=64, height=48, seed=1)


def test_the_config_fixes_the_split_by_simulation(dataset, tmp_path):
    ckpt = load_checkpoint(train(SEALED, dataset, tmp_path / "cnn", "cnn", "tracking", {}, False))
    again = load_checkpoint(train(SEALED, dataset, tmp_path / "seed5", "cnn", "tracking", {"seed": 5}, False))
    seqs = {s.render_id: s for s in read_sequences(dataset)}
    sims = {side: {seqs[i].sim_id for i in ckpt["split"][side]} for side in ("train", "val", "test")}
    assert sims["val"] == {"synsim000", "synsim001"} and sims["test"] == {"synsim002", "synsim003"}
    assert sims["train"] == {f"synsim{i:03d}" for i in range(4, 8)}
    assert again["split"] == ckpt["split"]  # fixed: the seed no longer draws it
    with pytest.raises(UserError, match="matches none"):
        train(SEALED, dataset, tmp_path / "bad", "cnn", "tracking", {"data.test_sims": ["nope"]}, False)
    with pytest.raises(UserError, match="snapshot_every"):
        train(SEALED, dataset, tmp_path / "bad", "cnn", "tracking", {"optim.snapshot_every": 0}, False)


def test_the_test_pours_are_scored_once_per_configuration(dataset, tmp_path):
    run = train(SEALED, dataset, tmp_path / "cnn", "cnn", "tracking", {}, False)
    ckpt = load_checkpoint(run)
    kw = {"slack_max": 0, "bins": 20, "figures": False}
    val = evaluate([run], dataset, tmp_path / "val", on="val", **kw)["tasks"]["tracking"]
    assert val["test_sequences"] == ckpt["split"]["val"] and val["scored_on"] == "val"
    evaluate([run], dataset, tmp_path / "val2", on="val", **kw)  # validation: as often as wanted
    assert read_test_scorings(dataset) == []

    first = evaluate([run], dataset, tmp_path / "test", on="test", **kw)["tasks"]["tracking"]
    assert first["test_sequences"] == ckpt["split"]["test"]
    ledger = read_test_scorings(dataset)
    assert len(ledger) == 1 and ledger[0]["fingerprint"] == fingerprint(ckpt)
    assert ledger[0]["ap_slack_0"] == first["models"]["cnn"]["slack_0"]["ap"]
    with pytest.raises(UserError, match="already scored"):
        evaluate([run], dataset, tmp_path / "test2", on="test", **kw)
    # the same configuration trained again elsewhere (other threads, another folder) is
    # the same configuration
    rerun = train(SEALED, dataset, tmp_path / "cnn2", "cnn", "tracking", {"threads": 2}, False)
    with pytest.raises(UserError, match="already scored"):
        evaluate([rerun], dataset, tmp_path / "test3", on="test", **kw)
    told = evaluate([run], dataset, tmp_path / "test4", on="test", again=True, **kw)["tasks"]["tracking"]
    assert told["models"]["cnn"]["slack_0"] == first["models"]["cnn"]["slack_0"]
    assert len(read_test_scorings(dataset)) == 2
    # another configuration is a new final configuration: scored once too
    other = train(SEALED, dataset, tmp_path / "lr", "cnn", "tracking", {"optim.lr": 1e-4}, False)
    evaluate([other], dataset, tmp_path / "test5", on="test", **kw)
    assert len(read_test_scorings(dataset)) == 3


def test_a_split_that_is_not_sealed_keeps_no_ledger(dataset, tmp_path):
    loose = {**SEALED, "data": {k: v for k, v in SEALED["data"].items() if not k.endswith("_sims")}}
    run = train(loose, dataset, tmp_path / "cnn", "cnn", "tracking", {}, False)
    for out in ("a", "b"):
        evaluate([run], dataset, tmp_path / out, on="test", slack_max=0, bins=20, figures=False)
    assert not (dataset / LEDGER).exists()
    with pytest.raises(UserError, match="no validation sequences"):
        evaluate([run], dataset, tmp_path / "c", on="val", slack_max=0, bins=20, figures=False)


def test_the_compare_command_refuses_a_second_final_scoring(dataset, tmp_path, capsys):
    config = tmp_path / "sealed.toml"
    config.write_text(
        'threads = 1\n'
        '[data]\nsize = [64, 48]\ncrop_size = [32, 32]\nworkers = 0\n'
        'val_sims = ["synsim00[01]"]\ntest_sims = ["synsim002", "synsim003"]\n'
        '[model]\nconv_channels = [4, 8, 8]\nfc_channels = 8\n'
        '[optim]\ncrop_steps = 2\nfull_steps = 4\ncrop_batch = 2\nbatch = 2\nsnapshot_every = 2\n')
    args = [str(dataset), str(tmp_path / "cmp"), "--config", str(config), "--seeds", "0",
            "--tasks", "tracking", "--models", "cnn"]
    assert compare_main(args) == 0  # trained, scored on the validation pours
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["tasks"]["tracking"]["scored_on"] == "val" and read_test_scorings(dataset) == []
    assert compare_main(args + ["--final"]) == 0
    final = json.loads((tmp_path / "cmp" / "final_summary.json").read_text())["tasks"]["tracking"]
    assert final["scored_on"] == "test" and len(read_test_scorings(dataset)) == 1
    assert final["budgets"]["cnn"]["labelled_frames"] == [2]
    assert compare_main(args + ["--final"]) == 0  # its scores kept: read, not scored again
    assert len(read_test_scorings(dataset)) == 1
    capsys.readouterr()
    other = [str(dataset), str(tmp_path / "cmp2")] + args[2:]
    assert compare_main(other + ["--final"]) == 2  # the same configuration in a new folder
    err = capsys.readouterr().err
    assert err.startswith("pourgen: error: ") and "already scored" in err and err.count("\n") == 1
    assert compare_main(other + ["--again"]) == 2  # --again alone: not a final scoring
    assert compare_main(other + ["--final", "--again"]) == 0
    assert len(read_test_scorings(dataset)) == 2
