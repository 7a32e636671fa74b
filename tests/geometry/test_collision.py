"""Collision proxies: a solid grown by a margin, closed, as big as the offset solid."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pourgen.geometry import load_container
from pourgen.geometry.cavity import solid_voxels
from pourgen.geometry.collision import grown_mesh


def test_grown_box_has_the_offset_volume():
    a, b, c, m = 0.04, 0.03, 0.02, 0.003
    box = trimesh.creation.box(extents=(a, b, c))
    grown = grown_mesh(box, m, 0.0008)
    assert grown.is_watertight
    # Steiner's formula for the parallel body of a box
    offset = a * b * c + 2 * m * (a * b + b * c + c * a) + np.pi * m * m * (a + b + c) + 4 / 3 * np.pi * m**3
    assert grown.volume == pytest.approx(offset, rel=0.03)
    assert np.allclose(grown.bounds, box.bounds + [[-m] * 3, [m] * 3], atol=0.0008)


def test_grown_cup_has_thicker_walls_and_keeps_its_opening():
    cup = load_container("cup", "pourer")
    m, pitch = 0.0025, 0.0005
    grown = grown_mesh(cup.mesh, m, 0.0015)
    assert grown.is_watertight
    # occupancy along the +x radius at mid-height: the wall [32, 40] mm grows to about [29.5, 42.5]
    n = 100
    solid = solid_voxels(grown, np.array([0.0, -pitch / 2, 0.05 - pitch / 2]), pitch, (n, 1, 1))[:, 0, 0]
    x = (np.arange(n) + 0.5) * pitch
    assert not solid[x < 0.032 - m - 0.0015].any()  # the cavity stays open
    assert solid[(x > 0.032 - m + 0.0015) & (x < 0.040 + m - 0.0015)].all()
    assert not solid[x > 0.040 + m + 0.0015].any()
    assert grown_mesh(cup.mesh, 0.0, 0.001) is cup.mesh
