"""The 81 pour variants, the render-variable space and the validation scenes, as data.

A simulation variant is a pourer x target x fill x trajectory; its id reads like
``cup-bowl-f60-slow``. The trajectories are the authors' (Schenck & Fox): tilt of the
pourer about a horizontal axis at its lip, in degrees against seconds.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import asdict, dataclass
from pathlib import PurePath

from pourgen.errors import UserError

POURERS = ("cup", "bottle", "mug")
TARGETS = ("bowl", "dog-dish", "fruit-bowl")
FILLS = (0.3, 0.6, 0.9)


@dataclass(frozen=True)
class Trajectory:
    """A pour: tilt rises at ``rate_deg_s`` for ``rise_s`` (capped at ``max_deg``), is held
    until ``hold_until_s``, then returns upright at ``return_rate_deg_s`` (0: never)."""

    name: str
    rate_deg_s: float
    rise_s: float
    max_deg: float
    hold_until_s: float
    return_rate_deg_s: float = 0.0

    def tilt_deg(self, t_s: float) -> float:
        peak = min(self.rate_deg_s * self.rise_s, self.max_deg)
        if t_s <= 0.0:
            return 0.0
        if t_s < self.rise_s:
            return min(self.rate_deg_s * t_s, self.max_deg)
        if self.return_rate_deg_s <= 0.0 or t_s <= self.hold_until_s:
            return peak
        return max(peak - self.return_rate_deg_s * (t_s - self.hold_until_s), 0.0)


TRAJECTORIES = {
    "slow": Trajectory("slow", rate_deg_s=9.0, rise_s=11.0, max_deg=99.0, hold_until_s=15.0),
    "fast": Trajectory("fast", rate_deg_s=18.0, rise_s=10.0, max_deg=180.0, hold_until_s=15.0),
    "partial": Trajectory(
        "partial", rate_deg_s=20.0, rise_s=5.0, max_deg=100.0, hold_until_s=7.0, return_rate_deg_s=20.0
    ),
}


@dataclass(frozen=True)
class Variant:
    """One of the 81 simulations."""

    id: str
    pourer: str
    target: str
    fill: float
    trajectory: str

    def as_dict(self) -> dict:
        return asdict(self)


def variant_id(pourer: str, target: str, fill: float, trajectory: str) -> str:
    return f"{pourer}-{target}-f{round(fill * 100):02d}-{trajectory}"


def container_name(source: str) -> str:
    """A container's name in sim ids: a built-in's own (``cup``), or a mesh file's stem
    with every character but letters, digits, ``_``, ``.`` and ``-`` made ``_``
    (``My Cup.obj`` -> ``My_Cup``). A pure function of the text: no file is read."""
    if source in POURERS + TARGETS:
        return source
    stem = PurePath(source).stem
    return re.sub(r"[^A-Za-z0-9_.-]", "_", stem).strip(".") or "mesh"


def pour_id(variant: Variant, pourer: str = "", target: str = "") -> str:
    """The sim id of ``variant`` poured from ``pourer`` into ``target`` (mesh files or
    built-ins; "": the variant's own), as :func:`pourgen.sim.pour.simulate_variant` names
    its record: ``cup-bowl-f60-slow`` with a mesh ``jug.obj`` as the pourer is
    ``jug-bowl-f60-slow``."""
    return variant_id(container_name(pourer or variant.pourer), container_name(target or variant.target),
                      variant.fill, variant.trajectory)


VARIANTS: tuple[Variant, ...] = tuple(
    Variant(variant_id(p, t, f, r), p, t, f, r)
    for p, t, f, r in itertools.product(POURERS, TARGETS, FILLS, TRAJECTORIES)
)
_BY_ID = {v.id: v for v in VARIANTS}


def get_variant(vid: str) -> Variant:
    """The variant with id ``vid``; a UserError naming the allowed form otherwise."""
    try:
        return _BY_ID[vid]
    except KeyError:
        raise UserError(
            f"unknown variant {vid!r}: expected POURER-TARGET-fFILL-TRAJECTORY with pourer in "
            f"{'/'.join(POURERS)}, target in {'/'.join(TARGETS)}, fill in f30/f60/f90, "
            f"trajectory in {'/'.join(TRAJECTORIES)} (see `pourgen variants`)"
        ) from None


def select_variants(patterns: list[str] | tuple[str, ...]) -> list[Variant]:
    """Variants matching ids or shell-style patterns (``cup-*-f60-*``, ``all``), in table order."""
    import fnmatch

    chosen: list[Variant] = []
    for pattern in patterns:
        if pattern == "all":
            matches = list(VARIANTS)
        elif any(c in pattern for c in "*?["):
            matches = [v for v in VARIANTS if fnmatch.fnmatchcase(v.id, pattern)]
            if not matches:
                raise UserError(f"variant pattern {pattern!r} matches none of the 81 variants")
        else:
            matches = [get_variant(pattern)]
        chosen.extend(v for v in matches if v not in chosen)
    return chosen


# --- The render-variable space (the paper's): 48 viewpoints x 8 videos x 6 x 6 textures
# --- x 2 reflectivities x 3 IORs, and liquid on/off for negatives.
CAMERA_AZIMUTHS_DEG = tuple(float(a) for a in range(0, 360, 45))  # 8 around the table
CAMERA_PITCHES = {"high": 35.0, "low": 12.0}  # degrees above the table plane
CAMERA_DISTANCES_M = (0.55, 0.7, 0.85)  # from the look-at point between the containers
BACKGROUND_VIDEOS = 8
POURER_TEXTURES = 6
TARGET_TEXTURES = 6
REFLECTIVITY = {"normal": 0.2, "none": 0.0}
IOR = {"air-like": 1.1, "low-water": 1.2, "water": 1.33}
PAPER_VIEWPOINTS = (0, 9, 18, 27, 36, 45)  # the 6 of 48 the paper's experiments used


@dataclass(frozen=True)
class Viewpoint:
    index: int
    azimuth_deg: float
    pitch: str
    pitch_deg: float
    distance_m: float


VIEWPOINTS: tuple[Viewpoint, ...] = tuple(
    Viewpoint(i, az, pitch, CAMERA_PITCHES[pitch], dist)
    for i, (az, pitch, dist) in enumerate(
        itertools.product(CAMERA_AZIMUTHS_DEG, CAMERA_PITCHES, CAMERA_DISTANCES_M)
    )
)


#: named viewpoint subsets (``[render] viewpoints``): "level" is the low pitch, the camera
#: about level with the target's rim as in the paper's experiments, where the liquid in
#: the target is hidden once poured; "high" the 35 degree pitch that looks into it
VIEWPOINT_SUBSETS: dict[str, tuple[int, ...]] = {
    "all": tuple(v.index for v in VIEWPOINTS),
    "paper": PAPER_VIEWPOINTS,
    "level": tuple(v.index for v in VIEWPOINTS if v.pitch == "low"),
    "high": tuple(v.index for v in VIEWPOINTS if v.pitch == "high"),
}


def render_space_size(with_negatives: bool = True) -> int:
    """Number of distinct renders per simulation (the paper: 82,944; 165,888 with negatives)."""
    n = (
        len(VIEWPOINTS)
        * BACKGROUND_VIDEOS
        * POURER_TEXTURES
        * TARGET_TEXTURES
        * len(REFLECTIVITY)
        * len(IOR)
    )
    return 2 * n if with_negatives else n


# Physics validation scenes, run by `pourgen validate CASE`.
VALIDATION_CASES = {
    "still-water": "a tank at rest stays at rest: max speed and surface drift over time",
    "sloshing": "a closed box released from a tilted surface: mass and surface height over time",
    "dam-break": "a water column (width a, height 2a) collapsing on a dry floor, against Martin & Moyce (1952)",
    "poiseuille": "gravity-driven channel flow between plates against the analytic parabola",
    "laplace": "a drop at rest without gravity: pressure jump against Laplace's 2 sigma / R, spurious currents",
    "capillary-wave": "a standing capillary-gravity wave: frequency against omega^2 = g k + sigma k^3 / rho",
    "falling-jet": "water fed through a nozzle: radius against continuity, centre line against the parabola, "
                   "with and without parcels",
}
