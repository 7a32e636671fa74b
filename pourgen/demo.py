"""`make demo`: the main job on the small embedded default.

Generates the dataset of ``scenes/demo.toml`` (simulate, render, index), then trains and
compares the three networks briefly on it, and prints where to look; the last line is the
dataset's report (``pourgen dataset report``), a page to open in a browser.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from pourgen.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "demo"
#: the smoke config cut to a few minutes; a quarter of the renders left (after the test
#: quarter) validates, as the comparison scores on validation sequences (the protocol)
DEMO_TRAINING = {"optim.crop_steps": 30, "optim.full_steps": 60, "optim.checkpoint_every": 30,
                 "optim.snapshot_every": 30, "data.val_fraction": 0.25}


def _run(*args: str) -> None:
    print("$ pourgen " + " ".join(args), flush=True)
    try:
        cli_main(list(args))
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise


def main() -> None:
    start = time.perf_counter()
    dataset = OUT / "dataset"
    _run("generate", str(ROOT / "scenes" / "demo.toml"), "-o", str(dataset))
    _run("dataset", "stats", str(dataset))
    _run("dataset", "report", str(dataset))
    from pourgen.cli import stage

    compare = stage("train.compare", "run_comparison")
    # The smoke config cut further so the demo stays a few minutes: a look, not a result.
    compare(dataset, OUT / "train", ROOT / "train" / "configs" / "smoke.toml", overrides=DEMO_TRAINING)
    print(f"\ndemo finished in {time.perf_counter() - start:.0f} s. Look at:")
    print(f"  {dataset}/renders/*/preview.mp4   rgb beside labels")
    print(f"  {dataset}/thumbnails.png           a thumbnail grid of the dataset")
    print(f"  {OUT}/train/                      PR curves, qualitative figure, metrics.json")
    print(f"and open the dataset's report in a browser:\n  {dataset / 'report' / 'index.html'}")


if __name__ == "__main__":
    from pourgen.errors import SimulationBlowUp, UserError

    try:
        main()
    except (UserError, SimulationBlowUp) as exc:  # as pourgen.cli.main reports them
        print(f"pourgen: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
