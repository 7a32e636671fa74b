"""SI <-> lattice units for the lattice-Boltzmann solver (the only place that converts).

Lattice units: one cell = 1, one step = 1, reference density = 1. Given the domain size,
the number of cells along its longest side and the fastest speed the liquid may reach,
:meth:`Units.from_resolution` chooses the cell size ``dx_m`` and the step ``dt_s`` so
that this speed maps to ``lattice_speed_limit`` (a Mach-number limit: the LBM is weakly
compressible, with errors growing as the lattice speed squared, and unstable towards the
lattice speed of sound 1/sqrt(3) ~ 0.577). Settings that would be unstable or meaningless
in float32 are refused with a :class:`pourgen.errors.UserError` that says why.

Mass is measured in units of the liquid's density times a cell volume, so the lattice
surface tension is sigma dt^2 / (rho dx^3) and a lattice pressure p (= rho_lattice / 3)
is p rho dx^2 / dt^2 in pascals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pourgen.errors import UserError

#: The largest lattice speed accepted (El'Beem keeps under about 0.17; beyond 0.3 the
#: compressibility error is ~10 % and the free-surface scheme becomes unstable).
MAX_LATTICE_SPEED = 0.3
#: tau - 1/2 below this cannot be represented meaningfully in float32 (ulp(0.5) = 6e-8).
MIN_TAU_MARGIN = 1e-6
#: tau above this: so viscous at this resolution that the scheme loses accuracy.
MAX_TAU = 10.0
#: the hydrostatic density variation 3 g H (lattice) over the liquid's height must stay
#: under this, or the artificial compressibility distorts the liquid's volume.
MAX_HYDROSTATIC_DENSITY_VARIATION = 0.1
MIN_CELLS = 8
#: water at room temperature (N/m, kg/m^3)
WATER_SURFACE_TENSION_N_M = 0.072
WATER_DENSITY_KG_M3 = 998.0


def relaxation_time(viscosity_m2_s: float, dt_s: float, dx_m: float) -> float:
    """The BGK/TRT relaxation time of kinematic viscosity ``viscosity_m2_s`` on cells of
    ``dx_m`` and steps of ``dt_s``: 3 nu dt / dx^2 + 1/2."""
    return 3.0 * (viscosity_m2_s * dt_s / dx_m**2) + 0.5  # as nu_lattice, to the bit


def tau_in_range(tau: float) -> bool:
    """Whether this relaxation time runs stably and meaningfully (see MIN_TAU_MARGIN, MAX_TAU)."""
    return MIN_TAU_MARGIN <= tau - 0.5 and tau <= MAX_TAU


def stable_presets_hint(taus: dict[str, float], current: str) -> str:
    """The end of a refusal: which presets (name -> the liquid's relaxation time there)
    would run the liquid, or that none does."""
    good = [f"sim.preset={name} (tau {tau:.3g})" for name, tau in taus.items() if name != current and tau_in_range(tau)]
    if good:
        return "use " + " or ".join(good)
    return f"no preset runs it (tau must lie in (0.5, {MAX_TAU:g}]): choose another sim.liquid"


@dataclass(frozen=True)
class Units:
    """Cell size, step and the lattice values of viscosity and gravity.

    Attributes:
        dx_m: cell edge, metres.
        dt_s: one solver step, seconds.
        shape: cells per axis (nx, ny, nz); z is up.
        viscosity_m2_s: kinematic viscosity of the liquid (water: 1e-6).
        gravity_m_s2: magnitude of gravity, acting along -z.
        speed_scale_m_s: the SI speed that maps to ``lattice_speed_limit``.
        lattice_speed_limit: the lattice speed given to ``speed_scale_m_s``.
        surface_tension_n_m: surface tension of the liquid against air, N/m; by default
            water's, WATER_SURFACE_TENSION_N_M (0 turns it off).
        density_kg_m3: the liquid's density (converts surface tension and pressure).
    """

    dx_m: float
    dt_s: float
    shape: tuple[int, int, int]
    viscosity_m2_s: float = 1e-6
    gravity_m_s2: float = 9.81
    speed_scale_m_s: float = 1.0
    lattice_speed_limit: float = 0.1
    surface_tension_n_m: float = WATER_SURFACE_TENSION_N_M
    density_kg_m3: float = WATER_DENSITY_KG_M3

    def __post_init__(self) -> None:
        if not (self.dx_m > 0 and self.dt_s > 0):
            raise UserError(f"cell size and step must be positive (dx={self.dx_m} m, "
                            f"dt={self.dt_s} s)")
        if len(self.shape) != 3 or min(self.shape) < 1:
            raise UserError(f"grid shape must be three positive cell counts, got {self.shape}")
        if max(self.shape) < MIN_CELLS:
            raise UserError(f"grid {self.shape} is too coarse: at least {MIN_CELLS} cells "
                            "along the longest side")
        if not self.viscosity_m2_s > 0:
            raise UserError(f"viscosity must be positive, got {self.viscosity_m2_s} m^2/s")
        if not self.gravity_m_s2 >= 0:
            raise UserError(f"gravity must be >= 0 (it acts along -z), got {self.gravity_m_s2}")
        if not 0 < self.lattice_speed_limit <= MAX_LATTICE_SPEED:
            raise UserError(
                f"lattice speed limit {self.lattice_speed_limit} outside (0, {MAX_LATTICE_SPEED}]:"
                " the LBM is weakly compressible (error ~ speed^2) and unstable towards the "
                "lattice sound speed 0.577")
        margin = self.tau - 0.5
        if margin < MIN_TAU_MARGIN:
            raise UserError(
                f"relaxation time tau = 0.5 + {margin:.2e} is too close to 0.5 for float32 "
                f"(needs tau - 0.5 >= {MIN_TAU_MARGIN:g}): raise the resolution, the viscosity "
                "or the lattice speed limit")
        if self.tau > MAX_TAU:
            raise UserError(
                f"relaxation time tau = {self.tau:.3g} exceeds {MAX_TAU:g}: the liquid is too "
                "viscous for this resolution and step; lower the viscosity, or raise "
                "max_speed_m_s (smaller steps)")
        variation = 3.0 * self.gravity_lattice * self.shape[2]
        if variation > MAX_HYDROSTATIC_DENSITY_VARIATION:
            raise UserError(
                f"gravity of {self.gravity_lattice:.3g} cells/step^2 makes the hydrostatic "
                f"density vary by {100 * variation:.1f} % over the domain height (more than "
                f"{100 * MAX_HYDROSTATIC_DENSITY_VARIATION:.0f} %): the lattice is too "
                "compressible; raise max_speed_m_s or lower the lattice speed limit")
        if not self.surface_tension_n_m >= 0:
            raise UserError(f"surface tension must be >= 0 N/m (0 turns it off), got "
                            f"{self.surface_tension_n_m}")
        if not self.density_kg_m3 > 0:
            raise UserError(f"liquid density must be positive, got {self.density_kg_m3} kg/m^3")
        limit = self.capillary_dt_limit_s
        if self.dt_s >= limit:
            raise UserError(
                f"surface tension {self.surface_tension_n_m:g} N/m needs a step under "
                f"{limit:.3g} s at {self.dx_m * 1e3:.3g} mm cells (capillary limit "
                f"sqrt(rho dx^3 / (2 pi sigma)), Brackbill et al. 1992; capillary waves "
                f"of the grid scale would be unstable), the step is {self.dt_s:.3g} s: raise "
                "max_speed_m_s (smaller steps), coarsen the grid or lower the surface tension")

    @classmethod
    def from_resolution(
        cls,
        domain_m: tuple[float, float, float],
        cells_longest: int,
        max_speed_m_s: float,
        viscosity_m2_s: float = 1e-6,
        gravity_m_s2: float = 9.81,
        lattice_speed_limit: float = 0.1,
        free_fall_height_m: float | None = None,
        surface_tension_n_m: float = WATER_SURFACE_TENSION_N_M,
        density_kg_m3: float = WATER_DENSITY_KG_M3,
    ) -> Units:
        """Choose dx from the longest side and dt from the fastest expected speed.

        The speed scale is the larger of ``max_speed_m_s`` and the free-fall speed
        sqrt(2 g h) over ``free_fall_height_m`` (default: the domain height), because
        liquid falling through the domain reaches that speed whatever the caller expects.

        Args:
            domain_m: (Lx, Ly, Lz) metres; each axis gets round(L / dx) cells (>= 1).
            cells_longest: cells along the longest side.
            max_speed_m_s: the fastest liquid speed expected, m/s.
            viscosity_m2_s: kinematic viscosity.
            gravity_m_s2: gravity magnitude (along -z).
            lattice_speed_limit: lattice speed given to the speed scale.
            free_fall_height_m: height over which liquid may fall freely; 0 to ignore.
            surface_tension_n_m: surface tension, N/m (default water's; 0: none).
            density_kg_m3: the liquid's density.
        """
        if len(domain_m) != 3 or not all(float(v) > 0 for v in domain_m):
            raise UserError(f"domain size must be three positive lengths in metres, got {domain_m}")
        if int(cells_longest) < MIN_CELLS:
            raise UserError(f"cells_longest = {cells_longest} is too coarse: at least {MIN_CELLS}")
        if not max_speed_m_s > 0:
            raise UserError(f"max_speed_m_s must be positive, got {max_speed_m_s}")
        if not 0 < lattice_speed_limit <= MAX_LATTICE_SPEED:
            raise UserError(
                f"lattice speed limit {lattice_speed_limit} outside (0, {MAX_LATTICE_SPEED}]:"
                " the LBM is weakly compressible (error ~ speed^2) and unstable towards the "
                "lattice sound speed 0.577")
        dx = max(float(v) for v in domain_m) / int(cells_longest)
        shape = tuple(max(1, int(round(float(v) / dx))) for v in domain_m)
        fall_h = float(domain_m[2]) if free_fall_height_m is None else float(free_fall_height_m)
        speed = max(float(max_speed_m_s), math.sqrt(2.0 * max(gravity_m_s2, 0.0) * max(fall_h, 0.0)))
        dt = lattice_speed_limit * dx / speed
        return cls(dx_m=dx, dt_s=dt, shape=shape, viscosity_m2_s=float(viscosity_m2_s),
                   gravity_m_s2=float(gravity_m_s2), speed_scale_m_s=speed,
                   lattice_speed_limit=float(lattice_speed_limit),
                   surface_tension_n_m=float(surface_tension_n_m),
                   density_kg_m3=float(density_kg_m3))

    # lattice values -----------------------------------------------------------------
    @property
    def nu_lattice(self) -> float:
        """Kinematic viscosity in cells^2/step."""
        return self.viscosity_m2_s * self.dt_s / self.dx_m**2

    @property
    def tau(self) -> float:
        """BGK/TRT relaxation time of the molecular viscosity: 3 nu + 1/2."""
        return relaxation_time(self.viscosity_m2_s, self.dt_s, self.dx_m)

    @property
    def gravity_lattice(self) -> float:
        """Gravity magnitude in cells/step^2."""
        return self.gravity_m_s2 * self.dt_s**2 / self.dx_m

    @property
    def surface_tension_lattice(self) -> float:
        """Surface tension in lattice units: sigma dt^2 / (rho dx^3)."""
        return self.surface_tension_n_m * self.dt_s**2 / (self.density_kg_m3 * self.dx_m**3)

    @property
    def capillary_dt_limit_s(self) -> float:
        """The largest stable step for this surface tension, seconds (inf without):
        sqrt(rho dx^3 / (2 pi sigma)) (Brackbill et al. 1992)."""
        if self.surface_tension_n_m == 0:
            return math.inf
        return math.sqrt(self.density_kg_m3 * self.dx_m**3
                         / (2.0 * math.pi * self.surface_tension_n_m))

    @property
    def domain_m(self) -> tuple[float, float, float]:
        """The grid's extent in metres (shape * dx; may differ slightly from the request)."""
        return tuple(n * self.dx_m for n in self.shape)

    # conversions --------------------------------------------------------------------
    def to_lattice_velocity(self, v_m_s):
        """m/s -> cells/step (scalars or numpy arrays)."""
        return v_m_s * (self.dt_s / self.dx_m)

    def to_si_velocity(self, u_lattice):
        """cells/step -> m/s."""
        return u_lattice * (self.dx_m / self.dt_s)

    def to_lattice_length(self, length_m):
        """metres -> cells."""
        return length_m / self.dx_m

    def to_si_length(self, cells):
        """cells -> metres."""
        return cells * self.dx_m

    def to_si_time(self, steps):
        """steps -> seconds."""
        return steps * self.dt_s

    def to_lattice_angular_velocity(self, w_rad_s):
        """rad/s -> rad/step."""
        return w_rad_s * self.dt_s

    def steps_for(self, duration_s: float) -> int:
        """Whole steps covering ``duration_s`` (rounded to nearest)."""
        return int(round(duration_s / self.dt_s))

    def to_si_pressure(self, p_lattice):
        """Lattice pressure (density / 3) -> pascals."""
        return p_lattice * self.density_kg_m3 * self.dx_m**2 / self.dt_s**2

    def to_si_volume(self, cells):
        """cells (cell volumes) -> m^3."""
        return cells * self.dx_m**3

    def describe(self) -> str:
        """One line for people: what a cell and a step mean."""
        nx, ny, nz = self.shape
        return (f"1 cell = {self.dx_m * 1e3:.3g} mm, 1 step = {self.dt_s * 1e3:.3g} ms, "
                f"grid {nx}x{ny}x{nz}, tau = {self.tau:.6f}, "
                f"nu = {self.nu_lattice:.3g} cells^2/step, g = {self.gravity_lattice:.3g} "
                f"cells/step^2, {self.speed_scale_m_s:.3g} m/s = {self.lattice_speed_limit:g} "
                f"cells/step, sigma = {self.surface_tension_lattice:.3g}")

    def as_dict(self) -> dict:
        """Plain values for a record's meta.json."""
        return {
            "dx_m": self.dx_m, "dt_s": self.dt_s, "shape": list(self.shape),
            "viscosity_m2_s": self.viscosity_m2_s, "gravity_m_s2": self.gravity_m_s2,
            "speed_scale_m_s": self.speed_scale_m_s,
            "lattice_speed_limit": self.lattice_speed_limit, "tau": self.tau,
            "nu_lattice": self.nu_lattice, "gravity_lattice": self.gravity_lattice,
            "surface_tension_n_m": self.surface_tension_n_m, "density_kg_m3": self.density_kg_m3,
            "surface_tension_lattice": self.surface_tension_lattice,
        }
