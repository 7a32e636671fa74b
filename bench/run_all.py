"""Run every benchmark program under bench/ and collect their figures in bench/results.json.

Each ``bench_*.py`` measures its own baseline in the same run and merges its figures into
``bench/results.json``: an object mapping a figure's name to
``{"value": number, "unit": "...", "baseline": "what it is compared with"}``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"


def main() -> int:
    programs = sorted(p for p in HERE.glob("bench_*.py"))
    failed = []
    for program in programs:
        print(f"== {program.name}", flush=True)
        start = time.perf_counter()
        code = subprocess.call([sys.executable, str(program), "--results", str(RESULTS)])
        print(f"== {program.name}: exit {code} in {time.perf_counter() - start:.1f} s", flush=True)
        if code:
            failed.append(program.name)
    if RESULTS.is_file():
        results = json.loads(RESULTS.read_text())
        width = max(map(len, results), default=0)
        for name, fig in sorted(results.items()):
            print(f"{name.ljust(width)}  {fig['value']:>12.4g} {fig['unit']:<10} vs {fig['baseline']}")
    if failed:
        print("failed: " + ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
