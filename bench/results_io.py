"""Merge benchmark figures into bench/results.json (read-modify-write, atomic).

Each figure is ``{"value", "unit", "baseline", "program", "run"}``: ``program`` is the
bench file that measured it and ``run`` the UTC time of the ``make bench`` (or the lone
program run) that did. ``bench/run_all.py`` marks the figures its run did not remeasure
(``"remeasured": false`` and why), so an old figure never passes for a new one.

A program whose optional extra is missing (Mitsuba for ``bench_pathtrace.py``) calls
``skip(reason)``: one line, exit code ``SKIP``; the runner counts it as skipped, not failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

DEFAULT = Path(__file__).resolve().parent / "results.json"
SKIP = 77  # the exit code of a program skipped for a missing optional part (automake's convention)
RUN_ENV = "POURGEN_BENCH_RUN"  # run_all.py sets it so every program of one run stamps the same time


def run_stamp() -> str:
    """The UTC time of this bench run, ``YYYY-MM-DDTHH:MM:SSZ``."""
    return os.environ.get(RUN_ENV) or time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def results_path_from_args(argv: list[str] | None = None) -> tuple[Path, argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--results", type=Path, default=DEFAULT)
    args, rest = parser.parse_known_args(argv)
    return args.results, args, rest


def skip(reason: str) -> None:
    """Say in one line why this benchmark cannot run here and exit with ``SKIP``."""
    print(f"{Path(sys.argv[0]).name}: skipped: {reason}", flush=True)
    sys.exit(SKIP)


def load(path: Path) -> dict:
    path = Path(path)
    return json.loads(path.read_text()) if path.is_file() else {}


def save(path: Path, results: dict) -> None:
    """Write ``results`` to ``path`` atomically (temp file, rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(results, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)


def record(path: Path, figures: dict[str, tuple[float, str, str]]) -> None:
    """Merge ``{name: (value, unit, baseline)}`` into the JSON object at ``path``."""
    results = load(path)
    program, run = Path(sys.argv[0]).name, run_stamp()
    for name, (value, unit, baseline) in figures.items():
        results[name] = {"value": float(value), "unit": unit, "baseline": baseline,
                         "program": program, "run": run}
    save(path, results)
