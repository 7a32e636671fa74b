"""simulate_variant: SimulationRecords on disk, every variant runs, resume is byte-identical."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import trimesh

from pourgen.config import SimConfig, to_dict
from pourgen.errors import UserError
from pourgen.records import SimulationRecord
from pourgen.records.ply import read_parcels_ply
from pourgen.sim import pour
from pourgen.sim.checkpoint import CHECKPOINT_DIR, CHECKPOINT_NAME
from pourgen.sim.pour import Preset, simulate_variant
from pourgen.sim.scene import build_scene
from pourgen.variants import VARIANTS

# a grid coarser than any preset (12.8 mm cells), for runs that only check plumbing
TINY = Preset("tiny", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1, wall_margin_cells=0.4)


def sim(variant_id, out, preset=TINY, min_cells=None, seed=0, **config):
    """simulate_variant on the CPU, quietly; ``preset`` a name or a Preset, ``config``
    the other SimConfig values."""
    grid = preset if isinstance(preset, Preset) else None
    cfg = SimConfig(arch="cpu", **({} if grid else {"preset": preset}), **config)
    return simulate_variant(variant_id, out, cfg, preset=grid, min_cells=min_cells, seed=seed,
                            progress=False)


def _volumes(path):
    with open(path / "volumes.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def test_record_layout_matches_the_contract(tmp_path):
    path = sim("mug-dog-dish-f90-fast", tmp_path, duration_s=0.1, seed=7)
    assert path == tmp_path / "mug-dog-dish-f90-fast"
    rec = SimulationRecord.open(path)
    meta = rec.meta
    assert rec.frames == 3 and meta["fps"] == 30 and meta["duration_s"] == pytest.approx(0.1)
    for key in ("variant", "preset", "resolution", "units", "dt_s", "pourer_inner_radius_m",
                "pourer_inner_height_m", "pourer_fill_height_m", "wall_time_s", "mass_drift",
                "containers", "version", "seed", "sim_id"):
        assert key in meta, key
    assert meta["variant"]["trajectory"] == "fast" and meta["variant"]["fill"] == 0.9
    assert meta["seed"] == 7, "the seed it was given, not a constant"
    assert meta["config"] == {**to_dict(SimConfig(arch="cpu", duration_s=0.1)), "preset": "tiny"}
    assert meta["resolution"] == meta["units"]["shape"]
    assert meta["steps_per_frame"] * meta["dt_s"] == pytest.approx(1 / 30)
    poses = rec.poses()
    assert set(poses) == {"pourer", "target"} and len(poses["pourer"]) == 3
    assert np.allclose(poses["target"][2], np.eye(4))
    for name in ("pourer", "target"):
        m = trimesh.load(rec.container_path(name))
        assert m.is_watertight
    # frame 0 holds all the liquid in the pourer, as a closed surface inside its cavity
    liquid = trimesh.load(rec.liquid_path(0))
    assert liquid.is_watertight and liquid.volume > 0
    vols = rec.volumes()
    assert [r["frame"] for r in vols] == [0, 1, 2]
    v0 = meta["initial_volume_m3"]
    assert vols[0]["pourer_m3"] == pytest.approx(v0, rel=1e-6)
    for row in vols:
        total = row["pourer_m3"] + row["target_m3"] + row["flight_m3"] + row["spilled_m3"]
        assert total == pytest.approx(v0, rel=1e-4)
    assert not (path / CHECKPOINT_DIR).exists()


@pytest.mark.slow
def test_every_container_and_fill_runs_without_breaking_the_solver(tmp_path):
    """Every pourer x target x fill (27 variants), two frames each on the tiny grid: no
    blow-up, liquid conserved. Two frames are the first 67 ms of a pour, where the three
    trajectories have barely begun to differ, so each combination runs one of them, the
    three in turn (each trajectory 9 times); the full pours are the slow tests below.

    They share one grid shape (the largest domain of all 81), so the solver compiles once.
    """
    shape = np.max([build_scene(v, TINY.dx_m).shape for v in VARIANTS], axis=0)
    combos = sorted({(v.pourer, v.target, v.fill) for v in VARIANTS})
    trajectories = sorted({v.trajectory for v in VARIANTS})
    chosen = [v for v in VARIANTS
              if v.trajectory == trajectories[combos.index((v.pourer, v.target, v.fill)) % 3]]
    assert len(chosen) == 27 and {v.trajectory for v in chosen} == set(trajectories)
    for v in chosen:
        path = sim(v.id, tmp_path, duration_s=2 / 30, min_cells=tuple(int(n) for n in shape))
        meta = json.loads((path / "meta.json").read_text())
        assert meta["frames"] == 2 and meta["resolution"] == shape.tolist()
        assert abs(meta["mass_drift"]) < 1e-4, v.id
        rows = _volumes(path)
        assert all(np.isfinite(list(r.values())).all() for r in rows)
        assert meta["initial_volume_m3"] > 0, v.id
        assert rows[0]["pourer_m3"] == pytest.approx(meta["initial_volume_m3"], rel=1e-6), v.id


def test_complete_record_is_skipped(tmp_path):
    path = sim("cup-bowl-f30-partial", tmp_path, duration_s=1 / 30)
    stamp = (path / "meta.json").stat().st_mtime_ns
    again = sim("cup-bowl-f30-partial", tmp_path, duration_s=1 / 30)
    assert again == path and (path / "meta.json").stat().st_mtime_ns == stamp


def test_complete_record_with_other_settings_is_refused_and_kept(tmp_path):
    path = sim("cup-bowl-f30-partial", tmp_path, duration_s=1 / 30)
    before = {p.relative_to(path): p.read_bytes() for p in path.rglob("*") if p.is_file()}
    with pytest.raises(UserError, match="frames = 1, not 2"):
        sim("cup-bowl-f30-partial", tmp_path, duration_s=2 / 30)
    with pytest.raises(UserError, match="preset_settings"):
        sim("cup-bowl-f30-partial", tmp_path, preset="test", duration_s=1 / 30)
    assert {p.relative_to(path): p.read_bytes() for p in path.rglob("*") if p.is_file()} == before


# (the tiny grid's pour sheds its first parcels near 2.6 s, the frame depending on how the
# CPU's code rounds: the parcel run checkpoints at the first frame with parcels in flight
# in the uninterrupted run, and is interrupted the frame after; checkpoint_every does not
# change a record's bytes)
@pytest.mark.parametrize("parcels,frames,every,crash", [
    ({}, 15, 5, 12),
    ({"parcel_capacity": 4096, "parcel_stream": True}, 90, None, None),
], ids=["grid", "parcels"])
def test_interrupted_run_resumes_to_identical_files(tmp_path, monkeypatch, parcels, frames, every, crash):
    whole = sim("cup-bowl-f90-fast", tmp_path / "a", duration_s=frames / 30, checkpoint_every=every or 0, **parcels)
    if every is None:
        flying = [len(read_parcels_ply(whole / "parcels" / f"{k:05d}.ply")) for k in range(frames)]
        every = next(k for k in range(2, frames - 2) if flying[k] > 0)
        crash = every + 1
    kwargs = dict(duration_s=frames / 30, checkpoint_every=every, **parcels)

    advance = pour._Run.advance_frame

    def crash_at(self, frame):
        if frame == crash:
            raise KeyboardInterrupt("simulated interruption")
        advance(self, frame)

    monkeypatch.setattr(pour._Run, "advance_frame", crash_at)
    with pytest.raises(KeyboardInterrupt):
        sim("cup-bowl-f90-fast", tmp_path / "b", **kwargs)
    broken = tmp_path / "b" / "cup-bowl-f90-fast"
    assert not (broken / "meta.json").exists()
    with np.load(broken / CHECKPOINT_DIR / CHECKPOINT_NAME) as z:
        assert int(z["frame"]) == crash // every * every
        assert not parcels or z["solver:parcels/counts"][0] > 0, "parcels in flight at the checkpoint"
    monkeypatch.setattr(pour._Run, "advance_frame", advance)
    resumed = sim("cup-bowl-f90-fast", tmp_path / "b", **kwargs)
    assert not (resumed / CHECKPOINT_DIR).exists()

    files_a = sorted(p.relative_to(whole) for p in whole.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(resumed) for p in resumed.rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) == frames * (2 if parcels else 1) + 5  # (parcels/ too)
    for rel in files_a:
        a, b = (whole / rel).read_bytes(), (resumed / rel).read_bytes()
        if rel.name == "meta.json":  # the wall time differs, and checkpoint_every as it was run; nothing else
            ma, mb = json.loads(a), json.loads(b)
            ma.pop("wall_time_s"), mb.pop("wall_time_s")
            ma["config"].pop("checkpoint_every"), mb["config"].pop("checkpoint_every")
            assert ma == mb
        else:
            assert a == b, rel
    if parcels:  # the record holds them: in flight, in the regions' volumes, in the mesh
        rec = SimulationRecord.open(whole)
        flying = [len(read_parcels_ply(whole / "parcels" / f"{k:05d}.ply")) for k in range(frames)]
        assert max(flying) > 0
        v0 = rec.meta["initial_volume_m3"]
        for row in rec.volumes():
            assert 0.0 <= row["parcel_flight_m3"] <= row["flight_m3"] + 1e-12
            total = row["pourer_m3"] + row["target_m3"] + row["flight_m3"] + row["spilled_m3"]
            assert total == pytest.approx(v0, rel=1e-4)
        assert rec.meta["parcels"]["capacity"] == 4096 and abs(rec.meta["mass_drift"]) < 1e-5


def test_stale_checkpoint_from_other_settings_restarts(tmp_path):
    rec = tmp_path / "cup-bowl-f60-slow"
    (rec / CHECKPOINT_DIR).mkdir(parents=True)
    (rec / CHECKPOINT_DIR / CHECKPOINT_NAME).write_bytes(b"not a checkpoint")
    path = sim("cup-bowl-f60-slow", tmp_path, duration_s=2 / 30, checkpoint_every=2)
    assert SimulationRecord.open(path).frames == 2


def test_bad_settings_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="sim.preset = 'huge'"):
        SimConfig(preset="huge")
    with pytest.raises(UserError, match="sim.duration_s"):
        SimConfig(duration_s=0.0)
    with pytest.raises(UserError, match="cup-vase"):
        simulate_variant("cup-vase-f60-slow", tmp_path)


@pytest.mark.slow
def test_cup_slow_pour_spills_at_its_geometric_tilt(tmp_path):
    """The 60 %-full cup, slow pour, first 7.5 s (to 67 degrees) on the test grid.

    It must start to spill when the tilt reaches the analytic spill tilt of a cylinder of
    its inner radius and height filled to its fill height, as the solver sees it (the
    walls grown by the preset's margin m: radius r - m, floor raised by m, crest raised
    by m), within spill_tol_deg (a cell of the grid moves the lip by 6.4 mm, about 5
    degrees here); keep pourer + target + flight + spilled equal to the initial volume
    (1e-4: float32 mass sums); and end with liquid in the bowl (with water's surface
    tension the stream has brought 4.6 % of the liquid there by 7.5 s, without it over
    5 %; any share over 2 % means the pour reached the target).
    """
    from pourgen.geometry.spill import spill_tilt_deg

    spill_tol_deg = 6.0
    path = sim("cup-bowl-f60-slow", tmp_path, preset="test", duration_s=7.5, checkpoint_every=0)
    meta = json.loads((path / "meta.json").read_text())
    rows = _volumes(path)
    v0 = meta["initial_volume_m3"]
    for row in rows:
        total = row["pourer_m3"] + row["target_m3"] + row["flight_m3"] + row["spilled_m3"]
        assert total == pytest.approx(v0, rel=1e-4), row
    m = meta["wall_margin_m"]
    analytic = spill_tilt_deg(meta["pourer_inner_radius_m"] - m, meta["pourer_inner_height_m"],
                              meta["pourer_fill_height_m"] - m)
    left = [r for r in rows if v0 - r["pourer_m3"] > 0.005 * v0]
    assert left, "nothing left the cup"
    onset_tilt = 9.0 * left[0]["t_s"]  # the slow pour tilts at 9 deg/s
    assert abs(onset_tilt - analytic) < spill_tol_deg, (onset_tilt, analytic)
    assert rows[-1]["target_m3"] > 0.02 * v0


@pytest.mark.slow
def test_mug_partial_pour_survives_the_turn_back(tmp_path):
    """The 60 %-full mug, partial pour, on the quick grid through the start of the return
    (t = 7.0 s) to 7.6 s: as the mug turned back, a film on its wall once flickered
    between interface and gas until the density blew up (at 7.38 s). It must run through,
    keep the four volumes summing to the initial one, and hold most liquid in the bowl."""
    path = sim("mug-bowl-f60-partial", tmp_path, preset="quick", duration_s=7.6, checkpoint_every=0)
    meta = json.loads((path / "meta.json").read_text())
    rows = _volumes(path)
    v0 = meta["initial_volume_m3"]
    assert len(rows) == 228
    for row in rows:
        total = row["pourer_m3"] + row["target_m3"] + row["flight_m3"] + row["spilled_m3"]
        assert total == pytest.approx(v0, rel=1e-4), row
    assert rows[-1]["target_m3"] > 0.5 * v0
