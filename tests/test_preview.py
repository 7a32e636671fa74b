"""The simulation preview: a shaded mp4 (or PNG sheet) drawn from a record's meshes."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from pourgen.errors import UserError
from pourgen.geometry import load_container
from pourgen.preview import HEIGHT, WIDTH, preview_simulation
from pourgen.records import write_json, write_meta, write_volumes_csv
from pourgen.records.ply import write_mesh_ply
from pourgen.sim.trajectories import tilt_pose

FRAMES = 4


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A small hand-made SimulationRecord: a cup tipping over a bowl, a drop of liquid falling."""
    root = tmp_path_factory.mktemp("sims") / "cup-bowl-f60-slow"
    cup, bowl = load_container("cup", "pourer"), load_container("bowl", "target")
    write_mesh_ply(root / "containers" / "pourer.ply", cup.mesh)
    write_mesh_ply(root / "containers" / "target.ply", bowl.mesh)
    pivot = np.array([-0.05, 0.0, 0.19])
    poses = {"pourer": [tilt_pose(20.0 * k, cup.lip_m, pivot).tolist() for k in range(FRAMES)],
             "target": [np.eye(4).tolist()] * FRAMES}
    write_json(root / "poses.json", poses)
    for k in range(FRAMES):
        drop = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
        drop.apply_translation([-0.04, 0.0, 0.17 - 0.03 * k])
        mesh = drop if k else trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
        write_mesh_ply(root / "liquid" / f"{k:05d}.ply", mesh)
    write_volumes_csv(root / "volumes.csv", [(k, k / 30, 1e-4, 0.0, 0.0, 0.0) for k in range(FRAMES)])
    write_meta(root, {"sim_id": root.name, "fps": 30, "frames": FRAMES, "containers": ["pourer", "target"],
                      "domain_lo_m": [-0.2, -0.12, 0.0], "domain_hi_m": [0.12, 0.12, 0.3]})
    return root


def test_mp4_has_every_frame_at_full_size(record, tmp_path):
    out = preview_simulation(record, tmp_path / "p.mp4")
    frames = np.stack(list(iio.imiter(out)))
    assert frames.shape == (FRAMES, HEIGHT, WIDTH, 3)  # no macro-block padding
    # something is drawn: the frames are not blank, and they change as the cup tips
    assert frames.std() > 10
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1


def test_liquid_is_drawn_blue(record, tmp_path):
    out = preview_simulation(record, tmp_path / "sheet.png")
    sheet = iio.imread(out)
    assert sheet.shape == (HEIGHT, 4 * WIDTH, 3)  # 4 frames in one row
    first, second = sheet[:, :WIDTH].astype(int), sheet[:, WIDTH : 2 * WIDTH].astype(int)

    def blue(img):
        return ((img[..., 2] > img[..., 0] + 40) & (img[..., 2] > img[..., 1] + 20)).sum()

    assert blue(first) < 20 < blue(second)  # frame 0 is dry, frame 1 has the drop


def test_bad_output_name_is_a_user_error(record, tmp_path):
    with pytest.raises(UserError, match="mp4"):
        preview_simulation(record, tmp_path / "p.gif")
