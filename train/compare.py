"""The paper's comparison: cnn, mfcnn and lstm trained on detection and tracking over
one dataset, evaluated on the same held-out sequences, plotted; repeated over seeds.

    metrics = run_comparison(dataset_dir, out_dir, "smoke")
    summary = run_seeds(dataset_dir, out_dir, "smoke", seeds=(0, 1, 2))

:func:`run_comparison` layout: ``OUT/<task>/<model>/`` one training run each (the lstm
starts from that task's crop-trained cnn, ``OUT/<task>/cnn/crop.pt``), ``OUT/eval/``
the evaluation (:func:`train.evaluate.evaluate`). Finished runs are kept and reused
when called again, so an interrupted comparison resumes. With ``docs_dir`` the figures
are copied there as ``pr_detection.png``, ``pr_tracking.png``, ``qualitative.png``
(detection, as the paper's figure) and ``qualitative_tracking.png``.

:func:`run_seeds` runs one comparison per seed under ``OUT/seed<k>/`` (the seed sets
the split of held-out simulations, the sampling and the initial weights, so every
network of one seed is scored on the same pours), scores the weight snapshots each run
kept (``optim.snapshot_every``) for the curve of test AP over iterations
(``OUT/seed<k>/curve/<task>_<step>/metrics.json``), and writes ``OUT/summary.json``: per task
and network (and baseline) the mean, spread and per-seed values of AP at every slack,
of AP on the memory frames (tracking), of the predicted / true liquid fraction, the
paired differences between networks, and the curve. As a command:

    python -m train.compare DATASET OUT --config smoke --seeds 0 1 2 --set KEY=VALUE ...
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pourgen.errors import UserError
from pourgen.records import read_json, write_json
from train.evaluate import evaluate
from train.loop import train
from train.models import MODELS, TASKS
from train.plots import plot_curves

log = logging.getLogger("train")

DOCS_FIGURES = {"pr_detection.png": "pr_detection.png", "pr_tracking.png": "pr_tracking.png",
                "qualitative_detection.png": "qualitative.png",
                "qualitative_tracking.png": "qualitative_tracking.png"}
SUMMARY_SLACKS = (0, 2, 5)


def _check_names(tasks: tuple[str, ...], models: tuple[str, ...]) -> None:
    for t in tasks:
        if t not in TASKS:
            raise UserError(f"unknown task {t!r}: allowed tasks are {', '.join(TASKS)}")
    for m in models:
        if m not in MODELS:
            raise UserError(f"unknown model {m!r}: allowed models are {', '.join(MODELS)}")


def run_comparison(dataset_dir: Path, out_dir: Path, config: Path | str | Mapping[str, Any] | None = "smoke",
                   overrides: Mapping[str, Any] | None = None, tasks: tuple[str, ...] = ("detection", "tracking"),
                   models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), slack_max: int = 5,
                   docs_dir: Path | None = None) -> dict[str, Any]:
    """Train every model on every task, evaluate them together, return the metrics
    (with the wall time of each run under ``"wall_time_s"``)."""
    _check_names(tasks, models)
    out_dir = Path(out_dir)
    metrics: dict[str, Any] = {"slack_max": slack_max, "tasks": {}, "wall_time_s": {}}
    # the lstm starts from the crop-trained cnn: train the cnn first when both are asked
    ordered = sorted(models, key=lambda m: (m == "lstm", list(MODELS).index(m)))
    for task in tasks:  # each task scored as soon as it is trained: a cut-off run keeps it
        checkpoints = []
        for name in ordered:
            extra = dict(overrides or {})
            cnn_crop = out_dir / task / "cnn" / "crop.pt"
            if name == "lstm" and cnn_crop.is_file():
                extra["optim.init_from"] = str(cnn_crop)
            start = time.time()
            checkpoints.append(train(config, dataset_dir, out_dir / task / name, name, task, extra, resume=True))
            metrics["wall_time_s"][f"{task}/{name}"] = round(time.time() - start, 1)
            log.info("%s %s trained in %.0f s", task, name, time.time() - start)
        done = out_dir / "eval" / f"metrics_{task}.json"
        if done.is_file():
            metrics["tasks"][task] = read_json(done)
        else:
            got = evaluate(checkpoints, dataset_dir, out_dir / "eval", slack_max=slack_max)
            metrics["bins"] = got["bins"]
            metrics["tasks"][task] = got["tasks"][task]
            write_json(done, metrics["tasks"][task])
    write_json(out_dir / "eval" / "metrics.json", metrics)
    if docs_dir is not None:
        Path(docs_dir).mkdir(parents=True, exist_ok=True)
        for src, dst in DOCS_FIGURES.items():
            if (out_dir / "eval" / src).is_file():
                shutil.copyfile(out_dir / "eval" / src, Path(docs_dir) / dst)
    return metrics


def score_snapshots(dataset_dir: Path, seed_dir: Path, tasks: tuple[str, ...],
                    models: tuple[str, ...]) -> dict[str, dict[str, dict[int, dict[str, Any]]]]:
    """{task: {model: {step: scores}}} of every snapshot under ``seed_dir`` and of the
    final weights, AP at slack 0 (and on the memory frames for tracking)."""
    curve: dict[str, dict[str, dict[int, dict[str, Any]]]] = {}
    for task in tasks:
        steps: dict[int, list[Path]] = {}
        for name in models:
            run = seed_dir / task / name
            for snap in sorted((run / "snapshots").glob("full_*.pt")):
                steps.setdefault(int(snap.stem.split("_")[1]), []).append(snap)
        for name in models:
            # the last weights: final.pt, or a snapshot when a validation set chose final.pt
            run = seed_dir / task / name
            if (run / "final.pt").is_file():
                last = int(read_json(run / "config.json")["config"]["optim"]["full_steps"])
                if not (run / "snapshots" / f"full_{last:06d}.pt").is_file():
                    steps.setdefault(last, []).append(run / "final.pt")
        curve[task] = {name: {} for name in models}
        for step in sorted(steps):
            where = seed_dir / "curve" / f"{task}_{step:06d}"
            if (where / "metrics.json").is_file():
                got = read_json(where / "metrics.json")
            else:
                got = evaluate(steps[step], dataset_dir, where, slack_max=0, figures=False)
            for name, m in got["tasks"][task]["models"].items():
                point = {"ap": m["slack_0"]["ap"]}
                if "memory" in m:
                    point["memory_ap"] = m["memory"]["slack_0"]["ap"]
                curve[task][name][step] = point
    return curve


def _stats(values: list[float | None]) -> dict[str, Any]:
    v = np.array([np.nan if x is None else x for x in values], np.float64)
    return {"mean": round(float(np.nanmean(v)), 4), "std": round(float(np.nanstd(v, ddof=1)), 4)
            if np.sum(~np.isnan(v)) > 1 else None, "min": round(float(np.nanmin(v)), 4),
            "max": round(float(np.nanmax(v)), 4), "seeds": [None if np.isnan(x) else round(float(x), 4) for x in v]}


def _scores(entry: Mapping[str, Any]) -> dict[str, float | None]:
    out: dict[str, float | None] = {f"ap_slack_{k}": entry[f"slack_{k}"]["ap"] for k in SUMMARY_SLACKS
                                    if f"slack_{k}" in entry}
    if "memory" in entry:
        out.update({f"memory_ap_slack_{k}": entry["memory"][f"slack_{k}"]["ap"] for k in SUMMARY_SLACKS
                    if f"slack_{k}" in entry["memory"]})
    frac = entry.get("liquid_fraction")
    if frac and frac["true"] > 0:
        out["fraction_ratio"] = frac["predicted_mean"] / frac["true"]
    return out


def summarise(per_task: dict[str, dict[int, dict[str, Any]]], curves: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Mean, spread and per-seed values over seeds; paired differences between networks.
    ``per_task``: {task: {seed: that task's metrics}} (:func:`train.evaluate.evaluate`)."""
    summary: dict[str, Any] = {"seeds": sorted({s for by_seed in per_task.values() for s in by_seed}),
                               "tasks": {}}
    for task in sorted(per_task):
        seeds = sorted(per_task[task])
        rows: dict[str, dict[str, list]] = {}
        for seed in seeds:
            t = per_task[task][seed]
            entries = {**t["models"], **{k: v for k, v in t["baselines"].items() if "slack_0" in v}}
            for name, entry in entries.items():
                for key, value in _scores(entry).items():
                    rows.setdefault(name, {}).setdefault(key, []).append(value)
        out: dict[str, Any] = {name: {k: _stats(v) for k, v in keys.items()} for name, keys in rows.items()}
        pairs = {}
        names = [n for n in reversed(list(MODELS)) if n in rows] + [n for n in rows if n not in MODELS]
        for i, a in enumerate(names):
            if a not in MODELS:
                break  # baselines only against the networks
            for b in names[i + 1:]:
                for key in ("ap_slack_0", "memory_ap_slack_0"):
                    if key in rows[a] and key in rows[b]:
                        d = [None if x is None or y is None else x - y for x, y in zip(rows[a][key], rows[b][key])]
                        pairs[f"{a} - {b} {key}"] = _stats(d)
        test = {str(s): per_task[task][s]["test_sequences"] for s in seeds}
        curve = {}
        for name in MODELS:
            points = {s: curves.get(s, {}).get(task, {}).get(name, {}) for s in seeds}  # {seed: {step: scores}}
            steps = sorted({st for by_step in points.values() for st in by_step})
            curve[name] = {str(st): {key: _stats([points[s].get(st, {}).get(key) for s in seeds])
                                     for key in ("ap", "memory_ap")
                                     if any(key in points[s].get(st, {}) for s in seeds)}
                           for st in steps}
            if not curve[name]:
                del curve[name]
        summary["tasks"][task] = {"seeds": seeds, "scores": out, "paired": pairs, "curve": curve,
                                  "test_sequences": test,
                                  "frames": [per_task[task][s]["frames"] for s in seeds]}
    return summary


def run_seeds(dataset_dir: Path, out_dir: Path, config: Path | str | Mapping[str, Any] | None = "smoke",
              overrides: Mapping[str, Any] | None = None, seeds: tuple[int, ...] = (0, 1, 2),
              tasks: tuple[str, ...] = ("detection", "tracking"),
              models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), slack_max: int = 5) -> dict[str, Any]:
    """One comparison per seed (resumed where it stopped), the snapshots scored, and
    ``OUT/summary.json`` over the seeds whose comparison is complete."""
    _check_names(tasks, models)
    out_dir = Path(out_dir)
    for seed in seeds:  # a seed scored on other tasks only runs again for the missing ones
        scored = out_dir / f"seed{seed}" / "eval"
        if not all((scored / f"metrics_{t}.json").is_file() for t in tasks):
            run_comparison(dataset_dir, out_dir / f"seed{seed}", config, {**dict(overrides or {}), "seed": seed},
                           tasks, models, slack_max)
    return summarise_folder(dataset_dir, out_dir, tasks, models)


def summarise_folder(dataset_dir: Path, out_dir: Path, tasks: tuple[str, ...] = ("detection", "tracking"),
                     models: tuple[str, ...] = ("cnn", "mfcnn", "lstm")) -> dict[str, Any]:
    """``OUT/summary.json`` (and ``summary.md``, ``ap_curve.png``) over every seed folder
    under ``out_dir`` whose task is scored, its snapshots scored for the curve."""
    per_task: dict[str, dict[int, dict[str, Any]]] = {}
    curves: dict[int, dict[str, Any]] = {}
    for seed_dir in sorted(Path(out_dir).glob("seed*")):
        seed = int(seed_dir.name[4:])
        done = [t for t in tasks if (seed_dir / "eval" / f"metrics_{t}.json").is_file()]
        for task in done:
            per_task.setdefault(task, {})[seed] = read_json(seed_dir / "eval" / f"metrics_{task}.json")
        curves[seed] = score_snapshots(dataset_dir, seed_dir, tuple(done), models)
    if not per_task:
        raise UserError(f"no scored comparison under {out_dir}")
    summary = summarise(per_task, curves)
    write_json(out_dir / "summary.json", summary)
    (out_dir / "summary.md").write_text(markdown(summary))
    if any(t["curve"] for t in summary["tasks"].values()):
        plot_curves({task: t["curve"] for task, t in summary["tasks"].items()}, out_dir / "ap_curve.png",
                    f"test AP over training, mean and range over seeds {', '.join(map(str, summary['seeds']))}")
    return summary


def _cell(stats: Mapping[str, Any] | None) -> str:
    if not stats or stats.get("mean") is None or np.isnan(stats["mean"]):
        return "-"
    spread = f" ± {stats['std']:.3f}" if stats.get("std") is not None else ""
    return f"{stats['mean']:.3f}{spread}"


def markdown(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown tables: mean ± standard deviation over seeds."""
    lines = [f"Seeds: {', '.join(map(str, summary['seeds']))} (mean ± standard deviation over seeds).", ""]
    for task, t in summary["tasks"].items():
        keys = [f"ap_slack_{k}" for k in SUMMARY_SLACKS]
        heads = [f"AP slack {k}" for k in SUMMARY_SLACKS]
        if task == "tracking":
            keys += [f"memory_ap_slack_{k}" for k in SUMMARY_SLACKS]
            heads += [f"memory AP slack {k}" for k in SUMMARY_SLACKS]
        keys.append("fraction_ratio")
        heads.append("predicted / true liquid")
        lines += [f"**{task}**", "", "| | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
        for name, scores in t["scores"].items():
            lines.append(f"| {name} | " + " | ".join(_cell(scores.get(k)) for k in keys) + " |")
        lines += ["", "| paired difference (per seed) | mean ± sd | min | max |", "|---|---|---|---|"]
        for pair, stats in t["paired"].items():
            if stats["mean"] is not None and not np.isnan(stats["mean"]):
                lines.append(f"| {pair} | {_cell(stats)} | {stats['min']:.3f} | {stats['max']:.3f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--config", default="smoke", help="a TOML path or a shipped name")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--tasks", nargs="+", default=["detection", "tracking"])
    parser.add_argument("--models", nargs="+", default=["cnn", "mfcnn", "lstm"])
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    from pourgen.config import parse_override

    try:
        overrides = dict((".".join(k), v) for k, v in map(parse_override, args.overrides))
        run_seeds(args.dataset, args.out, args.config, overrides, tuple(args.seeds), tuple(args.tasks),
                  tuple(args.models))
    except UserError as exc:
        print(f"pourgen: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
