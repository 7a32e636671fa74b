"""LBM throughput on a 128^3 box against the memory-bandwidth roofline, measured in one run.

1. Memory bandwidth: a taichi triad a = b + s c on three 256 MB float32 arrays, with as
   many threads as the solver uses (bytes moved: 12 per element).
2. Plain stream-collide (every cell fluid, TRT + Smagorinsky + Guo gravity) on 128^3,
   in MLUPS (million lattice-cell updates per second).
3. The full free-surface step (stream-collide with mass exchange plus the three surface
   passes) on 128^3, the lower 60 % liquid with a column on it, in MLUPS over all cells.

The roofline is bandwidth / bytes moved per cell update: 152 for the plain step (19
float32 read and written), 193 for the free-surface step (plus flags, mass, excess mass,
density and fill). Figures are merged into bench/results.json.

Usage: python bench/bench_lbm.py [--arch cpu|cuda|vulkan|auto] [--n 128] [--seconds 8]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import record, results_path_from_args  # noqa: E402

PLAIN_BYTES = 19 * 4 * 2
# stream-collide: + flag, mass read and write, excess mass, density written;
# surface_1 and surface_2: flags; surface_3: flag read and write, density, mass read and
# write, excess mass and fill written
FREE_SURFACE_BYTES = PLAIN_BYTES + (1 + 8 + 4 + 4) + 1 + 1 + (2 + 4 + 8 + 4 + 4)


def bandwidth_gb_s(ti, n_elems: int = 64 * 1024 * 1024, reps: int = 10) -> float:
    """Sustained triad bandwidth in GB/s (1e9 bytes), best of ``reps``."""

    @ti.kernel
    def triad(a: ti.types.ndarray(dtype=ti.f32, ndim=1), b: ti.types.ndarray(dtype=ti.f32, ndim=1),
              c: ti.types.ndarray(dtype=ti.f32, ndim=1), s: ti.f32):
        for i in range(a.shape[0]):
            a[i] = b[i] + s * c[i]

    a = ti.ndarray(ti.f32, shape=(n_elems,))
    b = ti.ndarray(ti.f32, shape=(n_elems,))
    c = ti.ndarray(ti.f32, shape=(n_elems,))
    b.fill(1.0)
    c.fill(2.0)
    triad(a, b, c, 0.5)
    ti.sync()
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        triad(a, b, c, 0.5)
        ti.sync()
        best = min(best, time.perf_counter() - t0)
    return 12.0 * n_elems / best / 1e9


def mlups(ti, sim, seconds: float) -> tuple[float, float]:
    """Cell updates per second (millions) over at least ``seconds``: per wall-clock second,
    and per CPU-second of this process (all its threads; a steadier figure on a machine
    shared with other jobs)."""
    sim.step(3)  # compile / warm up
    ti.sync()
    cells = sim.shape[0] * sim.shape[1] * sim.shape[2]
    steps = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        sim.step(5)
        steps += 5
        ti.sync()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            cpu = time.process_time() - c0
            return cells * steps / elapsed / 1e6, cells * steps / cpu / 1e6


def main() -> None:
    results, _, rest = results_path_from_args()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", default="cpu", choices=["auto", "cpu", "cuda", "vulkan"])
    parser.add_argument("--n", type=int, default=128, help="cells per side")
    parser.add_argument("--seconds", type=float, default=8.0, help="timing per kernel")
    parser.add_argument("--loop", default="auto", choices=["auto", "columns", "cells"],
                        help="threads per (i, j) column or per cell (auto: columns on the CPU)")
    args = parser.parse_args(rest)
    loop3d = {"auto": None, "columns": False, "cells": True}[args.loop]

    import taichi as ti

    from pourgen.sim.solver import FreeSurfaceLBM, ensure_taichi
    from pourgen.units import Units

    arch = ensure_taichi(args.arch)
    bw = bandwidth_gb_s(ti)
    print(f"memory bandwidth (triad, {arch}): {bw:.1f} GB/s", flush=True)

    n = args.n
    side = 0.2
    units = Units.from_resolution((side, side, side), n, max_speed_m_s=1.0)
    plain = FreeSurfaceLBM(units, arch=arch, free_surface=False, loop3d=loop3d)
    plain_rate, plain_cpu = mlups(ti, plain, args.seconds)
    del plain
    roof_plain = bw * 1e9 / PLAIN_BYTES / 1e6
    print(f"plain stream-collide {n}^3: {plain_rate:.1f} MLUPS = "
          f"{plain_rate / roof_plain:.0%} of the roofline ({roof_plain:.0f} MLUPS at "
          f"{PLAIN_BYTES} B/cell); {plain_cpu:.1f} MLUP per CPU-second", flush=True)

    fs = FreeSurfaceLBM(units, arch=arch, loop3d=loop3d)
    fs.add_liquid_box((0, 0, 0), (side, side, 0.6 * side))
    fs.add_liquid_box((0, 0, 0), (0.25 * side, 0.25 * side, 0.9 * side))
    fs_rate, fs_cpu = mlups(ti, fs, args.seconds)
    liquid = float((fs.cell_types() != 0).mean())
    roof_fs = bw * 1e9 / FREE_SURFACE_BYTES / 1e6
    print(f"free-surface step {n}^3 ({liquid:.0%} of cells liquid): {fs_rate:.1f} MLUPS = "
          f"{fs_rate / roof_fs:.0%} of the roofline ({roof_fs:.0f} MLUPS at "
          f"{FREE_SURFACE_BYTES} B/cell), {fs_rate / plain_rate:.2f} x plain; "
          f"{fs_cpu:.1f} MLUP per CPU-second", flush=True)

    where = f"{arch}, {n}^3, a thread per {'cell' if fs.loop3d else 'column'}"
    record(results, {
        "memory_bandwidth_gb_s": (bw, "GB/s", f"taichi triad on 3 x 256 MB float32 ({arch})"),
        "lbm_plain_mlups": (plain_rate, "MLUPS", f"plain D3Q19 TRT stream-collide, {where}"),
        "lbm_plain_roofline_fraction": (plain_rate / roof_plain, "fraction",
                                        f"measured bandwidth / {PLAIN_BYTES} B per cell update"),
        "lbm_free_surface_mlups": (fs_rate, "MLUPS",
                                   f"full free-surface step, {where}, {liquid:.0%} liquid"),
        "lbm_free_surface_roofline_fraction": (
            fs_rate / roof_fs, "fraction",
            f"measured bandwidth / {FREE_SURFACE_BYTES} B per cell update"),
        "lbm_free_surface_vs_plain": (fs_rate / plain_rate, "ratio",
                                      "plain stream-collide rate, same run"),
        "lbm_plain_mlup_per_cpu_s": (plain_cpu, "MLUP/CPU-s",
                                     f"plain step, cell updates per CPU-second, {where}"),
        "lbm_free_surface_mlup_per_cpu_s": (fs_cpu, "MLUP/CPU-s",
                                            f"free-surface step, per CPU-second, {where}"),
    })


if __name__ == "__main__":
    main()
