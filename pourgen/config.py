"""Stage configurations: frozen dataclasses loaded from TOML (or YAML) files and overrides.

Each stage has one frozen dataclass (:class:`SimConfig`, :class:`RenderConfig`,
:class:`DatasetConfig`); every field declares its type and what values are allowed, and
is validated at construction. Files under ``scenes/`` hold values; ``--set
section.key=value`` overrides them, typed by the field. Any problem (a file that is
missing or does not parse, an unknown key, a wrong type, a value out of range) is a
:class:`~pourgen.errors.UserError` whose one line names the key, the value and what is
allowed.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from pourgen.errors import UserError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def setting(default: Any, *, doc: str, choices: tuple | None = None, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False, key: str | None = None) -> Any:
    """A config field: its default, what it means, and what values are allowed. ``key``:
    its name in files and ``--set`` when that is not a Python name (``from``)."""
    meta = {"doc": doc, "choices": choices, "lo": lo, "hi": hi, "lo_open": lo_open}
    if key is not None:
        meta["key"] = key
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def variable(*, doc: str) -> Any:
    """A render variable's field: unset (None) it is drawn from the paper's space (or keeps
    its default); else a fixed value, a list, a range "lo..hi" or a folder/glob of files,
    checked by :func:`pourgen.render.variables.parse_spec`."""
    return field(default=None, metadata={"doc": doc, "variable": True})


def _allowed(f: dataclasses.Field) -> str:
    m = f.metadata
    if m.get("choices"):
        return "one of " + ", ".join(str(c) for c in m["choices"])
    parts = []
    if m.get("lo") is not None:
        parts.append(f"{'>' if m.get('lo_open') else '>='} {m['lo']}")
    if m.get("hi") is not None:
        parts.append(f"<= {m['hi']}")
    return " and ".join(parts) if parts else "any value"


_TYPE_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


def _coerce(value: Any, typ: Any, where: str) -> Any:
    """``value`` as type ``typ`` (int, float, bool, str, tuple[str, ...]), or a UserError."""
    if typ is Any:  # a render variable: checked by its dataclass
        return tuple(value) if isinstance(value, list) else value
    origin = typing.get_origin(typ)
    if origin is tuple:
        (item_type, _ellipsis) = typing.get_args(typ)
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)):
            raise UserError(f"{where} = {value!r}: expected a list of {_TYPE_NAMES[item_type]}s")
        return tuple(_coerce(v, item_type, where) for v in value)
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise UserError(f"{where} = {value!r}: expected true or false")
    if typ is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise UserError(f"{where} = {value!r}: expected an integer")
    if typ is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise UserError(f"{where} = {value!r}: expected a number")
    if typ is str:
        if isinstance(value, str):
            return value
        raise UserError(f"{where} = {value!r}: expected a string")
    raise TypeError(f"unsupported config type {typ!r}")  # a bug in a config class, not bad input


def config_key(f: dataclasses.Field) -> str:
    """The name of field ``f`` in config files, ``--set`` and :func:`to_dict`."""
    return f.metadata.get("key", f.name)


def _check(obj: Any, section: str) -> None:
    """Validate every field of the dataclass instance ``obj`` against its metadata."""
    for f in dataclasses.fields(obj):
        if not f.metadata:
            continue
        value = getattr(obj, f.name)
        where = f"{section}.{config_key(f)}" if section else config_key(f)
        m = f.metadata
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if m.get("choices") and item not in m["choices"]:
                raise UserError(f"{where} = {item!r} is not allowed: {_allowed(f)}")
            if m.get("lo") is not None and (item < m["lo"] or (m.get("lo_open") and item == m["lo"])):
                raise UserError(f"{where} = {item!r} is out of range: must be {_allowed(f)}")
            if m.get("hi") is not None and item > m["hi"]:
                raise UserError(f"{where} = {item!r} is out of range: must be {_allowed(f)}")


def _liquid_names() -> tuple[str, ...]:
    from pourgen.liquids import LIQUIDS

    return tuple(LIQUIDS)


_LIQUID_NAMES = _liquid_names()


#: the [sim] keys that name a mesh file (taken relative to the config file, as ``from``)
_SIM_MESH_KEYS = ("pourer_mesh", "target_mesh")


@dataclass(frozen=True)
class SimConfig:
    """How to simulate a pour (SI units)."""

    preset: str = setting("quick", doc="grid preset", choices=("test", "quick", "paper"))
    duration_s: float = setting(15.0, doc="simulated time per pour", lo=0.0, hi=60.0, lo_open=True)
    fps: int = setting(30, doc="frames written per simulated second", lo=1, hi=240)
    arch: str = setting("auto", doc="Taichi backend", choices=("auto", "cpu", "cuda", "vulkan"))
    checkpoint_every: int = setting(30, doc="frames between checkpoints (0: none)", lo=0)
    from_dataset: str = setting("", key="from", doc="a dataset folder to take the simulations from "
                                "instead of simulating (read only; relative to the config file)")
    liquid: str = setting("water", doc="the liquid poured: its density, viscosity and surface tension "
                          "(pourgen.liquids)", choices=_LIQUID_NAMES)
    surface_tension_n_m: float = setting(-1.0, doc="surface tension of the liquid, N/m (-1: the liquid's, "
                                         "water 0.072; 0 turns it off)", lo=-1.0, hi=1.0)
    parcel_capacity: int = setting(0, doc="room for parcels: liquid the grid cannot move (drops cut off "
                                   "from the rest, which otherwise hang where they were) flies on as parcels "
                                   "carrying its mass (pourgen.sim.parcels); 0 keeps all liquid on the grid, "
                                   "e.g. 65536", lo=0, hi=2**24)
    parcel_stream: bool = setting(False, doc="with parcels, liquid in the open air (outside the containers, "
                                  "off the walls and the table) leaves the grid as parcels too "
                                  "(pourgen.sim.parcels, the stream rule; docs/pours.md has what it does)")
    # a user's own containers (pourgen.geometry.load_container; docs/pours.md, "Own meshes")
    pourer_mesh: str = setting("", doc="pour from this mesh file (OBJ, PLY, GLB/glTF, STL) instead of each "
                               "variant's pourer: a closed solid, z up, opening up, pouring toward +x "
                               "(relative to the config file; '': the built-in)")
    target_mesh: str = setting("", doc="pour into this mesh file instead of each variant's target "
                               "(as pourer_mesh)")
    pourer_mesh_scale: float = setting(1.0, doc="metres per unit of pourer_mesh (0.001: a file in "
                                       "millimetres)", lo=0.0, lo_open=True)
    target_mesh_scale: float = setting(1.0, doc="metres per unit of target_mesh", lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        _check(self, "sim")
        from pourgen.mesh_file import MESH_SUFFIXES

        for key in _SIM_MESH_KEYS:
            path = getattr(self, key)
            if path and Path(path).suffix.lower() not in MESH_SUFFIXES:
                raise UserError(f"sim.{key} = {path!r}: expected a mesh file ({', '.join(MESH_SUFFIXES)})")
            if path and self.from_dataset:
                raise UserError(f"sim.{key} makes new pours: it does not go with sim.from (another dataset's)")
        sigma = self.surface_tension_n_m
        if sigma < 0.0 and sigma != -1.0:
            raise UserError(f"sim.surface_tension_n_m = {sigma!r}: give a value >= 0 N/m, or -1 for the liquid's")
        if sigma == self._liquid().surface_tension_n_m:
            # the liquid's own value, written out, is the same config as leaving it unset
            object.__setattr__(self, "surface_tension_n_m", -1.0)

    def _liquid(self):
        from pourgen.liquids import get_liquid

        return get_liquid(self.liquid, "sim.liquid")

    def liquid_properties(self):
        """The :class:`pourgen.liquids.Liquid` simulated: ``liquid``'s, with its surface
        tension replaced by ``surface_tension_n_m`` when that is set (>= 0)."""
        liquid = self._liquid()
        if self.surface_tension_n_m >= 0.0:
            liquid = dataclasses.replace(liquid, surface_tension_n_m=self.surface_tension_n_m)
        return liquid


@dataclass(frozen=True)
class RenderConfig:
    """How to render sequences of a simulation."""

    width: int = setting(400, doc="image width in pixels", lo=16, hi=4096)
    height: int = setting(300, doc="image height in pixels", lo=16, hi=4096)
    renders_per_sim: int = setting(2, doc="sequences rendered per simulation", lo=0)
    total_sequences: int = setting(0, doc="if > 0: this many sequences spread evenly over the "
                                   "simulations, instead of renders_per_sim each", lo=0)
    negative_share: float = setting(0.5, doc="share of sequences rendered without liquid", lo=0.0, hi=1.0)
    viewpoints: str = setting("all", doc="viewpoint subset: all 48, the paper's 6, the 24 level with "
                              "the target (12 degree pitch) or the 24 high (35 degrees)",
                              choices=("all", "paper", "level", "high"))
    frame_stride: int = setting(1, doc="render every n-th simulation frame", lo=1)
    # render variables (pourgen.render.variables.VARIABLES): unset, drawn from the paper's space
    viewpoint: Any = variable(doc="viewpoint index 0-47 (`pourgen variants --render-space`)")
    background_video: Any = variable(doc="built-in video 0-7, or video files")
    pourer_texture: Any = variable(doc="built-in pourer texture 0-5, or image files")
    target_texture: Any = variable(doc="built-in target texture 0-5, or image files")
    reflectivity: Any = variable(doc="liquid reflectivity: normal, none or a number in [0, 1]")
    ior: Any = variable(doc="liquid index of refraction: air-like, low-water, water or a number in [1, 3]")
    environment: Any = variable(doc="environment map: city, courtyard, forest, interior, night, studio, sunrise, "
                                    "sunset, or equirectangular images (.hdr)")
    highlights: Any = variable(doc="specular highlights on the liquid: true or false")
    hfov_deg: Any = variable(doc="horizontal field of view, degrees in [10, 120]")
    environment_rotation_deg: Any = variable(doc="environment turned about the vertical, degrees in [0, 360]")
    exposure_ev: Any = variable(doc="stops over the environment's auto exposure, in [-4, 4]")
    table: Any = variable(doc="table top: wood, laminate, cloth or an index 0-2")
    liquid: Any = variable(doc="the liquid's look: " + ", ".join(_LIQUID_NAMES) + ", a list or a glob of them "
                           "(sets ior, absorption_per_m and scattering_per_m unless those are set)")
    absorption_per_m: Any = variable(doc="optical absorption of the liquid, 1/m: a number (grey) or [r, g, b]")
    scattering_per_m: Any = variable(doc="reduced optical scattering of the liquid, 1/m: a number (grey) or "
                                     "[r, g, b]")

    def __post_init__(self) -> None:
        _check(self, "render")
        from pourgen.render.variables import parse_spec

        for name in self.variables():
            raw = getattr(self, name)
            if isinstance(raw, list):
                object.__setattr__(self, name, tuple(raw))
            parse_spec(name, raw)

    @classmethod
    def variables(cls) -> list[str]:
        """The names of the render variables a config may set."""
        return [f.name for f in dataclasses.fields(cls) if f.metadata.get("variable")]

    def variable_specs(self) -> dict[str, dict[str, Any]]:
        """name -> spec of each variable this config sets, folders and globs listed."""
        from pourgen.render.variables import parse_spec, resolve_spec

        specs = {name: resolve_spec(name, parse_spec(name, getattr(self, name))) for name in self.variables()}
        return {k: v for k, v in specs.items() if v is not None}


@dataclass(frozen=True)
class DatasetConfig:
    """A whole dataset: which pours, how simulated, how many renders, one seed."""

    name: str = setting("dataset", doc="dataset name")
    seed: int = setting(0, doc="dataset seed; every job's seed derives from it", lo=0)
    variants: tuple[str, ...] = setting(("all",), doc="variant ids or patterns (see `pourgen variants`)")
    sim: SimConfig = field(default_factory=SimConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self) -> None:
        _check(self, "")
        from pourgen.variants import select_variants

        select_variants(self.variants)  # unknown ids fail here, before any work starts


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def from_mapping(cls: type, data: Mapping[str, Any], section: str = "") -> Any:
    """Build the config dataclass ``cls`` from a nested mapping, rejecting unknown keys."""
    if not isinstance(data, Mapping):
        raise UserError(f"{section or 'config'} must be a table of keys, got {data!r}")
    types = _field_types(cls)
    names = {config_key(f): f.name for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{section}.{key}" if section else key
        if key not in names:
            raise UserError(f"unknown config key {where!r}: allowed keys are {', '.join(sorted(names))}")
        typ = types[names[key]]
        if dataclasses.is_dataclass(typ):
            kwargs[names[key]] = from_mapping(typ, value, where)
        else:
            kwargs[names[key]] = _coerce(value, typ, where)
    return cls(**kwargs)


def to_dict(config: Any) -> dict[str, Any]:
    """A config as plain JSON-able data under its file keys (tuples become lists); what
    :func:`from_mapping` reads back."""
    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {config_key(f): plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(config)


def read_config_file(path: Path) -> dict[str, Any]:
    """The raw mapping in a TOML (or YAML) file; a UserError if missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"config file not found: {path}")
    text = path.read_text(encoding="utf-8")
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise UserError(f"{path}: YAML configs need PyYAML (pip install pyyaml), or use TOML") from None
        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            raise UserError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"{path}: not valid TOML: {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a table of keys at the top level")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"section.key=value"`` as (["section", "key"], value); the value parsed as TOML
    when it is a TOML literal (numbers, true/false, [lists], "strings"), else a bare string."""
    if "=" not in text:
        raise UserError(f"override {text!r} must look like section.key=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".")]
    if not all(parts):
        raise UserError(f"override {text!r}: key {key!r} is not a dotted name like render.width")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """A copy of the nested mapping ``data`` with each ``section.key=value`` applied."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise UserError(f"override {text!r}: {part!r} is a value, not a section")
            node = child
        node[parts[-1]] = value
    return out


def _anchor_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """``data`` (a config mapping) with its relative paths (``sim.from``, the mesh files,
    render variables' files) taken relative to ``base`` (a config file's folder; the current
    folder for ``--set`` values), so that dataset.json and meta.json hold whole paths."""
    sim, render = data.get("sim"), data.get("render")
    for key in ("from", *_SIM_MESH_KEYS):
        if isinstance(sim, dict) and isinstance(sim.get(key), str) and sim[key]:
            sim = {**sim, key: os.path.abspath(base / Path(sim[key]).expanduser())}
            data = {**data, "sim": sim}
    if isinstance(render, dict):
        from pourgen.render.variables import VARIABLES, anchor_paths

        data = {**data, "render": {k: anchor_paths(k, v, base) if k in VARIABLES else v for k, v in render.items()}}
    return data


def load_config(cls: type, path: Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """Load ``cls`` from an optional file plus ``--set`` overrides, fully validated."""
    data = _anchor_paths(read_config_file(path), Path(path).parent) if path is not None else {}
    data = _anchor_paths(apply_overrides(data, overrides), Path.cwd())  # --set paths: from here
    try:
        return from_mapping(cls, data)
    except UserError as exc:
        if path is not None and not str(exc).startswith(str(path)):
            raise UserError(f"{path}: {exc}") from None
        raise


def load_section(cls: type, section: str, overrides: list[str] | tuple[str, ...] = (),
                 values: Mapping[str, Any] | None = None) -> Any:
    """A stage config (for single-stage commands) from ``values`` (a command's options),
    then its ``--set section.key=value`` overrides; other sections are refused."""
    data = _anchor_paths(apply_overrides({section: dict(values or {})}, overrides), Path.cwd())
    extra = sorted(set(data) - {section})
    if extra:
        raise UserError(f"unknown config section {extra[0]!r} here: use {section}.KEY=VALUE")
    return from_mapping(cls, data[section], section)
