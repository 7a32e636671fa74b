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
