"""bench/run_all.py: a benchmark whose optional extra is missing is skipped, not failed, and
the figures a run did not remeasure are marked so."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _program(folder: Path, name: str, body: str) -> None:
    (folder / name).write_text(f"import sys\nsys.path.insert(0, {str(BENCH)!r})\n" + textwrap.dedent(body))


def test_skipped_program_passes_and_its_old_figures_are_marked(tmp_path, capsys, bench_program):
    runner = bench_program("run_all")
    results = tmp_path / "results.json"
    results.write_text(json.dumps({
        "old_mae": {"value": 21.0, "unit": "MAE", "baseline": "path tracer", "program": "bench_optional.py",
                    "run": "2000-01-01T00:00:00Z"},
    }))
    _program(tmp_path, "bench_measured.py", """
        from results_io import record, results_path_from_args
        record(results_path_from_args()[0], {"speed": (3.0, "fps", "a baseline")})
    """)
    _program(tmp_path, "bench_optional.py", """
        from results_io import skip
        skip("Mitsuba 3 is not installed")
    """)
    assert runner.main(["--results", str(results)], bench_dir=tmp_path) == 0
    out = capsys.readouterr().out
    assert out.count("Mitsuba 3 is not installed") == 1  # said once, by the program itself
    assert "skipped: bench_optional.py" in out
    figures = json.loads(results.read_text())
    assert figures["speed"]["remeasured"] is True and figures["speed"]["program"] == "bench_measured.py"
    assert figures["old_mae"]["remeasured"] is False
    assert figures["old_mae"]["not_remeasured_because"] == "bench_optional.py skipped: Mitsuba 3 is not installed"
    assert figures["old_mae"]["value"] == 21.0


def test_failing_program_fails_the_run(tmp_path, bench_program):
    runner = bench_program("run_all")
    _program(tmp_path, "bench_broken.py", "raise SystemExit(3)\n")
    results = tmp_path / "results.json"
    assert runner.main(["--results", str(results)], bench_dir=tmp_path) == 1
