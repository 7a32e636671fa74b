"""Moving obstacles: a cup carried and tilted keeps its liquid; a paddle conserves mass."""

import math

import numpy as np
import pytest

from pourgen.units import Units

solver = pytest.importorskip("pourgen.sim.solver")
trimesh = pytest.importorskip("trimesh")

# The free-surface scenes here share one grid (28 x 14 x 20 cells of 5 mm; the layout
# comparison aside): taichi compiles the kernels per field shape, and solvers of a shape
# used before in the process reuse its fields and compiled kernels.
DOMAIN = (0.14, 0.07, 0.1)  # m
CELLS = 28  # 5 mm cells
WALL = 0.0125  # 2.5 cells: stays watertight on the lattice when tilted
INNER = (0.03, 0.03, 0.035)  # cup cavity, m


def _box(extents, centre):
    return trimesh.creation.box(extents=extents,
                                transform=trimesh.transformations.translation_matrix(centre))


def _cup():
    """An open-top box cup in its body frame: cavity centred on x = y = 0, floor at z = 0."""
    ix, iy, iz = INNER
    ox, oy = ix + 2 * WALL, iy + 2 * WALL
    parts = [
        _box((ox, oy, WALL), (0, 0, -WALL / 2)),  # floor
        _box((WALL, oy, iz), (-(ix + WALL) / 2, 0, iz / 2)),
        _box((WALL, oy, iz), ((ix + WALL) / 2, 0, iz / 2)),
        _box((ix, WALL, iz), (0, -(iy + WALL) / 2, iz / 2)),
        _box((ix, WALL, iz), (0, (iy + WALL) / 2, iz / 2)),
    ]
    return trimesh.util.concatenate(parts)


def _pose(x, z, tilt_rad):
    """Cup at (x, DOMAIN_y / 2, z), tilted about the y axis through its floor centre."""
    rot = trimesh.transformations.rotation_matrix(tilt_rad, (0, 1, 0))
    return trimesh.transformations.translation_matrix((x, DOMAIN[1] / 2, z)) @ rot


def _cavity_mask(s, pose):
    """Cells whose centre lies in the cup's cavity (below the rim) at ``pose``."""
    nx, ny, nz = s.shape
    dx = s.units.dx_m
    g = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) * dx for n in (nx, ny, nz)],
                             indexing="ij"), axis=-1).reshape(-1, 3)
    body = (g - pose[:3, 3]) @ pose[:3, :3]
    ix, iy, iz = INNER
    inside = ((np.abs(body[:, 0]) < ix / 2) & (np.abs(body[:, 1]) < iy / 2)
              & (body[:, 2] > 0) & (body[:, 2] < iz))
    return inside.reshape(nx, ny, nz)


def _centroid(s):
    """(3,) mass centroid of the liquid, world metres."""
    m = s.mass_field().astype(np.float64)
    out = []
    for axis in range(3):
        other = tuple(a for a in range(3) if a != axis)
        c = (np.arange(s.shape[axis]) + 0.5) * s.units.dx_m
        out.append((m.sum(axis=other) * c).sum() / m.sum())
    return np.array(out)


def test_carried_and_tilted_cup_keeps_its_liquid():
    """The cup moves 2 cm sideways and tilts by 20 degrees in 0.25 s (under 0.2 cells a
    step), liquid half-way up its cavity. Mass is exact up to float32 rounding (cells the
    wall covers hand their mass to neighbours or hold it in the wall, never drop it):
    1e-5 relative. At least 97 % of the liquid is in the cavity at the end (the tilt
    leaves 5 mm of freeboard; a few per cent are wall-adjacent cells whose centres fall
    just outside the ideal cavity), and its centroid moved with the cup: within a cell of
    where the cup's motion carries it (re-levelling in the tilted cup shifts it ~1.6 mm)."""
    units = Units.from_resolution(DOMAIN, CELLS, max_speed_m_s=0.5)
    s = solver.FreeSurfaceLBM(units, arch="cpu")
    x0, z0 = 0.05, 0.02
    start = _pose(x0, z0, 0.0)
    s.add_moving_obstacle("cup", _cup(), start)
    fill = _cavity_mask(s, start) & (
        (np.arange(s.shape[2]) + 0.5)[None, None, :] * units.dx_m < z0 + INNER[2] / 2)
    s.add_liquid_mask(fill)
    m0 = s.total_mass()
    in0 = s.liquid_volume_in_mask(_cavity_mask(s, start))
    assert in0 == pytest.approx(s.liquid_volume_m3(), rel=1e-6)
    c0 = _centroid(s)
    duration, shift, tilt = 0.25, 0.02, math.radians(20)
    steps = units.steps_for(duration)
    for n in range(1, steps + 1):
        a = n / steps
        s.step(1)
        s.set_obstacle_pose("cup", _pose(x0 + shift * a, z0, tilt * a),
                            linear_velocity_m_s=(shift / duration, 0, 0),
                            angular_velocity_rad_s=(0, tilt / duration, 0),
                            pivot_m=(x0 + shift * a, DOMAIN[1] / 2, z0))
    for _ in range(steps // 2):  # let it settle in the tilted cup
        s.step(1)
    end = _pose(x0 + shift, z0, tilt)
    assert abs(s.total_mass() - m0) / m0 < 1e-5
    assert s.liquid_volume_in_mask(_cavity_mask(s, end)) > 0.97 * s.liquid_volume_m3()
    carried = end[:3, :3] @ (start[:3, :3].T @ (c0 - start[:3, 3])) + end[:3, 3]
    assert np.abs(_centroid(s) - carried).max() < units.dx_m
    assert s.obstacle_mask("cup").sum() > 0


#: a narrow tank for the layout comparison: two layouts agree in every flag only while no
#: float32 rounding difference tips an interface conversion, which the few interface cells
#: of a small tank keep unlikely over its 60 steps
NARROW = ((0.12, 0.03, 0.06), 24)


def _paddle_scene(loop3d=None, soa=None, tank=(DOMAIN, CELLS)):
    """A paddle across the whole tank width, standing in water 3 cm deep."""
    domain, cells = tank
    units = Units.from_resolution(domain, cells, max_speed_m_s=0.5)
    s = solver.FreeSurfaceLBM(units, arch="cpu", loop3d=loop3d, soa=soa)
    paddle = trimesh.creation.box(extents=(0.0125, domain[1] + 0.02, 0.05))
    s.add_moving_obstacle("paddle", paddle, trimesh.transformations.translation_matrix(
        (0.02, domain[1] / 2, 0.035)))
    s.add_liquid_box((0, 0, 0), (domain[0], domain[1], 0.03))
    return s


def _push(s, steps, speed=0.15):
    y = s.shape[1] * s.units.dx_m / 2
    for _ in range(steps):
        s.step(1)
        x = 0.02 + speed * s.time_s
        # velocities derived from the previous pose and the steps since
        s.set_obstacle_pose("paddle", trimesh.transformations.translation_matrix((x, y, 0.035)))


def test_paddle_through_still_water_conserves_mass():
    """A paddle across the whole tank width is pushed 4 cm through the water at 0.15 m/s.
    Every covered cell's mass goes to its liquid neighbours (or is held in the wall until
    it can), so the total stays within 1e-5 relative (float32 rounding), and the water
    piles up in front of the paddle."""
    s = _paddle_scene()
    m0 = s.total_mass()
    steps = s.units.steps_for(0.04 / 0.15)
    _push(s, steps)
    assert abs(s.total_mass() - m0) / m0 < 1e-5
    fill = s.fill_fraction()
    height = fill.sum(axis=2).mean(axis=1) * s.units.dx_m  # (nx,) liquid height per column
    px = int((0.02 + 0.04) / s.units.dx_m)
    assert height[px + 2: px + 5].mean() > height[: px - 3].mean() + s.units.dx_m


def test_moving_obstacle_resume_is_bit_identical():
    """A run resumed from a checkpoint in a new solver ends bit-identical to the run that
    went on (the new solver takes over the first one's fields and compiled kernels)."""
    a = _paddle_scene()
    _push(a, 40)
    saved = {k: np.copy(v) for k, v in a.state_dict().items()}
    _push(a, 30)
    da = {k: np.copy(v) for k, v in a.state_dict().items()}
    del a
    b = _paddle_scene()
    b.load_state_dict(saved)
    _push(b, 30)
    db = b.state_dict()
    assert not np.array_equal(da["flag"], saved["flag"]), "the surface moved"
    for key in da:
        assert np.array_equal(da[key], db[key]), key


def test_gpu_layout_and_cpu_layout_agree():
    """The GPU's layout (a thread per cell, distributions direction-major), run on the
    CPU, against the CPU's (a thread per column, cell-major): a paddle making waves for 60
    steps, interface conversions included. The compiler schedules the float32 arithmetic
    of the two differently (last-bit differences from the first step), so they agree to
    rounding, and in every flag."""
    a = _paddle_scene(loop3d=False, soa=False, tank=NARROW)
    b = _paddle_scene(loop3d=True, soa=True, tank=NARROW)
    assert (a.loop3d, a.soa, b.loop3d, b.soa) == (False, False, True, True)
    flag0 = a.state_dict()["flag"]
    _push(a, 60)
    _push(b, 60)
    da, db = a.state_dict(), b.state_dict()
    assert not np.array_equal(da["flag"], flag0), "the surface moved"
    assert np.array_equal(da["flag"], db["flag"]) and np.array_equal(da["obst"], db["obst"])
    for key in ("f", "mass", "rho", "phi"):
        np.testing.assert_allclose(db[key], da[key], rtol=0, atol=2e-5, err_msg=key)
    assert b.total_mass() == pytest.approx(a.total_mass(), rel=1e-7)


def test_moving_wall_drives_couette_flow_at_its_speed_in_dense_liquid():
    """A lid sliding at U over liquid of density 1.5 (lattice; deep liquid is denser by its
    hydrostatic compression) drives the linear Couette profile u(z) = U z / H between it and
    the floor. The lid hands momentum to the liquid through the moving-wall bounce-back,
    2 w rho_w (c . U) / c_s^2: without the wall density rho_w the liquid would see a lid at
    U / rho, a third slower here. Steady after five diffusion times H^2 / nu."""
    nz, lid = 10, 2
    height = nz - lid  # liquid cells between the floor (the grid's wall) and the lid
    units = Units(dx_m=1e-3, dt_s=1e-3, shape=(4, 4, nz), viscosity_m2_s=1e-4, gravity_m_s2=0.0)
    assert units.tau == pytest.approx(0.8)
    s = solver.FreeSurfaceLBM(units, arch="cpu", free_surface=False,
                              periodic=(True, True, False), smagorinsky=0.0)
    dx = units.dx_m
    plate = trimesh.creation.box(extents=(0.02, 0.02, (lid + 0.4) * dx))
    pose = trimesh.transformations.translation_matrix((0.002, 0.002, (height + 1.2) * dx))
    s.add_moving_obstacle("lid", plate, pose)
    state = s.state_dict()
    assert s.obstacle_mask("lid").sum() == 4 * 4 * lid
    rho0 = 1.5
    state["f"] = state["f"] * np.float32(rho0)
    state["rho"] = state["rho"] * np.float32(rho0)
    s.load_state_dict(state)
    speed = units.to_si_velocity(0.05)
    s.set_obstacle_pose("lid", pose, linear_velocity_m_s=(speed, 0.0, 0.0))
    s.step(int(5 * height**2 / units.nu_lattice))
    # still that dense (float32 rounding of the steady flow repeats every step: 1.4e-5)
    assert s.density()[:, :, :height] == pytest.approx(rho0, rel=1e-4)
    u = s.velocity_m_s()[0, 0, :height, 0]  # the same in every column
    expected = speed * (np.arange(height) + 0.5) / height  # walls halfway between cells
    np.testing.assert_allclose(u, expected, rtol=0.01)


@pytest.mark.slow
def tipping_cup(**solver_args):
    """The cup 60 % full, to be tipped about its rim: (solver, pose(theta)), the solver
    built with ``solver_args``."""
    units = Units.from_resolution(DOMAIN, CELLS, max_speed_m_s=1.0)
    s = solver.FreeSurfaceLBM(units, arch="cpu", **solver_args)
    # cavity centre and inner floor at 4 cm: the rim's top is 2.5 cm under the grid's top
    # and 7.25 cm from the wall the liquid pours towards
    centre, floor = 0.04, 0.04
    rim = np.array([centre + INNER[0] / 2 + WALL, DOMAIN[1] / 2, floor + INNER[2]])
    base = trimesh.transformations.translation_matrix((centre, DOMAIN[1] / 2, floor))

    def pose(theta):
        return trimesh.transformations.rotation_matrix(theta, (0, 1, 0), point=rim) @ base

    s.add_moving_obstacle("cup", _cup(), pose(0.0))
    z = (np.arange(s.shape[2]) + 0.5) * units.dx_m
    s.add_liquid_mask(_cavity_mask(s, pose(0.0)) & (z < floor + 0.6 * INNER[2])[None, None, :])
    return s, pose


def test_pouring_out_stays_stable_and_conserves_mass():
    """The cup is tipped 90 degrees about its rim in 0.6 s and held: the liquid pours out,
    breaks into a stream and droplets, and lands. Droplets cut off from all liquid (they
    could never move on the lattice) turn into hidden gas-cell mass, cells running away
    under gravity are capped at lattice speed 0.25, so nothing blows up, and the total
    mass stays within 1e-5 relative (float32 rounding)."""
    s, pose = tipping_cup()
    units = s.units
    m0 = s.total_mass()
    rate = math.radians(90) / 0.6
    for _ in range(units.steps_for(0.9)):
        s.step(1)
        s.set_obstacle_pose("cup", pose(min(rate * s.time_s, math.radians(90))))
    assert abs(s.total_mass() - m0) / m0 < 1e-5
    inside = s.liquid_volume_in_mask(_cavity_mask(s, pose(math.radians(90))))
    assert inside < 0.6 * s.liquid_volume_m3()  # most of it has poured out
    speed = np.linalg.norm(s.velocity_m_s(), axis=-1)
    assert np.isfinite(speed).all() and speed.max() <= units.to_si_velocity(0.25) * 1.01
