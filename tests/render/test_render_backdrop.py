"""The built-in backdrop motion: real imagery (crops of the environment maps), people-sized,
passing with parallax; never flat colour."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.render import backdrop
from pourgen.render.assets import ENVIRONMENTS


@pytest.mark.parametrize("index", range(backdrop.VIDEOS))
def test_passers_are_textured_crops_with_parallax(index):
    motion = backdrop.BackdropMotion(index)
    assert 2 <= len(motion.passers) <= 4
    for p in motion.passers:
        sprite = p["sprite"]
        inside = sprite[..., 3] > 0.99
        colour = sprite[..., :3][inside]
        assert inside.sum() > 100
        # not a flat colour: the picture varies inside the outline, in every channel
        assert (colour.std(axis=0) > 0.03).all(), p["source"]
        assert p["source"] in ENVIRONMENTS
    # people-sized, walking, with parallax: on-screen size and speed scale as 1 / depth
    for p in motion.passers:
        f_px = backdrop.VIDEO_SIZE[0] / (2.0 * np.tan(np.radians(backdrop.BACKDROP_HFOV_DEG) / 2.0))
        height_m = p["sprite"].shape[0] * p["depth_m"] / f_px
        speed_m_s = abs(p["speed_px_s"]) * p["depth_m"] / f_px
        assert 1.5 <= height_m <= 1.95 and 0.5 <= speed_m_s <= 1.5
    near, far = min(motion.passers, key=lambda p: p["depth_m"]), max(motion.passers, key=lambda p: p["depth_m"])
    assert motion.passers[-1] is near  # drawn last: in front of the far ones
    assert near["depth_m"] <= far["depth_m"]


def test_overlay_moves_and_shows_the_pictures():
    motion = backdrop.BackdropMotion(2)
    a, b = motion.overlay(0), motion.overlay(15)
    assert a.shape == (192, 256, 4) and a.dtype == np.uint8
    assert not np.array_equal(a, b)
    covered = a[..., 3] == 255
    assert covered.sum() > 1000
    assert a[..., :3][covered].std(axis=0).min() > 10  # imagery, not flat fills
    assert np.array_equal(a, backdrop.BackdropMotion(2).overlay(0))  # deterministic
