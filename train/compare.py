"""The paper's comparison: cnn, mfcnn and lstm (and ``cnn_frames``, a cnn given the
lstm's labelled frames per update) trained on detection and tracking over one dataset,
evaluated on the same held-out sequences, plotted; repeated over seeds.

    metrics = run_comparison(dataset_dir, out_dir, "smoke")
    summary = run_seeds(dataset_dir, out_dir, "paper_camera", seeds=(0, 1, 2))
    final = run_seeds(dataset_dir, out_dir, "paper_camera", seeds=(0, 1, 2), final=True)

The protocol: every choice is made on the validation pours; the test pours are scored
with ``final`` only, once per configuration (a sealed split, ``data.test_sims``, is
recorded in ``DATASET/test_scorings.jsonl`` and a second scoring of the same
configuration refused unless ``again``; :func:`train.evaluate.check_test_scoring`).

:func:`run_comparison` layout: ``OUT/<task>/<run>/`` one training run each (the lstm
starts from that task's crop-trained cnn, ``OUT/<task>/cnn/crop.pt``), ``OUT/eval/``
the evaluation on the validation pours (:func:`train.evaluate.evaluate`), ``OUT/final/``
the one on the test pours. Finished runs are kept and reused when called again, so an
interrupted comparison resumes. With ``docs_dir`` the figures are copied there as
``pr_detection.png``, ``pr_tracking.png``, ``qualitative.png`` (detection, as the
paper's figure) and ``qualitative_tracking.png``.

:func:`run_seeds` runs one comparison per seed under ``OUT/seed<k>/`` (the seed sets
the sampling and the initial weights, and the split unless the config fixes it),
scores the weight snapshots each run kept (``optim.snapshot_every``) on the validation
pours for the curve of AP over iterations (``OUT/seed<k>/curve/<task>_<step>/``), and
writes ``OUT/summary.json`` (validation; ``OUT/final_summary.json`` with ``final``): per
task and network (and baseline) the mean, spread and per-seed values of AP at every
slack, of AP on the memory frames (tracking) and their groups, of the lstm with its
memory reset, of the predicted / true liquid fraction, each run's budget per update
(:mod:`train.budget`) and wall time, the paired differences between networks, and the
curve. As a command:

    python -m train.compare DATASET OUT --config paper_camera --seeds 0 1 2 [--final [--again]]
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pourgen.errors import UserError
from pourgen.records import read_json, write_json
from train.budget import update_budget
from train.checkpoint import load_checkpoint
from train.config import Overrides, config_from_dict, load_train_config, parse_sets, resolve_time_spans
from train.data import read_sequences, sequence_fps
from train.evaluate import evaluate
from train.loop import train
from train.models import MODELS, TASKS
from train.plots import plot_curves

log = logging.getLogger("train")

DOCS_FIGURES = {"pr_detection.png": "pr_detection.png", "pr_tracking.png": "pr_tracking.png",
                "qualitative_detection.png": "qualitative.png",
                "qualitative_tracking.png": "qualitative_tracking.png"}
SUMMARY_SLACKS = (0, 2, 5)
EQUAL_FRAMES = "cnn_frames"  # a cnn trained on the lstm's labelled frames per update
RUNS = (*MODELS, EQUAL_FRAMES)  # what a comparison can train
NETWORK_ORDER = ("lstm", "mfcnn", "cnn", EQUAL_FRAMES)  # the first of a paired difference
MEMORY_KEYS = ("memory", "memory_before", "memory_after")


def _check_names(tasks: tuple[str, ...], models: tuple[str, ...]) -> None:
    for t in tasks:
        if t not in TASKS:
            raise UserError(f"unknown task {t!r}: allowed tasks are {', '.join(TASKS)}")
    for m in models:
        if m not in RUNS:
            raise UserError(f"unknown model {m!r}: allowed models are {', '.join(RUNS)}")


def network_of(run: str) -> str:
    """The registered network a comparison's run trains."""
    return "cnn" if run == EQUAL_FRAMES else run


def lstm_frames_per_update(dataset_dir: Path, config: Path | str | Mapping[str, Any] | None,
                           task: str, overrides: Overrides) -> int:
    """The labelled frames of one lstm update under ``config`` (batch x unroll frames,
    the unroll converted from seconds at the dataset's frame rate when so set)."""
    cfg = load_train_config(config, task, dict(overrides))
    cfg = resolve_time_spans(cfg, sequence_fps(read_sequences(dataset_dir)))
    return cfg.optim.batch * cfg.optim.unroll


def run_comparison(dataset_dir: Path, out_dir: Path, config: Path | str | Mapping[str, Any] | None = "smoke",
                   overrides: Overrides | None = None, tasks: tuple[str, ...] = ("detection", "tracking"),
                   models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), slack_max: int = 5,
                   docs_dir: Path | None = None, final: bool = False, again: bool = False) -> dict[str, Any]:
    """Train every model on every task, evaluate them together, return the metrics
    (with each run's training wall time over all its calls under ``"wall_time_s"``, and
    per task its budget per update under ``"budgets"``). Scored on the validation pours
    (``OUT/eval``); with ``final``, on the test pours (``OUT/final``, once per
    configuration of a sealed split unless ``again``)."""
    _check_names(tasks, models)
    out_dir = Path(out_dir)
    side, folder = ("test", out_dir / "final") if final else ("val", out_dir / "eval")
    metrics: dict[str, Any] = {"slack_max": slack_max, "scored_on": side, "tasks": {}, "wall_time_s": {}}
    # the lstm starts from the crop-trained cnn: train the cnn first when both are asked
    ordered = sorted(models, key=lambda m: (m == "lstm", RUNS.index(m)))
    for task in tasks:  # each task scored as soon as it is trained: a cut-off run keeps it
        checkpoints, budgets = [], {}
        for name in ordered:
            extra = dict(overrides or {})
            cnn_crop = out_dir / task / "cnn" / "crop.pt"
            if name == "lstm" and cnn_crop.is_file():
                extra["optim.init_from"] = str(cnn_crop)
            if name == EQUAL_FRAMES:
                extra["optim.batch"] = lstm_frames_per_update(dataset_dir, config, task, extra)
            path = train(config, dataset_dir, out_dir / task / name, network_of(name), task, extra,
                         resume=True, label=name)
            checkpoints.append(path)
            ckpt = load_checkpoint(path)
            metrics["wall_time_s"][f"{task}/{name}"] = ckpt.get("wall_time_s")
            budgets[name] = update_budget(network_of(name), task, config_from_dict(ckpt["config"]))
            log.info("%s %s trained in %s s", task, name, ckpt.get("wall_time_s"))
        done = folder / f"metrics_{task}.json"
        if done.is_file():
            metrics["tasks"][task] = read_json(done)
        else:
            got = evaluate(checkpoints, dataset_dir, folder, slack_max=slack_max, on=side, again=again)
            metrics["bins"] = got["bins"]
            metrics["tasks"][task] = {**got["tasks"][task], "budgets": budgets}
            write_json(done, metrics["tasks"][task])
    write_json(folder / "metrics.json", metrics)
    if docs_dir is not None:
        Path(docs_dir).mkdir(parents=True, exist_ok=True)
        for src, dst in DOCS_FIGURES.items():
            if (folder / src).is_file():
                shutil.copyfile(folder / src, Path(docs_dir) / dst)
    return metrics


def score_snapshots(dataset_dir: Path, seed_dir: Path, tasks: tuple[str, ...],
                    models: tuple[str, ...]) -> dict[str, dict[str, dict[int, dict[str, Any]]]]:
    """{task: {model: {step: scores}}} of every snapshot under ``seed_dir`` and of the
    final weights, AP at slack 0 on the validation pours (and on the memory frames for
    tracking)."""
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
                got = evaluate(steps[step], dataset_dir, where, slack_max=0, figures=False, on="val",
                               ablate=False)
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


def _aps(entry: Mapping[str, Any], prefix: str = "") -> dict[str, float | None]:
    """AP at the summary's slacks (precision-only, and relaxing recall too) of one entry."""
    out: dict[str, float | None] = {}
    for k in SUMMARY_SLACKS:
        if f"slack_{k}" in entry:
            out[f"{prefix}ap_slack_{k}"] = entry[f"slack_{k}"]["ap"]
        if f"both_slack_{k}" in entry:
            out[f"{prefix}ap_both_slack_{k}"] = entry[f"both_slack_{k}"]["ap"]
    return out


def _scores(entry: Mapping[str, Any]) -> dict[str, float | None]:
    out = _aps(entry)
    for group in MEMORY_KEYS:
        if group in entry:
            out.update(_aps(entry[group], f"{group}_"))
    if "memory_negative" in entry:  # no liquid: AP undefined, the false alarm instead
        out["memory_negative_predicted_mean"] = entry["memory_negative"]["liquid_fraction"]["predicted_mean"]
    for reset, got in entry.get("ablation", {}).items():
        out[f"{reset}_ap_slack_0"] = got["slack_0"]["ap"]
        for group in MEMORY_KEYS:
            if group in got:
                ablated, whole = got[group]["slack_0"]["ap"], entry[group]["slack_0"]["ap"]
                out[f"{reset}_{group}_ap_slack_0"] = ablated
                if ablated is not None and whole:
                    out[f"{reset}_{group}_drop"] = 1.0 - ablated / whole  # share of the AP lost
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
        names = [n for n in NETWORK_ORDER if n in rows] + [n for n in rows if n not in NETWORK_ORDER]
        for i, a in enumerate(names):
            if a not in NETWORK_ORDER:
                break  # baselines only against the networks
            for b in names[i + 1:]:
                for key in ("ap_slack_0", "ap_slack_2", "memory_ap_slack_0", "memory_after_ap_slack_0"):
                    if key in rows[a] and key in rows[b]:
                        d = [None if x is None or y is None else x - y for x, y in zip(rows[a][key], rows[b][key])]
                        pairs[f"{a} - {b} {key}"] = _stats(d)
        test = {str(s): per_task[task][s]["test_sequences"] for s in seeds}
        curve = {}
        for name in RUNS:
            points = {s: curves.get(s, {}).get(task, {}).get(name, {}) for s in seeds}  # {seed: {step: scores}}
            steps = sorted({st for by_step in points.values() for st in by_step})
            curve[name] = {str(st): {key: _stats([points[s].get(st, {}).get(key) for s in seeds])
                                     for key in ("ap", "memory_ap")
                                     if any(key in points[s].get(st, {}) for s in seeds)}
                           for st in steps}
            if not curve[name]:
                del curve[name]
        budgets = {name: {key: [per_task[task][s].get("budgets", {}).get(name, {}).get(key) for s in seeds]
                          for key in ("labelled_frames", "input_frames", "flops")}
                   for name in RUNS if any(name in per_task[task][s].get("budgets", {}) for s in seeds)}
        summary["tasks"][task] = {"seeds": seeds, "scores": out, "paired": pairs, "curve": curve,
                                  "test_sequences": test, "budgets": budgets,
                                  "scored_on": per_task[task][seeds[0]].get("scored_on", "test"),
                                  "frames": [per_task[task][s]["frames"] for s in seeds]}
    return summary


def run_seeds(dataset_dir: Path, out_dir: Path, config: Path | str | Mapping[str, Any] | None = "smoke",
              overrides: Overrides | None = None, seeds: tuple[int, ...] = (0, 1, 2),
              tasks: tuple[str, ...] = ("detection", "tracking"),
              models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), slack_max: int = 5,
              final: bool = False, again: bool = False) -> dict[str, Any]:
    """One comparison per seed (resumed where it stopped), scored on the validation
    pours with the snapshots scored too, and ``OUT/summary.json`` over the seeds whose
    comparison is complete; with ``final``, scored on the test pours instead
    (``OUT/final_summary.json``; :func:`run_comparison`)."""
    _check_names(tasks, models)
    out_dir = Path(out_dir)
    folder = "final" if final else "eval"
    for seed in seeds:  # a seed scored on other tasks only runs again for the missing ones
        scored = out_dir / f"seed{seed}" / folder
        if not all((scored / f"metrics_{t}.json").is_file() for t in tasks):
            run_comparison(dataset_dir, out_dir / f"seed{seed}", config, {**dict(overrides or {}), "seed": seed},
                           tasks, models, slack_max, final=final, again=again)
    return summarise_folder(dataset_dir, out_dir, tasks, models, final=final)


def summarise_folder(dataset_dir: Path, out_dir: Path, tasks: tuple[str, ...] = ("detection", "tracking"),
                     models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), final: bool = False) -> dict[str, Any]:
    """``OUT/summary.json`` (and ``summary.md``, ``ap_curve.png``) over every seed folder
    under ``out_dir`` whose task is scored on the validation pours, its snapshots scored
    there for the curve; with ``final``, ``OUT/final_summary.json`` (and ``.md``) over
    the test scores, without a curve (the test pours are not scored per snapshot)."""
    per_task: dict[str, dict[int, dict[str, Any]]] = {}
    curves: dict[int, dict[str, Any]] = {}
    folder = "final" if final else "eval"
    for seed_dir in sorted(Path(out_dir).glob("seed*")):
        seed = int(seed_dir.name[4:])
        done = [t for t in tasks if (seed_dir / folder / f"metrics_{t}.json").is_file()]
        for task in done:
            per_task.setdefault(task, {})[seed] = read_json(seed_dir / folder / f"metrics_{task}.json")
        if not final:
            curves[seed] = score_snapshots(dataset_dir, seed_dir, tuple(done), models)
    if not per_task:
        raise UserError(f"no scored comparison under {out_dir}")
    summary = summarise(per_task, curves)
    name = "final_summary" if final else "summary"
    write_json(out_dir / f"{name}.json", summary)
    (out_dir / f"{name}.md").write_text(markdown(summary))
    if any(t["curve"] for t in summary["tasks"].values()):
        plot_curves({task: t["curve"] for task, t in summary["tasks"].items()}, out_dir / "ap_curve.png",
                    f"validation AP over training, mean and range over seeds {', '.join(map(str, summary['seeds']))}",
                    side="validation")
    return summary


def _cell(stats: Mapping[str, Any] | None) -> str:
    if not stats or stats.get("mean") is None or np.isnan(stats["mean"]):
        return "-"
    spread = f" ± {stats['std']:.3f}" if stats.get("std") is not None else ""
    return f"{stats['mean']:.3f}{spread}"


def _table(rows: Mapping[str, Mapping[str, Any]], keys: list[str], heads: list[str]) -> list[str]:
    lines = ["| | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for name, scores in rows.items():
        if any(k in scores for k in keys):
            lines.append(f"| {name} | " + " | ".join(_cell(scores.get(k)) for k in keys) + " |")
    return lines + [""]


def markdown(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown tables: mean ± standard deviation over seeds."""
    lines = [f"Seeds: {', '.join(map(str, summary['seeds']))} (mean ± standard deviation over seeds).", ""]
    for task, t in summary["tasks"].items():
        side = {"val": "validation", "test": "test"}.get(t.get("scored_on", "test"), "test")
        keys = [f"ap_slack_{k}" for k in SUMMARY_SLACKS] + [f"ap_both_slack_{k}" for k in SUMMARY_SLACKS[1:]]
        heads = [f"AP slack {k}" for k in SUMMARY_SLACKS] + [f"AP slack {k}, recall too" for k in SUMMARY_SLACKS[1:]]
        keys.append("fraction_ratio")
        heads.append("predicted / true liquid")
        lines += [f"**{task}** ({side} pours; slack on precision only, as the paper)", ""]
        lines += _table(t["scores"], keys, heads)
        if task == "tracking":
            keys = ["memory_ap_slack_0", "memory_ap_slack_2", "memory_before_ap_slack_0",
                    "memory_after_ap_slack_0", "memory_negative_predicted_mean"]
            heads = ["memory AP slack 0", "memory AP slack 2", "before the pour", "after the pour",
                     "negatives: predicted liquid"]
            lines += [f"**{task}, memory frames** (AP slack 0 unless said)", ""]
            lines += _table(t["scores"], keys, heads)
            keys = [f"reset_{r}_{g}" for r in ("state", "prediction", "both")
                    for g in ("memory_ap_slack_0", "memory_drop")]
            heads = [f"{r} reset: {g}" for r in ("state", "prediction", "both")
                     for g in ("memory AP", "share lost")]
            ablated = {n: s for n, s in t["scores"].items() if "reset_both_memory_ap_slack_0" in s}
            if ablated:
                lines += [f"**{task}, memory ablated** (reset before every frame)", ""]
                lines += _table(ablated, keys, heads)
        if t.get("budgets"):
            lines += ["| per update | labelled frames | input frames | GFLOP (forward + backward) |",
                      "|---|---|---|---|"]
            for name, b in t["budgets"].items():
                flops = [f for f in b["flops"] if f is not None]
                lines.append(f"| {name} | {b['labelled_frames'][0]} | {b['input_frames'][0]} | "
                             f"{flops[0] / 1e9:.2f} |" if flops else f"| {name} | - | - | - |")
            lines.append("")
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
    parser.add_argument("--final", action="store_true",
                        help="score the test pours (once per configuration of a sealed split)")
    parser.add_argument("--again", action="store_true",
                        help="with --final: score a configuration's test pours a second time")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    try:
        overrides = parse_sets(args.overrides)
        if args.again and not args.final:
            raise UserError("--again only goes with --final")
        run_seeds(args.dataset, args.out, args.config, overrides, tuple(args.seeds), tuple(args.tasks),
                  tuple(args.models), final=args.final, again=args.again)
    except UserError as exc:
        print(f"pourgen: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
