"""The pour scene as in the paper: the target on the table, the pourer above and beside it.

World frame: metres, z up, the table top is z = 0 (the floor of the solver's domain).
The target stands centred at the origin. The pourer stands upright with its base
``CLEARANCE_M`` above the target's top, its lip's outer edge (facing +x, the target) over
the target's inside, ``PIVOT_INSET`` of the target's inner radius in from its near rim;
it turns about the horizontal y axis through that edge. The domain is the box that holds
the target, the pourer swept over its whole trajectory and some table around, plus a
margin of cells, with every side a whole number of cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pourgen.geometry import Container, load_container
from pourgen.sim.trajectories import PourMotion, get_trajectory, tilt_pose
from pourgen.variants import Variant

CLEARANCE_M = 0.015  # gap between the target's top and the upright pourer's base
PIVOT_INSET = 0.5  # lip edge this fraction of the target's inner radius in from its rim
TABLE_MARGIN_M = 0.02  # table around the target's footprint, for spilled liquid
MARGIN_CELLS = 2  # free cells between anything and the domain's walls (not below)
SPILL_LAYER_CELLS = 2.5  # liquid this close to the table, outside the containers, is spilled


@dataclass(frozen=True, eq=False)
class PourScene:
    """One variant laid out in the world.

    pourer, target: containers (body frames as in ``pourgen.geometry``).
    motion: the pourer's trajectory about its pivot; target_pose: (4, 4) body -> world.
    fill_fraction: share of the pourer's cavity filled at t = 0.
    domain_lo_m, domain_hi_m: (3,) the solver's box (lo[2] = 0, the table).
    dx_m: cell edge the domain was snapped to.
    """

    variant: Variant
    pourer: Container
    target: Container
    motion: PourMotion
    target_pose: np.ndarray
    fill_fraction: float
    domain_lo_m: np.ndarray
    domain_hi_m: np.ndarray
    dx_m: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in np.rint((self.domain_hi_m - self.domain_lo_m) / self.dx_m))

    @property
    def free_fall_height_m(self) -> float:
        """From the pivot (where liquid leaves) down to the table: bounds the liquid's speed."""
        return float(self.motion.pivot_m[2])

    def pourer_pose(self, t_s: float) -> np.ndarray:
        return self.motion.pose(t_s)

    def cell_centres(self) -> np.ndarray:
        """(nx * ny * nz, 3) world cell centres, C order of (i, j, k)."""
        axes = [self.domain_lo_m[a] + (np.arange(n) + 0.5) * self.dx_m for a, n in enumerate(self.shape)]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grid], axis=1)

    def cavity_mask(self, container: Container, pose: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """(nx, ny, nz) bool: cells whose centre lies in ``container``'s cavity at ``pose``."""
        body = (centres - pose[:3, 3]) @ pose[:3, :3]  # R^T (x - t), row-wise
        return container.cavity.contains(body).reshape(self.shape)

    def spill_mask(self, centres: np.ndarray) -> np.ndarray:
        """(nx, ny, nz) bool: the layer of cells on the table where spilled liquid lies."""
        return (centres[:, 2] < SPILL_LAYER_CELLS * self.dx_m).reshape(self.shape)

    def initial_liquid(self, solid: np.ndarray) -> tuple[np.ndarray, float]:
        """The liquid at t = 0 as whole cells, and the level it stands at (body frame, m).

        solid: (nx, ny, nz) bool cells the obstacles cover. The liquid is the free cavity
        cells below the cell-layer boundary whose volume comes closest to
        ``fill_fraction`` of all free cavity cells: the share of what the voxelised
        pourer holds, so that "90 % full" stands as close under the rim on a coarse grid
        as on a fine one (the volume itself converges to the share of the true cavity).
        """
        centres = self.cell_centres()
        pose = self.pourer_pose(0.0)
        cavity = self.cavity_mask(self.pourer, pose, centres) & ~solid
        per_layer = cavity.sum(axis=(0, 1)).astype(np.float64)
        cum = np.concatenate([[0.0], np.cumsum(per_layer)])
        top = int(np.argmin(np.abs(cum - self.fill_fraction * cum[-1])))  # liquid in layers [0, top)
        mask = cavity.copy()
        mask[:, :, top:] = False
        level_world = self.domain_lo_m[2] + top * self.dx_m
        return mask, float(level_world - pose[2, 3])


def _swept_bounds(container: Container, motion: PourMotion, max_tilt_deg: float) -> np.ndarray:
    """(2, 3) world bounds of the container's vertices over tilts 0..max_tilt_deg."""
    hull = container.mesh.convex_hull.vertices
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for tilt in np.linspace(0.0, max_tilt_deg, int(np.ceil(max_tilt_deg)) + 1):
        pose = tilt_pose(tilt, np.array(motion.lip_body_m), np.array(motion.pivot_m))
        v = hull @ pose[:3, :3].T + pose[:3, 3]
        lo, hi = np.minimum(lo, v.min(0)), np.maximum(hi, v.max(0))
    return np.stack([lo, hi])


def build_scene(
    variant: Variant,
    dx_m: float,
    pourer: Container | None = None,
    target: Container | None = None,
    min_cells: tuple[int, int, int] | None = None,
) -> PourScene:
    """Lay out ``variant`` on a grid of cell edge dx_m (containers default to its built-ins).

    min_cells: grow the domain to at least this many cells per axis (about its centre in
    x and y, upward in z), e.g. to give several scenes one grid shape.
    """
    pourer = pourer or load_container(variant.pourer, "pourer")
    target = target or load_container(variant.target, "target")
    trajectory = get_trajectory(variant.trajectory)
    t_lo, t_hi = target.mesh.bounds
    rim_r = target.inner_radius_m
    pivot = np.array([
        -(1.0 - PIVOT_INSET) * rim_r,
        0.0,
        t_hi[2] + CLEARANCE_M + pourer.lip_m[2],
    ])
    motion = PourMotion(trajectory, tuple(float(v) for v in pourer.lip_m), tuple(float(v) for v in pivot))
    peak = max(trajectory.tilt_deg(t) for t in (trajectory.rise_s, trajectory.hold_until_s))
    swept = _swept_bounds(pourer, motion, peak)
    lo = np.minimum(swept[0], t_lo - [TABLE_MARGIN_M, TABLE_MARGIN_M, 0.0])
    hi = np.maximum(swept[1], t_hi + [TABLE_MARGIN_M, TABLE_MARGIN_M, 0.0])
    margin = MARGIN_CELLS * dx_m
    lo, hi = lo - margin, hi + margin
    lo[2] = 0.0  # the domain's floor is the table
    cells = np.ceil((hi - lo) / dx_m - 1e-9)
    if min_cells is not None:
        cells = np.maximum(cells, np.asarray(min_cells, dtype=np.float64))
    centre = 0.5 * (lo + hi)
    lo_snapped = centre - 0.5 * cells * dx_m
    lo_snapped[2] = 0.0
    hi_snapped = lo_snapped + cells * dx_m
    return PourScene(
        variant=variant, pourer=pourer, target=target, motion=motion, target_pose=np.eye(4),
        fill_fraction=float(variant.fill), domain_lo_m=lo_snapped, domain_hi_m=hi_snapped, dx_m=float(dx_m),
    )
