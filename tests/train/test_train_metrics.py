"""Precision-recall with slack against values computed by hand on small masks."""

import numpy as np
import pytest

from train.metrics import SlackPR, disc


def _at(curve, threshold):
    j = int(np.argmin(np.abs(curve.thresholds - threshold)))
    return curve.precision[j], curve.recall[j]


@pytest.fixture
def one_true_pixel():
    truth = np.zeros((5, 5), bool)
    truth[2, 2] = True
    scores = np.zeros((5, 5), np.float32)
    scores[2, 3] = 0.9  # a neighbour (distance 1) of the true pixel
    scores[4, 4] = 0.6  # diagonal, distance sqrt(8) = 2.83
    return scores, truth


def test_disc_is_euclidean():
    assert disc(0).tolist() == [[1]]
    assert disc(1).tolist() == [[0, 1, 0], [1, 1, 1], [0, 1, 0]]
    assert disc(2).sum() == 13  # 5x5 square less the 4 corners (distance sqrt 8)


def test_slack_counts_by_hand(one_true_pixel):
    scores, truth = one_true_pixel
    acc = SlackPR(slack_max=3, bins=10)
    acc.update(scores, truth)
    c = acc.curves("both")
    # threshold 0.9: only (2,3) predicted
    assert _at(c[0], 0.9) == (0.0, 0.0)  # no slack: wrong pixel, nothing recalled
    assert _at(c[1], 0.9) == (1.0, 1.0)  # within 1 pixel both ways
    # threshold 0.6: (2,3) and (4,4) predicted
    assert _at(c[1], 0.6) == (0.5, 1.0)
    assert _at(c[2], 0.6) == (0.5, 1.0)  # 2.83 > 2: a disc, not a square, leaves (4,4) out
    assert _at(c[3], 0.6) == (1.0, 1.0)
    # threshold 0: all 25 pixels predicted
    assert _at(c[0], 0.0) == (pytest.approx(1 / 25), 1.0)
    assert _at(c[1], 0.0) == (pytest.approx(5 / 25), 1.0)  # the 5 pixels of the radius-1 disc
    # the paper's slack, on precision only: the same precision, recall as at slack 0
    p = acc.curves()
    assert _at(p[1], 0.9) == (1.0, 0.0)  # the neighbour counts as right, recalls nothing
    assert _at(p[3], 0.6) == (1.0, 0.0)
    assert _at(p[1], 0.0) == (pytest.approx(5 / 25), 1.0)  # (2,2) itself predicted at 0
    for k in range(4):
        assert np.array_equal(p[k].recall, c[0].recall, equal_nan=True)
        assert np.array_equal(p[k].precision, c[k].precision, equal_nan=True)
    summary = acc.summary()
    assert set(summary) == {f"slack_{k}" for k in range(4)} | {f"both_slack_{k}" for k in (1, 2, 3)}
    assert summary["slack_1"]["ap"] < summary["both_slack_1"]["ap"]


def test_recall_needs_a_prediction_nearby():
    truth = np.zeros((6, 6), bool)
    truth[0, 0] = truth[5, 5] = True
    scores = np.zeros((6, 6), np.float32)
    scores[0, 1] = 0.8  # next to (0,0) only
    acc = SlackPR(slack_max=1, bins=10)
    acc.update(scores, truth)
    assert _at(acc.curve(0), 0.8) == (0.0, 0.0)
    assert _at(acc.curve(1, "both"), 0.8) == (1.0, 0.5)  # (0,0) recalled, (5,5) not
    assert _at(acc.curve(1), 0.8) == (1.0, 0.0)  # the paper's: neither pixel itself predicted


def test_accumulates_over_frames_and_perfect_ap():
    rng = np.random.default_rng(0)
    acc = SlackPR(slack_max=1, bins=100)
    total = 0
    for _ in range(3):
        truth = rng.random((8, 9)) < 0.2
        total += truth.sum()
        acc.update(truth.astype(np.float32), truth)  # a perfect predictor
    c0 = acc.curve(0)
    assert c0.positives == total
    assert c0.average_precision() == pytest.approx(1.0)
    assert c0.best_f1()[0] == pytest.approx(1.0)


def test_constant_scores_give_the_positive_rate():
    truth = np.zeros((4, 4), bool)
    truth[:1] = True  # 4 of 16
    acc = SlackPR(slack_max=0, bins=10)
    acc.update(np.full((4, 4), 0.3, np.float32), truth)
    c = acc.curve(0)
    assert c.average_precision() == pytest.approx(0.25)
    assert c.best_f1()[0] == pytest.approx(2 * 0.25 / 1.25)


def test_no_positives_gives_nan_ap():
    acc = SlackPR(slack_max=0, bins=10)
    acc.update(np.zeros((3, 3), np.float32), np.zeros((3, 3), bool))
    assert np.isnan(acc.curve(0).average_precision())
    assert acc.summary()["slack_0"]["ap"] is None
