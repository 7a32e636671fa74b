"""Physics validation scenes for the free-surface solver, each writing CSV, PNG and meta.json.

Cases (``run_case(case, out_dir, size="small"|"full", arch=...)``):

* ``still-water``: a half-full tank at rest must stay at rest (max speed, surface drift,
  mass drift over time).
* ``sloshing``: a closed tank released from a tilted (first-mode, cosine) surface; surface
  height at both end walls and mass over time; the first sloshing period against linear
  theory, omega^2 = (g k + sigma k^3 / rho) tanh(k h), k = pi / L (surface tension
  shortens it by 0.36 % here).
* ``dam-break``: a water column of width a and height 2a on a dry floor against a wall,
  released at t = 0; the leading edge against Martin & Moyce (1952).
* ``poiseuille``: body-force-driven channel flow between two walls (plain LBM) against
  the parabolic profile u(x) = g x (H - x) / (2 nu).
* ``laplace``: a drop at rest without gravity; the pressure jump inside minus outside
  against Laplace's 2 sigma / R, and the spurious currents around it.
* ``capillary-wave``: a standing capillary-gravity wave on a deep layer; its frequency
  against the linear dispersion relation omega^2 = (g k + sigma k^3 / rho) tanh(k h).
* ``falling-jet``: water fed through a nozzle falls: a vertical jet's radius against
  continuity, a horizontal jet's centre line against the parabola, with and without
  parcels (:mod:`pourgen.sim.falling_jet`).

The free-surface cases run with water's surface tension, 0.072 N/m (``Units``' default,
as in a pour), its walls a neutral 90 degree contact (:mod:`pourgen.sim.curvature`);
``poiseuille`` has no free surface and no surface tension.

Each returns a dict of figures (also in ``meta.json``).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from pourgen.errors import UserError
from pourgen.sim import figures_io

CASES = ("still-water", "sloshing", "dam-break", "poiseuille", "laplace", "capillary-wave",
         "falling-jet")
SIZES = ("small", "full")

#: Martin, J. C. & Moyce, W. J. (1952). Part IV. An experimental study of the collapse of
#: liquid columns on a rigid horizontal plane. Phil. Trans. R. Soc. Lond. A 244, 312-324,
#: Table 2: surge front of a square column (a = 2.25 in, height 2a, n^2 = 2), in their
#: dimensionless variables T = t sqrt(2 g / a), Z = front / a.
MARTIN_MOYCE_T = (0.41, 0.84, 1.19, 1.43, 1.63, 1.83, 1.98, 2.20, 2.32, 2.51, 2.65, 2.83,
                  2.98, 3.11, 3.33)
MARTIN_MOYCE_Z = (1.11, 1.22, 1.44, 1.67, 1.89, 2.11, 2.33, 2.56, 2.78, 3.00, 3.22, 3.44,
                  3.67, 3.89, 4.11)
MARTIN_MOYCE_A_M = 2.25 * 0.0254


def run_case(case: str, out_dir: Path, size: str = "small", arch: str = "auto") -> dict:
    """Run one validation case into ``out_dir``; returns its figures."""
    if case not in CASES:
        raise UserError(f"unknown validation case {case!r}; cases: {', '.join(CASES)}")
    if size not in SIZES:
        raise UserError(f"unknown size {size!r}; sizes: {', '.join(SIZES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fn = {"still-water": _still_water, "sloshing": _sloshing, "dam-break": _dam_break,
          "poiseuille": _poiseuille, "laplace": _laplace, "capillary-wave": _capillary_wave,
          "falling-jet": _falling_jet}[case]
    t0 = time.perf_counter()
    figures, meta = fn(out_dir, size, arch)
    meta.update({"case": case, "size": size, "wall_time_s": time.perf_counter() - t0,
                 "figures": figures})
    (out_dir / "meta.json").write_text(json.dumps(meta, indent=2, default=_jsonable) + "\n")
    return figures


def _falling_jet(out: Path, size: str, arch: str):
    from pourgen.sim import falling_jet

    return falling_jet.run(out, size, arch)


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


_write_csv = figures_io.write_csv
_pyplot = figures_io.pyplot


def _solver(units, arch, **kw):
    from pourgen.sim.solver import FreeSurfaceLBM

    return FreeSurfaceLBM(units=units, arch=arch, **kw)


def _column_height(fill: np.ndarray, dx: float) -> np.ndarray:
    """(nx, ny) liquid height per column, metres: the column's total fill times dx."""
    return fill.sum(axis=2, dtype=np.float64) * dx


# ---------------------------------------------------------------------- still water
def _still_water(out: Path, size: str, arch: str):
    from pourgen.units import Units

    n, duration = (24, 0.5) if size == "small" else (48, 2.0)
    box = (0.1, 0.05, 0.1)
    depth = 0.05
    units = Units.from_resolution(box, n, max_speed_m_s=0.5)
    s = _solver(units, arch)
    s.add_liquid_box((0, 0, 0), (box[0], box[1], depth))
    m0 = s.total_mass()
    h0 = _column_height(s.fill_fraction(), units.dx_m).mean()
    rows = []
    samples = 25
    per = max(1, units.steps_for(duration) // samples)
    for _ in range(samples + 1):
        speed = float(np.linalg.norm(s.velocity_m_s(), axis=-1).max())
        h = float(_column_height(s.fill_fraction(), units.dx_m).mean())
        m = s.total_mass()
        rows.append((s.time_s, speed, h - h0, (m - m0) / m0))
        if len(rows) <= samples:
            s.step(per)
    _write_csv(out / "still_water.csv", ["t_s", "max_speed_m_s", "surface_drift_m",
                                         "mass_drift"], rows)
    arr = np.array(rows)
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].plot(arr[:, 0], arr[:, 1] * 1e3)
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("max speed [mm/s]")
    ax[1].plot(arr[:, 0], arr[:, 2] * 1e6, label="surface drift [um]")
    ax[1].plot(arr[:, 0], arr[:, 3] * 1e6, label="mass drift [ppm]")
    ax[1].set_xlabel("t [s]")
    ax[1].legend()
    fig.suptitle(f"still water, {units.describe()}", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "still_water.png", dpi=120)
    plt.close(fig)
    figures = {"max_speed_m_s": float(arr[1:, 1].max()),
               "final_max_speed_m_s": float(arr[-1, 1]),
               "max_surface_drift_m": float(np.abs(arr[:, 2]).max()),
               "max_abs_mass_drift": float(np.abs(arr[:, 3]).max()),
               "steps": s.steps}
    return figures, {"units": units.as_dict(), "depth_m": depth, "tank_m": list(box),
                     "smagorinsky": s.smagorinsky}


# ---------------------------------------------------------------------- sloshing
def _sloshing(out: Path, size: str, arch: str):
    from pourgen.units import Units

    n, duration = (32, 1.0) if size == "small" else (64, 1.5)
    length, width, height = 0.1, 0.1 / 8, 0.1
    depth, amp = 0.05, 0.005
    g = 9.81
    units = Units.from_resolution((length, width, height), n, max_speed_m_s=0.5)
    s = _solver(units, arch, periodic=(False, True, False))
    nx, ny, nz = units.shape
    dx = units.dx_m
    x = (np.arange(nx) + 0.5) * dx
    z = (np.arange(nz) + 0.5) * dx
    surface = depth + amp * np.cos(math.pi * x / length)  # higher at x = 0
    mask = np.broadcast_to((z[None, :] < surface[:, None])[:, None, :], (nx, ny, nz))
    s.add_liquid_mask(mask)
    m0 = s.total_mass()
    k = math.pi / length
    capillary = units.surface_tension_n_m / units.density_kg_m3 * k**3
    omega = math.sqrt((g * k + capillary) * math.tanh(k * depth))
    period_theory = 2 * math.pi / omega
    samples = 120
    per = max(1, units.steps_for(duration) // samples)
    rows = []
    for i in range(samples + 1):
        h = _column_height(s.fill_fraction(), dx).mean(axis=1)
        rows.append((s.time_s, float(h[0]), float(h[-1]), (s.total_mass() - m0) / m0))
        if i < samples:
            s.step(per)
    _write_csv(out / "sloshing.csv", ["t_s", "height_left_m", "height_right_m", "mass_drift"],
               rows)
    arr = np.array(rows)
    diff = arr[:, 1] - arr[:, 2]
    period = _first_period(arr[:, 0], diff, period_theory)
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].plot(arr[:, 0], arr[:, 1] * 1e3, label="left wall")
    ax[0].plot(arr[:, 0], arr[:, 2] * 1e3, label="right wall")
    tt = np.linspace(0, arr[-1, 0], 400)
    wall_amp = arr[0, 1] - depth  # the first mode's height at the first cell centre
    ax[0].plot(tt, (depth + wall_amp * np.cos(omega * tt)) * 1e3, "k:", lw=0.8,
               label="linear theory (first mode)")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("surface height [mm]")
    ax[0].legend(fontsize=7)
    ax[1].plot(arr[:, 0], arr[:, 3] * 1e6)
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("mass drift [ppm]")
    fig.suptitle(f"sloshing: first period {period:.4f} s (linear theory {period_theory:.4f} s)",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "sloshing.png", dpi=120)
    plt.close(fig)
    figures = {"period_s": period, "period_theory_s": period_theory,
               "period_rel_error": (period - period_theory) / period_theory
               if math.isfinite(period) else float("nan"),
               "max_abs_mass_drift": float(np.abs(arr[:, 3]).max()), "steps": s.steps}
    return figures, {"units": units.as_dict(), "depth_m": depth, "amplitude_m": amp,
                     "tank_m": [length, width, height], "smagorinsky": s.smagorinsky}


def _first_period(t: np.ndarray, y: np.ndarray, guess: float) -> float:
    """Time of the first return of y(t) to its starting crest, between 0.5 and 1.5 times
    ``guess`` (parabolic refinement around the sampled maximum). Later periods are
    distorted by the finite amplitude and wall run-up; the first one is the clean one."""
    window = np.nonzero((t > 0.5 * guess) & (t < 1.5 * guess))[0]
    if len(window) < 3:
        return float("nan")
    i = int(window[np.argmax(y[window])])
    if 0 < i < len(y) - 1:
        y0, y1, y2 = y[i - 1], y[i], y[i + 1]
        den = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        return float(t[i] + shift * (t[i + 1] - t[i]))
    return float(t[i])


# ---------------------------------------------------------------------- dam break
def dam_break_front(fill: np.ndarray, dx: float) -> float:
    """Leading edge, metres from the back wall (x = 0): the liquid length along the floor.

    The bottom layer's fill (averaged across y) summed along x from the wall up to the
    first dry cell, so partly filled interface cells count by their fill.
    """
    row = fill[:, :, 0].mean(axis=1)
    dry = np.nonzero(row <= 0.0)[0]
    end = int(dry[0]) if len(dry) else len(row)
    return float(row[:end].sum()) * dx


def _dam_break(out: Path, size: str, arch: str):
    from pourgen.units import Units

    cells_a = 12 if size == "small" else 40
    a = MARTIN_MOYCE_A_M
    g = 9.81
    length, height = 5.0 * a, 2.5 * a
    dx = a / cells_a
    width = 4 * dx
    units = Units.from_resolution((length, width, height), int(round(length / dx)),
                                  max_speed_m_s=2.0, gravity_m_s2=g)
    s = _solver(units, arch, periodic=(False, True, False))
    s.add_liquid_box((0.0, 0.0, 0.0), (a, width, 2 * a))
    m0 = s.total_mass()
    t_end = 3.4 * math.sqrt(a / (2 * g))
    samples = 68
    per = max(1, units.steps_for(t_end) // samples)
    rows = []
    drift = 0.0
    for i in range(samples + 1):
        rows.append((s.time_s, dam_break_front(s.fill_fraction(), units.dx_m)))
        drift = max(drift, abs(s.total_mass() - m0) / m0)
        if i < samples:
            s.step(per)
    _write_csv(out / "front.csv", ["t_s", "front_m"], rows)
    arr = np.array(rows)
    T = arr[:, 0] * math.sqrt(2 * g / a)
    Z = arr[:, 1] / a
    exp_T = np.array(MARTIN_MOYCE_T)
    exp_Z = np.array(MARTIN_MOYCE_Z)
    sim_at_exp = np.interp(exp_T, T, Z)
    rel = (sim_at_exp - exp_Z) / exp_Z
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.8))
    ax.plot(T, Z, "-", label=f"pourgen LBM (a = {cells_a} cells)")
    ax.plot(exp_T, exp_Z, "o", mfc="none", label="Martin & Moyce (1952), a = 2.25 in")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = front / a")
    ax.set_title("dam break, column a x 2a", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "front.png", dpi=120)
    plt.close(fig)
    _write_csv(out / "front_vs_experiment.csv", ["T", "Z_experiment", "Z_simulated", "rel_error"],
               zip(exp_T.tolist(), exp_Z.tolist(), sim_at_exp.tolist(), rel.tolist(), strict=True))
    figures = {"front_mean_abs_rel_error": float(np.abs(rel).mean()),
               "front_max_abs_rel_error": float(np.abs(rel).max()),
               "front_mean_rel_error": float(rel.mean()),
               "max_abs_mass_drift": drift, "steps": s.steps}
    meta = {"column_width_m": a, "column_height_m": 2 * a, "gravity_m_s2": g,
            "domain_m": [length, width, height], "cells_per_column_width": cells_a,
            "units": units.as_dict(), "smagorinsky": s.smagorinsky,
            "experiment": "Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, 312-324, Table 2"}
    return figures, meta


# ---------------------------------------------------------------------- Poiseuille
def _poiseuille(out: Path, size: str, arch: str):
    from pourgen.units import Units

    n = 16 if size == "small" else 32
    gap, nu, g = 0.01, 1e-4, 9.81
    u_max = g * gap**2 / (8 * nu)
    dx = gap / n
    units = Units.from_resolution((gap, 4 * dx, 4 * dx), n, max_speed_m_s=u_max,
                                  viscosity_m2_s=nu, gravity_m_s2=g, free_fall_height_m=0.0,
                                  surface_tension_n_m=0.0)
    s = _solver(units, arch, smagorinsky=0.0, free_surface=False,
                periodic=(False, True, True))
    # the slowest mode decays as exp(-nu (pi/H)^2 t): run ~12 decay times
    decay_steps = (n**2) / (math.pi**2 * units.nu_lattice)
    s.step(int(12 * decay_steps))
    uz = -s.velocity_m_s()[:, :, :, 2].mean(axis=(1, 2))
    x = (np.arange(n) + 0.5) * units.dx_m
    exact = g * x * (gap - x) / (2 * nu)
    err = float(np.sqrt(np.mean((uz - exact) ** 2)) / np.sqrt(np.mean(exact**2)))
    _write_csv(out / "poiseuille.csv", ["x_m", "u_m_s", "u_analytic_m_s"],
               zip(x.tolist(), uz.tolist(), exact.tolist(), strict=True))
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    xx = np.linspace(0, gap, 200)
    ax.plot(xx * 1e3, g * xx * (gap - xx) / (2 * nu), "k-", lw=0.8, label="analytic")
    ax.plot(x * 1e3, uz, "o", mfc="none", label=f"LBM, {n} cells")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("u [m/s]")
    ax.set_title(f"Poiseuille channel, relative L2 error {err:.2%}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "poiseuille.png", dpi=120)
    plt.close(fig)
    figures = {"profile_rel_l2_error": err, "u_max_m_s": float(uz.max()),
               "u_max_analytic_m_s": u_max, "steps": s.steps}
    return figures, {"units": units.as_dict(), "gap_m": gap}


# ---------------------------------------------------------------------- Laplace drop
#: per size: drop radius (cells), box (cells), steps, viscosity (m^2/s). The small (CI)
#: drop is ten times more viscous, so that it settles in a quarter of the steps; the
#: Laplace jump does not depend on viscosity, the spurious currents do (they are lower).
LAPLACE_SIZES = {"small": (8, 24, 1000, 1e-4), "full": (12, 34, 9000, 1e-5)}
def _sphere_fill(shape: tuple, centre_cells: np.ndarray, radius_cells: float,
                 samples: int = 4) -> np.ndarray:
    """(nx, ny, nz) share of each cell inside a sphere (``samples``^3 points per cell)."""
    axes = [(np.arange(n * samples) + 0.5) / samples - c for n, c in zip(shape, centre_cells)]
    out = np.zeros(shape, dtype=np.float64)
    for i in range(shape[0]):  # one x-slab of cells at a time keeps the sample grid small
        x = axes[0][i * samples:(i + 1) * samples]
        r2 = (x[:, None, None] ** 2 + axes[1][None, :, None] ** 2
              + axes[2][None, None, :] ** 2)
        inside = (r2 < radius_cells**2).reshape(samples, shape[1], samples, shape[2], samples)
        out[i] = inside.mean(axis=(0, 2, 4))
    return out


def _laplace(out: Path, size: str, arch: str):
    """A drop of water's surface tension at rest, no gravity, in a closed box.

    The drop starts at the atmospheric density and breathes acoustically before it
    settles (viscosity ten times water's or more, :data:`LAPLACE_SIZES`, so that it
    settles in a few thousand steps; the Laplace pressure does not depend on viscosity).
    The pressure jump is the mean over the second half of the run of the inside density
    (fluid cells within R / 2 of the centre) minus the gas's, converted to pascals; R is
    the drop's equivalent radius from its liquid volume at the end.
    """
    from pourgen.units import Units

    radius_cells, n, steps, nu = LAPLACE_SIZES[size]
    radius_m = 1e-3
    sigma = 0.072
    dx = radius_m / radius_cells
    units = Units.from_resolution((n * dx,) * 3, n, max_speed_m_s=1.0, viscosity_m2_s=nu,
                                  gravity_m_s2=0.0, free_fall_height_m=0.0,
                                  surface_tension_n_m=sigma)
    s = _solver(units, arch)
    centre = np.full(3, n / 2.0)
    s.add_liquid_fill(_sphere_fill(units.shape, centre, radius_cells))
    m0 = s.total_mass()
    cell = np.stack(np.meshgrid(*(np.arange(k) + 0.5 for k in units.shape), indexing="ij"), -1)
    samples = 80
    per = steps // samples
    rows = []
    for i in range(samples + 1):
        rho = s.density()
        fill = s.fill_fraction()
        com = (cell * fill[..., None]).reshape(-1, 3).sum(0) / fill.sum()
        req = (3.0 * fill.sum(dtype=np.float64) / (4.0 * math.pi)) ** (1.0 / 3.0)
        inner = (s.cell_types() == 1) & (np.linalg.norm(cell - com, axis=-1) < req / 2)
        jump = units.to_si_pressure((float(rho[inner].mean()) - 1.0) / 3.0)
        speed = float(np.linalg.norm(s.velocity_m_s(), axis=-1).max())
        rows.append((s.time_s, jump, speed, req * dx, (s.total_mass() - m0) / m0))
        if i < samples:
            s.step(per)
    _write_csv(out / "laplace.csv", ["t_s", "pressure_jump_pa", "max_speed_m_s",
                                      "equivalent_radius_m", "mass_drift"], rows)
    arr = np.array(rows)
    settled = arr[len(arr) // 2:]
    r_eq = float(arr[-1, 3])
    laplace = 2.0 * sigma / r_eq
    jump = float(settled[:, 1].mean())
    speed = float(settled[-1, 2])
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].plot(arr[:, 0] * 1e3, arr[:, 1], label="LBM, inside minus outside")
    ax[0].axhline(laplace, color="k", ls=":", lw=0.8, label="Laplace 2 sigma / R")
    ax[0].axvspan(settled[0, 0] * 1e3, settled[-1, 0] * 1e3, color="0.9", label="averaged")
    ax[0].set_xlabel("t [ms]")
    ax[0].set_ylabel("pressure jump [Pa]")
    ax[0].legend(fontsize=7)
    ax[1].semilogy(arr[:, 0] * 1e3, arr[:, 2] * 1e3)
    ax[1].set_xlabel("t [ms]")
    ax[1].set_ylabel("largest speed [mm/s]")
    fig.suptitle(f"drop of R = {r_eq * 1e3:.3f} mm ({radius_cells} cells): jump {jump:.1f} Pa, "
                 f"Laplace {laplace:.1f} Pa ({(jump - laplace) / laplace:+.1%})", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "laplace.png", dpi=120)
    plt.close(fig)
    figures = {"pressure_jump_pa": jump, "laplace_pa": laplace,
               "pressure_rel_error": (jump - laplace) / laplace,
               "pressure_jump_std_pa": float(settled[:, 1].std()),
               "max_speed_m_s": speed,
               "spurious_capillary_number": speed * nu * units.density_kg_m3 / sigma,
               "max_abs_mass_drift": float(np.abs(arr[:, 4]).max()), "steps": s.steps}
    meta = {"radius_m": r_eq, "nominal_radius_m": radius_m, "radius_cells": radius_cells,
            "surface_tension_n_m": sigma, "pressure_jump_pa": jump, "max_speed_m_s": speed,
            "viscosity_m2_s": nu, "units": units.as_dict(), "smagorinsky": s.smagorinsky}
    return figures, meta


# ---------------------------------------------------------------------- capillary wave
#: per size: cells per wavelength, the speed given the lattice speed 0.1 (m/s; sets the
#: step), periods run. The wave itself moves at under 3 cm/s; the small (CI) size takes
#: steps twice as long (0.68 of the capillary limit at its 0.16 mm cells) over fewer periods.
CAPILLARY_SIZES = {"small": (64, 0.25, 2.25), "full": (128, 0.5, 3.25)}
def _capillary_wave(out: Path, size: str, arch: str):
    """A standing wave of wavelength 1 cm (capillary and gravity terms about 3 : 1) on
    water half a wavelength deep, periodic along x and y, released from rest with an
    amplitude of 2 % of the wavelength (k a = 0.13, 1.3 cells: finer amplitudes are not
    resolved by the fill of one layer of interface cells). The surface height per
    column (its total fill) is projected onto cos(k x); the period is the mean spacing of
    that amplitude's zero crossings, times two, over two to three periods
    (:data:`CAPILLARY_SIZES`).
    """
    from pourgen.units import Units

    cells, speed_scale, periods = CAPILLARY_SIZES[size]
    wavelength, g, sigma, nu, rho = 0.01, 9.81, 0.072, 1e-6, 998.0
    depth, amp = wavelength / 2, 0.02 * wavelength
    k = 2 * math.pi / wavelength
    omega2 = (g * k + sigma / rho * k**3) * math.tanh(k * depth)
    omega = math.sqrt(omega2)
    period_theory = 2 * math.pi / omega
    dx = wavelength / cells
    height = depth + wavelength / 4
    units = Units.from_resolution((wavelength, 2 * dx, height), cells, max_speed_m_s=speed_scale,
                                  viscosity_m2_s=nu, gravity_m_s2=g, free_fall_height_m=0.0,
                                  surface_tension_n_m=sigma, density_kg_m3=rho)
    s = _solver(units, arch, periodic=(True, True, False))
    nx, ny, nz = units.shape
    x = (np.arange(nx) + 0.5) * dx
    z_lo = np.arange(nz) * dx
    surface = depth + amp * np.cos(k * x)  # (nx,)
    fill = np.clip((surface[:, None] - z_lo[None, :]) / dx, 0.0, 1.0)  # (nx, nz)
    s.add_liquid_fill(np.broadcast_to(fill[:, None, :], units.shape))
    m0 = s.total_mass()
    duration = periods * period_theory
    samples = int(round(periods * 160 / 3.25))
    per = max(1, units.steps_for(duration) // samples)
    mode = np.cos(k * x)
    rows = []
    for i in range(samples + 1):
        h = _column_height(s.fill_fraction(), dx).mean(axis=1)
        rows.append((s.time_s, float(2.0 * np.mean((h - h.mean()) * mode)),
                     (s.total_mass() - m0) / m0))
        if i < samples:
            s.step(per)
    _write_csv(out / "capillary_wave.csv", ["t_s", "amplitude_m", "mass_drift"], rows)
    arr = np.array(rows)
    t, a = arr[:, 0], arr[:, 1]
    sign = np.sign(a)
    idx = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    crossings = t[idx] - a[idx] * (t[idx + 1] - t[idx]) / (a[idx + 1] - a[idx])
    period = float(2.0 * np.mean(np.diff(crossings))) if len(crossings) >= 2 else float("nan")
    omega_sim = 2 * math.pi / period
    # amplitude decay: a line through the log of the peaks between crossings
    peaks = [np.abs(a[lo:hi + 1]).max() for lo, hi in zip(idx[:-1], idx[1:])]
    peak_t = [t[lo + int(np.argmax(np.abs(a[lo:hi + 1])))] for lo, hi in zip(idx[:-1], idx[1:])]
    damping = float(-np.polyfit(peak_t, np.log(peaks), 1)[0]) if len(peaks) >= 2 else float("nan")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(t * 1e3, a * 1e6, label="LBM, cos(kx) amplitude")
    tt = np.linspace(0, t[-1], 600)
    ax.plot(tt * 1e3, amp * np.cos(omega * tt) * np.exp(-2 * nu * k**2 * tt) * 1e6, "k:", lw=0.8,
            label="linear theory")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("amplitude [um]")
    ax.legend(fontsize=7)
    ax.set_title(f"capillary-gravity wave, lambda = 1 cm ({cells} cells): omega {omega_sim:.1f} "
                 f"rad/s, theory {omega:.1f} ({(omega_sim - omega) / omega:+.1%})", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "capillary_wave.png", dpi=120)
    plt.close(fig)
    figures = {"omega_rad_s": omega_sim, "omega_theory_rad_s": omega,
               "omega_rel_error": (omega_sim - omega) / omega,
               "omega_gravity_only_rad_s": math.sqrt(g * k * math.tanh(k * depth)),
               "damping_1_s": damping, "damping_theory_1_s": 2 * nu * k**2,
               "max_abs_mass_drift": float(np.abs(arr[:, 2]).max()), "steps": s.steps}
    meta = {"wavelength_m": wavelength, "depth_m": depth, "amplitude_m": amp,
            "surface_tension_n_m": sigma, "density_kg_m3": rho, "viscosity_m2_s": nu,
            "gravity_m_s2": g, "period_theory_s": period_theory, "units": units.as_dict(),
            "smagorinsky": s.smagorinsky}
    return figures, meta
