"""Simulate one pour variant to a SimulationRecord (layout: docs/dev/CONTRACTS.md).

The scene (:mod:`pourgen.sim.scene`) goes into the free-surface solver: the target as a
static obstacle, the pourer as a moving one following its trajectory, the liquid as the
pourer's cavity filled to the variant's share. Each frame writes the liquid's surface
(:mod:`pourgen.sim.surface`) and a row of volumes; the container meshes, their poses,
``volumes.csv`` and finally ``meta.json`` are written at the end.

Volumes per frame (m^3, liquid at reference density): ``pourer_m3`` in the pourer's
cavity at its pose then, ``target_m3`` in the target's cavity, ``spilled_m3`` outside
both within ``SPILL_LAYER_CELLS`` cells of the table, ``flight_m3`` the rest. The four
add up to the solver's total liquid volume, so their sum against the initial volume
is the solver's mass drift (float32 rounding; stated in ``meta.json``). ``meta.json``'s
``coherence`` says in how many pieces the liquid flies (:mod:`pourgen.sim.coherence`).

Every ``checkpoint_every`` frames the solver's state, the frame index and the volume
rows so far go to ``.checkpoint/state.npz`` (:mod:`pourgen.sim.checkpoint`); a rerun
finds it and resumes from there. On the CPU the solver is bit-identical, so a resumed run writes the same
bytes as an uninterrupted one in every file but ``meta.json``'s ``wall_time_s``.

Pose updates: the pourer is re-voxelised ``updates`` times per frame, at the middle of
each stretch of steps, so that no point of it moves more than ``POSE_UPDATE_CELLS``
cells between updates; its walls carry the rigid velocity w x (x - pivot).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pourgen.config import SimConfig, to_dict
from pourgen.errors import UserError
from pourgen.geometry import Container
from pourgen.geometry.cavity import solid_voxels
from pourgen.geometry.collision import grown_mesh
from pourgen.liquids import DEFAULT_LIQUID, Liquid, get_liquid
from pourgen.records import frame_name, is_complete, prepare_record_dir, write_json, write_meta, write_volumes_csv
from pourgen.records.ply import write_mesh_ply, write_parcels_ply
from pourgen.sim import checkpoint
from pourgen.sim.coherence import Body, liquid_coherence
from pourgen.sim.coherence import summary as coherence_summary
from pourgen.sim.scene import SPILL_LAYER_CELLS, PourScene, build_scene
from pourgen.sim.surface import solver_surface
from pourgen.units import WATER_SURFACE_TENSION_N_M, Units, relaxation_time, stable_presets_hint, tau_in_range
from pourgen.variants import get_variant
from pourgen.variants import variant_id as make_variant_id

#: the spill layer's cylinder for the parcels' stream rule: wider than any scene
TABLE_RADIUS_M = 100.0
#: the cup's inside is 64 mm across: presets are named by how many cells span it
CUP_INNER_DIAMETER_M = 0.064
POSE_UPDATE_CELLS = 0.25
#: the most cells a pour's grid may have: 10x the largest built-in scene at the paper
#: preset (6.4 M cells, the bottle over the fruit bowl)
MAX_GRID_CELLS = 2**26
#: config keys that do not change a record's bytes (the backend: "auto" and "cpu" may
#: name the same one; it is recorded in meta.json's "arch" as it was run)
NOT_PHYSICS = ("checkpoint_every", "arch", "from")


@dataclass(frozen=True)
class Preset:
    """Grid resolution and the settings that go with it.

    cells_across_cup: cells spanning the cup's 64 mm inside (sets dx for every variant).
    lattice_speed_limit: lattice speed given to the free-fall speed from the lip.
    surface_upsample: marching-cubes samples per cell (2 on coarse grids, see surface.py).
    wall_margin_cells: the solver sees the containers grown by this many cells on every
    side (:mod:`pourgen.geometry.collision`): walls sampled at cell centres leak along
    diagonal links unless about 1.75 cells thick.
    smagorinsky: the LES constant C_s given to the solver (its eddy viscosity is what
    keeps water's near-inviscid lattice stable; 0.02 let the tilting cup blow up).
    """

    name: str
    cells_across_cup: float
    lattice_speed_limit: float
    surface_upsample: int
    wall_margin_cells: float
    smagorinsky: float = 0.1

    @property
    def dx_m(self) -> float:
        return CUP_INNER_DIAMETER_M / self.cells_across_cup


PRESETS = {
    # The coarsest grid on which the walls, grown by 0.4 cell, hold water: at 6.4 mm cells
    # a cup or a mug held at 40 degrees keeps all its liquid for 1 s (the bare 7-8 mm
    # walls lose 43 % of the cup's; grown by 0.25 cell the mug's still lose 7 %).
    "test": Preset("test", cells_across_cup=10, lattice_speed_limit=0.15, surface_upsample=2,
                   wall_margin_cells=0.4),
    "quick": Preset("quick", cells_across_cup=10, lattice_speed_limit=0.1, surface_upsample=2,
                    wall_margin_cells=0.4),
    # the authors' 180 cells over 5 units leave the cup's inside about 29 cells across;
    # the walls are then 3 cells or more
    "paper": Preset("paper", cells_across_cup=29, lattice_speed_limit=0.1, surface_upsample=1,
                    wall_margin_cells=0.0),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise UserError(f"unknown preset {name!r}: one of {', '.join(PRESETS)}") from None


def collision_mesh(container: Container, preset: Preset):
    """The mesh the solver voxelises for ``container``: grown by the preset's wall margin."""
    dx = preset.dx_m
    return grown_mesh(container.mesh, preset.wall_margin_cells * dx, dx / 4.0)


def _steps_per_frame(free_fall_height_m: float, preset: Preset, dx_m: float, fps: int) -> int:
    """Steps per frame keeping the free-fall speed from the lip under the lattice speed limit."""
    fall = math.sqrt(2.0 * 9.81 * free_fall_height_m)
    return math.ceil((1.0 / fps) * fall / (preset.lattice_speed_limit * dx_m) - 1e-9)


def preset_taus(scene: PourScene, fps: int, viscosity_m2_s: float) -> dict[str, float]:
    """The relaxation time of ``viscosity_m2_s`` under each preset for this pour (a finer
    grid or a higher lattice speed limit raises it: tau - 1/2 = 3 nu dt / dx^2)."""
    out = {}
    for name, p in PRESETS.items():
        n = _steps_per_frame(scene.free_fall_height_m, p, p.dx_m, fps)
        out[name] = relaxation_time(viscosity_m2_s, 1.0 / fps / n, p.dx_m)
    return out


def frame_units(scene: PourScene, preset: Preset, fps: int,
                surface_tension_n_m: float = WATER_SURFACE_TENSION_N_M,
                liquid: Liquid | None = None) -> tuple[Units, int]:
    """Units whose step divides a frame exactly, and the steps per frame.

    The step is the largest that keeps the free-fall speed from the lip under the preset's
    lattice speed limit and fits a whole number of times into 1 / fps. ``liquid`` (default
    water) gives the density and viscosity; ``surface_tension_n_m`` the surface tension.
    A liquid this preset cannot run stably is a UserError naming the presets that can.
    """
    liquid = liquid or get_liquid(DEFAULT_LIQUID)
    frame_dt = 1.0 / fps
    per_frame = _steps_per_frame(scene.free_fall_height_m, preset, scene.dx_m, fps)
    speed = preset.lattice_speed_limit * scene.dx_m * per_frame / frame_dt
    try:
        units = Units.from_resolution(
            domain_m=tuple(float(v) for v in scene.domain_hi_m - scene.domain_lo_m),
            cells_longest=max(scene.shape), max_speed_m_s=speed,
            lattice_speed_limit=preset.lattice_speed_limit, free_fall_height_m=0.0,
            surface_tension_n_m=surface_tension_n_m, viscosity_m2_s=liquid.viscosity_m2_s,
            density_kg_m3=liquid.density_kg_m3,
        )
    except UserError as exc:
        here = relaxation_time(liquid.viscosity_m2_s, frame_dt / per_frame, scene.dx_m)
        hint = "" if tau_in_range(here) else "; " + stable_presets_hint(
            preset_taus(scene, fps, liquid.viscosity_m2_s), preset.name)
        raise UserError(f"sim.liquid = {liquid.name!r} at sim.preset = {preset.name!r}: {exc}{hint}") from None
    if units.shape != scene.shape or not math.isclose(units.dx_m, scene.dx_m, rel_tol=1e-9):
        raise RuntimeError(f"units grid {units.shape} does not match the scene's {scene.shape}")
    return units, per_frame


def pose_updates_per_frame(scene: PourScene, dx_m: float, fps: int) -> int:
    """How often per frame to move the pourer so it moves under POSE_UPDATE_CELLS a time."""
    traj = scene.motion.trajectory
    w_max = math.radians(max(traj.rate_deg_s, traj.return_rate_deg_s))
    reach = float(np.linalg.norm(scene.pourer.mesh.vertices - scene.pourer.lip_m, axis=1).max())
    return max(1, math.ceil(w_max * reach / fps / (POSE_UPDATE_CELLS * dx_m)))


class _Run:
    """A scene in the solver, with the masks that sort the liquid into the four volumes."""

    def __init__(self, scene: PourScene, preset: Preset, config: SimConfig, tile: int | None = None):
        from pourgen.sim.solver import FreeSurfaceLBM

        fps = config.fps
        cells = math.prod(scene.shape)
        if cells > MAX_GRID_CELLS:
            raise UserError(f"{scene.pourer.kind} over {scene.target.kind} at preset {preset.name!r} needs a grid of "
                            f"{'x'.join(map(str, scene.shape))} cells, over the {MAX_GRID_CELLS / 1e6:.0f} M a pour "
                            "may have: the meshes are too big for the domain (a smaller sim.*_mesh_scale, or a "
                            "coarser preset)")
        self.scene, self.preset, self.fps = scene, preset, fps
        liquid = config.liquid_properties()
        self.liquid = liquid
        self.units, self.steps_per_frame = frame_units(scene, preset, fps, liquid.surface_tension_n_m, liquid)
        self.updates = pose_updates_per_frame(scene, scene.dx_m, fps)
        dx, lo = scene.dx_m, scene.domain_lo_m
        s = FreeSurfaceLBM(units=self.units, origin_m=lo, arch=config.arch, smagorinsky=preset.smagorinsky,
                           tile=tile, parcels=config.parcel_capacity)
        pourer_solid = collision_mesh(scene.pourer, preset)
        self.target_solid = collision_mesh(scene.target, preset)
        s.add_static_obstacle(self.target_solid, scene.target_pose)
        s.add_moving_obstacle("pourer", pourer_solid, scene.pourer_pose(0.0))
        # liquid inside a cavity, or spilled on the table, stays on the grid however thin
        # (parcels.py, the stream rule); the table's layer as a wide flat cylinder
        # (without containers there is no open air: only stranded mass makes parcels)
        if config.parcel_stream:
            for c, at in ((scene.pourer, dict(obstacle="pourer")),
                          (scene.target, dict(pose_4x4=scene.target_pose))):
                cav = c.cavity
                s.add_container(cav.max_radius_m, cav.floor_z_m, cav.rim_z_m, **at)
            s.add_container(TABLE_RADIUS_M, -TABLE_RADIUS_M, SPILL_LAYER_CELLS * dx)
        # the upright pourer's walls at the cell centres, to fill only free cavity cells (the
        # solver's own voxelisation may take a few more wall cells; it drops liquid there)
        upright = pourer_solid.copy()
        upright.apply_transform(scene.pourer_pose(0.0))
        solid = solid_voxels(upright, lo, dx, scene.shape)
        liquid, self.fill_level_z_m = scene.initial_liquid(solid)
        if not liquid.any():
            raise UserError(f"{scene.pourer.kind} filled to {scene.fill_fraction:.0%} holds no whole cell of "
                            f"{dx * 1e3:.3g} mm at preset {preset.name!r}: its cavity is too small for this "
                            "grid (a finer preset, or the mesh scaled up)")
        s.add_liquid_mask(liquid)
        self.solver = s
        self.pourer_solid = pourer_solid
        self.centres = scene.cell_centres()
        self.target_mask = scene.cavity_mask(scene.target, scene.target_pose, self.centres)
        self.spill_mask = scene.spill_mask(self.centres) & ~self.target_mask

    def advance_frame(self, frame: int) -> None:
        """Step from frame - 1 to frame, moving the pourer ``updates`` times on the way."""
        dt, n, s = self.units.dt_s, self.steps_per_frame, self.solver
        motion = self.scene.motion
        t0 = (frame - 1) / self.fps
        cuts = [(u * n) // self.updates for u in range(self.updates + 1)]
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b == a:
                continue
            t_mid = t0 + 0.5 * (a + b) * dt
            s.set_obstacle_pose("pourer", motion.pose(t_mid), linear_velocity_m_s=np.zeros(3),
                                angular_velocity_rad_s=motion.angular_velocity_rad_s(t_mid),
                                pivot_m=np.array(motion.pivot_m))
            s.step(b - a)

    def volumes(self, frame: int, parcels: dict | None = None) -> tuple[float, ...]:
        """(pourer, target, flight, spilled, parcels) m^3 now, the pourer at its frame pose:
        sums of one read of the solver's mass field (float64, as the solver's own volume
        sums), with each parcel (``parcels``, :meth:`FreeSurfaceLBM.parcels`) counted in
        the region of the cell it is in; the last, the part of the flight volume the
        parcels carry (``parcels`` None: the solver's now)."""
        parcels = self.solver.parcels() if parcels is None else parcels
        mass = self.solver.mass_field().astype(np.float64)
        cells = np.floor((parcels["position_m"] - self.scene.domain_lo_m) / self.scene.dx_m).astype(np.int64)
        cells = tuple(np.clip(cells, 0, np.array(mass.shape) - 1).T)
        lattice = parcels["volume_m3"] / self.scene.dx_m**3
        np.add.at(mass, cells, lattice)
        pose = self.scene.pourer_pose(frame / self.fps)
        pourer_mask = self.scene.cavity_mask(self.scene.pourer, pose, self.centres)
        flying = ~(pourer_mask | self.target_mask | self.spill_mask)[cells]

        def volume(mask=None) -> float:
            return self.units.to_si_volume(float(np.sum(mass if mask is None else mass[mask], dtype=np.float64)))

        total = volume()
        pourer = volume(pourer_mask)
        target = volume(self.target_mask & ~pourer_mask)
        spilled = volume(self.spill_mask & ~pourer_mask)
        carried = self.units.to_si_volume(float(np.sum(lattice[flying], dtype=np.float64)))
        return pourer, target, total - pourer - target - spilled, spilled, carried

    def coherence(self, record_dir: Path, frames: int) -> list:
        """The airborne liquid's pieces in each frame written (:mod:`pourgen.sim.coherence`)."""
        sc, fps = self.scene, self.fps
        bodies = [(Body.from_meshes(sc.pourer.cavity, self.pourer_solid),
                   [sc.pourer_pose(k / fps) for k in range(frames)]),
                  (Body.from_meshes(sc.target.cavity, self.target_solid), [sc.target_pose] * frames)]
        paths = [record_dir / "liquid" / frame_name(k, "ply") for k in range(frames)]
        return liquid_coherence(paths, bodies, SPILL_LAYER_CELLS * sc.dx_m)

    def surface(self, parcels: dict | None = None):
        """The liquid's surface now: the grid's, and the parcels' drops and streams
        (``parcels`` None: the solver's now)."""
        parcels = self.solver.parcels() if parcels is None else parcels
        return solver_surface(self.solver, parcels, self.scene.domain_lo_m, self.scene.dx_m,
                              upsample=self.preset.surface_upsample)

    def write_parcels(self, parcels: dict, path: Path) -> None:
        """parcels/NNNNN.ply: the parcels in flight (records.ply.PARCEL_PROPERTIES)."""
        mass = parcels["volume_m3"] * self.liquid.density_kg_m3
        write_parcels_ply(path, parcels["position_m"], parcels["velocity_m_s"], mass, parcels["id"],
                          parcels["prev"], parcels["age_s"], parcels["growth"])


@dataclass(frozen=True)
class _Pour:
    """What to simulate, resolved from a variant id and a config: the containers (built-in
    or loaded from mesh files), where each came from (``sources``: meta.json's
    ``variant.<role>_source``, and for a mesh file its ``_scale`` and ``_sha256``), the sim
    id naming them, the grid preset and the frames."""

    variant: Any
    pourer: Container
    target: Container
    sources: dict[str, Any]
    sim_id: str
    preset: Preset
    frames: int
    fps: int

    @property
    def variant_meta(self) -> dict[str, Any]:
        return dict(self.variant.as_dict(), pourer=self.pourer.kind, target=self.target.kind, **self.sources)


def _load_role(role: str, source: str, scale: float) -> tuple[Container, dict[str, Any]]:
    """The container of ``role`` from ``source`` (a built-in or a mesh file at ``scale``)
    and what names it in meta.json: a mesh file by its path, scale and bytes' SHA-256 (a
    record of the same path with other bytes is not the same pour; the record keeps the
    mesh itself in containers/, so rendering it never needs the file)."""
    from pourgen.geometry import BUILDERS, load_container
    from pourgen.mesh_file import file_sha256

    container = load_container(source, role, scale)
    if source in BUILDERS:
        return container, {f"{role}_source": source}
    return container, {f"{role}_source": source, f"{role}_scale": scale, f"{role}_sha256": file_sha256(Path(source))}


def _resolve(variant_id: str, config: SimConfig, preset: Preset | None, pourer: str | None,
             target: str | None) -> _Pour:
    """The pour ``variant_id`` under ``config``: its pourer ``pourer``, else
    ``config.pourer_mesh``, else the variant's (the target alike); UserErrors for unknown
    ids or meshes."""
    variant = get_variant(variant_id)
    pourer_c, pourer_meta = _load_role("pourer", str(pourer or config.pourer_mesh or variant.pourer),
                                       config.pourer_mesh_scale)
    target_c, target_meta = _load_role("target", str(target or config.target_mesh or variant.target),
                                       config.target_mesh_scale)
    return _Pour(variant, pourer_c, target_c, {**pourer_meta, **target_meta},
                 sim_id=make_variant_id(pourer_c.kind, target_c.kind, variant.fill, variant.trajectory),
                 preset=preset or get_preset(config.preset),
                 frames=max(1, round(config.duration_s * config.fps)), fps=config.fps)


def _resolved_config(config: SimConfig, spec: Preset) -> dict[str, Any]:
    """The config as it was run: ``preset`` names the grid actually used."""
    return {**to_dict(config), "preset": spec.name}


def _physics(config: dict[str, Any]) -> dict[str, Any]:
    """The part of a resolved config that decides the record's bytes."""
    return {k: v for k, v in config.items() if k not in NOT_PHYSICS}


def simulate_variant(variant_id: str, out_dir: Path, config: SimConfig | None = None, *, seed: int = 0,
                     preset: Preset | None = None, pourer: str | None = None, target: str | None = None,
                     min_cells: tuple[int, int, int] | None = None, progress: bool = True) -> Path:
    """Simulate a variant into ``out_dir/<sim_id>/`` and return that folder.

    variant_id: e.g. "cup-bowl-f60-slow" (see ``pourgen variants``). config: the grid
    preset, duration (frames = round(duration_s * fps), frame k at k / fps), backend and
    checkpoint interval (0: none), validated when it was built (default: ``SimConfig()``). seed: the dataset seed,
    recorded in meta.json (the solver draws no random numbers: physics does not depend on
    it). preset: a grid other than ``config.preset``'s (tests and benchmarks use coarser
    ones). pourer, target: a mesh file (or built-in name) instead of the variant's; the
    sim_id then names the file stems. min_cells: a least grid shape (the solver compiles
    its kernels once per shape, so runs that share one in a process start faster).

    A complete record made with these settings is returned as it is (one made with other
    settings is a UserError, and is kept); an incomplete one resumes from its checkpoint
    if that matches these settings, and is started afresh otherwise.
    """
    config = config or SimConfig()
    pour = _resolve(variant_id, config, preset, pourer, target)
    record_dir = Path(out_dir) / pour.sim_id
    if is_complete(record_dir):
        _check_same_settings(record_dir, pour, _resolved_config(config, pour.preset))
        return record_dir
    scene = build_scene(pour.variant, pour.preset.dx_m, pourer=pour.pourer, target=pour.target,
                        min_cells=min_cells)
    run = _Run(scene, pour.preset, config)
    fingerprint = checkpoint.fingerprint(sim_id=pour.sim_id, variant=pour.variant_meta,
                                         preset=asdict(pour.preset), frames=pour.frames, fps=pour.fps,
                                         config=_physics(_resolved_config(config, pour.preset)),
                                         arch=run.solver.arch,
                                         shape=list(scene.shape))
    state = _start_or_resume(run, record_dir, fingerprint)
    started = time.perf_counter()
    _simulate_frames(run, record_dir, pour, state, fingerprint, config.checkpoint_every, started, progress)
    state.wall_time_s += time.perf_counter() - started
    _write_record(record_dir, run, pour, state, _resolved_config(config, pour.preset), seed)
    checkpoint.remove(record_dir)
    return record_dir


def _start_or_resume(run: _Run, record_dir: Path, fingerprint: str) -> checkpoint.Progress:
    """The progress to go on from: the checkpoint's (its state loaded into the solver) when
    one matches, else frame -1 in a freshly emptied record folder."""
    saved = checkpoint.load(record_dir, fingerprint)
    if saved is not None:
        solver_state, state = saved
        run.solver.load_state_dict(solver_state)
    else:
        prepare_record_dir(record_dir)
        state = checkpoint.Progress(v0_m3=run.solver.liquid_volume_m3())
    (record_dir / "liquid").mkdir(parents=True, exist_ok=True)
    if run.solver.parcel_capacity:
        (record_dir / "parcels").mkdir(exist_ok=True)
    return state


def _simulate_frames(run: _Run, record_dir: Path, pour: _Pour, state: checkpoint.Progress, fingerprint: str,
                     checkpoint_every: int, started: float, progress: bool) -> None:
    """Frames state.frame + 1 .. frames - 1: step, write the liquid surface and the row of
    volumes; checkpoint every ``checkpoint_every`` frames (not at the first or last)."""
    from pourgen.sim.solver import SimulationBlowUp

    frames, fps = pour.frames, pour.fps
    bar = _progress_bar(frames, state.frame + 1, pour.sim_id, disable=not progress)
    try:
        for frame in range(state.frame + 1, frames):
            if frame > 0:
                try:
                    run.advance_frame(frame)
                except SimulationBlowUp as exc:
                    raise SimulationBlowUp(f"{pour.sim_id}, frame {frame}: {exc}") from exc
            parcels = run.solver.parcels()
            if run.solver.parcel_capacity:
                run.write_parcels(parcels, record_dir / "parcels" / frame_name(frame, "ply"))
            write_mesh_ply(record_dir / "liquid" / frame_name(frame, "ply"), run.surface(parcels))
            state.rows.append((frame, frame / fps, *run.volumes(frame, parcels)))
            state.frame = frame
            if checkpoint_every and frame % checkpoint_every == 0 and 0 < frame < frames - 1:
                saved = checkpoint.Progress(state.frame, state.rows, state.v0_m3,
                                            state.wall_time_s + time.perf_counter() - started)
                checkpoint.save(record_dir, run.solver.state_dict(), saved, fingerprint)
            bar.update(1)
            bar.set_postfix_str(f"{(frame + 1) / fps:.2f}/{frames / fps:.2f} s simulated")
    finally:
        bar.close()


def _write_record(record_dir: Path, run: _Run, pour: _Pour, state: checkpoint.Progress,
                  config: dict[str, Any], seed: int) -> None:
    """Containers, poses, volumes.csv, then meta.json (last: it marks the record complete)."""
    scene, spec, frames, fps = run.scene, pour.preset, pour.frames, pour.fps
    _write_containers(record_dir, scene, frames, fps)
    write_volumes_csv(record_dir / "volumes.csv", state.rows)
    v0 = state.v0_m3
    totals = np.array([sum(r[2:6]) for r in state.rows])
    flight_share = np.array([r[4] for r in state.rows]) / v0
    pourer_c, target_c = pour.pourer, pour.target
    write_meta(record_dir, {
        "sim_id": pour.sim_id,
        "variant": pour.variant_meta,
        "config": config,
        "preset": spec.name,
        "preset_settings": asdict(spec),
        "fps": fps,
        "frames": frames,
        "duration_s": frames / fps,
        "resolution": list(scene.shape),
        "units": run.units.as_dict(),
        "liquid": {**run.liquid.as_meta(), "source": run.liquid.source},
        "dt_s": run.units.dt_s,
        "steps_per_frame": run.steps_per_frame,
        "pose_updates_per_frame": run.updates,
        "domain_lo_m": scene.domain_lo_m.tolist(),
        "domain_hi_m": scene.domain_hi_m.tolist(),
        "pivot_m": list(scene.motion.pivot_m),
        "pourer_inner_radius_m": pourer_c.inner_radius_m,
        "pourer_inner_height_m": pourer_c.inner_height_m,
        "pourer_inner_volume_m3": pourer_c.inner_volume_m3,
        "pourer_fill_height_m": run.fill_level_z_m - pourer_c.cavity.floor_z_m,
        "target_inner_volume_m3": target_c.inner_volume_m3,
        "initial_volume_m3": v0,
        "nominal_fill_volume_m3": pour.variant.fill * pourer_c.inner_volume_m3,
        "mass_drift": float(totals[-1] / v0 - 1.0),
        "max_abs_mass_drift": float(np.abs(totals / v0 - 1.0).max()),
        "spill_layer_m": SPILL_LAYER_CELLS * scene.dx_m,
        "wall_margin_m": spec.wall_margin_cells * scene.dx_m,
        "coherence": coherence_summary(run.coherence(record_dir, frames), flight_share),
        "parcels": _parcel_summary(state.rows, flight_share, run.solver.parcel_capacity),
        "containers": ["pourer", "target"],
        "arch": run.solver.arch,
        "seed": seed,
        "wall_time_s": state.wall_time_s,
    })


def _parcel_summary(rows: list, flight_share: np.ndarray, capacity: int) -> dict[str, Any]:
    """The parcels' share of the liquid in flight: median and largest over the frames
    with at least coherence.FLIGHT_SHARE of the liquid in flight (None without such
    frames or without parcels)."""
    from pourgen.sim.coherence import FLIGHT_SHARE

    out: dict[str, Any] = {"capacity": capacity, "median_flight_share": None, "max_flight_share": None}
    judged = [r for r, f in zip(rows, flight_share) if f >= FLIGHT_SHARE and len(r) > 6 and r[4] > 0]
    if capacity and judged:
        shares = np.array([r[6] / r[4] for r in judged])
        out.update(median_flight_share=float(np.median(shares)), max_flight_share=float(shares.max()))
    return out


#: config keys added since records began, at the value that gives what records made before
#: them did: water (its surface tension written out, mended below), no parcels, the
#: variants' own containers
_BEFORE_KEYS = {"liquid": DEFAULT_LIQUID, "parcel_capacity": 0, "parcel_stream": False,
                "pourer_mesh": "", "target_mesh": "", "pourer_mesh_scale": 1.0, "target_mesh_scale": 1.0}


def _check_same_settings(record_dir: Path, pour: _Pour, config: dict[str, Any]) -> None:
    """A UserError when the complete record at ``record_dir`` was simulated with other
    settings than these (it is kept: another output folder, or deleting it, reruns).
    Records written before meta.json held the config are compared without it."""
    from pourgen.records import read_meta

    meta = read_meta(record_dir)
    asked = {"preset_settings": asdict(pour.preset), "frames": pour.frames, "fps": pour.fps,
             **{f"variant.{k}": v for k, v in pour.sources.items()}}
    if "config" in meta:
        asked.update({f"config.{k}": v for k, v in _physics(config).items()})
        earlier = {**_BEFORE_KEYS, **meta["config"]}
        if earlier.get("surface_tension_n_m") == get_liquid(earlier["liquid"]).surface_tension_n_m:
            earlier["surface_tension_n_m"] = -1.0
        meta = {**meta, "config": earlier}
    for key, want in asked.items():
        have = meta
        for part in key.split("."):
            have = have.get(part) if isinstance(have, dict) else None
        if have != want:
            raise UserError(f"{record_dir} holds a simulation with {key} = {have!r}, not {want!r}: "
                            "write to another folder or delete it to simulate again")


def _write_containers(record_dir: Path, scene: PourScene, frames: int, fps: int) -> None:
    """containers/<name>.ply in body frames and poses.json (body -> world, per frame)."""
    write_mesh_ply(record_dir / "containers" / "pourer.ply", scene.pourer.mesh)
    write_mesh_ply(record_dir / "containers" / "target.ply", scene.target.mesh)
    poses = {
        "pourer": [scene.pourer_pose(k / fps).tolist() for k in range(frames)],
        "target": [scene.target_pose.tolist() for _ in range(frames)],
    }
    write_json(record_dir / "poses.json", poses)


def _progress_bar(frames: int, first: int, sim_id: str, disable: bool):
    from tqdm import tqdm

    return tqdm(total=frames, initial=first, desc=sim_id, unit="frame", disable=disable,
                dynamic_ncols=True)
