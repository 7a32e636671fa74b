"""Training runs: checkpoints with the resolved config, exact resume, errors, evaluation."""

import json

import numpy as np
import pytest
import torch

from pourgen.errors import UserError
from train.checkpoint import load_checkpoint, model_from_checkpoint
from train.config import load_train_config
from train.data import FrameStore, load_frame, read_sequences
from train.evaluate import evaluate
from train.loop import train
from train.models import LSTMCNN
from train.predict import predict_sequence

TINY = {
    "threads": 1,
    "data": {"size": [64, 48], "crop_size": [32, 32], "workers": 0, "test_fraction": 0.25},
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
    assert load_train_config(None, "tracking").data.split_by == "sim"  # no pour on both sides
    for name in ("paper_detection", "paper_tracking"):
        assert load_train_config(name, "tracking").data.split_by == "sim"
    with pytest.raises(UserError, match="unknown config key 'optim.learning_rate'"):
        load_train_config(TINY, "tracking", {"optim.learning_rate": 1})
    with pytest.raises(UserError, match="unknown task"):
        load_train_config(TINY, "segmentation")
    bad = tmp_path / "bad.toml"
    bad.write_text("[data]\nsize = [1, 2, 3]\n")
    with pytest.raises(UserError, match="bad.toml"):
        load_train_config(bad, "detection")


def test_shipped_configs_load():
    for name in ("paper_detection", "paper_tracking", "smoke", "compare_cpu", "paper_camera"):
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
    # a finished run is reused only where it was trained as asked
    assert train(TINY, synthetic_dataset, tmp_path / "whole", "mfcnn", "detection",
                 {"optim.log_every": 2, "threads": 2}, True) == whole
    for change in ({"optim.lr": 0.5}, {"optim.full_steps": 6}, {"data.val_fraction": 0.25}):
        with pytest.raises(UserError, match="finished mfcnn detection run that differs in"):
            train(TINY, synthetic_dataset, tmp_path / "whole", "mfcnn", "detection", change, True)
    with pytest.raises(UserError, match="finished mfcnn detection run that differs in model/task"):
        train(TINY, synthetic_dataset, tmp_path / "whole", "cnn", "detection", {}, True)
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


def test_output_starts_at_the_weighted_losses_best_constant(synthetic_dataset, tmp_path):
    """Untrained, a network predicts the best constant of its loss everywhere: the
    training positive rate p unweighted (pos_weight 1), w p / (w p + 1 - p) with liquid
    weighted w (1/2 for w = (1 - p) / p); the lstm keeps the cnn's output layer."""
    zero = {"optim.crop_steps": 0, "optim.full_steps": 0}
    plain = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "p", "cnn", "detection",
                                  {**zero, "optim.pos_weight": 1.0}, False))
    p = plain["positive_rate"]
    assert 0 < p < 0.2
    assert float(plain["state_dict"]["up.deconv.bias"]) == pytest.approx(float(np.log(p / (1 - p))), abs=1e-5)
    auto = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "a", "cnn", "detection", zero, False))
    w = auto["pos_weight"]
    assert w == pytest.approx(min(100.0, (1 - p) / p), rel=1e-6)  # capped at optim.max_pos_weight
    # logit of w p / (w p + 1 - p); 0 (probability 1/2) when w = (1 - p) / p
    assert float(auto["state_dict"]["up.deconv.bias"]) == pytest.approx(float(np.log(w * p / (1 - p))), abs=1e-5)
    lstm = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "l", "lstm", "detection",
                                 {**zero, "optim.pos_weight": 3.0,
                                  "optim.init_from": str(tmp_path / "p" / "final.pt")}, False))
    assert torch.equal(lstm["state_dict"]["up.deconv.bias"], plain["state_dict"]["up.deconv.bias"])


@pytest.mark.parametrize("streams", [0, 4])
def test_lstm_trains_on_its_own_carried_predictions(synthetic_dataset, tmp_path, monkeypatch, streams):
    """Each training chunk starts from the state and the (detached) probability map its
    group's chunk before ended with, and a lane's state is zeroed exactly where a
    sequence begins: the network is trained as it is tested, never fed the truth. With
    4 streams at batch 2 the two groups of lanes take turns."""
    calls = []
    forward = LSTMCNN.forward

    def spy(self, x, prev=None, state=None, start=None, return_state=False):
        out = forward(self, x, prev, state, start=start, return_state=return_state)
        if torch.is_grad_enabled():  # the training chunks (the warm-up runs without)
            calls.append({"prev": prev, "state": state, "start": start, "out": out})
        return out

    monkeypatch.setattr(LSTMCNN, "forward", spy)
    assert {s.frames for s in read_sequences(synthetic_dataset)} == {24}
    train(TINY, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking",
          {"optim.full_steps": 8, "optim.unroll": 5, "optim.streams": streams}, False)
    lanes = streams or TINY["optim"]["batch"]
    groups = lanes // TINY["optim"]["batch"]
    assert len(calls) == 8 and all(c["out"][0].shape[:2] == (2, 5) for c in calls)
    for before, now in zip(calls, calls[groups:]):  # the same group's chunks in turn
        logits, (h, c), last = before["out"]
        assert now["prev"] is not None and now["state"] is not None
        assert torch.equal(now["prev"], torch.sigmoid(logits[:, -1]).detach())
        assert not now["prev"].requires_grad and torch.equal(now["state"][0], h.detach())
        assert torch.equal(now["state"][1], c.detach())
    for g in range(groups):
        starts = torch.cat([c["start"] for c in calls[g::groups]], dim=1)  # (2, 5 * turns)
        for row, lane in enumerate(range(g, lanes, groups)):
            offset = 24 * lane // lanes
            want = [(offset + j) % 24 == 0 for j in range(starts.shape[1])]
            assert starts[row].tolist() == want


def test_lstm_resumes_exactly(synthetic_dataset, tmp_path):
    init = {"optim.init_from": str(tmp_path / "cnn" / "crop.pt"), "optim.checkpoint_every": 3}
    train(TINY, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", {"optim.full_steps": 0}, False)
    whole = train(TINY, synthetic_dataset, tmp_path / "whole", "lstm", "tracking",
                  {**init, "optim.full_steps": 5}, False)
    part = train(TINY, synthetic_dataset, tmp_path / "part", "lstm", "tracking",
                 {**init, "optim.full_steps": 3}, False)
    assert load_checkpoint(part)["carry"] is not None
    (tmp_path / "part" / "final.pt").unlink()
    resumed = train(TINY, synthetic_dataset, tmp_path / "part", "lstm", "tracking",
                    {**init, "optim.full_steps": 5}, True)
    a, b = _weights(whole), _weights(resumed)
    assert all(torch.equal(a[k], b[k]) for k in a)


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
    assert len(rows) == 1 + 4 * 3 * 50  # (cnn, lstm, prior, visible+prior) x 3 slacks x 50
    assert not task["models"]["lstm"]["checkpoint"].startswith("/")  # no machine paths

    # every frame of every test sequence is scored, and the memory frames are those
    # without visible liquid, counted here from the PNGs
    seqs = {s.render_id: s for s in read_sequences(synthetic_dataset)}
    test = [seqs[i] for i in task["test_sequences"]]
    frames = [load_frame(s, k, "tracking", (64, 48)) for s in test for k in range(s.frames)]
    memory = [f for f in frames if not f[0][2].any()]
    assert 0 < len(memory) < len(frames)
    for name in ("cnn", "lstm", "prior", "visible+prior"):
        got = task["models"].get(name) or task["baselines"][name]
        assert got["frames"] == len(frames) == task["frames"]
        assert got["positives"] == sum(int(f[1].sum()) for f in frames)
        assert got["memory"]["frames"] == len(memory) == task["memory_frames"]
        assert got["memory"]["positives"] == sum(int(f[1].sum()) for f in memory)
    fraction = task["models"]["lstm"]["liquid_fraction"]
    assert fraction["true"] == pytest.approx(np.mean([f[1].mean() for f in frames]), abs=1e-6)


def test_evaluation_carries_the_lstm_state_through_a_sequence(synthetic_dataset, tmp_path):
    """Scoring a sequence in chunks gives what one unroll over all of it gives."""
    lstm = train(TINY, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking", {}, False)
    model = model_from_checkpoint(load_checkpoint(lstm))
    seq = read_sequences(synthetic_dataset)[1]
    store = FrameStore("tracking", (64, 48), tmp_path / "cache")
    chunked = np.stack([p for _, p, _, _ in predict_sequence(model, seq, store, chunk=5)])
    assert [k for k, *_ in predict_sequence(model, seq, store, chunk=7)] == list(range(seq.frames))
    x, _ = store.frames(seq, range(seq.frames))
    with torch.no_grad():
        whole = torch.sigmoid(model(torch.from_numpy(x)[None]))[0, :, 0].numpy()
    assert np.allclose(chunked, whole, atol=1e-5)


def test_checkpoints_are_written_whole_and_synced(tmp_path, monkeypatch):
    import errno
    import os

    import pourgen.records
    from pourgen.errors import DiskFull
    from train.checkpoint import save_checkpoint as _save

    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(pourgen.records.os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    path = tmp_path / "last.pt"
    _save(path, {"format": 1, "w": torch.arange(3.0)})
    assert synced, "the checkpoint was renamed into place without an fsync"
    assert torch.equal(torch.load(path)["w"], torch.arange(3.0))

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pourgen.records.os, "fsync", full)
    with pytest.raises(DiskFull, match="disk full"):
        _save(path, {"format": 1, "w": torch.zeros(3)})
    assert torch.equal(torch.load(path)["w"], torch.arange(3.0))  # the previous one kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]  # no partial file left


def test_checkpoints_keep_the_moving_average_of_the_weights(synthetic_dataset, tmp_path):
    """With optim.average = d, a checkpoint's weights are a_k = d a_(k-1) + (1 - d) w_k
    over the trained weights w_k (a_0 = w_0, the initialisation), the trained ones kept
    beside them; a resumed run continues both exactly."""
    avg = {"optim.average": 0.5, "optim.crop_steps": 0, "optim.snapshot_every": 1}
    w0 = _weights(train(TINY, synthetic_dataset, tmp_path / "init", "cnn", "detection",
                        {**avg, "optim.full_steps": 0}, False))
    final = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "run", "cnn", "detection",
                                  {**avg, "optim.full_steps": 2}, False))
    snap = load_checkpoint(tmp_path / "run" / "snapshots" / "full_000001.pt")
    w1, w2 = snap["trained_state_dict"], final["trained_state_dict"]
    assert not torch.equal(w1["up.deconv.weight"], w2["up.deconv.weight"])
    for k in w0:
        a1 = 0.5 * w0[k] + 0.5 * w1[k]
        assert torch.allclose(snap["state_dict"][k], a1, atol=1e-6)
        assert torch.allclose(final["state_dict"][k], 0.5 * a1 + 0.5 * w2[k], atol=1e-6)
    part = train(TINY, synthetic_dataset, tmp_path / "part", "cnn", "detection",
                 {**avg, "optim.full_steps": 1, "optim.checkpoint_every": 1}, False)
    part.unlink()
    resumed = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "part", "cnn", "detection",
                                    {**avg, "optim.full_steps": 2, "optim.checkpoint_every": 1}, True))
    for key in ("state_dict", "trained_state_dict"):
        assert all(torch.equal(final[key][k], resumed[key][k]) for k in w0)


@pytest.mark.parametrize("name", ["cnn", "lstm"])
def test_validation_set_chooses_the_final_weights(synthetic_dataset, tmp_path, monkeypatch, name):
    """With data.val_fraction, whole simulations of the training side are held out; every
    snapshot and the last weights are scored there (here by a stand-in score falling
    over training, so the first snapshot is the best), and final.pt holds the best
    one's weights, chosen without the test set."""
    import train.loop as loop

    real = loop.validation_ap
    falling = iter([0.5, 0.4, 0.3])
    seen = []

    def score(model, seqs, store):
        seen.append(real(model, seqs, store))  # the real score runs on the validation set
        return next(falling)

    monkeypatch.setattr(loop, "validation_ap", score)
    over = {"data.val_fraction": 0.3, "optim.full_steps": 6, "optim.snapshot_every": 2}
    final = train(TINY, synthetic_dataset, tmp_path / name, name, "tracking", over, False)
    ckpt = load_checkpoint(final)
    split = ckpt["split"]
    seqs = {s.render_id: s for s in read_sequences(synthetic_dataset)}
    sims = {side: {seqs[i].sim_id for i in split[side]} for side in ("train", "val", "test")}
    assert sims["val"] and not (sims["val"] & sims["train"]) and not (sims["val"] & sims["test"])
    assert len(seen) == 3 and all(0.0 <= a <= 1.0 for a in seen)
    assert json.loads((tmp_path / name / "val.json").read_text())["ap"] == {"2": 0.5, "4": 0.4, "6": 0.3}
    assert ckpt["step"] == 2 and ckpt["selected"] == {"step": 2, "val_ap": 0.5, "last_step": 6}
    first = load_checkpoint(tmp_path / name / "snapshots" / "full_000002.pt")["state_dict"]
    last = load_checkpoint(tmp_path / name / "snapshots" / "full_000006.pt")["state_dict"]
    assert all(torch.equal(v, first[k]) for k, v in ckpt["state_dict"].items())
    assert not all(torch.equal(v, last[k]) for k, v in ckpt["state_dict"].items())
    with pytest.raises(UserError, match="snapshot_every"):
        train(TINY, synthetic_dataset, tmp_path / "no_snapshots", name, "tracking",
              {"data.val_fraction": 0.3}, False)


def test_wall_time_adds_up_over_resumed_calls(synthetic_dataset, tmp_path, monkeypatch):
    """A run's wall time counts every call that trained it, not only the last one: the
    clock is moved on 100 s between the two calls here, which must not count, while each
    call's own time does."""
    import train.loop as loop

    clock = [1000.0]

    def tick():
        clock[0] += 1.0  # every reading of the clock: one second of training
        return clock[0]

    monkeypatch.setattr(loop.time, "time", tick)
    over = {"optim.crop_steps": 0, "optim.checkpoint_every": 1}
    part = train(TINY, synthetic_dataset, tmp_path / "run", "cnn", "detection", {**over, "optim.full_steps": 2}, False)
    first = load_checkpoint(part)["wall_time_s"]
    assert first > 0
    part.unlink()
    clock[0] += 100.0  # idle between the calls
    resumed = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "run", "cnn", "detection",
                                    {**over, "optim.full_steps": 4}, True))["wall_time_s"]
    before = load_checkpoint(tmp_path / "run" / "last.pt")
    assert before["step"] == 4
    assert first < resumed < first + 100.0


def test_time_spans_in_seconds_become_frames_at_the_datasets_rate(synthetic_dataset, tmp_path):
    """The synthetic sequences run at 10 frames/s: 0.3 s of mfcnn window is 3 frames, a
    0.55 s unroll 6 (rounded); a dataset without a frame rate refuses seconds."""
    from train.config import frames_of, resolve_time_spans

    assert frames_of(32 / 30, 30 / 3) == 11 and frames_of(180 / 30, 10) == 60  # the paper's at stride 3
    spans = {"model.window_s": 0.3, "optim.unroll_s": 0.55, "optim.crop_steps": 0, "optim.full_steps": 1}
    mf = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "mf", "mfcnn", "tracking", spans, False))
    assert mf["config"]["model"]["frames"] == 3 and mf["config"]["optim"]["unroll"] == 6
    assert mf["config"]["model"]["window_s"] == 0.3
    with pytest.raises(UserError, match="frame rate"):
        resolve_time_spans(load_train_config(TINY, "tracking", {"optim.unroll_s": 1.0}), None)
    resumed = train(TINY, synthetic_dataset, tmp_path / "mf", "mfcnn", "tracking", spans, True)
    assert resumed == tmp_path / "mf" / "final.pt"


def test_lstm_starts_from_the_cnns_trained_weights_not_their_average(synthetic_dataset, tmp_path):
    over = {"optim.average": 0.9, "optim.full_steps": 0, "optim.crop_steps": 3}
    train(TINY, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", over, False)
    crop = load_checkpoint(tmp_path / "cnn" / "crop.pt")
    lstm = load_checkpoint(train(TINY, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking",
                                 {**over, "optim.init_from": str(tmp_path / "cnn" / "crop.pt")}, False))
    key = "trunk.0.weight"
    assert not torch.equal(crop["trained_state_dict"][key], crop["state_dict"][key])
    assert torch.equal(lstm["trained_state_dict"][key], crop["trained_state_dict"][key])


def test_memory_groups_and_the_lstm_ablation(synthetic_dataset, tmp_path):
    """The memory frames split into before / after the pour and negatives, which add up
    to them; the lstm is scored with its state, its prediction and both reset, the
    last the same as every frame played alone from zeros."""
    lstm = train(TINY, synthetic_dataset, tmp_path / "lstm", "lstm", "tracking", {}, False)
    task = evaluate([lstm], synthetic_dataset, tmp_path / "eval", slack_max=1, bins=50,
                    figures=False)["tasks"]["tracking"]
    got = task["models"]["lstm"]
    groups = ("memory_before", "memory_after", "memory_negative")
    assert sum(got[g]["frames"] for g in groups) == got["memory"]["frames"] > 0
    assert sum(got[g]["positives"] for g in groups) == got["memory"]["positives"]
    assert got["memory_negative"]["positives"] == 0 and got["memory_negative"]["slack_0"]["ap"] is None
    assert got["memory_after"]["frames"] > 0 and got["memory_before"]["frames"] > 0
    assert set(got["ablation"]) == {"reset_state", "reset_prediction", "reset_both"}
    assert got["wall_time_s"] > 0
    for reset in got["ablation"].values():
        assert reset["frames"] == got["frames"] and reset["memory"]["frames"] == got["memory"]["frames"]
    model = model_from_checkpoint(load_checkpoint(lstm))
    seqs = {s.render_id: s for s in read_sequences(synthetic_dataset)}
    seq = seqs[task["test_sequences"][0]]
    store = FrameStore("tracking", (64, 48), tmp_path / "cache")
    alone = np.stack([p for _, p, _, _ in predict_sequence(model, seq, store, reset="both")])
    x, _ = store.frames(seq, range(seq.frames))
    with torch.no_grad():
        each = torch.sigmoid(model(torch.from_numpy(x)[:, None]))[:, 0, 0].numpy()  # every frame a sequence
    assert np.allclose(alone, each, atol=1e-5)
    carried = np.stack([p for _, p, _, _ in predict_sequence(model, seq, store)])
    assert not np.allclose(alone, carried, atol=1e-4)
    with pytest.raises(UserError, match="reset"):
        list(predict_sequence(model_from_checkpoint(load_checkpoint(
            train(TINY, synthetic_dataset, tmp_path / "cnn", "cnn", "tracking", {}, False))), seq, store,
            reset="state"))


def test_resume_rules_take_or_keep_every_key_they_name():
    """Each key that :data:`RESUME_RULES` lets a resumed run change takes the new value
    (or keeps the checkpoint's, where the rule says so); any other change is refused."""
    from train.config import config_from_dict, config_to_dict
    from train.loop import KEPT, RESUME_RULES, TAKEN, resumed_config

    stored = load_train_config(TINY, "tracking")
    ckpt = {"config": config_to_dict(stored), "model": "cnn", "task": "tracking"}
    given = config_to_dict(stored)
    for key in RESUME_RULES:
        *sections, name = key.split(".")
        node = given
        for section in sections:
            node = node[section]
        old = node[name]
        node[name] = {"auto": "cpu", "cpu": "auto"}.get(old, old + 1 if isinstance(old, int) else "other.pt")
    got = config_to_dict(resumed_config(ckpt, config_from_dict(given), "cnn", "tracking", "last.pt"))
    for key, rule in RESUME_RULES.items():
        *sections, name = key.split(".")
        a, b, s = got, given, ckpt["config"]
        for section in sections:
            a, b, s = a[section], b[section], s[section]
        assert a[name] == (b[name] if rule == TAKEN else s[name]) != (s[name] if rule == TAKEN else b[name]), key
        assert rule in (TAKEN, KEPT)
    with pytest.raises(UserError, match="differs in optim.lr"):
        resumed_config(ckpt, load_train_config(TINY, "tracking", {"optim.lr": 0.5}), "cnn", "tracking", "last.pt")
    with pytest.raises(UserError, match="model/task"):
        resumed_config(ckpt, stored, "mfcnn", "tracking", "last.pt")


def test_a_resumed_run_keeps_snapshots_at_its_new_snapshot_every(synthetic_dataset, tmp_path):
    """optim.snapshot_every may change on resume, and then it counts: a run trained 2
    steps without snapshots, resumed to 4 with one every step, keeps the weights at 3
    (the last weights are final.pt) and holds the new value in its config."""
    over = {"optim.crop_steps": 0, "optim.checkpoint_every": 1, "optim.snapshot_every": 0}
    part = train(TINY, synthetic_dataset, tmp_path / "run", "cnn", "detection", {**over, "optim.full_steps": 2}, False)
    part.unlink()
    final = train(TINY, synthetic_dataset, tmp_path / "run", "cnn", "detection",
                  {**over, "optim.full_steps": 4, "optim.snapshot_every": 1}, True)
    assert sorted(p.name for p in (tmp_path / "run" / "snapshots").iterdir()) == ["full_000003.pt"]
    assert load_checkpoint(final)["config"]["optim"]["snapshot_every"] == 1


def test_validation_scores_what_evaluation_scores(synthetic_dataset, tmp_path):
    """The AP a snapshot is chosen by during training is the slack-0 AP that evaluation
    on the validation pours gives the same weights: one scorer."""
    over = {"optim.crop_steps": 0, "optim.full_steps": 4, "data.val_fraction": 0.3, "optim.snapshot_every": 2}
    train(TINY, synthetic_dataset, tmp_path / "run", "mfcnn", "tracking", over, False)
    chosen_by = json.loads((tmp_path / "run" / "val.json").read_text())["ap"]
    assert set(chosen_by) == {"2", "4"}
    for step, ap in chosen_by.items():
        snapshot = tmp_path / "run" / "snapshots" / f"full_{int(step):06d}.pt"
        got = evaluate([snapshot], synthetic_dataset, tmp_path / f"eval{step}", 0, figures=False, on="val")
        assert round(got["tasks"]["tracking"]["models"]["mfcnn"]["slack_0"]["ap"], 6) == ap
