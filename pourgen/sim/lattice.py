"""D3Q19 lattice constants and cell-type flags (plain Python and numpy, no taichi).

Direction q has velocity ``C[q]`` and weight ``W[q]``; ``OPP[q]`` is its reverse.
Directions come in reverse pairs (1, 2), (3, 4), ...: ``OPP[q] = q + 1`` for odd q.
"""

from __future__ import annotations

import numpy as np

C: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0),
    (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1),
    (1, 1, 0), (-1, -1, 0), (1, 0, 1), (-1, 0, -1), (0, 1, 1), (0, -1, -1),
    (1, -1, 0), (-1, 1, 0), (1, 0, -1), (-1, 0, 1), (0, 1, -1), (0, -1, 1),
)
W: tuple[float, ...] = (1.0 / 3.0,) + (1.0 / 18.0,) * 6 + (1.0 / 36.0,) * 12
OPP: tuple[int, ...] = (0,) + tuple(q + 1 if q % 2 == 1 else q - 1 for q in range(1, 19))
Q = 19

C_NP = np.array(C, dtype=np.int64)  # (19, 3)
W_NP = np.array(W, dtype=np.float64)  # (19,)

# Cell flags: one bit per type, plus transition bits set during a step. A cell that is
# about to change keeps its old type bit, so neighbours reading it mid-kernel see the same
# type whether or not the transition bit is already set (determinism without atomics).
FLUID = 1
INTERFACE = 2
GAS = 4
SOLID = 8
TO_FLUID = 16  # interface -> fluid
TO_GAS = 32  # interface -> gas
TO_INTERFACE = 64  # gas -> interface
TO_PARCEL = 128  # with TO_GAS: its mass leaves the grid as a parcel (pourgen.sim.parcels)
IF = INTERFACE | TO_FLUID
IG = INTERFACE | TO_GAS
GI = GAS | TO_INTERFACE
IP = IG | TO_PARCEL

# Public cell-type codes returned by FreeSurfaceLBM.cell_types()
CELL_GAS = 0
CELL_FLUID = 1
CELL_INTERFACE = 2
CELL_SOLID = 3


def equilibrium(rho: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Second-order equilibrium distributions.

    Args:
        rho: (...) densities.
        u: (..., 3) lattice velocities.
    Returns:
        (..., 19) float64.
    """
    rho = np.asarray(rho, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    cu = u @ C_NP.T.astype(np.float64)  # (..., 19)
    uu = np.sum(u * u, axis=-1, keepdims=True)
    return W_NP * rho[..., None] * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu)


def neighbour_any(mask: np.ndarray, periodic: tuple[bool, bool, bool]) -> np.ndarray:
    """True where any of the 18 D3Q19 neighbours of a cell is True.

    Outside the grid counts as False unless the axis is periodic.
    """
    out = np.zeros_like(mask, dtype=bool)
    for c in C[1:]:
        shifted = mask
        for axis, d in enumerate(c):
            if d == 0:
                continue
            if periodic[axis]:
                shifted = np.roll(shifted, d, axis=axis)
            else:
                rolled = np.zeros_like(shifted)
                sl_dst = [slice(None)] * 3
                sl_src = [slice(None)] * 3
                if d > 0:
                    sl_dst[axis] = slice(d, None)
                    sl_src[axis] = slice(None, -d)
                else:
                    sl_dst[axis] = slice(None, d)
                    sl_src[axis] = slice(-d, None)
                rolled[tuple(sl_dst)] = shifted[tuple(sl_src)]
                shifted = rolled
        out |= shifted
    return out
