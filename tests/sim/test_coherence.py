"""Stream coherence and region volumes of liquid meshes: pieces in the air, volume where."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from pourgen.config import SimConfig
from pourgen.geometry import load_container
from pourgen.sim import coherence as C
from pourgen.sim.pour import Preset, simulate_variant
from pourgen.sim.trajectories import tilt_pose


def _sphere(centre, radius):
    m = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    m.apply_translation(centre)
    return m


def _union(*meshes):
    return trimesh.util.concatenate(meshes)


def test_pieces_and_largest_share_of_droplets_in_the_air():
    # radii 12, 6 and 1.5 mm: volumes 1728 : 216 : 3.4, the last under 1 % (mist)
    mesh = _union(_sphere([0.0, 0.0, 0.1], 0.012), _sphere([0.05, 0.0, 0.1], 0.006),
                  _sphere([0.0, 0.05, 0.1], 0.0015))
    c = C.coherence(C.fill_mesh(mesh), [], floor_z_m=0.0)
    assert c.pieces == 2
    assert c.largest_share == pytest.approx(1728 / (1728 + 216 + 3.4), abs=0.02)
    assert c.airborne_m3 == pytest.approx(mesh.volume, rel=0.05)
    # the same liquid joined by a bridge is one piece
    bridge = trimesh.creation.cylinder(radius=0.003, segment=[[0.0, 0.0, 0.1], [0.05, 0.0, 0.1]])
    joined = C.coherence(C.fill_mesh(_union(mesh, bridge)), [], floor_z_m=0.0)
    assert joined.pieces == 1 and joined.largest_share > 0.99


def test_liquid_in_a_container_or_on_the_table_is_not_airborne():
    cup = load_container("cup", "pourer")
    body = C.Body.from_meshes(cup.cavity, cup.mesh)
    pose = tilt_pose(60.0, np.asarray(cup.lip_m), np.array([0.0, 0.0, 0.2]))
    inside = (pose @ np.array([0.0, 0.0, 0.03, 1.0]))[:3]  # 3 cm above the cup's base, inside it
    drop = _sphere(inside, 0.008)
    assert C.coherence(C.fill_mesh(drop), [(body, pose)], floor_z_m=0.0).pieces == 0
    moved = pose.copy()
    moved[:3, 3] += [0.3, 0.0, 0.0]  # the cup elsewhere: the same drop flies
    flying = C.coherence(C.fill_mesh(drop), [(body, moved)], floor_z_m=0.0)
    assert flying.pieces == 1 and flying.largest_share == 1.0
    puddle = _sphere([0.0, 0.0, 0.004], 0.006)  # mostly under a 1 cm spill layer
    below = C.coherence(C.fill_mesh(puddle), [], floor_z_m=0.01)
    assert below.airborne_m3 < 0.1 * puddle.volume
    empty = C.coherence(C.fill_mesh(trimesh.Trimesh()), [], floor_z_m=0.0)
    assert empty.pieces == 0 and math.isnan(empty.largest_share)


def test_region_volumes_follow_the_cells_their_voxels_fall_in():
    dx, origin = 0.01, np.zeros(3)
    shape = (10, 10, 10)
    left = np.zeros(shape, dtype=bool)
    left[:5] = True
    solid = np.zeros(shape, dtype=bool)
    solid[:, :, :2] = True  # cells below z = 2 cm are left out of every region
    def cap(r, h):  # volume of a sphere's cap of height h
        return np.pi * h * h * (3 * r - h) / 3

    # centres 1 mm and 0.5 mm off the cell faces put those faces between voxel centres
    ball = _sphere([0.051, 0.05, 0.05], 0.02)  # x = 5 cm cuts a cap 19 mm high off it
    vols = C.region_volumes(C.fill_mesh(ball), {"left": left, "right": ~left}, origin, dx, exclude=solid)
    assert vols["left"] == pytest.approx(cap(0.02, 0.019), rel=0.05)
    assert vols["left"] + vols["right"] == pytest.approx(ball.volume, rel=0.03)
    low = C.region_volumes(C.fill_mesh(_sphere([0.05, 0.05, 0.0205], 0.015)), {"all": np.ones(shape, bool)},
                           origin, dx, exclude=solid)
    assert low["all"] == pytest.approx(cap(0.015, 0.0145), rel=0.05)  # what lies above z = 2 cm


def test_summary_takes_medians_over_frames_with_liquid_in_flight():
    frames = [C.Coherence(0, math.nan, 0.0), C.Coherence(5, 0.3, 1e-6), C.Coherence(1, 1.0, 1e-6),
              C.Coherence(2, 0.8, 1e-6), C.Coherence(9, 0.2, 1e-7)]
    s = C.summary(frames, np.array([0.0, 0.05, 0.1, 0.03, 0.01]))  # the last: 1 % in flight, not judged
    assert s["frames_judged"] == 3 and s["median_pieces"] == 2 and s["max_pieces"] == 5
    assert s["median_largest_share"] == pytest.approx(0.8)
    assert s["pieces"] == [0, 5, 1, 2, 9] and s["largest_share"][0] is None
    json.dumps(s, allow_nan=False)
    none = C.summary(frames[:1], np.array([0.0]))
    assert none["frames_judged"] == 0 and none["median_pieces"] is None


def test_a_pour_record_carries_its_coherence(tmp_path):
    tiny = Preset("tiny", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1, wall_margin_cells=0.4)
    path = simulate_variant("cup-bowl-f90-fast", tmp_path, SimConfig(arch="cpu", duration_s=0.1), preset=tiny,
                            progress=False)
    meta = json.loads((path / "meta.json").read_text())
    coh = meta["coherence"]
    assert len(coh["pieces"]) == meta["frames"] == 3
    assert coh["pieces"] == [0, 0, 0]  # all liquid still in the upright cup
    assert C.record_coherence(path) == coh  # the same from the record on disk
