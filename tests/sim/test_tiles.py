"""Active tiles: the tiled step gives the dense step's fields bit for bit."""

import math

import numpy as np
import pytest

solver = pytest.importorskip("pourgen.sim.solver")
trimesh = pytest.importorskip("trimesh")

from tests.sim.test_moving import tipping_cup  # noqa: E402

STATE = ("f", "flag", "mass", "massex", "phi", "rho", "obst", "bulk", "wall_u")


def _pour(tile, steps, periodic=(False, False, False)):
    """The cup of the moving-obstacle tests tipped about its rim (the liquid pours out,
    breaks up and lands), ``steps`` steps, the cup moved every 4; returns the solver."""
    s, pose = tipping_cup(tile=tile, periodic=periodic)
    rate = math.radians(90) / 0.6
    for _ in range(steps // 4):
        s.step(4)
        s.set_obstacle_pose("cup", pose(min(rate * s.time_s, math.radians(90))))
    return s


def test_tiled_step_is_bit_identical_to_the_dense_step():
    """A pour both ways, 240 steps with the cup moved every 4: every field the same."""
    steps = 240
    dense, tiled = _pour(0, steps), _pour(4, steps)
    assert dense.tile == 0 and tiled.tile == 4
    da, db = dense.state_dict(), tiled.state_dict()
    assert np.count_nonzero(da["flag"] & 2) > 20, "an interface to convert"
    for key in STATE:
        assert np.array_equal(da[key], db[key]), key
    assert dense.total_mass() == tiled.total_mass()
    active = tiled.active_mask()
    assert 0 < active.mean() < 0.6
    # every cell holding liquid or mass, and its 26 neighbours, is in the active tiles
    held = tiled.mass_field() != 0
    near = held.copy()
    for d in np.ndindex(3, 3, 3):
        shifted = held
        for axis, o in enumerate(d):
            shifted = np.roll(shifted, o - 1, axis=axis)
        near |= shifted
    inside = np.zeros_like(near)
    inside[1:-1, 1:-1, 1:-1] = True  # np.roll wraps: the grid's faces are walls here
    assert active[near & inside].all()


def test_tiled_step_on_a_periodic_axis_agrees_with_the_dense_step():
    """The same pour with y periodic (the cup's walls wrap round). The wrap's branches
    change how the compiler orders the mass exchange's float32 sums (fast math), so the
    two agree to rounding (excess shares differ in the 7th digit from the first steps),
    and in every flag."""
    steps = 60
    dense, tiled = _pour(0, steps, (False, True, False)), _pour(4, steps, (False, True, False))
    da, db = dense.state_dict(), tiled.state_dict()
    for key in ("flag", "obst", "bulk"):
        assert np.array_equal(da[key], db[key]), key
    for key in ("f", "mass", "rho", "phi"):
        np.testing.assert_allclose(db[key], da[key], rtol=0, atol=2e-5, err_msg=key)
    assert tiled.total_mass() == pytest.approx(dense.total_mass(), rel=1e-7)


def test_dense_sweep_of_the_tiled_step_gives_the_same_fields():
    """Where most tiles are active the tiled step sweeps every cell (solver.DENSE_FROM).
    The pour of the first test, swept densely from its first step (dense_from 0), then
    over the tiles again from the mass check after dense_from rose above 1, against the
    dense step: every
    field the same, the tile list whole again after the dense steps."""
    steps = 240
    dense = _pour(0, steps)
    s, pose = tipping_cup(tile=4)
    s.dense_from = 0.0
    rate = math.radians(90) / 0.6
    for n in range(steps // 4):
        if n == steps // 8:
            s.dense_from = 2.0
            assert s.swept["dense"] > 0 and s.active_share() < 0.6
        s.step(4)
        s.set_obstacle_pose("cup", pose(min(rate * s.time_s, math.radians(90))))
    assert s.swept["dense"] == 128 and s.swept["tiles"] == steps - 128, s.swept
    da, db = dense.state_dict(), s.state_dict()
    for key in STATE:
        assert np.array_equal(da[key], db[key]), key
    assert dense.total_mass() == s.total_mass()


def test_dense_sweep_lists_the_tiles_before_they_are_read():
    """Steps swept densely keep no tile list: the mass and the active cells read after
    them come from a list made again, as after tiled steps."""
    a, _ = tipping_cup(tile=4)
    b, _ = tipping_cup(tile=4)
    b.dense_from = 0.0
    a.step(70)
    b.step(70)  # six steps after the last mass check
    assert b.swept == {"tiles": 0, "dense": 70}
    assert np.array_equal(a.active_mask(), b.active_mask())
    assert a.total_mass() == b.total_mass()
    assert np.array_equal(a.mass_field(), b.mass_field())
