"""Free-surface lattice-Boltzmann solver (D3Q19, TRT + Smagorinsky, Guo forcing) in Taichi.

Method (Koerner et al. 2005; Thuerey 2007; the kernel split follows Lehmann's FluidX3D):

* Cells are fluid, interface, gas or solid. Fluid and interface cells carry distributions
  ``f`` (double-buffered, pull streaming), a mass ``m`` and a fill ``phi = m / rho``.
* ``stream_collide``: pull the distributions; from solid neighbours by moving-wall
  bounce-back (f_q = f_opp + 6 w_q rho (c_q . u_wall), rho the cell's density), from gas
  neighbours reconstructed from the gas density rho_A (f_q = feq_q(rho_A, u) +
  feq_opp(rho_A, u) - f_opp; rho_A = 1, the atmosphere, plus the Laplace jump of surface
  tension 3 sigma (1/R1 + 1/R2) with the curvature from the fill field, computed before
  each step by :mod:`pourgen.sim.curvature`; see ``kernels.gas_density``).
  Mass moves across every fluid/interface link as the difference of the two distributions
  travelling along it, weighted by the mean fill for interface-interface links, and
  excess mass handed out in the previous step is gathered. TRT collision (magic parameter
  1/4) with a Smagorinsky eddy viscosity (its strain rate with Guo's force correction) and
  Guo's gravity source. Interface cells that over- or under-fill (offset ``kappa``), and
  lonely ones (no gas neighbour / no fluid neighbour and almost empty), are flagged.
* ``surface_1``: gas cells next to a cell becoming fluid become interface; interface
  cells about to empty next to one stay interface.
* ``surface_2``: new interface cells get the equilibrium of their neighbours' mean
  velocity at the atmospheric density (they lie at the free surface); fluid cells next
  to a cell becoming gas become interface.
* ``surface_3``: conversions are applied; mass beyond [0, rho] (all of it for cells
  becoming gas) is split evenly among the fluid/interface neighbours, who gather it in the
  next ``stream_collide``; with no such neighbour it stays in the cell. Total mass is
  therefore conserved up to float32 rounding.

Every kernel writes only its own cell and reads neighbour data that the kernel does not
change (or flag bits that mean the same before and after the change), so a CPU run is
bit-identical run after run. Totals are taken in float64 numpy from the fields.

Moving obstacles (:meth:`FreeSurfaceLBM.set_obstacle_pose`) are re-voxelised from a body
frame occupancy grid; covered cells hand their mass to their liquid neighbours (or keep
it, inside the wall, until a neighbour can take it), uncovered cells are refilled with
the equilibrium of their neighbours, and walls carry their local rigid-body velocity in
the bounce-back.

The free-surface step sweeps only the active tiles, the cells near the liquid
(:mod:`pourgen.sim.tiles`, :mod:`pourgen.sim.step`), in three launches a step; every
cell outside them is gas or wall with no mass, which the dense sweep would leave as it is.
"""

import math
import os
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pourgen.errors import SimulationBlowUp, UserError
from pourgen.sim import lattice as L
from pourgen.sim.voxelize import BodyGrid, body_grid, occupancy_at_pose
from pourgen.units import Units

try:
    import taichi as ti
except ImportError as exc:  # pragma: no cover - depends on the install
    raise UserError("the solver needs taichi: pip install 'pourgen[sim]'") from exc

from pourgen.sim import curvature as C  # noqa: E402  (after the taichi check)
from pourgen.sim import inflow as I  # noqa: E402
from pourgen.sim import kernels as K  # noqa: E402
from pourgen.sim import parcels as P  # noqa: E402
from pourgen.sim import step as S  # noqa: E402
from pourgen.sim import taichi_frontend  # noqa: E402
from pourgen.sim import tiles as T  # noqa: E402

ARCHES = ("auto", "cpu", "cuda", "vulkan")
_TAICHI_ARCH: str | None = None

#: total mass may not drift further than this fraction (float32 rounding gives ~1e-6).
MASS_RUNAWAY = 0.05
#: every this many steps the mass is summed (float64) to catch a runaway.
MASS_CHECK_EVERY = 64
#: the tiled step sweeps every cell (the same passes, bit for bit) from this share of its
#: tiles active on, and returns to the tiles below :data:`BACK_TO_TILES` of it; the share
#: is read at each mass check. A tile's cells cost more swept from its list than in the
#: dense loop (a 96^3 box, CPU time a step over the tiles against every cell: 1.0x with a
#: third of the tiles active, 1.1x at half, 1.2x at three quarters, 1.3x at 0.92), so a
#: grid nearly all near liquid ran 0.72x the dense step's speed over the tiles
#: (bench/bench_lbm.py's 128^3 box, 62 % liquid).
DENSE_FROM = 0.5
BACK_TO_TILES = 0.75
_FIRST_MOVING = 2
#: the blow-up flag's value while no step has blown up
_NO_BLOW_UP = 2**31 - 1
#: distribution layout per arch (see FreeSurfaceLBM's ``soa``): direction-major where
#: threads run a cell each in lock-step (coalesced loads), cell-major on the CPU, where a
#: thread walks a column and bench/bench_lbm.py measured it faster.
SOA_BY_ARCH = {"cpu": False, "cuda": True, "vulkan": True}
#: where each direction lies in a cell's 76-byte record (cell-major layout): first the
#: rest value, then one of each reverse pair, then their reverses. The collision computes
#: a pair's two values as A + B and A - B; stored side by side (lattice order), LLVM's SLP
#: vectoriser packs each pair into a 2-lane vector and spends about as many shuffles on it
#: as it saves arithmetic; in this order it leaves them scalar (plain step 1.08x, paired
#: in one process).
CELL_ORDER = (0,) + tuple(range(1, L.Q, 2)) + tuple(range(2, L.Q, 2))
__all__ = ["FreeSurfaceLBM", "SimulationBlowUp", "ensure_taichi"]

#: a parcel's fields in a state dict (parcels.ParcelSet's names), and none of them
_PARCEL_KEYS = ("pos", "vel", "mass", "pid", "prev", "born", "growth")
_NO_PARCELS = {"pos": np.zeros((0, 3), np.float32), "vel": np.zeros((0, 3), np.float32),
               "mass": np.zeros(0, np.float32), "pid": np.zeros(0, np.int32),
               "prev": np.zeros(0, np.int32), "born": np.zeros(0, np.int32),
               "growth": np.zeros(0, np.float32)}
_STATE_KEYS = ("f", "flag", "mass", "massex", "phi", "rho", "obst", "bulk", "wall_u", "steps",
               "mass0", "shape")


def ensure_taichi(arch: str = "auto") -> str:
    """Initialise taichi once per process; returns the arch in use ("cpu", "cuda", ...).

    ``auto`` takes CUDA, then Vulkan, then the CPU. Asking for an arch that is not
    available, or for another arch after the first initialisation, is a UserError.
    """
    global _TAICHI_ARCH
    if arch not in ARCHES:
        raise UserError(f"unknown arch {arch!r}; choose one of {', '.join(ARCHES)}")
    if _TAICHI_ARCH is not None:
        if arch not in ("auto", _TAICHI_ARCH):
            raise UserError(f"taichi already runs on {_TAICHI_ARCH} in this process; "
                            f"cannot switch to {arch}")
        return _TAICHI_ARCH
    taichi_frontend.install()
    # Field shapes are compile-time constants, so every new grid shape builds every kernel
    # anew. Taichi's own IR optimisation of the unrolled 19-direction kernels is most of
    # that build (7x the rest on the CPU here) and buys the step its speed (the lean
    # collision steps about half as fast without it); POURGEN_FAST_BUILD=1 skips it where
    # build time matters more than step time (the test suite; bench/bench_frontend.py).
    fast_build = os.environ.get("POURGEN_FAST_BUILD", "0") == "1"
    cache = Path(os.environ.get("POURGEN_CACHE", Path.home() / ".cache" / "pourgen")) / "taichi"
    cache.mkdir(parents=True, exist_ok=True)
    wanted = {"cpu": [ti.cpu], "cuda": [ti.cuda], "vulkan": [ti.vulkan],
              "auto": [ti.cuda, ti.vulkan, ti.cpu]}[arch]
    for a in wanted:
        try:
            ti.init(arch=a, default_fp=ti.f32, offline_cache=True, advanced_optimization=not fast_build,
                    offline_cache_file_path=str(cache), log_level=ti.WARN)
        except Exception:  # noqa: BLE001 - taichi raises assorted errors per backend
            continue
        got = ti.lang.impl.current_cfg().arch
        name = {ti.cpu: "cpu", ti.x64: "cpu", ti.arm64: "cpu", ti.cuda: "cuda",
                ti.vulkan: "vulkan"}.get(got, str(got))
        if got == a or (a == ti.cpu and name == "cpu"):
            _TAICHI_ARCH = name
            return name
        ti.reset()
    raise UserError(f"taichi arch {arch!r} is not available on this machine")


@dataclass
class _Moving:
    """A registered moving obstacle (solver-internal bookkeeping)."""

    grid: BodyGrid
    occ: object  # taichi u8 ndarray holding grid.occupancy
    code: int  # its value in the obstacle-id array
    pose: np.ndarray  # (4, 4) current pose, body -> world
    pose_step: int  # step count when the pose was set


class FreeSurfaceLBM:
    """A free-surface LBM scene on a regular grid; z is up, gravity along -z.

    Cell (i, j, k) has its centre at ``origin_m + (index + 0.5) * dx``. The grid is
    closed by solid walls (halfway bounce-back) except along ``periodic`` axes.

    Build the scene (liquid, obstacles), then :meth:`step`. Arrays leave the solver as
    numpy, shape (nx, ny, nz, ...).

    Args:
        units: grid and step (:class:`pourgen.units.Units`).
        origin_m: world position of the grid's low corner, metres.
        arch: "auto" | "cpu" | "cuda" | "vulkan".
        smagorinsky: Smagorinsky constant C_s of the LES eddy viscosity (0 = off). At
            water's viscosity tau is within 1e-4 of 1/2 and the eddy viscosity is what
            keeps the surface stable: 0.1 held a sloshing tank that 0.02 did not.
        free_surface: False runs the plain single-phase LBM (every open cell is fluid).
        periodic: per axis, wrap around instead of a wall.
        loop3d: a thread per cell (True) or per (i, j) column (False) in the per-step
            kernels; None takes columns on the CPU, cells on a GPU. The two agree to float32
            rounding (each is bit-identical run after run on the CPU).
        soa: distributions direction-major (True: 19 arrays of cells, so neighbouring
            threads of a GPU read neighbouring addresses) or cell-major (False: one
            76-byte record per cell); None takes :data:`SOA_BY_ARCH` of the arch.
        tile: edge in cells of the active tiles the free-surface step sweeps
            (:mod:`pourgen.sim.tiles`: three launches a step over the cells near the
            liquid); 0 sweeps every cell, a launch per pass, as the plain step does. The
            two give bit-identical fields with Taichi's IR optimisation off (the test
            build), the same to float32 rounding with it on (the compiler orders the mass
            exchange's sums differently in the two loops). None takes
            :data:`pourgen.sim.tiles.DEFAULT_TILE`.
        parcels: room for this many parcels (:mod:`pourgen.sim.parcels`: liquid the grid
            cannot hold flies on as parcels that carry its mass); 0 keeps every drop on
            the grid. Needs the tiled step.
    """

    def __init__(self, units: Units, origin_m=(0.0, 0.0, 0.0), arch: str = "auto",
                 smagorinsky: float = 0.1, free_surface: bool = True,
                 periodic: tuple = (False, False, False), loop3d: bool | None = None,
                 soa: bool | None = None, tile: int | None = None, parcels: int = 0):
        if not smagorinsky >= 0:
            raise UserError(f"smagorinsky constant must be >= 0, got {smagorinsky}")
        if len(periodic) != 3:
            raise UserError(f"periodic must name three axes, got {periodic}")
        self.arch = ensure_taichi(arch)
        self.loop3d = self.arch != "cpu" if loop3d is None else bool(loop3d)
        self.soa = SOA_BY_ARCH.get(self.arch, True) if soa is None else bool(soa)
        tile = T.DEFAULT_TILE if tile is None else int(tile)
        if tile < 0:
            raise UserError(f"tile edge must be >= 0 cells (0 = dense), got {tile}")
        self.tile = tile if free_surface else 0
        parcels = int(parcels)
        if parcels < 0:
            raise UserError(f"parcel capacity must be >= 0 (0 = no parcels), got {parcels}")
        if parcels and not self.tile:
            raise UserError("parcels need the free-surface step over active tiles (tile > 0)")
        self.parcel_capacity = parcels
        self.units = units
        self.origin_m = np.asarray(origin_m, dtype=np.float64).reshape(3)
        self.smagorinsky = float(smagorinsky)
        self.free_surface = bool(free_surface)
        self.periodic = tuple(bool(p) for p in periodic)
        self.shape = tuple(int(n) for n in units.shape)
        self._tau0 = float(units.tau)
        self._g = float(units.gravity_lattice)
        self._les_c = 18.0 * self.smagorinsky**2
        # surface tension (lattice) acts only at a free surface
        self._sigma = float(units.surface_tension_lattice) if self.free_surface else 0.0
        nx, ny, nz = self.shape
        fields = _acquire_fields((nx + 2, ny + 2, nz + 2), self.soa, self.tile, parcels)
        weakref.finalize(self, _release_fields, fields)
        self._fields = fields
        self._f = fields.f
        self._flag, self._obst, self._transit = fields.flag, fields.obst, fields.transit
        self._bulk = fields.bulk
        self._mass, self._massex = fields.mass, fields.massex
        self._phi, self._rho = fields.phi, fields.rho
        self._wall_u, self._bad = fields.wall_u, fields.bad
        self._normal, self._curv, self._scratch = fields.normal, fields.curv, fields.scratch
        self._cur = 0  # which of the two buffers in _f holds the current distributions
        self.steps = 0
        self._started = False
        self._mass0 = 0.0
        self._fill_init = np.zeros(self.shape, dtype=np.float32)
        self._static_solid = np.zeros(self.shape, dtype=bool)
        self._moving: dict = {}
        self._containers: list = []  # (obstacle name or None, pose, radius_m, z_lo_m, z_hi_m)
        self._inflows: list = []  # (padded linear cells int32, lattice velocity), in order
        self._injected = 0.0  # lattice mass the inflows have added
        #: the tiled step's active share from which it sweeps every cell (:data:`DENSE_FROM`;
        #: above 1 never): the fields are the same either way, only the cost differs
        self.dense_from = DENSE_FROM
        self._dense_sweep = False  # the tiled step sweeping every cell now
        self._listed = True  # the tile list holds the cells near liquid now
        self._chosen = False  # the sweep chosen since the start or a restore
        self.swept = {"tiles": 0, "dense": 0}  # steps taken each way

    # ------------------------------------------------------------------ scene building
    @property
    def time_s(self) -> float:
        """Simulated time, seconds."""
        return self.steps * self.units.dt_s

    def _require_setup(self, what: str) -> None:
        if self._started:
            raise UserError(f"{what} must be called before the first step")

    def add_liquid_box(self, lo_m, hi_m) -> None:
        """Fill the axis-aligned box [lo_m, hi_m] (world metres) with liquid at rest.

        Cells the box covers partly get the covered fraction as their fill, so the
        liquid volume equals the box's volume (inside the grid, outside obstacles).
        """
        self._require_setup("add_liquid_box")
        lo = np.asarray(lo_m, dtype=np.float64) - self.origin_m
        hi = np.asarray(hi_m, dtype=np.float64) - self.origin_m
        if lo.shape != (3,) or hi.shape != (3,) or np.any(hi <= lo):
            raise UserError(f"liquid box needs lo < hi on every axis, got {lo_m} .. {hi_m}")
        dx = self.units.dx_m
        cover = []
        for a, n in enumerate(self.shape):
            edges = np.arange(n + 1) * dx
            c = np.clip(np.minimum(edges[1:], hi[a]) - np.maximum(edges[:-1], lo[a]), 0, None)
            cover.append(c / dx)
        frac = cover[0][:, None, None] * cover[1][None, :, None] * cover[2][None, None, :]
        self._fill_init = np.clip(self._fill_init + frac.astype(np.float32), 0.0, 1.0)

    def add_liquid_mask(self, mask) -> None:
        """Fill the cells where ``mask`` (nx, ny, nz) bool is True with liquid at rest."""
        self._require_setup("add_liquid_mask")
        mask = np.asarray(mask)
        if mask.shape != self.shape:
            raise UserError(f"liquid mask has shape {mask.shape}, the grid is {self.shape}")
        self._fill_init[mask.astype(bool)] = 1.0

    def add_liquid_fill(self, fill) -> None:
        """Add liquid by cell: ``fill`` (nx, ny, nz) in [0, 1] is each cell's liquid share
        (for surfaces finer than a cell); fills add up, capped at a full cell."""
        self._require_setup("add_liquid_fill")
        fill = np.asarray(fill, dtype=np.float64)
        if fill.shape != self.shape or not np.all((fill >= 0) & (fill <= 1)):
            raise UserError(f"liquid fill must be {self.shape} values in [0, 1], got shape "
                            f"{fill.shape}")
        self._fill_init = np.clip(self._fill_init + fill.astype(np.float32), 0.0, 1.0)

    def _body(self, mesh) -> BodyGrid:
        # a third of a cell: the voxelised wall is at most a sixth of a cell too thick
        return body_grid(mesh, pitch_m=self.units.dx_m / 3.0)

    def add_static_obstacle(self, mesh, pose_4x4=None) -> None:
        """Voxelise a trimesh at ``pose_4x4`` (body -> world; default identity) as solid."""
        self._require_setup("add_static_obstacle")
        pose = np.eye(4) if pose_4x4 is None else np.asarray(pose_4x4, dtype=np.float64)
        occ = occupancy_at_pose(self._body(mesh), pose, self.shape, self.origin_m,
                                self.units.dx_m)
        self._static_solid |= occ

    def add_moving_obstacle(self, name: str, mesh, pose_4x4=None) -> None:
        """Register an obstacle that :meth:`set_obstacle_pose` moves; placed at ``pose_4x4``."""
        self._require_setup("add_moving_obstacle")
        if name in self._moving:
            raise UserError(f"a moving obstacle named {name!r} is already registered")
        code = _FIRST_MOVING + len(self._moving)
        if code > 255:
            raise UserError("at most 254 moving obstacles")
        pose = np.eye(4) if pose_4x4 is None else np.asarray(pose_4x4, dtype=np.float64)
        if pose.shape != (4, 4):
            raise UserError(f"obstacle pose must be a 4x4 matrix, got shape {pose.shape}")
        grid = self._body(mesh)
        occ = ti.ndarray(ti.u8, shape=grid.occupancy.shape)
        occ.from_numpy(grid.occupancy.astype(np.uint8))
        self._moving[name] = _Moving(grid=grid, occ=occ, code=code, pose=pose, pose_step=0)

    def add_inflow(self, centre_m, radius_m: float, velocity_m_s) -> int:
        """A nozzle feeding liquid at ``velocity_m_s`` (along one axis) through a disc of
        ``radius_m`` centred at ``centre_m`` (world), with its solid cap and ring
        (:mod:`pourgen.sim.inflow`). The mass check counts what flows in. Returns the
        cells of its exit, whose area times the speed is the flow it feeds."""
        self._require_setup("add_inflow")
        disc, solid = I.nozzle_cells(self.shape, self.origin_m, self.units.dx_m, centre_m,
                                     radius_m, velocity_m_s)
        self._static_solid |= solid
        padded = np.argwhere(disc) + 1
        p = self.shape[1] + 2, self.shape[2] + 2
        cells = ((padded[:, 0] * p[0] + padded[:, 1]) * p[1] + padded[:, 2]).astype(np.int32)
        u = self.units.to_lattice_velocity(np.asarray(velocity_m_s, dtype=np.float64))
        self._inflows.append((cells, tuple(float(x) for x in u)))
        return len(cells) // I.LAYERS

    def inflow_mass(self) -> float:
        """Lattice mass the inflows have fed in so far (float64)."""
        return self._injected

    def _feed(self) -> None:
        """The inflows' cells made full liquid before a step (their tiles marked active)."""
        ts = self._fields.tiles
        # (without tiles the tile fields are not read: any field stands in for them)
        mark, size = (ts.mark, ts.size) if self.tile else (self._flag, self._flag)
        for cells, u in self._inflows:
            self._injected += I.apply_inflow(self._f[self._cur], self._flag, self._bulk, self._mass,
                                             self._phi, self._rho, cells, u, mark, size,
                                             self.periodic, bool(self.tile))

    def add_container(self, radius_m: float, z_lo_m: float, z_hi_m: float, obstacle: str | None = None,
                      pose_4x4=None) -> None:
        """A container's cavity as a cylinder about its body z axis (radius, floor and rim
        heights in its body frame, metres): with parcels, liquid inside it stays on the
        grid however thin (:mod:`pourgen.sim.parcels`, the stream rule). ``obstacle``
        names the moving obstacle it rides on (its pose follows); else it stands at
        ``pose_4x4`` (body -> world; default identity)."""
        if obstacle is not None and obstacle not in self._moving:
            raise UserError(f"no moving obstacle named {obstacle!r} to carry a container")
        if len(self._containers) >= P.MAX_CONTAINERS:
            raise UserError(f"at most {P.MAX_CONTAINERS} containers")
        if not (radius_m > 0 and z_hi_m > z_lo_m):
            raise UserError(f"a container needs radius > 0 and rim above floor, got {radius_m}, "
                            f"{z_lo_m} .. {z_hi_m}")
        pose = np.eye(4) if pose_4x4 is None else np.asarray(pose_4x4, dtype=np.float64)
        self._containers.append((obstacle, pose, float(radius_m), float(z_lo_m), float(z_hi_m)))
        if self._started:
            self._place_containers()

    def _place_containers(self) -> None:
        """The containers' cylinders at their obstacles' poses into the parcel fields (the
        unused slots zero)."""
        ps = self._fields.parcels
        if ps is None:
            return
        words = np.zeros(ps.containers.shape, dtype=np.float32)
        for c, (name, pose, r, z0, z1) in enumerate(self._containers):
            at = self._moving[name].pose if name is not None else pose
            words[c] = P.container_words(at, self.origin_m, self.units.dx_m, r, z0, z1)
        ps.containers.from_numpy(words)

    # ------------------------------------------------------------------ initial state
    def _start(self) -> None:
        """Turn the scene description into the initial fields (once)."""
        if self._started:
            return
        self._started = True
        solid = self._static_solid.copy()
        obst = np.where(solid, K.OBST_STATIC, K.OBST_NONE).astype(np.uint8)
        for mv in self._moving.values():
            occ = occupancy_at_pose(mv.grid, mv.pose, self.shape, self.origin_m,
                                    self.units.dx_m)
            free = occ & (obst == K.OBST_NONE)
            obst[free] = mv.code
            solid |= free
        if self.free_surface:
            fill = np.where(solid, 0.0, self._fill_init.astype(np.float64))
        else:
            fill = np.where(solid, 0.0, 1.0)
        liquid = fill > 0
        gas = ~liquid & ~solid
        fluid = liquid & (fill >= 1.0) & ~L.neighbour_any(gas, self.periodic)
        interface = liquid & ~fluid
        rho = self._hydrostatic_density(fill, liquid)
        flags = np.full(self.shape, L.GAS, dtype=np.uint8)
        flags[fluid] = L.FLUID
        flags[interface] = L.INTERFACE
        flags[solid] = L.SOLID
        mass = np.where(fluid, rho, np.where(interface, fill * rho, 0.0))
        phi = np.where(fluid, 1.0, np.where(interface, fill, 0.0))
        self._flag.from_numpy(self._pad(flags, L.SOLID, np.uint8))
        self._obst.from_numpy(self._pad(obst, K.OBST_STATIC, np.uint8))
        self._mass.from_numpy(self._pad(mass, 0.0, np.float32))
        self._phi.from_numpy(self._pad(phi, 0.0, np.float32))
        self._rho.from_numpy(self._pad(np.where(solid, 1.0, rho), 1.0, np.float32))
        self._massex.fill(0.0)
        self._wall_u.fill(0.0)
        self._transit.fill(0)
        self._bulk.fill(0)
        self._bad.fill(_NO_BLOW_UP)
        for f in self._f:
            K.init_equilibrium(f, self._rho)
        self._cur = 0
        self._reset_parcels()
        self._retile()
        self._mass0 = self.total_mass()

    def _reset_parcels(self) -> None:
        """No parcels, no births; the containers placed (the fields may be reused)."""
        ps = self._fields.parcels
        if ps is None:
            return
        ps.counts.fill(0)
        ps.last.fill(-1)
        self._place_containers()

    def _pad(self, a: np.ndarray, value, dtype) -> np.ndarray:
        nx, ny, nz = self.shape
        p = np.full((nx + 2, ny + 2, nz + 2), value, dtype=dtype)
        p[1:-1, 1:-1, 1:-1] = a
        return p

    def _hydrostatic_density(self, fill: np.ndarray, liquid: np.ndarray) -> np.ndarray:
        """Density 1 + 3 g depth of liquid at rest (depth in cells to the local surface)."""
        nx, ny, nz = self.shape
        rho = np.ones(self.shape, dtype=np.float64)
        if self.periodic[2] or self._g == 0.0:
            return rho
        above = np.zeros((nx, ny), dtype=np.float64)  # fill of the liquid run above
        for k in range(nz - 1, -1, -1):
            f = fill[:, :, k]
            wet = liquid[:, :, k]
            above = np.where(wet, above, 0.0)  # a dry cell ends the run
            rho[:, :, k] = np.where(wet, 1.0 + 3.0 * self._g * np.maximum(above + f - 0.5, 0.0),
                                    1.0)
            above = above + np.where(wet, f, 0.0)
        return rho

    def _retile(self) -> None:
        """List the active tiles from every cell (after the fields changed outside a step,
        or after steps that swept every cell and kept no list)."""
        if self.tile:
            ts = self._fields.tiles
            T.mark_all(self._flag, self._mass, ts.mark, ts.tiles, ts.count, ts.size, self.periodic)
            self._listed = True

    def active_share(self) -> float:
        """The share of the grid's tiles active for the next step (1 when dense)."""
        self._start()
        if not self.tile:
            return 1.0
        if not self._listed:
            self._retile()
        ts = self._fields.tiles
        return int(ts.count[0]) / float(np.prod(ts.counts))

    def _choose_sweep(self) -> None:
        """Sweep every cell from :attr:`dense_from` of the tiles active on, over the tiles
        again below :data:`BACK_TO_TILES` of it (no switching back and forth about one
        share)."""
        share = self.active_share()
        self._dense_sweep = share >= self.dense_from * (BACK_TO_TILES if self._dense_sweep else 1.0)

    def active_mask(self) -> np.ndarray:
        """(nx, ny, nz) bool: the cells the next step sweeps (all of them when dense)."""
        self._start()
        if not self.tile:
            return np.ones(self.shape, dtype=bool)
        if not self._listed:
            self._retile()
        ts = self._fields.tiles
        out = np.zeros(self.shape, dtype=np.uint8)
        T.active_mask(ts.mark, ts.tiles, ts.count, ts.size, out)
        return out.astype(bool)

    def _tiled_step(self, dense: bool = False):
        """The tiled step's kernels from the current buffer, over the active tiles or
        (``dense``) every cell (built once per field set)."""
        key = (self._cur, self.periodic, self._les_c > 0.0, self._sigma > 0.0, self.loop3d,
               self.parcel_capacity > 0, dense)
        kernels = self._fields.step_kernels
        if key not in kernels:
            kernels[key] = S.build_free_surface_step(
                self._fields, self._f[self._cur], self._f[1 - self._cur], periodic=self.periodic,
                les=key[2], tension=key[3], loop3d=self.loop3d, parcels=key[5], dense=dense)
        return kernels[key]

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps. Raises :class:`SimulationBlowUp` naming the step.

        The kernels are queued without waiting on them: the blow-up flag (the first step
        whose density left its range) is read once at the end, and the total mass every
        ``MASS_CHECK_EVERY`` steps, so a GPU runs ahead of the host.
        """
        self._start()
        if self.tile:
            self._step_tiled(int(n))
            return
        per = self.periodic
        tension = self._sigma > 0.0
        for _ in range(int(n)):
            if self._inflows:
                self._feed()
            src, dst = self._f[self._cur], self._f[1 - self._cur]
            if tension:
                C.interface_curvature(self._flag, self._phi, self._normal, self._curv,
                                      self._scratch, per, self.loop3d)
            K.stream_collide(src, dst, self._flag, self._bulk, self._mass, self._massex,
                             self._phi, self._rho, self._wall_u, self._bad, self.steps + 1,
                             self._tau0, self._les_c, self._g, self._les_c > 0.0,
                             self.free_surface, per, self.loop3d, self._curv, self._sigma,
                             tension)
            if self.free_surface:
                K.surface_1(self._flag, per, self.loop3d)
                K.surface_2(dst, self._flag, self._rho, self._g, per, self.loop3d)
                K.surface_3(self._flag, self._mass, self._massex, self._phi, self._rho, per,
                            self.loop3d)
            self._cur = 1 - self._cur
            self.steps += 1
            if self.free_surface and self.steps % MASS_CHECK_EVERY == 0:
                self._check_blow_up()
                self._check_mass()
        self._check_blow_up()

    def _step_tiled(self, n: int) -> None:
        """``n`` steps over the active tiles, or over every cell while most tiles are
        active (:mod:`pourgen.sim.step`; see :meth:`step` and :data:`DENSE_FROM`)."""
        tau0, les_c, g, sigma = self._tau0, self._les_c, self._g, self._sigma
        kernels = {}
        if not self._chosen:
            self._choose_sweep()
            self._chosen = True
        for _ in range(n):
            if self._inflows:
                self._feed()
            dense = self._dense_sweep
            kern = kernels.get((self._cur, dense))
            if kern is None:
                kern = kernels[self._cur, dense] = self._tiled_step(dense)
            kern(self.steps + 1, C.Scratch.stamp_id(), tau0, les_c, g, sigma)
            self._listed = not dense
            self.swept["dense" if dense else "tiles"] += 1
            self._cur = 1 - self._cur
            self.steps += 1
            if self.steps % MASS_CHECK_EVERY == 0:
                self._check_blow_up()
                self._check_mass()
                self._choose_sweep()
        if not self._listed:  # the read-outs and the next step read the list
            self._retile()
        self._check_blow_up()
        self._check_parcel_room()

    def _check_parcel_room(self) -> None:
        ps = self._fields.parcels
        if ps is not None and int(ps.counts[P.ParcelSet.REFUSED]) > 0:
            raise UserError(
                f"parcel store full ({ps.capacity} parcels) at step {self.steps} (t = "
                f"{self.time_s:.4g} s): raise sim.parcel_capacity")

    def _check_blow_up(self) -> None:
        bad = int(self._bad[0])
        if bad != _NO_BLOW_UP:
            t = bad * self.units.dt_s
            raise SimulationBlowUp(
                f"simulation blew up at step {bad} (t = {t:.4g} s): "
                f"density left [{K.RHO_MIN}, {K.RHO_MAX}] or became NaN; lower the "
                "lattice speed limit, refine the grid or raise the Smagorinsky constant")

    def _check_mass(self) -> None:
        m = self.total_mass()
        m0 = self._mass0 + self._injected
        if not math.isfinite(m) or (m0 > 0 and abs(m - m0) > MASS_RUNAWAY * m0):
            raise SimulationBlowUp(
                f"simulation blew up at step {self.steps} (t = {self.time_s:.4g} s): total "
                f"mass {m:.6g} against {m0:.6g} at the start")

    # ------------------------------------------------------------------ moving obstacles
    def set_obstacle_pose(self, name: str, pose_4x4, linear_velocity_m_s=None,
                          angular_velocity_rad_s=None, pivot_m=None) -> None:
        """Move a registered obstacle to ``pose_4x4`` (body -> world) now.

        The walls move at v + w x (x - pivot) (SI; pivot defaults to the pose's origin).
        Without velocities they are derived from the previous pose and the steps since
        it was set (zero if no step passed). Move less than a cell per call.

        Cells the body newly covers hand their liquid mass to their liquid neighbours
        (or hold it inside the wall until a neighbour can take it); cells it uncovers
        reopen as interface cells initialised from their liquid neighbours, or as gas.
        """
        if name not in self._moving:
            raise UserError(f"no moving obstacle named {name!r}; registered: "
                            f"{', '.join(self._moving) or 'none'}")
        mv = self._moving[name]
        pose = np.asarray(pose_4x4, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise UserError(f"obstacle pose must be a finite 4x4 matrix, got {pose_4x4!r}")
        if not self._started:
            mv.pose = pose
            mv.pose_step = self.steps
            return
        dt = self.units.dt_s
        dx = self.units.dx_m
        pivot = pose[:3, 3] if pivot_m is None else np.asarray(pivot_m, dtype=np.float64)
        if linear_velocity_m_s is None and angular_velocity_rad_s is None:
            elapsed = (self.steps - mv.pose_step) * dt
            v, w = (_rigid_velocity(mv.pose, pose, elapsed) if elapsed > 0
                    else (np.zeros(3), np.zeros(3)))
            pivot = pose[:3, 3]
        else:
            v = np.zeros(3) if linear_velocity_m_s is None else np.asarray(
                linear_velocity_m_s, dtype=np.float64)
            w = np.zeros(3) if angular_velocity_rad_s is None else np.asarray(
                angular_velocity_rad_s, dtype=np.float64)

        def cells(p):  # world metres -> padded cell coordinates
            return ((np.asarray(p, dtype=np.float64) - self.origin_m) / dx + 1.0).tolist()

        per = self.periodic
        K.absorb_excess(self._flag, self._mass, self._massex, per)
        K.classify_cover(mv.occ, mv.code, self._obst, self._transit, self._wall_u,
                         ti.Matrix(pose[:3, :3].T.tolist()), ti.Vector(cells(pose[:3, 3])),
                         ti.Vector((mv.grid.origin_m / dx).tolist()), dx / mv.grid.pitch_m,
                         ti.Vector((v * dt / dx).tolist()), ti.Vector((w * dt).tolist()),
                         ti.Vector(cells(pivot)))
        K.apply_cover(self._f[self._cur], mv.code, self._flag, self._bulk, self._obst,
                      self._transit, self._mass, self._phi, self._rho, self._wall_u, self._g, per)
        K.share_held(mv.code, self._flag, self._obst, self._mass, self._massex, per)
        mv.pose = pose
        mv.pose_step = self.steps
        if any(c[0] == name for c in self._containers):
            self._place_containers()
        self._retile()

    def obstacle_mask(self, name: str) -> np.ndarray:
        """(nx, ny, nz) bool: the cells obstacle ``name`` covers now."""
        self._start()
        if name not in self._moving:
            raise UserError(f"no moving obstacle named {name!r}")
        return self._interior(self._obst) == self._moving[name].code

    # ------------------------------------------------------------------ read-out
    def _interior(self, arr) -> np.ndarray:
        return arr.to_numpy()[1:-1, 1:-1, 1:-1]

    def fill_fraction(self) -> np.ndarray:
        """(nx, ny, nz) float32 in [0, 1]: 1 fluid, m/rho interface, 0 gas and solid."""
        self._start()
        return np.clip(self._interior(self._phi), 0.0, 1.0).astype(np.float32)

    def mass_field(self) -> np.ndarray:
        """(nx, ny, nz) float32 liquid mass per cell (lattice units, 1 = a full cell at
        atmospheric density); excess mass in flight between steps is counted in the
        cells that take it in, mass held inside moving walls in the wall cells."""
        self._start()
        out = np.zeros(self.shape, dtype=np.float32)
        if self.tile:  # no mass outside the active tiles
            if not self._listed:
                self._retile()
            ts = self._fields.tiles
            S.effective_mass_tiled(self._flag, self._mass, self._massex, ts.mark, ts.tiles, ts.count,
                                   ts.size, self.periodic, out)
        else:
            K.effective_mass(self._flag, self._mass, self._massex, out, self.periodic)
        return out

    def total_mass(self) -> float:
        """Total liquid mass in lattice units (the grid's and the parcels'), in float64."""
        return float(np.sum(self.mass_field(), dtype=np.float64)) + self.parcel_mass()

    def _parcel_arrays(self, keys=_PARCEL_KEYS) -> dict:
        """The parcels in use as numpy arrays, field ``keys`` of the parcel set (lattice
        units; empty without parcels)."""
        ps = self._fields.parcels
        n = 0 if ps is None else int(ps.counts[P.ParcelSet.IN_USE])
        if n == 0:
            return {k: _NO_PARCELS[k] for k in keys}
        return {k: getattr(ps, k).to_numpy()[:n] for k in keys}

    def parcel_mass(self) -> float:
        """Mass the parcels carry, lattice units, summed in float64."""
        self._start()
        return float(np.sum(self._parcel_arrays(("mass",))["mass"], dtype=np.float64))

    def parcels(self) -> dict:
        """The parcels in flight, in SI: ``position_m`` (N, 3) world, ``velocity_m_s`` (N, 3),
        ``volume_m3`` (N,) at atmospheric density (mass * dx^3, as
        :meth:`liquid_volume_m3`), ``id`` and ``prev`` (N,) int (the parcel before it in
        its stream, -1 none), ``age_s`` (N,) since its birth, ``growth`` (N,) e-foldings
        of the breakup mode of its thread to ``prev`` (broken from
        :data:`pourgen.sim.parcel_mesh.BREAKUP_GROWTHS`); in slot order."""
        self._start()
        a = self._parcel_arrays()
        u = self.units
        return {  # (padded cell coordinates: cell i spans [i, i + 1), the grid's origin at 1)
            "position_m": self.origin_m + u.to_si_length(a["pos"].astype(np.float64) - 1.0),
            "velocity_m_s": u.to_si_velocity(a["vel"].astype(np.float64)),
            "volume_m3": u.to_si_volume(a["mass"].astype(np.float64)),
            "id": a["pid"].astype(np.int64),
            "prev": a["prev"].astype(np.int64),
            "age_s": u.to_si_time(self.steps - a["born"].astype(np.int64)),
            "growth": a["growth"].astype(np.float64),
        }

    def liquid_volume_m3(self) -> float:
        """Liquid volume at the reference (atmospheric) density: mass * dx^3.

        Exactly conserved; at the start it exceeds the geometric volume of the liquid by
        its hydrostatic compression, 3 g h / 2 in lattice units (well under 1 %)."""
        return self.total_mass() * self.units.dx_m**3

    def liquid_volume_in_mask(self, mask) -> float:
        """Liquid volume (m^3, at reference density) in the cells where ``mask`` is True."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.shape:
            raise UserError(f"mask has shape {mask.shape}, the grid is {self.shape}")
        return float(np.sum(self.mass_field()[mask], dtype=np.float64)) * self.units.dx_m**3

    def cell_types(self) -> np.ndarray:
        """(nx, ny, nz) uint8: lattice.CELL_GAS / CELL_FLUID / CELL_INTERFACE / CELL_SOLID."""
        self._start()
        fl = self._interior(self._flag)
        out = np.full(fl.shape, L.CELL_GAS, dtype=np.uint8)
        out[(fl & L.FLUID) != 0] = L.CELL_FLUID
        out[(fl & L.INTERFACE) != 0] = L.CELL_INTERFACE
        out[(fl & L.SOLID) != 0] = L.CELL_SOLID
        return out

    def _current_density(self) -> None:
        """Bring the density field up to date (the plain step does not write it)."""
        if not self.free_surface:
            K.store_density(self._f[self._cur], self._flag, self._rho)

    def density(self) -> np.ndarray:
        """(nx, ny, nz) float32 lattice density (1 = atmospheric); 0 where no liquid."""
        self._start()
        self._current_density()
        rho = self._interior(self._rho)
        fl = self._interior(self._flag)
        return np.where((fl & (L.FLUID | L.INTERFACE)) != 0, rho, 0.0).astype(np.float32)

    def velocity_m_s(self) -> np.ndarray:
        """(nx, ny, nz, 3) float32 liquid velocity in m/s (0 in gas and solid cells)."""
        self._start()
        out = np.zeros(self.shape + (3,), dtype=np.float32)
        K.velocity(self._f[self._cur], self._flag, self._g, out)
        return out * np.float32(self.units.dx_m / self.units.dt_s)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Every array needed to resume bit-identically (numpy; poses per obstacle)."""
        self._start()
        self._current_density()
        d = {
            "f": self._distributions(),
            "flag": self._flag.to_numpy(),
            "mass": self._mass.to_numpy(),
            "massex": self._massex.to_numpy(),
            "phi": self._phi.to_numpy(),
            "rho": self._rho.to_numpy(),
            "obst": self._obst.to_numpy(),
            "bulk": self._bulk.to_numpy(),
            "wall_u": self._wall_u.to_numpy(),
            "steps": np.array(self.steps, dtype=np.int64),
            "mass0": np.array(self._mass0, dtype=np.float64),
            "shape": np.array(self.shape, dtype=np.int64),
        }
        if self._inflows:
            d["inflow/injected"] = np.array(self._injected, dtype=np.float64)
        for name, mv in self._moving.items():
            d[f"pose/{name}"] = mv.pose.copy()
            d[f"pose_step/{name}"] = np.array(mv.pose_step, dtype=np.int64)
        ps = self._fields.parcels
        if ps is not None:
            for k, v in self._parcel_arrays().items():
                d[f"parcels/{k}"] = v
            d["parcels/counts"] = ps.counts.to_numpy()
            d["parcels/last"] = ps.last.to_numpy()
        return d

    def _distributions(self) -> np.ndarray:
        """(X, Y, Z, 19) float32 current distributions of the padded grid, lattice order."""
        nx, ny, nz = self.shape
        out = np.zeros((nx + 2, ny + 2, nz + 2, L.Q), dtype=np.float32)
        K.read_distributions(self._f[self._cur], out)
        return out

    def load_state_dict(self, d: dict) -> None:
        """Restore a :meth:`state_dict` into a solver built with the same scene."""
        missing = [k for k in _STATE_KEYS if k not in d]
        if missing:
            raise UserError(f"checkpoint lacks {', '.join(missing)}: it was written by another "
                            "solver version; start the simulation again")
        if tuple(np.asarray(d["shape"]).tolist()) != self.shape:
            raise UserError(f"checkpoint grid {tuple(np.asarray(d['shape']).tolist())} does "
                            f"not match this grid {self.shape}")
        for name in self._moving:
            if f"pose/{name}" not in d:
                raise UserError(f"checkpoint lacks the pose of moving obstacle {name!r}")
        self._started = True
        f = np.ascontiguousarray(d["f"], dtype=np.float32)
        for buf in self._f:
            K.write_distributions(buf, f)
        self._cur = 0
        self._flag.from_numpy(np.asarray(d["flag"], dtype=np.uint8))
        self._mass.from_numpy(np.asarray(d["mass"], dtype=np.float32))
        self._massex.from_numpy(np.asarray(d["massex"], dtype=np.float32))
        self._phi.from_numpy(np.asarray(d["phi"], dtype=np.float32))
        self._rho.from_numpy(np.asarray(d["rho"], dtype=np.float32))
        self._obst.from_numpy(np.asarray(d["obst"], dtype=np.uint8))
        self._wall_u.from_numpy(np.asarray(d["wall_u"], dtype=np.float32))
        self._transit.fill(0)
        self._bulk.from_numpy(np.asarray(d["bulk"], dtype=np.uint8))
        self._bad.fill(_NO_BLOW_UP)
        self.steps = int(d["steps"])
        self._mass0 = float(d["mass0"])
        self._injected = float(d.get("inflow/injected", 0.0))
        for name, mv in self._moving.items():
            mv.pose = np.asarray(d[f"pose/{name}"], dtype=np.float64)
            mv.pose_step = int(d[f"pose_step/{name}"])
        self._load_parcels(d)
        self._retile()
        self._chosen = False

    def _load_parcels(self, d: dict) -> None:
        ps = self._fields.parcels
        self._reset_parcels()
        if ps is None or "parcels/counts" not in d:  # (a state without parcels: none in flight)
            return
        counts = np.asarray(d["parcels/counts"], dtype=np.int32)
        n = int(counts[P.ParcelSet.IN_USE])
        if n > ps.capacity:
            raise UserError(f"checkpoint holds {n} parcels, more than the store's {ps.capacity}: "
                            "raise sim.parcel_capacity")
        for k in _PARCEL_KEYS:
            field = getattr(ps, k)
            full = field.to_numpy()
            full[:n] = np.asarray(d[f"parcels/{k}"])
            field.from_numpy(full)
        ps.dest.fill(-1)
        ps.counts.from_numpy(counts)
        ps.last.from_numpy(np.asarray(d["parcels/last"], dtype=np.int32))


@dataclass
class _Fields:
    """One solver's taichi fields, padded grid shape (X, Y, Z), each scalar field dense
    on its own (a kernel reading flags reads flags only)."""

    key: tuple  # (shape, soa)
    f: tuple  # two buffers of distributions, each (X, Y, Z) x 19 float32
    flag: object  # (X, Y, Z) u8 cell flags (lattice.FLUID, ...)
    obst: object  # (X, Y, Z) u8 obstacle id (0 none, 1 static/wall, 2.. moving)
    transit: object  # (X, Y, Z) u8 scratch for obstacle moves
    bulk: object  # (X, Y, Z) u8: 1 where all neighbours were fluid (fast path)
    mass: object  # (X, Y, Z) float32
    massex: object  # (X, Y, Z) float32 excess mass handed to each liquid neighbour
    phi: object  # (X, Y, Z) float32 fill
    rho: object  # (X, Y, Z) float32 density
    wall_u: object  # (X, Y, Z) x 3 float32 wall velocity of solid cells
    bad: object  # (1,) int32: first step that blew up, or _NO_BLOW_UP
    normal: object  # (X, Y, Z) x 3 float32 interface normal (curvature scratch)
    curv: object  # (X, Y, Z) float32 interface curvature, 1/cell
    scratch: object  # curvature.Scratch: the curvature passes' cell lists and stamps
    tiles: object  # tiles.TileSet, or None for a dense solver
    parcels: object  # parcels.ParcelSet, or None without parcels
    iparams: object  # (1,) int32: the tiled step's step number
    fparams: object  # (4,) float32: its tau0, les_c, g, sigma
    step_kernels: dict  # the tiled step kernels bound to these fields, by settings


#: released field sets by padded shape. Taichi compiles a kernel per field it is given
#: (seconds to tens of seconds for stream_collide), so solvers of a shape already used
#: in this process reuse its fields and compiled kernels; a process's first field set of
#: each shape also hits taichi's offline cache from earlier runs.
_FIELD_POOL: dict = {}


def _acquire_fields(shape: tuple, soa: bool, tile: int, parcels: int = 0) -> _Fields:
    key = (shape, soa, tile, parcels)
    free = _FIELD_POOL.setdefault(key, [])
    if free:
        return free.pop()
    fb = ti.FieldsBuilder()
    bufs = []
    for _ in range(2):
        f = ti.Vector.field(19, ti.f32)
        if soa:  # direction q of cell (i, j, k) at q * X * Y * Z + (i * Y + j) * Z + k
            for q in range(19):
                fb.dense(ti.ijk, shape).place(f.get_scalar_field(q))
        else:  # at ((i * Y + j) * Z + k) * 19 + CELL_ORDER.index(q)
            fb.dense(ti.ijk, shape).place(*(f.get_scalar_field(q) for q in CELL_ORDER))
        bufs.append(f)
    flag, obst, transit, bulk = (ti.field(ti.u8) for _ in range(4))
    mass, massex, phi, rho = (ti.field(ti.f32) for _ in range(4))
    wall_u = ti.Vector.field(3, ti.f32)
    for field in (flag, obst, transit, bulk, mass, massex, phi, rho, wall_u):
        fb.dense(ti.ijk, shape).place(field)
    bad = ti.field(ti.i32)
    fb.dense(ti.i, 1).place(bad)
    normal = ti.Vector.field(3, ti.f32)
    curv = ti.field(ti.f32)
    fb.dense(ti.ijk, shape).place(normal)
    fb.dense(ti.ijk, shape).place(curv)
    scratch = C.Scratch(fb, shape)
    tiles = T.TileSet(fb, shape, tile) if tile else None
    parcel_set = P.ParcelSet(fb, shape, parcels) if parcels else None
    iparams, fparams = ti.field(ti.i32), ti.field(ti.f32)
    fb.dense(ti.i, 1).place(iparams)
    fb.dense(ti.i, 4).place(fparams)
    fb.finalize()
    return _Fields(key, tuple(bufs), flag, obst, transit, bulk, mass, massex, phi, rho, wall_u,
                   bad, normal, curv, scratch, tiles, parcel_set, iparams, fparams, {})


def _release_fields(fields: _Fields) -> None:
    _FIELD_POOL.setdefault(fields.key, []).append(fields)


def _rigid_velocity(pose_a: np.ndarray, pose_b: np.ndarray, elapsed_s: float):
    """Linear velocity of pose_b's origin and angular velocity, from pose_a to pose_b."""
    v = (pose_b[:3, 3] - pose_a[:3, 3]) / elapsed_s
    r = pose_b[:3, :3] @ pose_a[:3, :3].T
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos)
    if angle < 1e-12:
        return v, np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    norm = np.linalg.norm(axis)
    if norm < 1e-12:  # 180 degrees: axis from the symmetric part
        vals, vecs = np.linalg.eigh((r + r.T) / 2.0)
        axis = vecs[:, np.argmax(vals)]
    else:
        axis = axis / norm
    return v, axis * angle / elapsed_s
