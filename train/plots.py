"""Figures of the evaluation: precision-recall curves with slack, and the qualitative
grid of the paper's Fig. 5 (input, labels, each network's heatmap). Matplotlib, Agg."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from train.metrics import PRCurve  # noqa: E402

TITLES = {"cnn": "CNN", "mfcnn": "MF-CNN", "lstm": "LSTM-CNN", "cnn_frames": "CNN, the LSTM-CNN's frames",
          "prior": "per-pixel prior (train)"}


def plot_pr(curves: dict[str, list[PRCurve]], path: Path, title: str) -> Path:
    """One panel per network, one line per slack (0..k pixels)."""
    names = list(curves)
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.6), squeeze=False,
                             sharey=True)
    for ax, name in zip(axes[0], names, strict=True):
        lines = curves[name]
        colors = plt.cm.viridis(np.linspace(0, 0.9, len(lines)))
        for c, color in zip(lines, colors, strict=True):
            ok = ~np.isnan(c.precision) & ~np.isnan(c.recall)
            ax.plot(c.recall[ok], c.precision[ok], color=color, lw=1.4, label=f"{c.slack} px")
        ap0, apk = lines[0].average_precision(), lines[-1].average_precision()
        ax.set_title(f"{TITLES.get(name, name)}\nAP {ap0:.2f} (0 px), {apk:.2f} ({lines[-1].slack} px)",
                     fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("recall")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("precision")
    axes[0][-1].legend(title="slack", fontsize=7, title_fontsize=8, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass(frozen=True)
class QualitativeRow:
    """One row of the qualitative figure."""

    caption: str
    image: np.ndarray  # (H, W, 3) uint8: the network input as shown
    label: np.ndarray  # (H, W) bool: the target
    heatmaps: dict[str, np.ndarray]  # network -> (H, W) probability


def plot_qualitative(rows: list[QualitativeRow], path: Path) -> Path:
    names = list(rows[0].heatmaps) if rows else []
    cols = 2 + len(names)
    h, w = rows[0].label.shape
    cell = 2.2
    fig, axes = plt.subplots(len(rows), cols, squeeze=False,
                             figsize=(cell * cols, cell * h / w * len(rows) + 0.5))
    heads = ["Input", "Labels"] + [TITLES.get(n, n) for n in names]
    for i, row in enumerate(rows):
        panels = [row.image, row.label.astype(np.float32)] + [row.heatmaps[n] for n in names]
        for j, panel in enumerate(panels):
            ax = axes[i][j]
            if panel.ndim == 3:
                ax.imshow(panel)
            else:
                ax.imshow(panel, cmap="inferno", vmin=0, vmax=1, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(heads[j], fontsize=9)
        axes[i][0].set_ylabel(row.caption, fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tracking_image(x: np.ndarray) -> np.ndarray:
    """The one-hot tracking input (4, H, W) as colours: pourer red, target green,
    visible liquid blue, background black (as in the paper's label images)."""
    rgb = np.stack([x[0], x[1], x[2]], axis=-1)
    return (rgb * 255).astype(np.uint8)


def plot_curves(curves: dict[str, dict[str, dict[str, dict[str, dict]]]], path: Path, title: str,
                side: str = "test") -> Path:
    """AP on the ``side`` sequences (slack 0) over full-image iterations, one panel per task: per network the
    mean over seeds and the band from the lowest to the highest seed; for tracking also
    the AP on memory frames (dashed). ``curves``: {task: {model: {step: {"ap": stats,
    "memory_ap": stats}}}} with stats {"mean", "min", "max"} as in ``summary.json``."""
    tasks = list(curves)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.4 * len(tasks), 3.4), squeeze=False)
    colors = {"cnn": "tab:blue", "mfcnn": "tab:orange", "lstm": "tab:green", "cnn_frames": "tab:purple"}
    for ax, task in zip(axes[0], tasks, strict=True):
        for name, points in curves[task].items():
            steps = sorted(points, key=int)
            x = np.array([int(s) for s in steps])
            for key, style in (("ap", "-"), ("memory_ap", "--")):
                if not all(key in points[s] for s in steps):
                    continue
                mean = np.array([points[s][key]["mean"] for s in steps])
                lo = np.array([points[s][key]["min"] for s in steps])
                hi = np.array([points[s][key]["max"] for s in steps])
                label = TITLES.get(name, name) + (" (memory frames)" if key == "memory_ap" else "")
                ax.plot(x, mean, style, color=colors.get(name), marker="o", ms=3, label=label)
                ax.fill_between(x, lo, hi, color=colors.get(name), alpha=0.15 if key == "ap" else 0.08)
        ax.set_title(task, fontsize=10)
        ax.set_xlabel("full-image iterations")
        ax.set_ylabel(f"{side} AP, slack 0")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right", framealpha=0.7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
