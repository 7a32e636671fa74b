"""The falling-jet validation: liquid fed through a nozzle at a fixed speed falls under
gravity, with and without parcels (``pourgen validate falling-jet``).

Two jets of water (its surface tension), each fed by an inflow (:mod:`pourgen.sim.inflow`)
of radius r0 at speed v0:

* **vertical**: the nozzle points down. Continuity (the flow rate pi r^2 v the same at
  every height) and free fall (v^2 = v0^2 + 2 g z) give the radius a distance z below
  the nozzle, r(z) = r0 (1 + 2 g z / v0^2)^(-1/4), r0 the radius of the nozzle's exit
  as the grid has it (its cells' area, :func:`flow_radius_m`). Figures: the time-mean radius of
  the liquid's surface over z in [1, 10] cm against it (its largest relative error),
  and the face-connected pieces of the liquid over the first 10 cm (their median over
  the frames: one is an unbroken stream).
* **horizontal**: the nozzle points along x. The centre line (the liquid's mean height
  at each x) against the ballistic parabola z0 - g x^2 / (2 v0^2), over the first
  10 cm of the path, in cells.

The liquid is measured as a user sees it: the surface a record would hold (the grid's
surface and, with parcels, their drops and threads, :mod:`pourgen.sim.parcel_mesh`),
filled on voxels of ``VOXEL_M``. The floor's pool lies inside a registered container
(its layer), and so does the nozzle (the cells it feeds), so that only the stream is in
the open air. Mass drift is the total
(grid and parcels) against the start plus what the nozzle fed in.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import ndimage

from pourgen.sim.figures_io import pyplot, write_csv

G = 9.81
V0_M_S = 0.5
R0_M = 4.0e-3
#: the stream's length that is judged (below the nozzle, and along the horizontal path)
JUDGED_M = 0.10
#: the first centimetre below the nozzle is left out of the radius (the liquid leaves the
#: nozzle's disc as a cylinder and takes a cell or two to contract to the free stream)
NEAR_M = 0.01
VOXEL_M = 5.0e-4
#: the floor's pool: this deep a layer is a container (parcels land in it, the grid keeps it)
POOL_LAYER_M = 0.02
#: per size: cells across R0 (the radius), frames measured
SIZES = {"small": (1.6, 6), "full": (2.5, 10)}
FPS = 60.0
PARCEL_ROOM = 1 << 15


def continuity_radius_m(z_m, r0_m: float = R0_M, v0_m_s: float = V0_M_S, g: float = G):
    """The free-falling jet's radius z below the nozzle, from continuity."""
    return r0_m * (1.0 + 2.0 * g * np.asarray(z_m, dtype=np.float64) / v0_m_s**2) ** -0.25


def parabola_z_m(x_m, z0_m: float, v0_m_s: float = V0_M_S, g: float = G):
    """The ballistic centre line of a jet leaving horizontally at height z0."""
    return z0_m - g * np.asarray(x_m, dtype=np.float64) ** 2 / (2.0 * v0_m_s**2)


def flow_radius_m(disc_cells: int, dx_m: float) -> float:
    """The radius of the disc whose area is the nozzle's exit (``disc_cells`` cells of
    ``dx_m``): the inflow moves that area at v0, so continuity holds for this radius.
    At a radius of 1.6 cells the cells whose centres lie within R0 cover up to 1.5x its
    area, and the reference radius with them."""
    return dx_m * math.sqrt(disc_cells / math.pi)


def _jet(direction: str, size: str, parcels: bool, arch: str):
    """A solver with one nozzle; returns (solver, nozzle centre (m), the radius of its
    flow, :func:`flow_radius_m`)."""
    from pourgen.sim.solver import FreeSurfaceLBM
    from pourgen.units import Units

    per_r0, _ = SIZES[size]
    dx = R0_M / per_r0
    if direction == "down":
        domain, nozzle, v = (0.06, 0.06, 0.14), (0.03, 0.03, 0.125), (0.0, 0.0, -V0_M_S)
    else:
        domain, nozzle, v = (0.12, 0.04, 0.14), (0.012, 0.02, 0.12), (V0_M_S, 0.0, 0.0)
    cells = int(round(max(domain) / dx))
    vmax = math.sqrt(V0_M_S**2 + 2 * G * domain[2])
    units = Units.from_resolution(domain, cells, max_speed_m_s=vmax, free_fall_height_m=0.0)
    s = FreeSurfaceLBM(units, arch=arch, parcels=PARCEL_ROOM if parcels else 0)
    r_flow = flow_radius_m(s.add_inflow(nozzle, R0_M, v), s.units.dx_m)
    if parcels:
        # the nozzle's cells, and the pool on the floor, are the grid's
        pose = np.eye(4)
        if direction != "down":  # the body's z axis along the jet (world x)
            pose[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
        pose[:3, 3] = nozzle
        reach = 1.5 * dx
        s.add_container(R0_M + reach, -reach, reach, pose_4x4=pose)
        s.add_container(100.0, -100.0, POOL_LAYER_M)
    return s, np.asarray(nozzle), r_flow


def _surface(s):
    from pourgen.sim.surface import solver_surface

    return solver_surface(s, s.parcels(), s.origin_m, s.units.dx_m)


def _voxels(mesh):
    from pourgen.sim.coherence import fill_mesh

    return fill_mesh(mesh, VOXEL_M)


def _frames(s, size: str):
    """Step the solver to each measured frame (yields the frame's number), once the
    stream has reached 10 cm down and settled."""
    _, frames = SIZES[size]
    t_fall = (-V0_M_S + math.sqrt(V0_M_S**2 + 2 * G * JUDGED_M)) / G
    start = t_fall + 0.08
    s.step(s.units.steps_for(start))
    per = max(1, s.units.steps_for(1.0 / FPS))
    for k in range(frames):
        s.step(per)
        yield k


def _mass_drift(s, m0: float) -> float:
    fed = m0 + s.inflow_mass()
    return abs(s.total_mass() - fed) / fed


def vertical(size: str, parcels: bool, arch: str) -> dict:
    """The vertical jet's figures (see the module)."""
    s, nozzle, r_flow = _jet("down", size, parcels, arch)
    m0 = s.total_mass()
    z_exit = nozzle[2]
    depth = np.arange(NEAR_M, JUDGED_M, 2 * VOXEL_M)
    radii, pieces = [], []
    for _ in _frames(s, size):
        vox = _voxels(_surface(s))
        occ = vox.occupancy
        z = vox.origin_m[2] + np.arange(occ.shape[2]) * vox.pitch_m
        area = occ.sum(axis=(0, 1)) * vox.pitch_m**2
        radii.append(np.interp(z_exit - depth, z, np.sqrt(area / math.pi), left=0.0, right=0.0))
        slab = occ & ((z >= z_exit - JUDGED_M) & (z <= z_exit))[None, None, :]
        labels, n = ndimage.label(slab, structure=ndimage.generate_binary_structure(3, 1))
        sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
        pieces.append(int((sizes > 0.01 * max(sizes.sum(), 1)).sum()))
    r = np.mean(radii, axis=0)
    want = continuity_radius_m(depth, r_flow)
    rel = (r - want) / want
    return {"depth_m": depth, "radius_m": r, "continuity_radius_m": want,
            "radius_max_abs_rel_error": float(np.abs(rel).max()),
            "radius_mean_rel_error": float(rel.mean()),
            "pieces_median": float(np.median(pieces)), "pieces": pieces,
            "mass_drift": _mass_drift(s, m0), "steps": s.steps, "dx_m": s.units.dx_m,
            "flow_radius_m": r_flow}


def horizontal(size: str, parcels: bool, arch: str) -> dict:
    """The horizontal jet's figures (see the module)."""
    s, nozzle, _ = _jet("along-x", size, parcels, arch)
    m0 = s.total_mass()
    x0, z0 = nozzle[0], nozzle[2]
    # the first JUDGED_M of the path along the parabola, from the nozzle's disc on
    xs = np.linspace(0.0, 0.12, 2401)
    path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(parabola_z_m(xs, z0))))])
    x_end = float(np.interp(JUDGED_M, path, xs))
    along = np.arange(NEAR_M, x_end, 2 * VOXEL_M)
    lines = []
    for _ in _frames(s, size):
        vox = _voxels(_surface(s))
        occ = vox.occupancy & ((vox.origin_m[2] + np.arange(vox.occupancy.shape[2]) * vox.pitch_m)
                               > POOL_LAYER_M)[None, None, :]
        x = vox.origin_m[0] + np.arange(occ.shape[0]) * vox.pitch_m
        z = vox.origin_m[2] + np.arange(occ.shape[2]) * vox.pitch_m
        count = occ.sum(axis=(1, 2))
        zsum = (occ.sum(axis=1) * z[None, :]).sum(axis=1)
        centre = np.where(count > 0, zsum / np.maximum(count, 1), np.nan)
        lines.append(np.interp(x0 + along, x, centre))
    line = np.nanmean(np.array(lines), axis=0)
    want = parabola_z_m(along, z0)
    dev_cells = np.abs(line - want) / s.units.dx_m
    return {"x_m": along, "centre_z_m": line, "parabola_z_m": want,
            "centre_max_abs_dev_cells": float(np.nanmax(dev_cells)) if np.isfinite(dev_cells).any()
            else math.inf, "centre_covered": float(np.isfinite(line).mean()),
            "mass_drift": _mass_drift(s, m0), "steps": s.steps, "dx_m": s.units.dx_m}


def run(out: Path, size: str, arch: str):
    """The four runs (two jets, with and without parcels): figures, meta, CSV and a plot."""
    runs = {(jet, p): (vertical if jet == "vertical" else horizontal)(size, p, arch)
            for jet in ("vertical", "horizontal") for p in (False, True)}
    figures = {}
    for (jet, p), r in runs.items():
        tag = f"{jet}_{'parcels' if p else 'grid'}"
        for k, v in r.items():
            if np.isscalar(v) and k not in ("dx_m", "flow_radius_m"):
                figures[f"{tag}_{k}"] = v
    for p in (False, True):
        tag = "parcels" if p else "grid"
        v, h = runs[("vertical", p)], runs[("horizontal", p)]
        write_csv(out / f"radius_{tag}.csv", ["depth_m", "radius_m", "continuity_radius_m"],
                   zip(v["depth_m"].tolist(), v["radius_m"].tolist(), v["continuity_radius_m"].tolist(),
                       strict=True))
        write_csv(out / f"centre_line_{tag}.csv", ["x_m", "centre_z_m", "parabola_z_m"],
                   zip(h["x_m"].tolist(), h["centre_z_m"].tolist(), h["parabola_z_m"].tolist(), strict=True))
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    _panel(ax[0], runs, "vertical", ("depth_m", "radius_m", "continuity_radius_m"), (100, 1e3),
           ("below the nozzle [cm]", "radius [mm]", "continuity"))
    _panel(ax[1], runs, "horizontal", ("x_m", "centre_z_m", "parabola_z_m"), (100, 100),
           ("from the nozzle [cm]", "centre line height [cm]", "parabola"))
    fig.tight_layout()
    fig.savefig(Path(out) / "falling_jet.png", dpi=120)
    plt.close(fig)
    meta = {"v0_m_s": V0_M_S, "r0_m": R0_M, "judged_m": JUDGED_M, "voxel_m": VOXEL_M,
            "dx_m": runs[("vertical", True)]["dx_m"], "flow_radius_m": runs[("vertical", True)]["flow_radius_m"],
            "fps": FPS}
    return figures, meta


def _panel(ax, runs: dict, jet: str, keys: tuple, scale: tuple, labels: tuple) -> None:
    """One jet's measured curves with and without parcels against its theory."""
    x, y, theory = keys
    ref = runs[(jet, True)]
    ax.plot(ref[x] * scale[0], ref[theory] * scale[1], "k-", lw=0.8, label=labels[2])
    for p, style in ((False, "s"), (True, "o")):
        r = runs[(jet, p)]
        ax.plot(r[x] * scale[0], r[y] * scale[1], style, ms=3, mfc="none",
                label=f"{'with' if p else 'without'} parcels")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(f"{jet} jet", fontsize=9)
    ax.legend(fontsize=8)
