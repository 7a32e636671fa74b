"""Evaluation of trained networks on their held-out sequences: the validation pours
(``on="val"``, where every choice is made) or the test pours (``on="test"``).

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
remembered), split three ways: ``memory_before`` (sequences with liquid, before any
liquid was seen: liquid in the pourer), ``memory_after`` (after it was first seen: the
pour remembered) and ``memory_negative`` (sequences without liquid: AP is undefined, the
predicted fraction is the false alarm). The lstm is also scored with its memory ablated
(``ablation``): its state, its fed-back prediction, or both reset to zeros before every
frame. Per network: the predicted liquid fraction of the test frames (mean
probability with the loss's ``pos_weight`` undone, and the share of pixels at >= 0.5)
beside the true one.

A split that a config seals (``data.test_sims``) is scored on its test pours once per
configuration: every such scoring is recorded in ``DATASET/test_scorings.jsonl``
(:func:`record_test_scoring`) and a second one of the same configuration is refused
unless ``again``.

Writes, per task: ``pr_<task>.csv`` (model, slack, threshold, precision, recall),
``pr_<task>.png``, and ``qualitative_<task>.png`` (per test sequence shown, the frame
with the most target pixels; a negative sequence last when there is one); and
``metrics.json`` over all tasks (checkpoints named relative to ``out_dir``).
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import os
import time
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


RESETS = ("state", "prediction", "both")  # the lstm's memory ablations


@torch.no_grad()
def predict_sequence(model: torch.nn.Module, seq: Sequence, store: FrameStore,
                     chunk: int = 16, reset: str | None = None
                     ) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """Yields (frame, probability (H, W), target (H, W) bool, input (C, H, W)) for every
    frame of ``seq`` in order, ``chunk`` frames through the network at a time (the
    lstm's state and last prediction carried from chunk to chunk). ``reset``: the
    network's memory taken away before every frame: the lstm's "state", its fed-back
    "prediction" or "both" zeroed (frames then go through one at a time); "both" for any
    network, every frame seen alone (the mfcnn's window filled with the frame itself,
    the cnn unchanged: it has no memory to take)."""
    kind = model.kind
    if reset is not None:
        if reset not in RESETS or (kind != "recurrent" and reset != "both"):
            raise UserError(f"reset = {reset!r}: one of {', '.join(RESETS)} for the lstm, 'both' for "
                            "the others")
        chunk = 1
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
            if reset == "both":  # the frame alone: no earlier frames in its window
                window = []
            if not window:
                window = [feats[:1]] * (model.frames - 1)  # the first frame repeated before it
            window = window + list(feats.split(1))
            stacks = [torch.cat(window[j : j + model.frames]) for j in range(len(frames))]
            window = window[len(frames):]
            logits = model.head(torch.stack(stacks), size[::-1])[:, 0]  # (n, H, W)
        else:
            if reset in ("state", "both"):
                state = None
            if reset in ("prediction", "both"):
                prev = None
            out, state, prev = model(x[None], prev, state, return_state=True)
            logits = out[0, :, 0]  # (n, H, W)
        probs = torch.sigmoid(logits).numpy()
        for j, k in enumerate(frames):
            yield k, probs[j], ys[j], xs[j]


def memory_use(model: torch.nn.Module, seqs: list[Sequence], store: FrameStore) -> dict[str, float]:
    """What a network's memory is worth on tracking: AP (slack 0) on the frames after a
    pour where no liquid is in view (``memory_after`` frames), played as a sequence
    (``ap``) and with every frame seen alone (``ap_alone``, ``reset="both"``), and the
    share of the AP lost without memory (``drop`` = 1 - ap_alone / ap). A network
    without memory loses nothing (drop 0)."""
    got = {}
    for key, reset in (("ap", None), ("ap_alone", "both")):
        pr = SlackPR(0)
        for s in seqs:
            if s.negative:
                continue
            unseen = ~store.visible_liquid(s).any(axis=(1, 2))  # (n,) memory frames
            after = np.maximum.accumulate(~unseen)  # liquid seen at or before the frame
            for k, prob, truth, _ in predict_sequence(model, s, store, reset=reset):
                if unseen[k] and after[k]:
                    pr.update(prob, truth)
        got[key] = pr.curve(0).average_precision()
    got["drop"] = 1.0 - got["ap_alone"] / got["ap"] if got["ap"] > 0 else float("nan")
    return got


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


def _check_split(entries: list[dict[str, Any]], task: str, on: str) -> list[str]:
    scored = entries[0]["split"].get(on) or []
    if not scored:
        raise UserError(f"{task}: {entries[0]['label']}'s split has no {SIDES[on]} sequences"
                        + (" (set data.val_sims or data.val_fraction)" if on == "val" else ""))
    for e in entries[1:]:
        leaked = set(scored) & set(e["split"]["train"])
        if leaked:
            raise UserError(f"{task}: {e['label']} was trained on {SIDES[on]} sequence(s) of "
                            f"{entries[0]['label']}: {', '.join(sorted(leaked)[:3])}")
    return scored


SIDES = {"val": "validation", "test": "test"}
LEDGER = "test_scorings.jsonl"  # in the dataset folder: every scoring of a sealed test set
# what may differ between two runs of one configuration (where it ran, how often it logged)
RUNTIME_KEYS = ("device", "threads", "data.workers", "optim.log_every", "optim.checkpoint_every",
                "optim.init_from")


def fingerprint(ckpt: dict[str, Any]) -> str:
    """A short hash of what a checkpoint's run was: network, label, task and resolved
    config without :data:`RUNTIME_KEYS` (the same configuration trained again has it)."""
    cfg = json.loads(json.dumps(ckpt["config"]))
    for key in RUNTIME_KEYS:
        *path, last = key.split(".")
        node = cfg
        for part in path:
            node = node.get(part, {})
        node.pop(last, None)
    what = {"model": ckpt["model"], "label": ckpt.get("label") or ckpt["model"], "task": ckpt["task"],
            "config": cfg}
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def sealed(ckpt: dict[str, Any]) -> bool:
    """Whether the checkpoint's config seals its test pours (``data.test_sims`` set)."""
    return bool(ckpt["config"]["data"].get("test_sims"))


def read_test_scorings(dataset_dir: Path) -> list[dict[str, Any]]:
    """Every scoring of the dataset's sealed test pours so far, oldest first."""
    path = Path(dataset_dir) / LEDGER
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def check_test_scoring(entries: list[dict[str, Any]], dataset_dir: Path, again: bool) -> None:
    """A UserError when a sealed configuration among ``entries`` was scored on the test
    pours before and ``again`` is not given."""
    done = {r["fingerprint"]: r for r in read_test_scorings(dataset_dir)}
    for e in entries:
        before = done.get(fingerprint(e)) if sealed(e) else None
        if before is not None and not again:
            raise UserError(f"the test pours of {dataset_dir} were already scored for this {e['task']} "
                            f"{e['label']} configuration (seed {e['config']['seed']}, {before['time']}): "
                            "the test set is scored once per final configuration; make choices on the "
                            "validation pours, or score it again knowingly (--again)")


def record_test_scoring(entries: list[dict[str, Any]], dataset_dir: Path,
                        scored: dict[str, Any]) -> None:
    """Append one ledger line per sealed configuration scored on the test pours."""
    lines = [json.dumps({"fingerprint": fingerprint(e), "task": e["task"], "model": e["model"],
                         "label": e["label"], "seed": e["config"]["seed"], "step": int(e["step"]),
                         "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                         "ap_slack_0": scored["models"][e["label"]]["slack_0"]["ap"],
                         "config": e["config"]}, sort_keys=True)
             for e in entries if sealed(e)]
    if lines:
        with open(Path(dataset_dir) / LEDGER, "a") as f:
            f.write("".join(line + "\n" for line in lines))
            f.flush()
            os.fsync(f.fileno())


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


def evaluate(checkpoints: list[Path], dataset_dir: Path, out_dir: Path, slack_max: int = 5,
             bins: int = 1000, qualitative_rows: int = 5, figures: bool = True, on: str = "test",
             again: bool = False, ablate: bool = True) -> dict[str, Any]:
    """Score ``checkpoints`` (any mix of networks and tasks) on their held-out
    sequences: ``on`` = "test" or "val" (the validation pours).

    Returns (and writes as ``OUT/metrics.json``) per task: the sequences scored, frames
    and positive pixels, and per network (keyed by its run's label) and baseline AP and
    best F1 at each slack 0..``slack_max``, the frames scored, the liquid fractions and,
    for tracking, the same on the memory frames; with ``ablate``, the lstm's scores with
    its memory reset (:data:`RESETS`). ``figures=False`` skips the CSV and the figures
    (for curves). The test pours of a sealed split are scored once per configuration
    (:func:`check_test_scoring`) unless ``again``.
    """
    if on not in SIDES:
        raise UserError(f"on = {on!r}: 'val' or 'test'")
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
        ckpt["label"] = ckpt.get("label") or ckpt["model"]
        if any(e["label"] == ckpt["label"] for e in by_task[ckpt["task"]]):
            raise UserError(f"two {ckpt['label']} checkpoints for task {ckpt['task']}: pass one")
        by_task[ckpt["task"]].append(ckpt)
    if on == "test":
        check_test_scoring([e for es in by_task.values() for e in es], Path(dataset_dir), again)
    seqs = {s.render_id: s for s in read_sequences(dataset_dir)}
    metrics: dict[str, Any] = {"slack_max": slack_max, "bins": bins, "scored_on": on, "tasks": {}}
    for task in sorted(by_task):
        order = list(MODELS)
        entries = sorted(by_task[task], key=lambda e: (order.index(e["model"]), e["label"]))
        metrics["tasks"][task] = _evaluate_task(task, entries, seqs, Path(dataset_dir), out_dir,
                                                slack_max, bins, qualitative_rows, figures, on, ablate)
        if on == "test":
            record_test_scoring(entries, Path(dataset_dir), metrics["tasks"][task])
    write_json(out_dir / "metrics.json", metrics)
    return metrics


def _evaluate_task(task: str, entries: list[dict[str, Any]], seqs: dict[str, Sequence],
                   dataset_dir: Path, out_dir: Path, slack_max: int, bins: int, rows: int,
                   figures: bool, on: str = "test", ablate: bool = True) -> dict[str, Any]:
    cfg = config_from_dict(entries[0]["config"])
    size = tuple(cfg.data.size)
    for e in entries[1:]:
        if tuple(config_from_dict(e["config"]).data.size) != size:
            raise UserError(f"{task}: checkpoints were trained at different input sizes")
    test_ids = _check_split(entries, task, on)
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
    # (n,) the memory group of each frame: liquid seen at an earlier frame or not
    groups = {s.render_id: [memory_group(s.negative, bool(f)) for f in
                            np.maximum.accumulate(~remembered[s.render_id])] for s in test}

    def score(model: torch.nn.Module, acc: Scores, w: float, reset: str | None = None,
              show: str | None = None) -> None:
        for s in test:
            for k, prob, truth, x in predict_sequence(model, s, store, reset=reset):
                acc.update(prob, truth, bool(remembered[s.render_id][k]), calibrate(prob, w),
                           groups[s.render_id][k])
                if show and picks.get(s.render_id) == k:
                    shown[(s.render_id, k)].update({show: prob, "_truth": truth, "_image": _display(x, task)})

    scores: dict[str, Scores] = {}
    ablations: dict[str, dict[str, Any]] = {}
    shown: dict[tuple[str, int], dict[str, Any]] = defaultdict(dict)
    for e in entries:
        model = model_from_checkpoint(e)
        scores[e["label"]] = Scores(slack_max, bins, memory)
        score(model, scores[e["label"]], float(e["pos_weight"]), show=e["label"])
        if ablate and model.kind == "recurrent":
            for reset in RESETS:
                acc = Scores(slack_max, bins, memory)
                score(model, acc, float(e["pos_weight"]), reset)
                ablations.setdefault(e["label"], {})[f"reset_{reset}"] = acc.summary()
        log.info("evaluated %s %s on %d %s sequences", task, e["label"], len(test), SIDES[on])
    prior, _ = target_prior(store, train)
    baselines = {"prior": Scores(slack_max, bins, memory)}
    if task == "tracking":
        baselines["visible+prior"] = Scores(slack_max, bins, memory)
    for s in test:
        target = store.arrays(s)["target"]
        for k in range(s.frames):
            truth, mem = np.asarray(target[k]), bool(remembered[s.render_id][k])
            group = groups[s.render_id][k]
            baselines["prior"].update(prior, truth, mem, group=group)
            if "visible+prior" in baselines:
                baselines["visible+prior"].update(np.where(seen[s.render_id][k], 1.0, prior), truth, mem,
                                                  group=group)
    scores.update(baselines)
    positives = int(scores["prior"].all.pr.positives)

    qual = []
    if figures:
        curves = {name: acc.all.pr.curves() for name, acc in scores.items()}
        with open(out_dir / f"pr_{task}.csv", "w", newline="") as f:
            wr = csv.writer(f)
            wr.writerow(["task", "model", "slack_px", "threshold", "precision", "recall"])
            for name, lines in curves.items():
                for c in lines:
                    for t, p, r in zip(c.thresholds, c.precision, c.recall, strict=True):
                        wr.writerow([task, name, c.slack, f"{t:.4f}", "" if np.isnan(p) else f"{p:.6f}",
                                     "" if np.isnan(r) else f"{r:.6f}"])
        plot_pr(curves, out_dir / f"pr_{task}.png", f"{task}: precision-recall, slack on precision "
                f"({SIDES[on]} sequences: {len(test)}, liquid pixels: {positives})")
        qual = [QualitativeRow(f"{task}\n{rid} f{k}", d["_image"], d["_truth"],
                               {e["label"]: d[e["label"]] for e in entries})
                for (rid, k), d in sorted(shown.items(), key=lambda kv: (seqs[kv[0][0]].negative, kv[0]))]
        if qual:
            plot_qualitative(qual, out_dir / f"qualitative_{task}.png")
    return {
        "scored_on": on,
        "test_sequences": test_ids,
        "frames": int(sum(s.frames for s in test)),
        "memory_frames": int(sum(int(m.sum()) for m in remembered.values())) if memory else None,
        "positive_pixels": positives,
        "models": {e["label"]: {"checkpoint": e["path"], "step": int(e["step"]),
                                "wall_time_s": e.get("wall_time_s"),
                                **scores[e["label"]].summary(),
                                **({"ablation": ablations[e["label"]]} if e["label"] in ablations else {})}
                   for e in entries},
        "baselines": {**{name: acc.summary() for name, acc in baselines.items()},
                      "all_background": {"best_f1": 0.0, "recall": 0.0}},
        "qualitative": [r.caption.replace("\n", " ") for r in qual],
    }
