"""Run every benchmark program under bench/ and collect their figures in bench/results.json.

Each ``bench_*.py`` measures its own baseline in the same run and merges its figures into
``bench/results.json``: an object mapping a figure's name to
``{"value": number, "unit": "...", "baseline": "what it is compared with", "program", "run"}``
(see ``results_io``). A program whose optional extra is not installed says so in one line
and exits ``results_io.SKIP``: it is skipped, not failed. After the run every figure this
run did not write is marked ``"remeasured": false`` with the reason (its program skipped,
failed, or no longer writes it); figures it wrote carry ``"remeasured": true``.
Exit code 0 when no program failed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import RUN_ENV, SKIP, load, run_stamp, save  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results.json"


def mark_remeasured(results: dict, run: str, outcome: dict[str, str]) -> dict:
    """Flag each figure as remeasured in ``run`` or not, with why not.

    ``outcome`` maps a program's file name to ``"ran"``, ``"skipped: ..."`` or ``"failed"``.
    """
    for fig in results.values():
        if fig.get("run") == run:
            fig["remeasured"] = True
            fig.pop("not_remeasured_because", None)
            continue
        program = fig.get("program")
        state = outcome.get(program, "not run") if program else "unknown program"
        why = f"{program} {state}" if program else "measured before programs were recorded"
        if state == "ran":
            why = f"{program} ran but no longer writes this figure"
        fig["remeasured"] = False
        fig["not_remeasured_because"] = why
    return results


def run_program(program: Path, results: Path, env: dict) -> tuple[int, str]:
    """Run one bench program, passing its output through as it comes; its exit code and last line."""
    last = ""
    with subprocess.Popen([sys.executable, str(program), "--results", str(results)], env=env,
                          stdout=subprocess.PIPE, text=True, bufsize=1) as proc:
        for line in proc.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            last = line.strip() or last
    return proc.returncode, last


def main(argv: list[str] | None = None, bench_dir: Path = HERE) -> int:
    """Run the named bench programs (all ``bench_*.py`` in ``bench_dir`` when none are named)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("programs", nargs="*", help="e.g. bench_records.py (default: every bench_*.py)")
    parser.add_argument("--results", type=Path, default=bench_dir / RESULTS.name)
    args = parser.parse_args(argv)
    programs = [bench_dir / name for name in args.programs] or sorted(bench_dir.glob("bench_*.py"))
    missing = [p.name for p in programs if not p.is_file()]
    if missing:
        parser.error("no such bench program: " + ", ".join(missing))
    run = run_stamp()
    env = dict(os.environ, **{RUN_ENV: run})
    outcome: dict[str, str] = {}
    for program in programs:
        print(f"== {program.name}", flush=True)
        start = time.perf_counter()
        code, last = run_program(program, args.results, env)
        if code == SKIP:
            reason = last.split("skipped: ", 1)[-1] if last else "its optional part is missing"
            outcome[program.name] = f"skipped: {reason}"
        else:
            outcome[program.name] = "ran" if code == 0 else f"failed (exit {code})"
        said = "skipped" if code == SKIP else outcome[program.name]  # the program gave its reason already
        print(f"== {program.name}: {said} in {time.perf_counter() - start:.1f} s", flush=True)
    results = mark_remeasured(load(args.results), run, outcome)
    if results:
        save(args.results, results)
        width = max(map(len, results))
        for name, fig in sorted(results.items()):
            stale = "" if fig["remeasured"] else "  (not remeasured)"
            print(f"{name.ljust(width)}  {fig['value']:>12.4g} {fig['unit']:<10} vs {fig['baseline']}{stale}")
    failed = [name for name, state in outcome.items() if state.startswith("failed")]
    skipped = [name for name, state in outcome.items() if state.startswith("skipped")]
    if skipped:
        print("skipped: " + ", ".join(skipped))
    if failed:
        print("failed: " + ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
