"""The paper's comparison: cnn, mfcnn and lstm trained on detection and tracking over
one dataset, evaluated on the same held-out sequences, plotted.

    metrics = run_comparison(dataset_dir, out_dir, "smoke")

Layout: ``OUT/<task>/<model>/`` one training run each (the lstm starts from that task's
crop-trained cnn, ``OUT/<task>/cnn/crop.pt``), ``OUT/eval/`` the evaluation
(:func:`train.evaluate.evaluate`). Finished runs are kept and reused when called again.
With ``docs_dir`` the figures are copied there as ``pr_detection.png``,
``pr_tracking.png``, ``qualitative.png`` (detection, as the paper's figure) and
``qualitative_tracking.png``.
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path
from typing import Any, Mapping

from pourgen.errors import UserError
from pourgen.records import write_json
from train.evaluate import evaluate
from train.loop import train
from train.models import MODELS, TASKS

log = logging.getLogger("train")

DOCS_FIGURES = {"pr_detection.png": "pr_detection.png", "pr_tracking.png": "pr_tracking.png",
                "qualitative_detection.png": "qualitative.png",
                "qualitative_tracking.png": "qualitative_tracking.png"}


def run_comparison(dataset_dir: Path, out_dir: Path, config: Path | str | Mapping[str, Any] | None = "smoke",
                   overrides: Mapping[str, Any] | None = None, tasks: tuple[str, ...] = ("detection", "tracking"),
                   models: tuple[str, ...] = ("cnn", "mfcnn", "lstm"), slack_max: int = 5,
                   docs_dir: Path | None = None) -> dict[str, Any]:
    """Train every model on every task, evaluate them together, return the metrics
    (with the wall time of each run under ``"wall_time_s"``)."""
    for t in tasks:
        if t not in TASKS:
            raise UserError(f"unknown task {t!r}: allowed tasks are {', '.join(TASKS)}")
    for m in models:
        if m not in MODELS:
            raise UserError(f"unknown model {m!r}: allowed models are {', '.join(MODELS)}")
    out_dir = Path(out_dir)
    checkpoints, wall = [], {}
    # the lstm starts from the crop-trained cnn: train the cnn first when both are asked
    ordered = sorted(models, key=lambda m: (m == "lstm", list(MODELS).index(m)))
    for task in tasks:
        for name in ordered:
            extra = dict(overrides or {})
            cnn_crop = out_dir / task / "cnn" / "crop.pt"
            if name == "lstm" and cnn_crop.is_file():
                extra["optim.init_from"] = str(cnn_crop)
            start = time.time()
            checkpoints.append(train(config, dataset_dir, out_dir / task / name, name, task, extra, resume=True))
            wall[f"{task}/{name}"] = round(time.time() - start, 1)
            log.info("%s %s trained in %.0f s", task, name, wall[f"{task}/{name}"])
    metrics = evaluate(checkpoints, dataset_dir, out_dir / "eval", slack_max=slack_max)
    metrics["wall_time_s"] = wall
    write_json(out_dir / "eval" / "metrics.json", metrics)
    if docs_dir is not None:
        Path(docs_dir).mkdir(parents=True, exist_ok=True)
        for src, dst in DOCS_FIGURES.items():
            if (out_dir / "eval" / src).is_file():
                shutil.copyfile(out_dir / "eval" / src, Path(docs_dir) / dst)
    return metrics
