"""bench_lbm's measurement arguments, as other bench programs build them: every field its
measurement reads is there (a field added to its parser reaches bench_frontend's child)."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


def test_child_args_hold_every_field_the_measurement_reads(bench_program):
    lbm = bench_program("bench_lbm")
    read = set(re.findall(r"\bargs\.(\w+)", inspect.getsource(lbm.child)))
    assert {"child", "tile", "soa", "loop", "n", "seconds", "arch"} <= read
    args = lbm.child_args(child="lbm", n=64)
    assert read <= set(vars(args)), read - set(vars(args))
    assert (args.child, args.n, args.tile, args.loop) == ("lbm", 64, None, "auto")


def test_child_args_refuse_a_field_the_program_does_not_have(bench_program):
    with pytest.raises(TypeError, match="no argument"):
        bench_program("bench_lbm").child_args(tiles=4)


def test_bench_frontend_builds_its_step_measurement_from_child_args():
    source = (BENCH / "bench_frontend.py").read_text()
    assert "bench_lbm.child(bench_lbm.child_args(" in source
    assert "Namespace(" not in source
