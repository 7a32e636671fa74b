"""Render variables: drawn per sequence from a numpy Generator over the paper's space,
or from what a render config says for each.

The paper's space (48 viewpoints = 8 azimuths x 2 pitches x 3 distances, 8 background
videos, 6 pourer and 6 target textures, reflectivity normal/none, IOR air-like/low-water/
water) is data in :mod:`pourgen.variants`; the look beyond the paper's (8 environments
turned about the vertical and exposed up or down, 3 table tops) is in
:mod:`pourgen.render.assets`, and a variable the config leaves unset is drawn from its
default spec (``Variable.default``). A render config (``[render]``, ``--set
render.KEY=VALUE``) may set any variable of :data:`VARIABLES` to

- a fixed value: ``ior = 1.5``, ``ior = "water"``, ``pourer_texture = "logo.png"``;
- a list to draw from uniformly: ``ior = [1.0, 1.2, 1.5]``;
- a range to draw from uniformly: ``ior = "1.0..1.6"`` (integers for the indices:
  ``viewpoint = "0..7"``);
- for image sources (textures, background videos, environments): a folder or a glob of
  the user's files, ``background_video = "clips/*.mp4"``, drawn from uniformly;
- for ``liquid``: names of :data:`pourgen.liquids.LIQUIDS`, one, a list or a glob
  (``liquid = "*"``); a liquid sets ``ior``, ``absorption_per_m`` and
  ``scattering_per_m`` unless the config sets them too. An RGB coefficient is a number
  (grey) or ``[r, g, b]`` in 1/m; a list of such values is drawn from.

Every draw happens whatever the config says, in a fixed order (the paper's variables
first, as they always were, then one uniform number per entry of :data:`VARIABLES`), so
fixing or widening one variable leaves the others as they were. Adding a variable is a
field of :class:`RenderVariables` (the renderer reads it), a row of :data:`VARIABLES` and
a ``variable(...)`` line in :class:`pourgen.config.RenderConfig`.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pourgen import variants as space
from pourgen.errors import UserError
from pourgen.liquids import LIQUIDS, get_liquid, match_liquids
from pourgen.render.assets import ENVIRONMENTS, TABLES

HFOV_DEG = 49.1  # a 35 mm lens on a 32 mm sensor, as the authors' Blender camera


@dataclass(frozen=True)
class RenderVariables:
    """What one sequence looks like. Textures and the video are built-in indices or paths
    (a built-in "video" is the motion of the environment backdrop, a path real footage);
    ``environment`` is a built-in name or the path of an equirectangular map, turned by
    ``environment_rotation_deg`` about the vertical; ``exposure_ev`` stops over its auto
    exposure; ``table`` a built-in table top (0 wood, 1 laminate, 2 cloth); ``liquid`` the
    name of the liquid whose optics ``ior``, ``absorption_per_m`` and ``scattering_per_m``
    (1/m per RGB channel, :mod:`pourgen.liquids`) came from, None for the paper's clear
    liquid (no absorption, no scattering) or coefficients set by hand."""

    viewpoint: int
    background_video: int | str
    pourer_texture: int | str
    target_texture: int | str
    reflectivity: float
    ior: float
    negative: bool
    environment: str = ENVIRONMENTS[0]
    highlights: bool = True
    hfov_deg: float = HFOV_DEG
    environment_rotation_deg: float = 0.0
    exposure_ev: float = 0.0
    table: int = 0
    liquid: str | None = None
    absorption_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scattering_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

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
        out["absorption_per_m"] = list(self.absorption_per_m)
        out["scattering_per_m"] = list(self.scattering_per_m)
        return out


def _name_of(levels: dict[str, float], value: float) -> str | None:
    return next((k for k, v in levels.items() if v == value), None)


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


def _viewpoint(key: str, value: Any) -> int:
    n = len(space.VIEWPOINTS)
    if isinstance(value, str) and value.isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
        raise UserError(f"{key} = {value!r}: expected an index 0-{n - 1} (see `pourgen variants --render-space`)")
    return value


def _number(lo: float, hi: float) -> Callable[[str, Any], float]:
    def check(key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
            raise UserError(f"{key} = {value!r}: expected a number in [{lo}, {hi}]")
        return float(value)
    return check


def _environment(key: str, value: Any) -> str:
    if value in ENVIRONMENTS:
        return value
    if not (isinstance(value, str) and Path(value).expanduser().is_file()):
        raise UserError(f"{key} = {value!r}: expected one of {', '.join(ENVIRONMENTS)} or the path of an "
                        "equirectangular image (.hdr radiance, or an 8-bit picture)")
    return str(Path(value).expanduser().resolve())


def _table(key: str, value: Any) -> int:
    if isinstance(value, str) and value in TABLES:
        return TABLES.index(value)
    if isinstance(value, str) and value.isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < len(TABLES):
        raise UserError(f"{key} = {value!r}: expected one of {', '.join(TABLES)} or an index 0-{len(TABLES) - 1}")
    return value


def _liquid(key: str, value: Any) -> str:
    return get_liquid(value, key).name


#: the largest optical coefficient accepted, 1/m (espresso absorbs ~9e3 1/m in the blue)
MAX_COEFFICIENT_PER_M = 1.0e5


def _rgb(key: str, value: Any) -> tuple[float, float, float]:
    """An optical coefficient in 1/m: a number (the same in every channel) or [r, g, b]."""
    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= MAX_COEFFICIENT_PER_M

    if number(value):
        return (float(value),) * 3
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(number(v) for v in value):
        return tuple(float(v) for v in value)
    raise UserError(f"{key} = {value!r}: expected a number in [0, {MAX_COEFFICIENT_PER_M:g}] (1/m) or three of "
                    "them [r, g, b]")


@dataclass(frozen=True)
class Variable:
    """What values a render variable takes. ``check(key, value)`` validates one fixed value
    and returns it normalised (a UserError names a bad one); ``numeric`` is "int" or "float"
    when a range ``"lo..hi"`` makes sense; ``files``: it may be a folder or glob of files;
    ``default``: the spec it is drawn from when the config leaves it unset (None: the
    paper's draw or the field's default); ``names``: the names a glob (``"*milk*"``) is
    matched against; ``triple``: its value is an RGB triple, so a list of three numbers
    is one value, not three to draw from."""

    check: Callable[[str, Any], Any]
    numeric: str | None = None
    files: bool = False
    default: dict[str, Any] | None = None
    names: tuple[str, ...] | None = None
    triple: bool = False


EXPOSURE_EV_RANGE = (-0.7, 0.7)  # stops about each environment's auto exposure


#: every render variable a config may set, in the order of their draws (append new ones)
VARIABLES: dict[str, Variable] = {
    "viewpoint": Variable(_viewpoint, "int"),
    "background_video": Variable(lambda k, v: _index_or_path(k, v, space.BACKGROUND_VIDEOS), "int", files=True),
    "pourer_texture": Variable(lambda k, v: _index_or_path(k, v, space.POURER_TEXTURES), "int", files=True),
    "target_texture": Variable(lambda k, v: _index_or_path(k, v, space.TARGET_TEXTURES), "int", files=True),
    "reflectivity": Variable(lambda k, v: _level(k, v, space.REFLECTIVITY, 0.0, 1.0), "float"),
    "ior": Variable(lambda k, v: _level(k, v, space.IOR, 1.0, 3.0), "float"),
    "environment": Variable(_environment, files=True, default={"choices": list(ENVIRONMENTS)}),
    "highlights": Variable(_flag),
    "hfov_deg": Variable(_number(10.0, 120.0), "float"),
    "environment_rotation_deg": Variable(_number(0.0, 360.0), "float", default={"range": [0.0, 360.0]}),
    "exposure_ev": Variable(_number(-4.0, 4.0), "float", default={"range": list(EXPOSURE_EV_RANGE)}),
    "table": Variable(_table, "int", default={"range": [0, len(TABLES) - 1]}),
    "liquid": Variable(_liquid, names=tuple(LIQUIDS)),
    "absorption_per_m": Variable(_rgb, triple=True),
    "scattering_per_m": Variable(_rgb, triple=True),
}
#: what a liquid's name sets, unless the config sets it too
LIQUID_OPTICS = ("ior", "absorption_per_m", "scattering_per_m")

_NUMBER = r"(-?\d+(?:\.\d+)?(?:[eE]-?\d+)?)"
_RANGE = re.compile(rf"^\s*{_NUMBER}\s*\.\.\s*{_NUMBER}\s*$")
_GLOB = re.compile(r"[*?[]")


def _is_file_set(value: Any) -> bool:
    return isinstance(value, str) and (bool(_GLOB.search(value)) or Path(value).expanduser().is_dir())


def parse_spec(name: str, raw: Any) -> dict[str, Any] | None:
    """The spec of variable ``name`` from a config value: None (drawn from the paper's space
    or its default), ``{"fixed": v}``, ``{"choices": [v, ...]}``, ``{"range": [lo, hi]}`` or
    ``{"files": pattern}`` (a folder or glob, listed by :func:`resolve_spec`). A UserError
    names the key and what is allowed."""
    key = f"render.{name}"
    var = VARIABLES[name]
    if raw is None:
        return None
    if var.triple and isinstance(raw, (list, tuple)) and len(raw) == 3 and \
            all(not isinstance(v, (list, tuple)) for v in raw):
        return {"fixed": var.check(key, raw)}
    if var.names is not None and isinstance(raw, str) and _GLOB.search(raw):
        return {"choices": match_liquids(raw, key)}
    if isinstance(raw, (list, tuple)):
        if not raw:
            raise UserError(f"{key} = []: give at least one value to draw from")
        return {"choices": [var.check(key, v) for v in raw]}
    if isinstance(raw, str) and _RANGE.match(raw):
        if var.numeric is None:
            raise UserError(f"{key} = {raw!r}: a range lo..hi needs a numeric variable")
        lo, hi = (float(x) for x in _RANGE.match(raw).groups())
        if var.numeric == "int":
            if not (lo.is_integer() and hi.is_integer()):
                raise UserError(f"{key} = {raw!r}: a range of indices takes integers, e.g. 0..5")
            lo, hi = int(lo), int(hi)
        if not lo <= hi:
            raise UserError(f"{key} = {raw!r}: the range's low end must not exceed its high end")
        return {"range": [var.check(key, lo), var.check(key, hi)]}
    if var.files and _is_file_set(raw):
        resolve_spec(name, {"files": raw})  # at least one file, now
        return {"files": raw}
    return {"fixed": var.check(key, raw)}


def resolve_spec(name: str, spec: dict[str, Any] | None) -> dict[str, Any] | None:
    """``spec`` with a folder or glob listed as ``{"choices": [files, sorted]}``."""
    if spec is None or "files" not in spec:
        return spec
    pattern = Path(spec["files"]).expanduser()
    if pattern.is_dir():
        files = sorted(p for p in pattern.iterdir() if p.is_file() and not p.name.startswith("."))
    else:
        files = sorted(Path(p) for p in glob.glob(str(pattern)) if Path(p).is_file())
    if not files:
        raise UserError(f"render.{name} = {spec['files']!r}: no files there")
    return {"choices": [str(p.resolve()) for p in files]}


def anchor_paths(name: str, raw: Any, base: Path) -> Any:
    """``raw`` with relative file paths, folders and globs made relative to ``base`` (the
    folder of the config file they were written in)."""
    if not VARIABLES[name].files:
        return raw
    if isinstance(raw, (list, tuple)):
        return [anchor_paths(name, v, base) for v in raw]
    if isinstance(raw, str) and raw not in ENVIRONMENTS and not raw.isdigit() and not _RANGE.match(raw):
        path = Path(raw).expanduser()
        return raw if path.is_absolute() else os.path.abspath(base / path)
    return raw


def _pick(spec: dict[str, Any], u: float, numeric: str | None) -> Any:
    """The value of ``spec`` for a uniform number ``u`` in [0, 1)."""
    if "fixed" in spec:
        return spec["fixed"]
    if "choices" in spec:
        items = spec["choices"]
        return items[min(int(u * len(items)), len(items) - 1)]
    lo, hi = spec["range"]
    if numeric == "int":
        return lo + min(int(u * (hi - lo + 1)), hi - lo)
    return float(lo + u * (hi - lo))


def sample_render_variables(rng: np.random.Generator, viewpoints: str = "all",
                            specs: dict[str, dict[str, Any] | None] | None = None,
                            negative: bool = False) -> RenderVariables:
    """Draw one sequence's variables: uniform over each factor of the paper's space;
    ``viewpoints`` a subset of :data:`pourgen.variants.VIEWPOINT_SUBSETS` ("all" 48,
    "paper" 6, "level" or "high" 24 each); then each variable that ``specs`` (name ->
    :func:`resolve_spec`'d spec) sets, or that has a default spec, takes its value from
    that spec. ``negative`` (no liquid) is given, not drawn: the plan picks the negatives
    of each simulation (:func:`pourgen.pipeline.plan.plan_renders`)."""
    if viewpoints not in space.VIEWPOINT_SUBSETS:
        raise UserError(f"viewpoints {viewpoints!r} must be one of {', '.join(space.VIEWPOINT_SUBSETS)}")
    pool = space.VIEWPOINT_SUBSETS[viewpoints]
    rng.random()  # not used (the plan picks negatives): drawn so that each seed keeps its variables
    viewpoint = int(pool[int(rng.integers(len(pool)))])
    video = int(rng.integers(space.BACKGROUND_VIDEOS))
    pourer = int(rng.integers(space.POURER_TEXTURES))
    target = int(rng.integers(space.TARGET_TEXTURES))
    reflectivity = float(list(space.REFLECTIVITY.values())[int(rng.integers(len(space.REFLECTIVITY)))])
    ior = float(list(space.IOR.values())[int(rng.integers(len(space.IOR)))])
    drawn = RenderVariables(viewpoint, video, pourer, target, reflectivity, ior, negative)
    changes = {}
    for name, var in VARIABLES.items():
        u = float(rng.random())  # drawn for every variable, set or not
        spec = (specs or {}).get(name) or var.default
        if spec is not None:
            value = _pick(spec, u, var.numeric)
            changes[name] = tuple(float(x) for x in value) if var.triple else value  # JSON made it a list
    given = {name for name, spec in (specs or {}).items() if spec is not None}
    return _with_liquid_optics(dataclasses.replace(drawn, **changes), given)


def _with_liquid_optics(variables: RenderVariables, given: set[str]) -> RenderVariables:
    """``variables`` with the optics (:data:`LIQUID_OPTICS`) of its named liquid, except
    those in ``given`` (set explicitly: they win)."""
    if variables.liquid is None:
        return variables
    liquid = get_liquid(variables.liquid)
    return dataclasses.replace(variables, **{k: getattr(liquid, k) for k in LIQUID_OPTICS if k not in given})


OVERRIDE_KEYS = (*VARIABLES, "negative")


def apply_overrides(variables: RenderVariables, overrides: dict[str, Any] | None) -> RenderVariables:
    """``variables`` with the fixed values of ``overrides`` (keys of :data:`OVERRIDE_KEYS`,
    optionally prefixed "render."), each validated; a UserError names a bad key or value."""
    changes: dict[str, Any] = {}
    for raw_key, value in (overrides or {}).items():
        key = raw_key.removeprefix("render.")
        if key == "negative":
            changes[key] = _flag(key, value)
        elif key in VARIABLES:
            changes[key] = VARIABLES[key].check(key, value)
        else:
            raise UserError(f"unknown render variable {raw_key!r}: allowed are {', '.join(OVERRIDE_KEYS)}")
    out = dataclasses.replace(variables, **changes)
    return _with_liquid_optics(out, set(changes) - {"liquid"}) if "liquid" in changes else out
