"""The memoised source positions change nothing Taichi reports, only how often it formats them."""

from __future__ import annotations

import pytest

from pourgen.sim import solver, taichi_frontend

ti = pytest.importorskip("taichi")


def _error_of_a_broken_kernel() -> str:
    """The compile error of a kernel whose unrolled loop reads an undefined name."""
    field = ti.field(ti.f32, shape=4)

    @ti.kernel
    def broken():
        for i in field:
            for q in ti.static(range(3)):
                field[i] += q * undefined_name  # noqa: F821 - the error under test

    with pytest.raises(Exception) as err:
        broken()
    return str(err.value)


def test_errors_read_the_same_with_memoised_positions(monkeypatch):
    solver.ensure_taichi("cpu")
    monkeypatch.setattr(taichi_frontend._Context, "get_pos_info", taichi_frontend._FORMAT)
    plain = _error_of_a_broken_kernel()
    taichi_frontend.install()
    memo = _error_of_a_broken_kernel()
    again = _error_of_a_broken_kernel()
    assert "undefined_name" in plain and "^" in plain, plain
    assert memo == plain and again == plain
    assert taichi_frontend._MEMO, "positions were formatted through the memo"
