"""Precision and recall with slack, accumulated over frames as histograms of scores.

With slack ``k`` pixels (the paper's figures use 0..k):

- a predicted positive (score >= threshold) is correct if a true positive lies within
  Euclidean pixel distance ``k`` of it: precision = |P and dilate(T, disc k)| / |P|;
- recall stays exact, as in the paper, which relaxes precision only: recall = |T and P|
  / |T| (:meth:`SlackPR.curve`, the ``slack_k`` figures);
- the variant relaxing recall as well (a true positive recalled if a predicted positive
  lies within distance ``k``: recall = |T and dilate(P, disc k)| / |T|) is kept as a
  second figure (``relax="both"``, the ``both_slack_k`` figures).

The neighbourhood is a disc (pixel offsets (dy, dx) with dy^2 + dx^2 <= k^2), since the
paper speaks of pixel distance. A true pixel is recalled at threshold ``t`` exactly when
the maximum score within its disc is >= t, so the recall side needs one grey-scale
dilation of the score map per slack rather than one per threshold, and both sides
become histograms over ``bins`` equal-width score bins in [0, 1]. Thresholds are the
bin edges ``j / bins``, j = 0 .. bins-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def disc(k: int) -> np.ndarray:
    """The (2k+1, 2k+1) uint8 structuring element of offsets within distance ``k``."""
    r = np.arange(-k, k + 1)
    return (r[:, None] ** 2 + r[None, :] ** 2 <= k * k).astype(np.uint8)


@dataclass(frozen=True)
class PRCurve:
    """One precision-recall curve: arrays over ``thresholds`` (descending order).

    ``precision`` is NaN where nothing is predicted at that threshold. ``positives`` is
    the number of true positive pixels; ``recall`` is NaN throughout when it is 0.
    """

    slack: int
    thresholds: np.ndarray  # (n,) descending
    precision: np.ndarray  # (n,)
    recall: np.ndarray  # (n,)
    positives: int

    def average_precision(self) -> float:
        """Sum over thresholds (high to low) of precision times the recall gained."""
        if self.positives == 0:
            return float("nan")
        gained = np.diff(np.concatenate([[0.0], self.recall]))
        return float(np.sum(np.nan_to_num(self.precision, nan=0.0) * gained))

    def best_f1(self) -> tuple[float, float]:
        """(best F1 over thresholds, its threshold); (0, nan) if nothing is ever right."""
        p, r = np.nan_to_num(self.precision), np.nan_to_num(self.recall)
        denom = p + r
        f1 = np.where(denom > 0, 2 * p * r / np.where(denom > 0, denom, 1), 0.0)
        j = int(np.argmax(f1))
        if f1[j] <= 0:
            return 0.0, float("nan")
        return float(f1[j]), float(self.thresholds[j])


class SlackPR:
    """Accumulates precision/recall with slack 0..``slack_max`` over many frames."""

    def __init__(self, slack_max: int, bins: int = 1000):
        if slack_max < 0:
            raise ValueError(f"slack_max must be >= 0, got {slack_max}")
        self.slack_max = slack_max
        self.bins = bins
        self.kernels = [disc(k) for k in range(slack_max + 1)]
        # pixels per score bin; those of them near a true pixel (per slack); true pixels
        # per bin of the highest score within their disc (per slack)
        self.predicted = np.zeros(bins, np.int64)
        self.correct = np.zeros((slack_max + 1, bins), np.int64)
        self.recalled = np.zeros((slack_max + 1, bins), np.int64)
        self.positives = 0

    def _bin(self, scores: np.ndarray) -> np.ndarray:
        return np.clip((scores * self.bins).astype(np.int64), 0, self.bins - 1)

    def update(self, scores: np.ndarray, truth: np.ndarray) -> None:
        """Add one frame: ``scores`` (H, W) float in [0, 1], ``truth`` (H, W) bool."""
        scores = np.ascontiguousarray(scores, dtype=np.float32)
        truth = np.asarray(truth, dtype=bool)
        if scores.shape != truth.shape or scores.ndim != 2:
            raise ValueError(f"scores {scores.shape} and truth {truth.shape}: need one (H, W)")
        b = self._bin(scores)
        self.predicted += np.bincount(b.ravel(), minlength=self.bins)
        t8 = truth.astype(np.uint8)
        n_true = int(t8.sum())
        self.positives += n_true
        for k, kernel in enumerate(self.kernels):
            near_truth = cv2.dilate(t8, kernel).astype(bool) if k else truth
            self.correct[k] += np.bincount(b[near_truth], minlength=self.bins)
            if n_true:
                near_max = cv2.dilate(scores, kernel) if k else scores
                self.recalled[k] += np.bincount(self._bin(near_max[truth]), minlength=self.bins)

    def curve(self, slack: int, relax: str = "precision") -> PRCurve:
        """The curve at ``slack`` pixels, thresholds from high to low: the slack on
        precision only (``relax="precision"``, the paper's) or on recall as well
        (``relax="both"``)."""
        if relax not in ("precision", "both"):
            raise ValueError(f"relax = {relax!r}: 'precision' or 'both'")
        # counts of pixels with score >= threshold j/bins: reverse cumulative sums
        pred = np.cumsum(self.predicted[::-1])
        corr = np.cumsum(self.correct[slack][::-1])
        rec = np.cumsum(self.recalled[slack if relax == "both" else 0][::-1])
        with np.errstate(invalid="ignore", divide="ignore"):
            precision = np.where(pred > 0, corr / np.maximum(pred, 1), np.nan)
            recall = rec / self.positives if self.positives else np.full(self.bins, np.nan)
        thresholds = np.arange(self.bins - 1, -1, -1) / self.bins
        return PRCurve(slack, thresholds, precision, recall, self.positives)

    def curves(self, relax: str = "precision") -> list[PRCurve]:
        return [self.curve(k, relax) for k in range(self.slack_max + 1)]

    def summary(self) -> dict[str, dict[str, float | None]]:
        """{"slack_k": {"ap", "best_f1", "best_threshold"}} for k = 0..slack_max, the
        slack on precision only (the paper's), and the same as "both_slack_k" with the
        slack on recall too (k >= 1; at 0 they are the same)."""
        out = {}
        for relax, prefix in (("precision", "slack"), ("both", "both_slack")):
            for c in self.curves(relax):
                if relax == "both" and c.slack == 0:
                    continue
                f1, thr = c.best_f1()
                ap = c.average_precision()
                out[f"{prefix}_{c.slack}"] = {
                    "ap": None if np.isnan(ap) else round(ap, 6),
                    "best_f1": round(f1, 6),
                    "best_threshold": None if np.isnan(thr) else round(thr, 6),
                }
        return out
