"""Datasets over the index: splits, decoding, targets of both tasks, clips and crops."""

import imageio.v3 as iio
import numpy as np
import pytest
import torch

from pourgen.errors import UserError
from train.data import (
    ClipDataset,
    FrameStore,
    SequenceStreams,
    load_frame,
    read_sequences,
    split_sequences,
    target_prior,
)


def test_missing_dataset_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="no dataset"):
        read_sequences(tmp_path)


def test_split_holds_out_whole_sequences(synthetic_dataset):
    seqs = read_sequences(synthetic_dataset)
    train, test = split_sequences(seqs, 0.25, "render", seed=3)
    assert len(test) == 4 and len(train) == 12
    assert not {s.render_id for s in train} & {s.render_id for s in test}
    again = split_sequences(seqs, 0.25, "render", seed=3)[1]
    assert [s.render_id for s in again] == [s.render_id for s in test]
    assert sum(s.negative for s in test) == 1  # 4 negatives: one held out, 3 of 12 positives
    by_sim = split_sequences(seqs, 0.25, "sim", seed=3)
    assert not {s.sim_id for s in by_sim[0]} & {s.sim_id for s in by_sim[1]}


def test_detection_frame_matches_the_pngs(synthetic_dataset):
    seq = read_sequences(synthetic_dataset)[0]
    seen = 0
    for k in range(seq.frames):
        x, y = load_frame(seq, k, "detection", (64, 48))
        rgb = iio.imread(seq.frame_path("rgb", k))
        labels = iio.imread(seq.frame_path("labels", k))  # RGBA
        assert x.shape == (3, 48, 64) and x.dtype == np.float32
        assert np.allclose((x + 0.5) * 255, rgb.transpose(2, 0, 1), atol=1e-3)
        assert np.array_equal(y, labels[..., 3] == 3)
        seen += y.sum()
    assert seen > 0  # the stream shows in some frames


def test_tracking_frame_is_one_hot_and_amodal(synthetic_dataset):
    seq = read_sequences(synthetic_dataset)[0]
    labels = iio.imread(seq.frame_path("labels", 0))
    x, y = load_frame(seq, 0, "tracking", (64, 48))
    assert x.shape == (4, 48, 64)
    assert np.array_equal(x.sum(0), np.ones((48, 64)))
    assert np.array_equal(x[0] > 0, labels[..., 3] == 1)  # pourer visible
    assert np.array_equal(y, labels[..., 2] > 0)
    assert y.any() and not (x[2] > 0).any()  # liquid at frame 0 is all hidden in the cup
    # a smaller input keeps label values, shrunk by area: a pixel is liquid where at
    # least half of its 2 x 2 block is, and its visible class is the block's majority
    xs, ys = load_frame(seq, 0, "tracking", (32, 24))
    assert set(np.unique(xs)) <= {0.0, 1.0} and ys.shape == (24, 32)
    blocks = (labels[..., 2] > 0).reshape(24, 2, 32, 2).mean(axis=(1, 3))
    assert np.array_equal(ys, blocks >= 0.5)


def test_labels_shrink_by_area_not_nearest_neighbour():
    """A stream one source pixel wide in every other column of 3 x 3 blocks: nearest
    neighbour keeps whatever pixel it samples (speckle or nothing); by area, a block is
    liquid exactly where at least half of it is, and takes its majority visible class."""
    from train.data import shrink_labels

    lab = np.zeros((6, 9, 4), np.uint8)
    lab[:, 0:2, 2] = 255  # 2 of 3 columns of the first block column: liquid
    lab[:, 3, 2] = 255  # 1 of 3 columns of the second: not
    lab[:3, 6:9, 3] = 3  # the top right block visibly liquid, the bottom right pourer
    lab[3:, 6:8, 3] = 1
    small = shrink_labels(lab, (3, 2))
    assert small.shape == (2, 3, 4)
    assert (small[..., 2] > 0).tolist() == [[True, False, False], [True, False, False]]
    assert small[..., 3].tolist() == [[0, 0, 3], [0, 0, 1]]
    assert np.array_equal(shrink_labels(lab, (9, 6)), lab)
    half = np.zeros((2, 2, 4), np.uint8)
    half[0, :, 3] = 3  # half visible liquid, half pourer: liquid (at least half of it)
    half[1, :, 3] = 1
    assert shrink_labels(half, (1, 1))[0, 0, 3] == 3


def test_fixed_split_by_simulation_names_and_patterns(synthetic_dataset):
    from train.data import fixed_split

    seqs = read_sequences(synthetic_dataset)
    train, val, test = fixed_split(seqs, ("synsim00[01]",), ("synsim002", "synsim01*"))
    assert {s.sim_id for s in val} == {"synsim000", "synsim001"}
    assert {s.sim_id for s in test} == {"synsim002"} | {f"synsim{i:03d}" for i in range(10, 16)}
    assert len(train) + len(val) + len(test) == len(seqs)
    assert not {s.sim_id for s in train} & ({s.sim_id for s in val} | {s.sim_id for s in test})
    with pytest.raises(UserError, match="matches none"):
        fixed_split(seqs, ("nosuchsim",), ())
    with pytest.raises(UserError, match="both"):
        fixed_split(seqs, ("synsim003",), ("synsim00*",))


def test_frame_store_decodes_once_and_matches_the_pngs(synthetic_dataset, tmp_path):
    seqs = read_sequences(synthetic_dataset)[:3]
    for task in ("detection", "tracking"):
        store = FrameStore(task, (64, 48), tmp_path / task)
        for s in seqs:
            x, y = store.frames(s, range(s.frames))
            want = [load_frame(s, k, task, (64, 48)) for k in range(s.frames)]
            assert np.array_equal(x, np.stack([w[0] for w in want]))
            assert np.array_equal(y, np.stack([w[1] for w in want]))
        again = FrameStore(task, (64, 48), tmp_path / task)  # a later run maps the cache
        assert isinstance(again.arrays(seqs[0])["target"], np.memmap)
        assert np.array_equal(again.frames(seqs[0], [3, 1])[0], store.frames(seqs[0], [3, 1])[0])


def test_clips_are_deterministic(synthetic_dataset, tmp_path):
    seqs = read_sequences(synthetic_dataset)
    ds = ClipDataset(FrameStore("tracking", (64, 48), tmp_path), seqs, clip_len=5, seed=1)
    a, b = ds[7], ds[7]
    assert a["x"].shape == (5, 4, 48, 64) and a["y"].shape == (5, 1, 48, 64)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(ds[8]["x"], a["x"])


@pytest.mark.parametrize("lanes,batch", [(3, 3), (6, 3)])
def test_streams_play_whole_sequences_from_their_first_frame(synthetic_dataset, tmp_path, lanes, batch):
    """Every lane runs through whole sequences in order, frame 0 flagged as a start, the
    frames before step 0 given to the warm-up: the lstm sees sequences as at test. With
    more lanes than the batch, the groups of lanes take turns."""
    seqs = read_sequences(synthetic_dataset)[:5]
    store = FrameStore("tracking", (64, 48), tmp_path)
    streams = SequenceStreams(store, seqs, lanes=lanes, unroll=7, seed=2, batch=batch)
    groups = lanes // batch
    steps = [streams.batch(i) for i in range(12 * groups)]  # 84 frames per lane: 3+ sequences
    assert [b["group"] for b in steps] == [i % groups for i in range(12 * groups)]
    for lane in range(lanes):
        g, row = lane % groups, lane // groups
        assert streams.group(g)[row] == lane
        warm, mine = streams.warmup(g), steps[g::groups]
        n = streams.offset(lane)
        assert n == 24 * lane // lanes
        x = torch.cat([warm["x"][row, warm["x"].shape[1] - n:]] + [b["x"][row] for b in mine])
        y = torch.cat([b["y"][row, :, 0] for b in mine])
        start = torch.cat([warm["start"][row, warm["x"].shape[1] - n:]] + [b["start"][row] for b in mine])
        if n:
            assert bool(warm["start"][row, warm["x"].shape[1] - n])
        firsts = torch.nonzero(start).flatten().tolist()
        assert firsts[:4] == [0, 24, 48, 72]  # one whole sequence after another
        for f in firsts[:3]:
            j = streams._at(lane, f)[0]
            want_x, want_y = store.frames(seqs[j], range(24))
            assert np.array_equal(x[f : f + 24].numpy(), want_x)
            assert np.array_equal(y[max(f - n, 0) : f - n + 24].numpy(), want_y[max(n - f, 0):])
    again = SequenceStreams(store, seqs, lanes=lanes, unroll=7, seed=2, batch=batch).batch(5)
    assert again["group"] == steps[5]["group"]
    assert all(torch.equal(again[k], steps[5][k]) for k in ("x", "y", "start"))
    with pytest.raises(UserError, match="multiple of optim.batch"):
        SequenceStreams(store, seqs, lanes=4, unroll=7, seed=2, batch=3)


def test_crops_center_on_liquid(synthetic_dataset, tmp_path):
    seqs = [s for s in read_sequences(synthetic_dataset) if not s.negative]
    ds = ClipDataset(FrameStore("detection", (64, 48), tmp_path), seqs, clip_len=1, seed=0, crop=(24, 16))
    for i in range(10):
        item = ds[i]
        assert item["x"].shape == (1, 3, 16, 24)
        assert item["y"][-1].sum() > 0


def test_target_prior_is_over_every_frame(synthetic_dataset, tmp_path):
    seqs = read_sequences(synthetic_dataset)
    prior, rate = target_prior(FrameStore("tracking", (64, 48), tmp_path), seqs)
    ys = [load_frame(s, k, "tracking", (64, 48))[1] for s in seqs for k in range(s.frames)]
    assert np.allclose(prior, np.mean(ys, axis=0), atol=1e-6)
    assert rate == pytest.approx(float(np.mean(ys)), abs=1e-6)
