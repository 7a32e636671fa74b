"""Render variables: drawn per sequence from a numpy Generator over the paper's space.

The space itself (48 viewpoints = 8 azimuths x 2 pitches x 3 distances, 8 background
videos, 6 pourer and 6 target textures, reflectivity normal/none, IOR air-like/low-water/
water) is data in :mod:`pourgen.variants`. Every variable is always drawn, in a fixed
order, so fixing one with an override leaves the others as they were.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pourgen import variants as space
from pourgen.errors import UserError

HFOV_DEG = 49.1  # a 35 mm lens on a 32 mm sensor, as the authors' Blender camera


@dataclass(frozen=True)
class RenderVariables:
    """What one sequence looks like. Textures and the video are built-in indices or paths;
    ``environment`` is "lab" or a path to an equirectangular image."""

    viewpoint: int
    background_video: int | str
    pourer_texture: int | str
    target_texture: int | str
    reflectivity: float
    ior: float
    negative: bool
    environment: str = "lab"
    highlights: bool = True
    hfov_deg: float = HFOV_DEG

    @property
    def view(self) -> space.Viewpoint:
        return space.VIEWPOINTS[self.viewpoint]

    def as_meta(self) -> dict[str, Any]:
        """Every variable, with the viewpoint spelled out and named levels where they have one."""
        out = dataclasses.asdict(self)
        v = self.view
        out.update(azimuth_deg=v.azimuth_deg, pitch=v.pitch, pitch_deg=v.pitch_deg, distance_m=v.distance_m)
        out["reflectivity_level"] = _name_of(space.REFLECTIVITY, self.reflectivity)
        out["ior_level"] = _name_of(space.IOR, self.ior)
        return out


def _name_of(levels: dict[str, float], value: float) -> str | None:
    return next((k for k, v in levels.items() if v == value), None)


def sample_render_variables(rng: np.random.Generator, negative_share: float = 0.0,
                            viewpoints: str = "all") -> RenderVariables:
    """Draw one sequence's variables: uniform over each factor of the space; a negative
    (no liquid) with probability ``negative_share``; ``viewpoints`` "all" (48) or "paper" (6)."""
    if not 0.0 <= negative_share <= 1.0:
        raise UserError(f"negative share {negative_share} must lie in [0, 1]")
    if viewpoints not in ("all", "paper"):
        raise UserError(f"viewpoints {viewpoints!r} must be 'all' or 'paper'")
    pool = range(len(space.VIEWPOINTS)) if viewpoints == "all" else space.PAPER_VIEWPOINTS
    negative = bool(rng.random() < negative_share)
    viewpoint = int(pool[int(rng.integers(len(pool)))])
    video = int(rng.integers(space.BACKGROUND_VIDEOS))
    pourer = int(rng.integers(space.POURER_TEXTURES))
    target = int(rng.integers(space.TARGET_TEXTURES))
    reflectivity = float(list(space.REFLECTIVITY.values())[int(rng.integers(len(space.REFLECTIVITY)))])
    ior = float(list(space.IOR.values())[int(rng.integers(len(space.IOR)))])
    return RenderVariables(viewpoint, video, pourer, target, reflectivity, ior, negative)


def _index_or_path(key: str, value: Any, count: int) -> int | str:
    if isinstance(value, bool):
        raise UserError(f"{key} = {value!r}: expected an index 0-{count - 1} or a file path")
    if isinstance(value, int):
        if not 0 <= value < count:
            raise UserError(f"{key} = {value}: built-in indices are 0-{count - 1} (or give a file path)")
        return value
    if isinstance(value, str):
        if value.isdigit():
            return _index_or_path(key, int(value), count)
        path = Path(value).expanduser()
        if not path.is_file():
            raise UserError(f"{key} = {value!r}: no such file (expected an index 0-{count - 1} or a file path)")
        return str(path.resolve())
    raise UserError(f"{key} = {value!r}: expected an index 0-{count - 1} or a file path")


def _level(key: str, value: Any, levels: dict[str, float], lo: float, hi: float) -> float:
    if isinstance(value, str) and value in levels:
        return float(levels[value])
    if isinstance(value, (int, float)) and not isinstance(value, bool) and lo <= value <= hi:
        return float(value)
    named = ", ".join(f"{k} ({v})" for k, v in levels.items())
    raise UserError(f"{key} = {value!r}: expected one of {named} or a number in [{lo}, {hi}]")


def _flag(key: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    raise UserError(f"{key} = {value!r}: expected true or false")


OVERRIDE_KEYS = ("viewpoint", "background_video", "pourer_texture", "target_texture", "reflectivity", "ior",
                 "negative", "environment", "highlights", "hfov_deg")


def apply_overrides(variables: RenderVariables, overrides: dict[str, Any] | None) -> RenderVariables:
    """``variables`` with the fixed values of ``overrides`` (keys of :data:`OVERRIDE_KEYS`,
    optionally prefixed "render."), each validated; a UserError names a bad key or value."""
    changes: dict[str, Any] = {}
    for raw_key, value in (overrides or {}).items():
        key = raw_key.removeprefix("render.")
        if key == "viewpoint":
            n = len(space.VIEWPOINTS)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
                raise UserError(f"viewpoint = {value!r}: expected an index 0-{n - 1} "
                                "(see `pourgen variants --render-space`)")
            changes[key] = value
        elif key == "background_video":
            changes[key] = _index_or_path(key, value, space.BACKGROUND_VIDEOS)
        elif key in ("pourer_texture", "target_texture"):
            count = space.POURER_TEXTURES if key == "pourer_texture" else space.TARGET_TEXTURES
            changes[key] = _index_or_path(key, value, count)
        elif key == "reflectivity":
            changes[key] = _level(key, value, space.REFLECTIVITY, 0.0, 1.0)
        elif key == "ior":
            changes[key] = _level(key, value, space.IOR, 1.0, 3.0)
        elif key in ("negative", "highlights"):
            changes[key] = _flag(key, value)
        elif key == "environment":
            if value != "lab" and not (isinstance(value, str) and Path(value).expanduser().is_file()):
                raise UserError(f"environment = {value!r}: expected 'lab' or the path of an equirectangular image")
            changes[key] = value if value == "lab" else str(Path(value).expanduser().resolve())
        elif key == "hfov_deg":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 10.0 <= value <= 120.0:
                raise UserError(f"hfov_deg = {value!r}: expected a number of degrees in [10, 120]")
            changes[key] = float(value)
        else:
            raise UserError(f"unknown render variable {raw_key!r}: allowed are {', '.join(OVERRIDE_KEYS)}")
    return dataclasses.replace(variables, **changes)
