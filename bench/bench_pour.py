"""A pour's step on a real pour state: the tiled step against the dense step, and with parcels.

The state: ``cup-bowl-f90-fast`` (``--variant``) simulated to 2 s (``--at``), the pour
under way (liquid in the cup, the stream, the bowl), at the quick and paper presets
(``--presets``). It is made once per run by the tiled solver and saved; each measurement
restores it into a solver of its own process and steps on through ``--frames`` frames as
a pour does (the pourer moved a few times a frame), after one frame of warm-up (kernel
builds excluded). Dense (``tile = 0``: a sweep over every cell, a launch per pass, the
step of main before active tiles) and tiled (``tile = 4`` and ``8``) run in the same
rounds, each in turn in a process of its own, so a change in load hits all alike. The
state is made without parcels; the tiled step with parcels (``--parcels``, room for that
many) starts from it too, so its warm-up frame turns the stream in flight into parcels
and the timed frames carry them (the cost of parcels on the same pour).

Reported per preset: ms per step (wall clock) and CPU ms per step (all threads), medians
over ``--rounds``; the tiled over dense ratios; kernel launches per step and the share of
the step's wall time spent in Python (not in taichi's native launch call), from one
profiled frame; the share of the grid in active tiles. Figures merge into
bench/results.json.

Usage: python bench/bench_pour.py [--presets quick|quick,paper] [--rounds 3] [--frames 2]
       [--tiles 0,4,8] [--parcels 65536]
"""

import argparse
import cProfile
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from results_io import record, results_path_from_args  # noqa: E402


def _run(args, tile, parcels=0, stream=False):
    """The pour's scene in a solver with active tiles of edge ``tile`` (0 = dense) and
    room for ``parcels`` parcels (0: none; ``stream``: with the stream rule)."""
    from pourgen.config import SimConfig
    from pourgen.sim import pour as P
    from pourgen.sim.scene import build_scene
    from pourgen.variants import get_variant

    preset = P.get_preset(args.preset)
    scene = build_scene(get_variant(args.variant), preset.dx_m)
    config = SimConfig(preset=args.preset, arch="cpu", parcel_capacity=parcels, parcel_stream=stream)
    return P._Run(scene, preset, config, tile=tile)


def child_state(args) -> dict:
    """Simulate to ``args.at`` seconds and save the solver's state to ``args.state``."""
    import numpy as np

    run = _run(args, None)
    frames = round(args.at * run.fps)
    for frame in range(1, frames + 1):
        run.advance_frame(frame)
    np.savez(args.state, frame=np.array(frames), **run.solver.state_dict())
    return {"frame": frames, "shape": list(run.solver.shape), "steps_per_frame": run.steps_per_frame}


def child_time(args) -> dict:
    """Restore the state, warm up a frame, time ``args.frames`` frames, profile one more."""
    import numpy as np
    import taichi as ti

    run = _run(args, args.tile, args.parcels, bool(args.stream))
    with np.load(args.state) as z:
        frame = int(z["frame"])
        run.solver.load_state_dict({k: z[k] for k in z.files if k != "frame"})
    s = run.solver
    active = float(s.active_mask().mean())
    frame += 1
    run.advance_frame(frame)  # builds (or loads) the kernels
    ti.sync()
    steps0 = s.steps
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(args.frames):
        frame += 1
        run.advance_frame(frame)
    ti.sync()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = s.steps - steps0
    prof = cProfile.Profile()
    steps1 = s.steps
    frame += 1
    t1 = time.perf_counter()
    prof.enable()
    run.advance_frame(frame)
    ti.sync()
    prof.disable()
    pwall = time.perf_counter() - t1
    st = pstats.Stats(prof)
    launches, native = 0, 0.0
    for (_, _, name), (_, ncalls, tottime, _, _) in st.stats.items():
        if "launch_kernel" in name and "built-in" in name:
            launches += ncalls
            native += tottime
    psteps = s.steps - steps1
    carried = float(s.parcel_mass() / s.total_mass())
    return {"parcel_share": carried, "ms_per_step": 1e3 * wall / steps, "cpu_ms_per_step": 1e3 * cpu / steps,
            "launches_per_step": launches / psteps, "python_share": max(0.0, 1.0 - native / pwall),
            "active_share": active, "cells": int(np.prod(s.shape)), "steps": steps}


def run_child(mode: str, args, preset: str, state: Path, tile: int = 0, parcels: int = 0,
              stream: int = 0) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode, "--preset", preset,
           "--variant", args.variant, "--at", str(args.at), "--frames", str(args.frames),
           "--state", str(state), "--tile", str(tile), "--parcels", str(parcels), "--stream", str(stream)]
    env = dict(os.environ, PYTHONPATH=str(HERE.parent))
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    results, _, rest = results_path_from_args()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="quick",
                        help="comma-separated presets (quick,paper: the paper state takes an hour here)")
    parser.add_argument("--variant", default="cup-bowl-f90-fast")
    parser.add_argument("--at", type=float, default=2.0, help="seconds into the pour")
    parser.add_argument("--frames", type=int, default=2, help="frames timed per measurement")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--tiles", default="0,4,8", help="tile edges; 0 (dense) is the baseline")
    parser.add_argument("--parcels", type=int, default=65536,
                        help="parcel room for the tiled step with parcels (tile 4; 0: not measured)")
    parser.add_argument("--child", choices=["state", "time"], default=None, help=argparse.SUPPRESS)
    parser.add_argument("--preset", default="quick", help=argparse.SUPPRESS)
    parser.add_argument("--state", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--tile", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--stream", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(rest)
    if args.child:
        print(json.dumps(child_state(args) if args.child == "state" else child_time(args)))
        return
    tiles = sorted({0, *(int(t) for t in args.tiles.split(","))})
    runs = [(t, 0, 0) for t in tiles] + ([(4, args.parcels, 0), (4, args.parcels, 1)] if args.parcels else [])
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets.split(","):
            state = Path(tmp) / f"{preset}.npz"
            made = run_child("state", args, preset, state)
            print(f"{preset}: state at {args.at} s, grid {made['shape']}, "
                  f"{made['steps_per_frame']} steps a frame", flush=True)
            figs = {c: [] for c in runs}
            for r in range(args.rounds):
                for c in runs:
                    figs[c].append(run_child("time", args, preset, state, *c))
                print(f"{preset} round {r + 1}/{args.rounds}: " + "; ".join(
                    f"tile {t}{' parcels' if p else ''}{' stream' if st else ''}: "
                    f"{figs[(t, p, st)][-1]['ms_per_step']:.2f} ms/step" for t, p, st in runs)
                    + f"; load {os.getloadavg()[0]:.1f}", flush=True)

            def med(t, key, figs=figs, parcels=0, stream=0):
                return statistics.median(f[key] for f in figs[(t, parcels, stream)])

            where = (f"{args.variant} at {args.at} s, {preset} preset, grid {made['shape']}, "
                     f"{args.frames} frames a measurement, median of {args.rounds} interleaved "
                     f"rounds, load {os.getloadavg()[1]:.1f} on {os.cpu_count()} cores")
            dense = med(0, "ms_per_step")
            out[f"pour_{preset}_dense_ms_per_step"] = (dense, "ms", f"dense step, {where}")
            out[f"pour_{preset}_dense_launches_per_step"] = (med(0, "launches_per_step"), "launches",
                                                             f"dense step, {where}")
            out[f"pour_{preset}_dense_python_share"] = (med(0, "python_share"), "fraction",
                                                        f"dense step's wall time in Python, {where}")
            for t in tiles[1:]:
                tiled = med(t, "ms_per_step")
                cpu = med(t, "cpu_ms_per_step") / med(0, "cpu_ms_per_step")
                key = f"pour_{preset}_tile{t}"
                out[f"{key}_ms_per_step"] = (tiled, "ms", f"tiled step (tile {t}), {where}")
                out[f"{key}_vs_dense"] = (tiled / dense, "ratio",
                                          f"dense step ({dense:.2f} ms), same rounds, {where}")
                out[f"{key}_cpu_vs_dense"] = (cpu, "ratio", f"CPU time per step of the dense step, {where}")
                out[f"{key}_launches_per_step"] = (med(t, "launches_per_step"), "launches", where)
                out[f"{key}_python_share"] = (med(t, "python_share"), "fraction",
                                              f"tiled step's wall time in Python, {where}")
                out[f"{key}_active_share"] = (med(t, "active_share"), "fraction",
                                              f"cells in active tiles, {where}")
                print(f"{preset}: tile {t} {tiled:.2f} ms/step = {tiled / dense:.2f} x dense "
                      f"({dense:.2f} ms), CPU {cpu:.2f} x; launches/step "
                      f"{med(t, 'launches_per_step'):.2f} against {med(0, 'launches_per_step'):.2f}; "
                      f"Python share {med(t, 'python_share'):.0%} against {med(0, 'python_share'):.0%}; "
                      f"active {med(t, 'active_share'):.1%} of {figs[(t, 0, 0)][0]['cells']} cells", flush=True)
            for stream, name in ((0, "parcels"), (1, "parcels_stream")) if args.parcels else ():
                with_p = med(4, "ms_per_step", parcels=args.parcels, stream=stream)
                without = med(4, "ms_per_step")
                share = med(4, "parcel_share", parcels=args.parcels, stream=stream)
                rules = "the stranded and stream rules" if stream else "the stranded rule"
                out[f"pour_{preset}_{name}_ms_per_step"] = (with_p, "ms", f"tiled step (tile 4) with parcels "
                                                            f"({rules}), {where}")
                out[f"pour_{preset}_{name}_vs_tile4"] = (
                    with_p / without, "ratio", f"tiled step (tile 4) without parcels ({without:.2f} ms), "
                    f"same state and rounds; parcels by {rules}, {share:.2%} of the liquid in them, {where}")
                print(f"{preset}: with parcels ({rules}) {with_p:.2f} ms/step = {with_p / without:.2f} x "
                      f"without ({without:.2f} ms); {share:.2%} of the liquid in parcels", flush=True)
    record(results, out)


if __name__ == "__main__":
    main()
