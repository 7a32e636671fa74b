"""Obstacle voxelisation: volumes, open cavities, and placement at a pose."""

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
from pourgen.sim.voxelize import body_grid, occupancy_at_pose  # noqa: E402


def test_closed_meshes_voxelise_to_their_volume():
    """Voxel centres inside the mesh: the volume comes out within 2 % at 25 voxels across."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    g = body_grid(sphere, 0.004)
    assert g.occupancy.sum() * 0.004**3 == pytest.approx(sphere.volume, rel=0.02)
    box = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    g = body_grid(box, 0.002)
    assert g.occupancy.sum() * 0.002**3 == pytest.approx(0.1 * 0.06 * 0.04, rel=0.02)


def test_open_cavity_stays_empty_and_overlaps_stay_solid():
    floor = trimesh.creation.box(extents=(0.05, 0.05, 0.01))
    wall = trimesh.creation.box(extents=(0.01, 0.05, 0.05),
                                transform=trimesh.transformations.translation_matrix((0.02, 0, 0.02)))
    cup = trimesh.util.concatenate([floor, wall])  # the parts overlap at the corner
    g = body_grid(cup, 0.0025)
    origin, p = g.origin_m, g.pitch_m

    def solid_at(point):
        idx = np.floor((np.asarray(point) - origin) / p + 0.5).astype(int)
        return bool(g.occupancy[tuple(idx)])

    assert solid_at((0.0, 0.0, 0.0))  # floor
    assert solid_at((0.02, 0.0, 0.0))  # the overlap of floor and wall
    assert solid_at((0.02, 0.0, 0.03))  # wall
    assert not solid_at((0.0, 0.0, 0.02))  # above the floor, beside the wall: open


def test_occupancy_at_pose_places_the_body():
    box = trimesh.creation.box(extents=(0.02, 0.01, 0.01))
    g = body_grid(box, 0.001)
    shape, dx = (20, 20, 20), 0.005
    pose = trimesh.transformations.translation_matrix((0.05, 0.05, 0.05))
    occ = occupancy_at_pose(g, pose, shape, (0, 0, 0), dx)
    assert occ.sum() == 4 * 2 * 2
    idx = np.argwhere(occ)
    assert idx.min(axis=0).tolist() == [8, 9, 9] and idx.max(axis=0).tolist() == [11, 10, 10]
    # turned 90 degrees about z: the long side now runs along y
    turned = pose @ trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1))
    idx = np.argwhere(occupancy_at_pose(g, turned, shape, (0, 0, 0), dx))
    assert (idx.max(axis=0) - idx.min(axis=0)).tolist() == [1, 3, 1]
