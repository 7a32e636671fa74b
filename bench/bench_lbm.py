"""LBM throughput on a 128^3 box against the memory-bandwidth roofline, measured in one run.

1. Memory bandwidth, the higher of two triads a = b + s c on three 256 MB float32 arrays
   (beyond the last-level cache) with as many threads as the solver uses, 12 B moved per
   element: a taichi triad on fields, and a STREAM-style C triad compiled with the
   system's ``cc`` (-O3 -march=native -fopenmp) at bench time (left out without a
   compiler).
2. Plain stream-collide (every cell fluid, TRT + Smagorinsky + Guo gravity) on 128^3,
   in MLUPS (million lattice-cell updates per second), for both distribution layouts on
   this arch (cell-major and direction-major).
3. The full free-surface step (stream-collide with mass exchange plus the three surface
   passes) on 128^3, the lower 60 % liquid with a column on it, in MLUPS over all cells.

The roofline is bandwidth / bytes moved per cell update, counted from what the kernels
read and write per cell kind (:data:`BYTES`), weighted by the share of each kind.

The machine may be shared with other work: every figure is the median of ``--rounds``
rounds; each round measures every variant once, in turn and each in a process of its own,
triads included, so a change in load hits all of them alike. A baseline kernel runs in
every round too and the ratios to it are reported: by default the solver of commit
``f853cdf`` (:data:`BASELINE_COMMIT`, the kernel before the current one), taken from this
checkout's git history (left out where git or the commit is missing), or ``--baseline
DIR``, another checkout of pourgen (e.g. ``git worktree add ../base <commit>``);
``--baseline-commit ''`` runs none. Figures are merged into bench/results.json.

Usage: python bench/bench_lbm.py [--arch cpu|cuda|vulkan|auto] [--n 128] [--seconds 6]
       [--loop auto|columns|cells] [--rounds 3] [--baseline DIR --baseline-name TEXT]
       [--baseline-commit COMMIT]
"""

import argparse
import inspect
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from results_io import record, results_path_from_args  # noqa: E402

TRIAD_ELEMENTS = 64 * 1024 * 1024  # 256 MB per float32 array
#: the commit whose solver is the default baseline: main before the lean kernel of issue 12
BASELINE_COMMIT = "f853cdf"
_F = 19 * 4  # one cell's distributions, bytes
#: bytes read + written per cell update, by step and cell kind. Stream-collide reads the
#: cell's flag; a liquid cell reads its 19 distributions (its own rest value and 18 pulled
#: from neighbours: each is read once per step over the grid) and writes 19, reads its
#: bulk byte (all neighbours fluid; rewritten at the liquid's edge). The free-surface step
#: adds, per liquid cell, mass read and write, the neighbours' excess mass (read by up to
#: 18 neighbours, from cache: 4 B per cell), density written, and at interface cells the
#: fill; surface_1 and surface_2 read every flag; surface_3 reads flag, mass, excess and
#: density of settled cells (bulk liquid, empty gas) without writing, and writes flag,
#: mass, excess and fill at the few that change (neglected here). Solid cells: flag, and
#: the excess in surface_3. With surface tension the curvature passes read every flag once
#: (the interface cells listed); their stencils, over the interface cells and their
#: neighbours (3 % of the bench's cells), read from cache (neglected).
_CURV = 1
BYTES = {
    "plain": {"fluid": 1 + 1 + 2 * _F, "solid": 1},
    "free_surface": {
        "fluid": (1 + 1 + 2 * _F + 8 + 4 + 4) + 1 + 1 + (1 + 4 + 4 + 4) + _CURV,
        "interface": (1 + 1 + 2 * _F + 8 + 4 + 4 + 4 + 1) + 1 + 1 + (1 + 4 + 4 + 4 + 1 + 4 + 4 + 4)
        + _CURV,
        "gas": 1 + 1 + 1 + (1 + 4 + 4) + _CURV,
        "solid": 1 + 1 + 1 + (1 + 4) + _CURV,
    },
}

C_TRIAD = r"""
#include <stdio.h>
#include <stdlib.h>
#include <omp.h>
int main(int argc, char **argv) {
    long n = atol(argv[1]); int reps = atoi(argv[2]);
    float *a = malloc(n * sizeof(float)), *b = malloc(n * sizeof(float)), *c = malloc(n * sizeof(float));
    #pragma omp parallel for
    for (long i = 0; i < n; i++) { a[i] = 0.0f; b[i] = 1.0f; c[i] = 2.0f; }
    double best = 1e30;
    for (int r = 0; r < reps; r++) {
        double t0 = omp_get_wtime();
        #pragma omp parallel for
        for (long i = 0; i < n; i++) a[i] = b[i] + 0.5f * c[i];
        double t = omp_get_wtime() - t0;
        if (t < best) best = t;
    }
    printf("%.6f %f\n", 12.0 * n / best / 1e9, a[n / 2]);
    return 0;
}
"""


# ------------------------------------------------------------------ measurements (child)
def taichi_triad_gb_s(ti, n_elems: int = TRIAD_ELEMENTS, reps: int = 10) -> float:
    """Triad bandwidth of taichi fields in GB/s (1e9 bytes), best of ``reps``."""
    fb = ti.FieldsBuilder()
    a, b, c = (ti.field(ti.f32) for _ in range(3))
    for x in (a, b, c):
        fb.dense(ti.i, n_elems).place(x)
    tree = fb.finalize()

    @ti.kernel
    def triad(a: ti.template(), b: ti.template(), c: ti.template(), s: ti.f32):
        for i in a:
            a[i] = b[i] + s * c[i]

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
    tree.destroy()
    return 12.0 * n_elems / best / 1e9


def mlups(ti, sim, seconds: float) -> tuple[float, float]:
    """Cell updates per second (millions) over at least ``seconds``: per wall-clock second,
    and per CPU-second of this process (all its threads)."""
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


def child(args) -> dict:
    """One measurement in this process (its own taichi); returns the figures."""
    import numpy as np
    import taichi as ti

    from pourgen.sim import solver as S
    from pourgen.units import Units

    arch = S.ensure_taichi(args.arch)
    if args.child == "triad":
        return {"arch": arch, "taichi_triad_gb_s": taichi_triad_gb_s(ti)}
    extra = {} if args.soa is None else {"soa": bool(args.soa)}
    if args.loop != "auto":
        extra["loop3d"] = args.loop == "cells"
    n, side = args.n, 0.2
    units = Units.from_resolution((side, side, side), n, max_speed_m_s=1.0)
    plain = S.FreeSurfaceLBM(units, arch=arch, free_surface=False, **extra)
    plain_rate, plain_cpu = mlups(ti, plain, args.seconds)
    loop3d = plain.loop3d
    del plain
    if args.tile is not None:
        extra["tile"] = args.tile
    def scene(units):
        """A pool 0.6 deep with a column 0.9 high in one corner."""
        sim = S.FreeSurfaceLBM(units, arch=arch, **extra)
        sim.add_liquid_box((0, 0, 0), (side, side, 0.6 * side))
        sim.add_liquid_box((0, 0, 0), (0.25 * side, 0.25 * side, 0.9 * side))
        return sim

    fs = scene(units)
    fs_rate, fs_cpu = mlups(ti, fs, args.seconds)
    types = fs.cell_types()
    share = {kind: float(np.mean(types == code)) for kind, code in (
        ("gas", 0), ("fluid", 1), ("interface", 2), ("solid", 3))}
    out = {"arch": arch, "loop3d": loop3d, "plain": plain_rate, "plain_cpu": plain_cpu,
           "free_surface": fs_rate, "free_surface_cpu": fs_cpu, "share": share}
    del fs
    if "surface_tension_n_m" in inspect.signature(Units.from_resolution).parameters:
        # the same free-surface scene without the curvature passes (solvers before surface
        # tension, such as the baseline's, measure only this one as "free_surface")
        units0 = Units.from_resolution((side, side, side), n, max_speed_m_s=1.0, surface_tension_n_m=0.0)
        out["free_surface_no_tension"], out["free_surface_no_tension_cpu"] = mlups(ti, scene(units0), args.seconds)
    return out


# ------------------------------------------------------------------ orchestration (parent)
def c_triad(workdir: Path):
    """Compile the C triad; returns a callable giving GB/s, or None without a compiler."""
    cc = shutil.which("cc")
    if cc is None:
        return None
    src, exe = workdir / "triad.c", workdir / "triad"
    src.write_text(C_TRIAD)
    if subprocess.call([cc, "-O3", "-march=native", "-fopenmp", str(src), "-o", str(exe)]):
        return None

    def run(threads: int) -> float:
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        out = subprocess.run([str(exe), str(TRIAD_ELEMENTS), "10"], env=env, check=True,
                             capture_output=True, text=True).stdout
        return float(out.split()[0])
    return run


def checkout_of_commit(repo: Path, commit: str, workdir: Path) -> Path | None:
    """The ``pourgen`` package of ``commit`` in this repository's history, unpacked under
    ``workdir``; None where git, the history or the commit is missing."""
    git, tar = shutil.which("git"), shutil.which("tar")
    if git is None or tar is None:
        return None
    archive = subprocess.run([git, "-C", str(repo), "archive", commit, "pourgen"],
                             capture_output=True)
    if archive.returncode:
        return None
    dest = workdir / f"pourgen-{commit}"
    dest.mkdir()
    subprocess.run([tar, "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def run_child(src: Path, mode: str, args, soa=None, tile=None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode, "--arch", args.arch,
           "--n", str(args.n), "--seconds", str(args.seconds), "--loop", args.loop]
    if soa is not None:
        cmd += ["--soa", str(int(soa))]
    if tile is not None:
        cmd += ["--tile", str(tile)]
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def bytes_per_update(step: str, share: dict) -> float:
    """Bytes moved per cell update of ``step``, weighted by the share of each cell kind."""
    table = BYTES[step]
    if step == "plain":  # every open cell is fluid
        return table["fluid"] * (1.0 - share["solid"]) + table["solid"] * share["solid"]
    return sum(table[kind] * share[kind] for kind in table)


def child_args(**values) -> argparse.Namespace:
    """The arguments of one measurement (:func:`child`) as this program's own parser gives
    them, with ``values`` replaced: other programs that run a measurement of this one
    (``bench_frontend.py``) get every field it reads."""
    args = parser().parse_args([])
    unknown = set(values) - set(vars(args))
    if unknown:
        raise TypeError(f"bench_lbm has no argument {sorted(unknown)}")
    vars(args).update(values)
    return args


def parser() -> argparse.ArgumentParser:
    """The program's arguments (those after ``--results``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", default="cpu", choices=["auto", "cpu", "cuda", "vulkan"])
    parser.add_argument("--n", type=int, default=128, help="cells per side")
    parser.add_argument("--seconds", type=float, default=6.0, help="timing per kernel")
    parser.add_argument("--loop", default="auto", choices=["auto", "columns", "cells"],
                        help="threads per (i, j) column or per cell (auto: columns on the CPU)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (median)")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="another pourgen checkout, measured in the same rounds")
    parser.add_argument("--baseline-name", default=None,
                        help="what the --baseline checkout is, for results.json (e.g. its "
                        "commit)")
    parser.add_argument("--baseline-commit", default=BASELINE_COMMIT,
                        help="without --baseline: the commit of this repository whose solver "
                        "is the baseline ('' for none)")
    parser.add_argument("--child", choices=["triad", "lbm"], default=None,
                        help=argparse.SUPPRESS)
    parser.add_argument("--soa", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--tile", type=int, default=None, help=argparse.SUPPRESS)
    return parser


def main() -> None:
    results, _, rest = results_path_from_args()
    args = parser().parse_args(rest)
    if args.child:
        print(json.dumps(child(args)))
        return

    repo = HERE.parent
    variants = {"cell-major": (repo, False), "direction-major": (repo, True)}
    # the free-surface step swept densely (every cell, a launch per pass), as before active tiles
    dense_soa = {"cpu": False}.get(args.arch, None)
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline is not None:
            if not (args.baseline / "pourgen" / "sim" / "kernels.py").is_file():
                print(f"pourgen: error: {args.baseline} is not a pourgen checkout",
                      file=sys.stderr)
                sys.exit(2)
            variants["baseline"] = (args.baseline.resolve(), None)
            baseline_name = args.baseline_name or "baseline checkout"
        elif args.baseline_commit:
            src = checkout_of_commit(repo, args.baseline_commit, Path(tmp))
            if src is None:
                print(f"no baseline: commit {args.baseline_commit} is not in this checkout's "
                      "git history", flush=True)
            else:
                variants["baseline"] = (src, None)
                baseline_name = args.baseline_name or f"the solver of commit {args.baseline_commit}"
        figures = {name: [] for name in variants}
        triads = {"taichi": [], "c": []}
        c_run = c_triad(Path(tmp))
        for r in range(args.rounds):
            t = run_child(repo, "triad", args)
            triads["taichi"].append(t["taichi_triad_gb_s"])
            threads = os.cpu_count() or 1
            if c_run is not None and t["arch"] == "cpu":
                triads["c"].append(c_run(threads))
            for name, (src, soa) in variants.items():
                figures[name].append(run_child(src, "lbm", args, soa))
            figures.setdefault("dense", []).append(run_child(repo, "lbm", args, dense_soa, tile=0))
            load = os.getloadavg()[0]
            print(f"round {r + 1}/{args.rounds}: triad taichi {t['taichi_triad_gb_s']:.1f}"
                  + (f", C {triads['c'][-1]:.1f}" if triads["c"] else "") + " GB/s; "
                  + "; ".join(f"{name} {f[-1]['plain']:.1f} / {f[-1]['free_surface']:.1f}"
                              for name, f in figures.items())
                  + f" MLUPS plain / free surface; load {load:.1f}", flush=True)

    def med(name, key):
        return statistics.median(f[key] for f in figures[name])

    arch = figures["cell-major"][0]["arch"]
    bw_taichi = statistics.median(triads["taichi"])
    bw_c = statistics.median(triads["c"]) if triads["c"] else float("nan")
    bw = max(bw_taichi, bw_c) if triads["c"] else bw_taichi
    best = max(("cell-major", "direction-major"), key=lambda name: med(name, "plain"))
    share = figures[best][-1]["share"]
    b_plain = bytes_per_update("plain", figures[best][-1]["share"])
    b_fs = bytes_per_update("free_surface", share)
    plain, fs = med(best, "plain"), med(best, "free_surface")
    roof_plain, roof_fs = bw * 1e3 / b_plain, bw * 1e3 / b_fs
    load = os.getloadavg()
    where = (f"{arch}, {args.n}^3, a thread per "
             f"{'cell' if figures[best][0]['loop3d'] else 'column'}, {best} distributions, "
             f"median of {args.rounds} interleaved rounds, load average {load[1]:.1f} "
             f"on {os.cpu_count()} cores")
    print(f"memory bandwidth: taichi field triad {bw_taichi:.1f} GB/s, C triad "
          f"{bw_c:.1f} GB/s; roofline at {bw:.1f} GB/s")
    for name in variants:
        print(f"{name}: plain {med(name, 'plain'):.1f} MLUPS, free surface "
              f"{med(name, 'free_surface'):.1f} MLUPS")
    print(f"plain {plain:.1f} MLUPS = {plain / roof_plain:.0%} of the roofline "
          f"({roof_plain:.0f} MLUPS at {b_plain:.0f} B/cell); free surface {fs:.1f} MLUPS = "
          f"{fs / roof_fs:.0%} of the roofline ({roof_fs:.0f} MLUPS at {b_fs:.0f} B/cell), "
          f"{fs / plain:.2f} x plain")
    liquid = share["fluid"] + share["interface"]
    out = {
        "memory_bandwidth_gb_s": (bw, "GB/s", "the higher of the two triads below"),
        "memory_bandwidth_taichi_triad_gb_s": (
            bw_taichi, "GB/s", f"taichi field triad on 3 x 256 MB float32 ({arch}), median of "
            f"{args.rounds} rounds interleaved with the LBM runs"),
        "lbm_plain_mlups": (plain, "MLUPS", f"plain D3Q19 TRT stream-collide, {where}"),
        "lbm_plain_bytes_per_cell": (b_plain, "B", "read + written per cell update "
                                     "(distributions, flag, bulk byte)"),
        "lbm_plain_roofline_fraction": (plain / roof_plain, "fraction",
                                        f"{bw:.1f} GB/s / {b_plain:.0f} B per cell update"),
        "lbm_free_surface_mlups": (fs, "MLUPS",
                                   f"full free-surface step, {where}, {liquid:.0%} liquid"),
        "lbm_free_surface_bytes_per_cell": (
            b_fs, "B", "read + written per cell update, weighted by the cell kinds "
            + ", ".join(f"{k} {v:.0%}" for k, v in share.items())),
        "lbm_free_surface_roofline_fraction": (
            fs / roof_fs, "fraction", f"{bw:.1f} GB/s / {b_fs:.0f} B per cell update"),
        "lbm_free_surface_vs_plain": (fs / plain, "ratio",
                                      "plain stream-collide rate, same rounds"),
        "lbm_plain_mlup_per_cpu_s": (med(best, "plain_cpu"), "MLUP/CPU-s",
                                     f"plain step, cell updates per CPU-second, {where}"),
        "lbm_free_surface_mlup_per_cpu_s": (med(best, "free_surface_cpu"), "MLUP/CPU-s",
                                            f"free-surface step, per CPU-second, {where}"),
    }
    if "free_surface_no_tension" in figures[best][0]:
        fs0 = med(best, "free_surface_no_tension")
        print(f"free surface without surface tension {fs0:.1f} MLUPS, {fs0 / plain:.2f} x plain")
        out["lbm_free_surface_no_tension_mlups"] = (
            fs0, "MLUPS", f"the free-surface step without surface tension (no curvature passes), {where}")
        out["lbm_free_surface_no_tension_vs_plain"] = (fs0 / plain, "ratio",
                                                       "plain stream-collide rate, same rounds")
        out["lbm_free_surface_no_tension_mlup_per_cpu_s"] = (
            med(best, "free_surface_no_tension_cpu"), "MLUP/CPU-s",
            f"free-surface step without surface tension, per CPU-second, {where}")
    other = "direction-major" if best == "cell-major" else "cell-major"
    out[f"lbm_plain_{other.replace('-', '_')}_vs_{best.replace('-', '_')}"] = (
        med(other, "plain") / plain, "ratio", f"plain step with {other} distributions "
        f"against {best}, same rounds ({med(other, 'plain'):.1f} MLUPS)")
    if triads["c"]:
        out["memory_bandwidth_c_triad_gb_s"] = (
            bw_c, "GB/s", f"C triad (cc -O3 -march=native -fopenmp, {os.cpu_count()} threads) "
            f"on 3 x 256 MB float32, median of {args.rounds} interleaved rounds")
    dense_fs = med("dense", "free_surface")
    print(f"free surface, active tiles against the dense sweep: {fs / dense_fs:.2f} x "
          f"({dense_fs:.1f} MLUPS dense)")
    out["lbm_free_surface_tiled_vs_dense"] = (
        fs / dense_fs, "ratio", f"the same free-surface step swept densely (every cell, a launch per "
        f"pass: main before active tiles), same rounds ({dense_fs:.1f} MLUPS), {where}")
    if "baseline" in variants:
        base_plain, base_fs = med("baseline", "plain"), med("baseline", "free_surface")
        out["lbm_plain_vs_baseline"] = (plain / base_plain, "ratio", (
            f"{baseline_name}: its plain step measured in the same rounds ({base_plain:.1f} "
            "MLUPS)"))
        out["lbm_free_surface_vs_baseline"] = (fs / base_fs, "ratio", (
            f"{baseline_name}: its free-surface step, same rounds ({base_fs:.1f} MLUPS)"))
        if "free_surface_no_tension" in figures[best][0]:
            out["lbm_free_surface_no_tension_vs_baseline"] = (
                med(best, "free_surface_no_tension") / base_fs, "ratio",
                f"{baseline_name}: its free-surface step (no surface tension), same rounds")
        cpu_plain = med(best, "plain_cpu") / med("baseline", "plain_cpu")
        cpu_fs = med(best, "free_surface_cpu") / med("baseline", "free_surface_cpu")
        out["lbm_plain_vs_baseline_per_cpu_s"] = (cpu_plain, "ratio", (
            f"{baseline_name}: cell updates per CPU-second of the plain step, same rounds"))
        out["lbm_free_surface_vs_baseline_per_cpu_s"] = (cpu_fs, "ratio", (
            f"{baseline_name}: cell updates per CPU-second of the free-surface step, "
            "same rounds"))
        print(f"against the baseline: plain {plain / base_plain:.2f} x ({cpu_plain:.2f} x per "
              f"CPU-second), free surface {fs / base_fs:.2f} x ({cpu_fs:.2f} x)")
    record(results, out)


if __name__ == "__main__":
    main()
