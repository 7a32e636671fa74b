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
from typing import Any

import numpy as np
import torch

from pourgen.errors import UserError
from pourgen.records import write_json
from train.checkpoint import load_checkpoint, model_from_checkpoint
from train.config import config_from_dict
from train.data import FrameStore, Sequence, read_sequences, target_prior
from train.models import MODELS
from train.plots import QualitativeRow, plot_pr, plot_qualitative, tracking_image
from train.predict import RESETS
from train.scoring import BINS, MemoryFrames, Scores, score_sequences

log = logging.getLogger("train")


def memory_use(model: torch.nn.Module, seqs: list[Sequence], store: FrameStore) -> dict[str, float]:
    """What a network's memory is worth on tracking: AP (slack 0) on the frames after a
    pour where no liquid is in view (``memory_after`` frames), played as a sequence
    (``ap``) and with every frame seen alone (``ap_alone``, ``reset="both"``), and the
    share of the AP lost without memory (``drop`` = 1 - ap_alone / ap). A network
    without memory loses nothing (drop 0)."""
    positives = [s for s in seqs if not s.negative]
    memory = {s.render_id: MemoryFrames.of(s, store) for s in positives}
    got = {}
    for key, reset in (("ap", None), ("ap_alone", "both")):
        acc = score_sequences(model, positives, store, Scores(0, BINS, memory=True), memory, reset=reset)
        got[key] = acc.groups["memory_after"].pr.curve(0).average_precision()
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


def evaluate(checkpoints: list[Path], dataset_dir: Path, out_dir: Path, slack_max: int = 5,
             bins: int = BINS, qualitative_rows: int = 5, figures: bool = True, on: str = "test",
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
    """The metrics of one task's ``entries`` on their ``on`` sequences (and its figures)."""
    cfg = config_from_dict(entries[0]["config"])
    test_ids, test, train = _task_sequences(task, entries, seqs, on)
    store = FrameStore.for_dataset(dataset_dir, task, tuple(cfg.data.size), cfg.threads)
    picks = _pick_frames(test, store, rows, cfg.seed) if figures else {}
    memory = {s.render_id: MemoryFrames.of(s, store) for s in test}
    tracking = task == "tracking"
    shown: dict[tuple[str, int], dict[str, Any]] = defaultdict(dict)  # the qualitative figure's frames
    scores: dict[str, Scores] = {}
    ablations: dict[str, dict[str, Any]] = {}
    for e in entries:
        def show(s: Sequence, k: int, prob: np.ndarray, truth: np.ndarray, x: np.ndarray,
                 label: str = e["label"]) -> None:
            if picks.get(s.render_id) == k:
                shown[(s.render_id, k)].update({label: prob, "_truth": truth, "_image": _display(x, task)})

        model = model_from_checkpoint(e)
        w = float(e["pos_weight"])
        scores[e["label"]] = score_sequences(model, test, store, Scores(slack_max, bins, tracking), memory,
                                             w, on_frame=show)
        if ablate and model.kind == "recurrent":
            ablations[e["label"]] = {
                f"reset_{reset}": score_sequences(model, test, store, Scores(slack_max, bins, tracking),
                                                  memory, w, reset).summary()
                for reset in RESETS}
        log.info("evaluated %s %s on %d %s sequences", task, e["label"], len(test), SIDES[on])
    baselines = _score_baselines(tracking, store, train, test, memory, slack_max, bins)
    scores.update(baselines)
    positives = int(scores["prior"].all.pr.positives)
    qual = []
    if figures:
        title = (f"{task}: precision-recall, slack on precision ({SIDES[on]} sequences: {len(test)}, "
                 f"liquid pixels: {positives})")
        qual = _write_figures(task, scores, entries, shown, seqs, out_dir, title)
    return {
        "scored_on": on,
        "test_sequences": test_ids,
        "frames": int(sum(s.frames for s in test)),
        "memory_frames": int(sum(int(m.remembered.sum()) for m in memory.values())) if tracking else None,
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


def _task_sequences(task: str, entries: list[dict[str, Any]], seqs: dict[str, Sequence], on: str
                    ) -> tuple[list[str], list[Sequence], list[Sequence]]:
    """(ids scored, sequences scored, training sequences) of one task's checkpoints; a
    UserError when they differ in input size, leak, or name sequences not in the dataset."""
    size = tuple(config_from_dict(entries[0]["config"]).data.size)
    for e in entries[1:]:
        if tuple(config_from_dict(e["config"]).data.size) != size:
            raise UserError(f"{task}: checkpoints were trained at different input sizes")
    test_ids = _check_split(entries, task, on)
    missing = [i for i in test_ids + entries[0]["split"]["train"] if i not in seqs]
    if missing:
        raise UserError(f"{task}: sequence {missing[0]} of the checkpoint's split is not in "
                        "the dataset (evaluate on the dataset it was trained on)")
    return test_ids, [seqs[i] for i in test_ids], [seqs[i] for i in entries[0]["split"]["train"]]


def _score_baselines(tracking: bool, store: FrameStore, train: list[Sequence], test: list[Sequence],
                     memory: dict[str, MemoryFrames], slack_max: int, bins: int) -> dict[str, Scores]:
    """The baselines scored on ``test``: the per-pixel prior over the ``train`` frames and,
    for tracking, visible liquid plus the prior."""
    prior, _ = target_prior(store, train)
    baselines = {"prior": Scores(slack_max, bins, tracking)}
    if tracking:
        baselines["visible+prior"] = Scores(slack_max, bins, tracking)
    for s in test:
        target = store.arrays(s)["target"]
        mem = memory[s.render_id]
        for k in range(s.frames):
            truth, remembered, group = np.asarray(target[k]), bool(mem.remembered[k]), mem.groups[k]
            baselines["prior"].update(prior, truth, remembered, group=group)
            if tracking:
                baselines["visible+prior"].update(np.where(mem.visible[k], 1.0, prior), truth, remembered,
                                                  group=group)
    return baselines


def _write_figures(task: str, scores: dict[str, Scores], entries: list[dict[str, Any]],
                   shown: dict[tuple[str, int], dict[str, Any]], seqs: dict[str, Sequence], out_dir: Path,
                   title: str) -> list[QualitativeRow]:
    """``pr_<task>.csv``, ``pr_<task>.png`` and ``qualitative_<task>.png``; the figure's rows."""
    curves = {name: acc.all.pr.curves() for name, acc in scores.items()}
    with open(out_dir / f"pr_{task}.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["task", "model", "slack_px", "threshold", "precision", "recall"])
        for name, lines in curves.items():
            for c in lines:
                for t, p, r in zip(c.thresholds, c.precision, c.recall, strict=True):
                    wr.writerow([task, name, c.slack, f"{t:.4f}", "" if np.isnan(p) else f"{p:.6f}",
                                 "" if np.isnan(r) else f"{r:.6f}"])
    plot_pr(curves, out_dir / f"pr_{task}.png", title)
    qual = [QualitativeRow(f"{task}\n{rid} f{k}", d["_image"], d["_truth"],
                           {e["label"]: d[e["label"]] for e in entries})
            for (rid, k), d in sorted(shown.items(), key=lambda kv: (seqs[kv[0][0]].negative, kv[0]))]
    if qual:
        plot_qualitative(qual, out_dir / f"qualitative_{task}.png")
    return qual
