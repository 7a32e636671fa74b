"""Scoring a network over held-out sequences: the one scorer of the validation during
training (:func:`validation_ap`) and of evaluation (:func:`score_sequences`).

Every frame of every sequence is played as at test (:func:`train.predict.predict_sequence`)
and accumulated in :class:`Scores`: precision-recall with slack over all frames and, for
tracking, over the memory frames (no liquid in view) split by :data:`MEMORY_GROUPS`, and
the predicted liquid fractions beside the true one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch

from train.data import FrameStore, Sequence
from train.metrics import SlackPR
from train.predict import predict_sequence

BINS = 1000  # score bins of the precision-recall histograms (thresholds j / BINS)
MEMORY_GROUPS = ("memory_before", "memory_after", "memory_negative")


def memory_group(negative: bool, seen_before: bool) -> str:
    """Which memory frames a frame without visible liquid belongs to: of a sequence
    without liquid, or of one with liquid before / after liquid was first seen."""
    return "memory_negative" if negative else "memory_after" if seen_before else "memory_before"


class _Frames:
    """Precision-recall and liquid fractions over a set of frames."""

    def __init__(self, slack_max: int, bins: int):
        self.pr = SlackPR(slack_max, bins)
        self.frames = self.pixels = self.decided = 0
        self.expected = 0.0

    def update(self, scores: np.ndarray, truth: np.ndarray, calibrated: np.ndarray) -> None:
        self.pr.update(scores, truth)
        self.frames += 1
        self.pixels += truth.size
        self.decided += int((scores >= 0.5).sum())
        self.expected += float(calibrated.sum())

    def summary(self) -> dict[str, Any]:
        px = max(self.pixels, 1)
        return {**self.pr.summary(), "frames": self.frames, "positives": int(self.pr.positives),
                "liquid_fraction": {"true": round(self.pr.positives / px, 6),
                                    "predicted_mean": round(self.expected / px, 6),
                                    "predicted_at_0.5": round(self.decided / px, 6)}}


class Scores:
    """Everything scored for one network or baseline: precision-recall over all test
    frames and (``memory``) over the memory frames alone, and split by
    :data:`MEMORY_GROUPS`, and the liquid fractions."""

    def __init__(self, slack_max: int, bins: int, memory: bool):
        self.all = _Frames(slack_max, bins)
        self.groups = {g: _Frames(slack_max, bins) for g in ("memory", *MEMORY_GROUPS)} if memory else {}

    def update(self, scores: np.ndarray, truth: np.ndarray, memory_frame: bool,
               calibrated: np.ndarray | None = None, group: str | None = None) -> None:
        """One frame: ``scores`` (H, W) in [0, 1], ``truth`` (H, W) bool; ``calibrated``
        (H, W) the probabilities with the training's class weighting undone; ``group``
        the memory frame's :data:`MEMORY_GROUPS` entry."""
        calibrated = scores if calibrated is None else calibrated
        self.all.update(scores, truth, calibrated)
        if self.groups and memory_frame:
            for name in ("memory", group):
                if name is not None:
                    self.groups[name].update(scores, truth, calibrated)

    def summary(self) -> dict[str, Any]:
        out = self.all.summary()
        for name, frames in self.groups.items():
            got = frames.summary()
            if name == "memory":
                del got["liquid_fraction"]
            out[name] = got
        return out


def calibrate(prob: np.ndarray, pos_weight: float) -> np.ndarray:
    """Probabilities of a network trained with liquid pixels weighted ``pos_weight``, as
    if unweighted: the weighted loss's optimum q = w p / (w p + 1 - p), inverted."""
    return prob / (prob + pos_weight * (1.0 - prob) + 1e-12)


@dataclass(frozen=True)
class MemoryFrames:
    """Which frames of a sequence are memory frames (no liquid in view) and their
    :data:`MEMORY_GROUPS` entry."""

    visible: np.ndarray  # (n, H, W) bool: liquid in view
    remembered: np.ndarray  # (n,) bool: no liquid in view anywhere in the frame
    groups: list[str]  # (n,) memory group of each frame

    @classmethod
    def of(cls, seq: Sequence, store: FrameStore) -> "MemoryFrames":
        visible = store.visible_liquid(seq)
        remembered = ~visible.any(axis=(1, 2))
        # liquid seen at an earlier frame (or this one) or not
        groups = [memory_group(seq.negative, bool(f)) for f in np.maximum.accumulate(~remembered)]
        return cls(visible, remembered, groups)


# called with (sequence, frame, probability (H, W), target (H, W), input (C, H, W))
FrameHook = Callable[[Sequence, int, np.ndarray, np.ndarray, np.ndarray], None]


def score_sequences(model: torch.nn.Module, seqs: list[Sequence], store: FrameStore, acc: Scores,
                    memory: dict[str, MemoryFrames] | None = None, pos_weight: float | None = None,
                    reset: str | None = None, on_frame: FrameHook | None = None) -> Scores:
    """``acc`` updated with every frame of ``seqs`` as ``model`` predicts it (``reset``:
    :func:`~train.predict.predict_sequence`'s memory ablation); ``memory`` per render id
    (for the memory frames' scores), ``pos_weight`` the training's class weighting
    (undone for the liquid fractions), ``on_frame`` called with each frame."""
    for s in seqs:
        mem = memory[s.render_id] if memory is not None else None
        for k, prob, truth, x in predict_sequence(model, s, store, reset=reset):
            calibrated = None if pos_weight is None else calibrate(prob, pos_weight)
            if mem is None:
                acc.update(prob, truth, False, calibrated)
            else:
                acc.update(prob, truth, bool(mem.remembered[k]), calibrated, mem.groups[k])
            if on_frame is not None:
                on_frame(s, k, prob, truth, x)
    return acc


@torch.no_grad()
def validation_ap(model: torch.nn.Module, seqs: list[Sequence], store: FrameStore) -> float:
    """AP at slack 0 of ``model`` (on the CPU) over every frame of ``seqs``, each
    sequence played from its first frame as at test: what evaluation gives as the
    ``slack_0`` AP of the same weights on the same sequences."""
    model.eval()
    acc = score_sequences(model, seqs, store, Scores(0, BINS, memory=False))
    return acc.all.pr.curve(0).average_precision()
