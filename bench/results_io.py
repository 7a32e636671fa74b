"""Merge benchmark figures into bench/results.json (read-modify-write, atomic)."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

DEFAULT = Path(__file__).resolve().parent / "results.json"


def results_path_from_args(argv: list[str] | None = None) -> tuple[Path, argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--results", type=Path, default=DEFAULT)
    args, rest = parser.parse_known_args(argv)
    return args.results, args, rest


def record(path: Path, figures: dict[str, tuple[float, str, str]]) -> None:
    """Merge ``{name: (value, unit, baseline)}`` into the JSON object at ``path``."""
    path = Path(path)
    results = json.loads(path.read_text()) if path.is_file() else {}
    for name, (value, unit, baseline) in figures.items():
        results[name] = {"value": float(value), "unit": unit, "baseline": baseline}
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(results, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)
