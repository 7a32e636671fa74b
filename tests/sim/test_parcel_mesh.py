"""The parcels' surface: drops and stream tubes hold the parcels' volume; a stream is drawn
joined until its threads' Rayleigh-Plateau mode has grown to pinch-off."""

import math

import numpy as np
import pytest
from scipy import ndimage

from pourgen.sim.coherence import fill_mesh
from pourgen.sim.parcel_mesh import BREAKUP_GROWTHS, breakup_time_s, parcel_mesh, stream_segments

WATER = (1000.0, 0.072, 1.0e-6)  # density kg/m^3, surface tension N/m, viscosity m^2/s
PITCH = 2.0e-4  # voxels for the union's volume: a tenth of the thinnest radius here


def _stream(n, spacing_m, volume_m3, growth, prev=True):
    """n parcels in a row along x, each born after the one before it (ids 0..n-1)."""
    return {
        "position_m": np.stack([np.arange(n) * spacing_m, np.zeros(n), np.full(n, 0.1)], axis=1),
        "volume_m3": np.full(n, volume_m3),
        "id": np.arange(n),
        "prev": np.arange(n) - 1 if prev else np.full(n, -1),
        "age_s": np.full(n, 0.01),
        "growth": np.full(n, float(growth)),
    }


def test_breakup_time_is_rayleigh_plateau_with_the_viscous_correction():
    # inviscid limit: 7 e-foldings of sqrt(sigma / (rho r^3)) / sqrt(8)
    r = 3e-3
    inviscid = 7.0 * math.sqrt(8.0) * math.sqrt(1000.0 * r**3 / 0.072)
    assert breakup_time_s(r, 1000.0, 0.072, 0.0) == pytest.approx(inviscid)
    assert breakup_time_s(r, *WATER) == pytest.approx(0.385, abs=0.005)  # a 6 mm water stream
    assert breakup_time_s(1e-3, *WATER) < breakup_time_s(r, *WATER) / 4  # thinner breaks sooner
    assert breakup_time_s(r, 1400.0, 0.06, 1e-2) > 50 * breakup_time_s(r, *WATER)  # honey-like
    assert np.isinf(breakup_time_s(r, 1000.0, 0.0, 1e-6))


def _volume_and_pieces(mesh):
    vox = fill_mesh(mesh, PITCH)
    _, pieces = ndimage.label(vox.occupancy)
    return vox.occupancy.sum() * PITCH**3, pieces


def test_a_young_stream_is_one_tube_holding_its_parcels_volume():
    v = 20e-9  # 20 uL a parcel, 4 mm apart: a thread 2.5 mm across
    p = _stream(6, 4e-3, v, growth=1.0)
    assert len(stream_segments(p)) == 5
    volume, pieces = _volume_and_pieces(parcel_mesh(p))
    assert pieces == 1
    assert volume == pytest.approx(6 * v, rel=0.1)


def test_a_stream_grown_to_breakup_is_drops_of_the_same_volume():
    v = 20e-9
    p = _stream(6, 4e-3, v, growth=BREAKUP_GROWTHS)
    assert len(stream_segments(p)) == 0
    volume, pieces = _volume_and_pieces(parcel_mesh(p))
    assert pieces == 6
    assert volume == pytest.approx(6 * v, rel=0.1)
    # just short of it, it is still one; one thread broken makes two pieces
    p["growth"][:] = 0.99 * BREAKUP_GROWTHS
    assert _volume_and_pieces(parcel_mesh(p))[1] == 1
    p["growth"][3] = BREAKUP_GROWTHS
    assert _volume_and_pieces(parcel_mesh(p))[1] == 2


def test_parcels_without_a_predecessor_in_flight_are_drops_and_deficits_are_nothing():
    p = _stream(3, 4e-3, 20e-9, growth=0.0, prev=False)
    p["volume_m3"][1] = -1e-12  # a deficit carried to where it lands
    volume, pieces = _volume_and_pieces(parcel_mesh(p))
    assert pieces == 2 and volume == pytest.approx(2 * 20e-9, rel=0.1)
