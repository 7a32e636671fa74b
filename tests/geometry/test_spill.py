"""The analytic spill tilt of a cylinder, checked against a direct volume integration."""

from __future__ import annotations

import numpy as np
import pytest

from pourgen.geometry.spill import spill_tilt_deg, wedge_volume_m3


def _held_volume(radius, height, tilt_rad, n=400):
    """Volume under the plane through the downhill rim point, integrated on a grid."""
    x = (np.arange(n) + 0.5) / n * 2 * radius - radius
    xx, yy = np.meshgrid(x, x, indexing="ij")
    inside = xx**2 + yy**2 < radius**2
    # plane through (r, 0, H) at slope tan(tilt) rising away from the downhill side
    depth = np.clip(height - (radius - xx) * np.tan(tilt_rad), 0.0, height)
    return float((depth * inside).sum() * (2 * radius / n) ** 2)


@pytest.mark.parametrize("tilt_deg", [10.0, 40.0, 60.0, 75.0, 85.0])
def test_wedge_volume_matches_integration(tilt_deg):
    r, h = 0.032, 0.094
    assert wedge_volume_m3(r, h, np.radians(tilt_deg)) == pytest.approx(
        _held_volume(r, h, np.radians(tilt_deg)), rel=0.01
    )


def test_spill_tilt_of_the_cup_fills():
    r, h = 0.032, 0.094
    # 60 % full: still above half, tan = (H - h) / r
    assert spill_tilt_deg(r, h, 0.6 * h) == pytest.approx(np.degrees(np.arctan(0.4 * h / r)))
    # 30 % full: a wedge; the held volume at that tilt is the liquid's
    t30 = spill_tilt_deg(r, h, 0.3 * h)
    assert wedge_volume_m3(r, h, np.radians(t30)) == pytest.approx(np.pi * r * r * 0.3 * h, rel=1e-9)
    assert spill_tilt_deg(r, h, 0.9 * h) < spill_tilt_deg(r, h, 0.6 * h) < t30 < 90.0
