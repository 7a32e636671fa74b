"""When a tilted cylinder starts to spill: the level surface reaches the downhill rim.

Liquid of depth h fills an upright cylindrical cavity of radius r and height H. Tilted
by theta, at rest, its free surface is level; it spills once that plane passes through
the lowest point of the rim. While the plane still meets the floor everywhere
(h >= H / 2) the volume is pi r^2 (H - r tan theta), so tan theta = (H - h) / r.
Below half full, the liquid is a cylindrical wedge (ungula) on the floor, whose volume
tan(theta) * integral_{x0}^{r} (x - x0) 2 sqrt(r^2 - x^2) dx, with the plane meeting
the floor at x0 = r - H / tan(theta), is set equal to pi r^2 h.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq


def wedge_volume_m3(radius_m: float, height_m: float, tilt_rad: float) -> float:
    """Liquid a cylinder (radius, height) holds tilted by tilt_rad with the surface at its rim."""
    r, big_h, t = radius_m, height_m, np.tan(tilt_rad)
    if big_h - 2.0 * r * t >= 0.0:
        return float(np.pi * r * r * (big_h - r * t))
    x0 = r - big_h / t
    s = np.sqrt(max(r * r - x0 * x0, 0.0))
    # closed form of integral_{x0}^{r} (x - x0) 2 sqrt(r^2 - x^2) dx
    integral = (2.0 / 3.0) * s**3 - x0 * (0.5 * np.pi * r * r - x0 * s - r * r * np.arcsin(x0 / r))
    return float(t * integral)


def spill_tilt_deg(radius_m: float, height_m: float, fill_height_m: float) -> float:
    """Tilt (degrees from upright) at which a cylinder filled to fill_height_m starts to spill."""
    if not 0.0 < fill_height_m <= height_m:
        raise ValueError("fill height must be in (0, height]")
    target = np.pi * radius_m**2 * fill_height_m
    if fill_height_m >= 0.5 * height_m:
        return float(np.degrees(np.arctan((height_m - fill_height_m) / radius_m)))
    tilt = brentq(lambda a: wedge_volume_m3(radius_m, height_m, a) - target, 1e-9, 0.5 * np.pi - 1e-9)
    return float(np.degrees(tilt))
