"""Evaluation of trained networks on their held-out sequences.

Each network runs over whole test sequences as it would online: the cnn frame by
frame; the mfcnn on the window of its last ``frames`` frames (the first frame repeated
before the sequence starts); the lstm from frame 0 with a zero "previous prediction"
and its state carried through the sequence. Every frame of every test sequence is
scored. Beside the networks, baselines are scored the same way: the per-pixel prior (the
target's rate at each pixel over every training frame) and, for tracking, "visible
liquid plus the prior" (1 where liquid is seen, the prior elsewhere: what a tracker
without memory of hidden liquid could do); always predicting background recalls
nothing (F1 0). For tracking, every score is also given on the memory frames alone
(``memory``: the frames where no liquid is visible, so whatever liquid there is must be
remembered). Per network: the predicted liquid fraction of the test frames (mean
probability with the loss's ``pos_weight`` undone, and the share of pixels at >= 0.5)
beside the true one.

Writes, per task: ``pr_<task>.csv`` (model, slack, threshold, precision, recall),
``pr_<task>.png``, and ``qualitative_<task>.png`` (per test sequence shown, the frame
with the most target pixels; a negative sequence last when there is one); and
``metrics.json`` over all tasks (checkpoints named relative to ``out_dir``).
"""

from __future__ import annotations

import csv
import logging
import os
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch

from pourgen.errors import UserError
from pourgen.records import write_json
from train.checkpoint import load_checkpoint
from train.config import config_from_dict
from train.data import FrameStore, Sequence, read_sequences, target_prior
from train.loop import model_from_checkpoint
from train.metrics import SlackPR
from train.models import MODELS
from train.plots import QualitativeRow, plot_pr, plot_qualitative, tracking_image

log = logging.getLogger("train")


@torch.no_grad()
def predict_sequence(model: torch.nn.Module, seq: Sequence, store: FrameStore,
                     chunk: int = 16) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """Yields (frame, probability (H, W), target (H, W) bool, input (C, H, W)) for every
    frame of ``seq`` in order, ``chunk`` frames through the network at a time (the
    lstm's state and last prediction carried from chunk to chunk)."""
    kind = model.kind
    size = store.size
    state, prev, window = None, None, []
    for first in range(0, seq.frames, chunk):
        frames = range(first, min(first + chunk, seq.frames))
        xs, ys = store.frames(seq, frames)  # (n, C, H, W), (n, H, W)
        x = torch.from_numpy(xs)
        if kind == "frame":
            logits = model(x)[:, 0]  # (n, H, W)
        elif kind == "window":
            feats = model.encode(x)  # (n, F, h, w)
            if not window:
                window = [feats[:1]] * (model.frames - 1)  # frame 0 repeated before the start
            window = window + list(feats.split(1))
            stacks = [torch.cat(window[j : j + model.frames]) for j in range(len(frames))]
            window = window[len(frames):]
            logits = model.head(torch.stack(stacks), size[::-1])[:, 0]  # (n, H, W)
        else:
            out, state, prev = model(x[None], prev, state, return_state=True)
            logits = out[0, :, 0]  # (n, H, W)
        probs = torch.sigmoid(logits).numpy()
        for j, k in enumerate(frames):
            yield k, probs[j], ys[j], xs[j]


def _display(x: np.ndarray, task: str) -> np.ndarray:
    if task == "detection":
        return ((x.transpose(1, 2, 0) + 0.5) * 255).round().astype(np.uint8)
    return tracking_image(x)


def _pick_frames(seqs: list[Sequence], store: FrameStore, rows: int, seed: int) -> dict[str, int]:
    """{render_id: frame} for the qualitative figure: up to ``rows - 1`` sequences with
    liquid drawn by ``seed`` (their frame with most target pixels), then one negative."""
    rng = np.random.default_rng(seed)
    positives = [s for s in seqs if not s.negative]
    negatives = [s for s in seqs if s.negative]
    n_pos = rows - 1 if negatives else rows
    chosen = [positives[j] for j in sorted(rng.permutation(len(positives))[:n_pos])]
    picks = {}
    for s in chosen:
        counts = np.asarray(store.arrays(s)["target"]).sum(axis=(1, 2))
        picks[s.render_id] = int(np.argmax(counts))
    if negatives:
        s = negatives[int(rng.integers(len(negatives)))]
        picks[s.render_id] = s.frames // 2
    return picks


def _check_split(entries: list[dict[str, Any]], task: str) -> list[str]:
    test = entries[0]["split"]["test"]
    for e in entries[1:]:
        leaked = set(test) & set(e["split"]["train"])
        if leaked:
            raise UserError(f"{task}: {e['model']} was trained on test sequence(s) of "
                            f"{entries[0]['model']}: {', '.join(sorted(leaked)[:3])}")
    return test


class Scores:
    """Everything scored for one network or baseline: precision-recall over all test
    frames and (``memory``) over the memory frames alone, and the liquid fractions."""

    def __init__(self, slack_max: int, bins: int, memory: bool):
        self.all = SlackPR(slack_max, bins)
        self.memory = SlackPR(slack_max, bins) if memory else None
        self.frames = self.memory_frames = self.pixels = self.decided = 0
        self.expected = 0.0

    def update(self, scores: np.ndarray, truth: np.ndarray, memory_frame: bool,
               calibrated: np.ndarray | None = None) -> None:
        """One frame: ``scores`` (H, W) in [0, 1], ``truth`` (H, W) bool; ``calibrated``
        (H, W) the probabilities with the training's class weighting undone."""
        self.all.update(scores, truth)
        if self.memory is not None and memory_frame:
            self.memory.update(scores, truth)
            self.memory_frames += 1
        self.frames += 1
        self.pixels += truth.size
        self.decided += int((scores >= 0.5).sum())
        self.expected += float((scores if calibrated is None else calibrated).sum())

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {**self.all.summary(), "frames": self.frames,
                               "positives": int(self.all.positives)}
        if self.memory is not None:
            out["memory"] = {**self.memory.summary(), "frames": self.memory_frames,
                             "positives": int(self.memory.positives)}
        px = max(self.pixels, 1)
        out["liquid_fraction"] = {"true": round(self.all.positives / px, 6),
                                  "predicted_mean": round(self.expected / px, 6),
                                  "predicted_at_0.5": round(self.decided / px, 6)}
        return out


def calibrate(prob: np.ndarray, pos_weight: float) -> np.ndarray:
    """Probabilities of a network trained with liquid pixels weighted ``pos_weight``, as
    if unweighted: the weighted loss's optimum q = w p / (w p + 1 - p), inverted."""
    return prob / (prob + pos_weight * (1.0 - prob) + 1e-12)


def evaluate(checkpoints: list[Path], dataset_dir: Path, out_dir: Path, slack_max: int = 5,
             bins: int = 1000, qualitative_rows: int = 5, figures: bool = True) -> dict[str, Any]:
    """Score ``checkpoints`` (any mix of networks and tasks) on their test sequences.

    Returns (and writes as ``OUT/metrics.json``) per task: test sequences, frames and
    positive pixels, and per network and baseline AP and best F1 at each slack
    0..``slack_max``, the frames scored, the liquid fractions and, for tracking, the same
    on the memory frames. ``figures=False`` skips the CSV and the figures (for curves).
    """
    if not checkpoints:
        raise UserError("no checkpoints to evaluate")
    if slack_max < 0:
        raise UserError(f"slack_max = {slack_max}: must be >= 0")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_task: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for path in checkpoints:
        ckpt = load_checkpoint(Path(path))
        ckpt["path"] = os.path.relpath(Path(path).resolve(), out_dir.resolve())
        if any(e["model"] == ckpt["model"] for e in by_task[ckpt["task"]]):
            raise UserError(f"two {ckpt['model']} checkpoints for task {ckpt['task']}: pass one")
        by_task[ckpt["task"]].append(ckpt)
    seqs = {s.render_id: s for s in read_sequences(dataset_dir)}
    metrics: dict[str, Any] = {"slack_max": slack_max, "bins": bins, "tasks": {}}
    for task in sorted(by_task):
        order = list(MODELS)
        entries = sorted(by_task[task], key=lambda e: order.index(e["model"]))
        metrics["tasks"][task] = _evaluate_task(task, entries, seqs, Path(dataset_dir), out_dir,
                                                slack_max, bins, qualitative_rows, figures)
    write_json(out_dir / "metrics.json", metrics)
    return metrics


def _evaluate_task(task: str, entries: list[dict[str, Any]], seqs: dict[str, Sequence],
                   dataset_dir: Path, out_dir: Path, slack_max: int, bins: int, rows: int,
                   figures: bool) -> dict[str, Any]:
    cfg = config_from_dict(entries[0]["config"])
    size = tuple(cfg.data.size)
    for e in entries[1:]:
        if tuple(config_from_dict(e["config"]).data.size) != size:
            raise UserError(f"{task}: checkpoints were trained at different input sizes")
    test_ids = _check_split(entries, task)
    missing = [i for i in test_ids + entries[0]["split"]["train"] if i not in seqs]
    if missing:
        raise UserError(f"{task}: sequence {missing[0]} of the checkpoint's split is not in "
                        "the dataset (evaluate on the dataset it was trained on)")
    test = [seqs[i] for i in test_ids]
    train = [seqs[i] for i in entries[0]["split"]["train"]]
    store = FrameStore.for_dataset(dataset_dir, task, size, cfg.threads)
    picks = _pick_frames(test, store, rows, cfg.seed) if figures else {}
    memory = task == "tracking"
    seen = {s.render_id: store.visible_liquid(s) for s in test}  # (n, H, W) bool
    remembered = {rid: ~v.any(axis=(1, 2)) for rid, v in seen.items()}  # (n,) memory frames

    scores: dict[str, Scores] = {}
    shown: dict[tuple[str, int], dict[str, Any]] = defaultdict(dict)
    for e in entries:
        model = model_from_checkpoint(e)
        acc = scores[e["model"]] = Scores(slack_max, bins, memory)
        w = float(e["pos_weight"])
        for s in test:
            for k, prob, truth, x in predict_sequence(model, s, store):
                acc.update(prob, truth, bool(remembered[s.render_id][k]), calibrate(prob, w))
                if picks.get(s.render_id) == k:
                    shown[(s.render_id, k)].update(
                        {e["model"]: prob, "_truth": truth, "_image": _display(x, task)})
        log.info("evaluated %s %s on %d sequences", task, e["model"], len(test))
    prior, _ = target_prior(store, train)
    baselines = {"prior": Scores(slack_max, bins, memory)}
    if task == "tracking":
        baselines["visible+prior"] = Scores(slack_max, bins, memory)
    for s in test:
        target = store.arrays(s)["target"]
        for k in range(s.frames):
            truth, mem = np.asarray(target[k]), bool(remembered[s.render_id][k])
            baselines["prior"].update(prior, truth, mem)
            if "visible+prior" in baselines:
                baselines["visible+prior"].update(np.where(seen[s.render_id][k], 1.0, prior), truth, mem)
    scores.update(baselines)
    positives = int(scores["prior"].all.positives)

    qual = []
    if figures:
        curves = {name: acc.all.curves() for name, acc in scores.items()}
        with open(out_dir / f"pr_{task}.csv", "w", newline="") as f:
            wr = csv.writer(f)
            wr.writerow(["task", "model", "slack_px", "threshold", "precision", "recall"])
            for name, lines in curves.items():
                for c in lines:
                    for t, p, r in zip(c.thresholds, c.precision, c.recall, strict=True):
                        wr.writerow([task, name, c.slack, f"{t:.4f}", "" if np.isnan(p) else f"{p:.6f}",
                                     "" if np.isnan(r) else f"{r:.6f}"])
        plot_pr(curves, out_dir / f"pr_{task}.png", f"{task}: precision-recall with slack "
                f"(held-out sequences: {len(test)}, liquid pixels: {positives})")
        qual = [QualitativeRow(f"{task}\n{rid} f{k}", d["_image"], d["_truth"],
                               {e["model"]: d[e["model"]] for e in entries})
                for (rid, k), d in sorted(shown.items(), key=lambda kv: (seqs[kv[0][0]].negative, kv[0]))]
        if qual:
            plot_qualitative(qual, out_dir / f"qualitative_{task}.png")
    return {
        "test_sequences": test_ids,
        "frames": int(sum(s.frames for s in test)),
        "memory_frames": int(sum(int(m.sum()) for m in remembered.values())) if memory else None,
        "positive_pixels": positives,
        "models": {e["model"]: {"checkpoint": e["path"], "step": int(e["step"]),
                                **scores[e["model"]].summary()} for e in entries},
        "baselines": {**{name: acc.summary() for name, acc in baselines.items()},
                      "all_background": {"best_f1": 0.0, "recall": 0.0}},
        "qualitative": [r.caption.replace("\n", " ") for r in qual],
    }
