"""Kernel building: what a fresh process pays before its first step, in the same run.

Field shapes are compile-time constants in Taichi, so a grid shape the offline cache has not
seen builds every solver kernel anew. Measured here, each in its own process, the settings
alternating:
- a cold build (an empty offline cache) of a short coarse pour, with Taichi's own IR
  optimisation (its default, what ``ensure_taichi`` uses) and without it
  (``POURGEN_FAST_BUILD=1``, what the test suite uses);
- the plain and free-surface step on a 128^3 box under both settings (cell updates per
  CPU-second): what the build saving costs in the step;
- a warm build (cache filled) with and without the memoised source positions of
  ``pourgen.sim.taichi_frontend``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import record, results_path_from_args  # noqa: E402

CHILD = """
import json, sys, time
from pathlib import Path
import taichi as ti
job, advanced, memo = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1"
_init = ti.init
ti.init = lambda *a, **k: _init(*a, **{**k, "advanced_optimization": advanced})
if not memo:
    import pourgen.sim.taichi_frontend as frontend
    frontend.install = lambda: None
start = time.process_time()
if job == "build":
    from pourgen.config import SimConfig
    from pourgen.sim.pour import Preset, simulate_variant
    coarse = Preset("coarse", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1,
                    wall_margin_cells=0.4)
    simulate_variant("mug-dog-dish-f90-fast", Path(sys.argv[4]), SimConfig(arch="cpu", duration_s=0.1),
                     preset=coarse, progress=False)
    print(json.dumps({"cpu_s": time.process_time() - start}))
else:
    sys.path.insert(0, sys.argv[4])
    import bench_lbm
    r = bench_lbm.child(bench_lbm.child_args(child="lbm", arch="cpu", n=128, seconds=3.0))
    print(json.dumps({"plain": r["plain_cpu"], "free_surface": r["free_surface_cpu"]}))
"""


def _run(job: str, advanced: bool, memo: bool, cache: Path | None = None) -> dict:
    """One child process; ``cache`` an offline cache folder (None: the user's own)."""
    with tempfile.TemporaryDirectory() as out:
        arg = str(Path(__file__).resolve().parent) if job == "step" else out
        env = {**os.environ, **({"POURGEN_CACHE": str(cache)} if cache else {})}
        res = subprocess.run([sys.executable, "-c", CHILD, job, str(int(advanced)), str(int(memo)), arg],
                             check=True, capture_output=True, text=True, env=env)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    results, _, rest = results_path_from_args()
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(rest)
    with tempfile.TemporaryDirectory() as tmp:
        cold = {adv: _run("build", adv, True, Path(tmp) / f"advanced{int(adv)}")["cpu_s"] for adv in (False, True)}
    for adv in (True, False):  # fill the user's cache for what follows (unmeasured)
        _run("step", adv, True)
    _run("build", False, True)
    step = {True: [], False: []}
    warm = {True: [], False: []}
    for _ in range(args.rounds):
        for adv in (True, False):
            step[adv].append(_run("step", adv, True))
        for memo in (True, False):
            warm[memo].append(_run("build", False, memo)["cpu_s"])
    rate = {(adv, kind): statistics.median(r[kind] for r in step[adv])
            for adv in (True, False) for kind in ("plain", "free_surface")}
    memo_s, plain_s = statistics.median(warm[True]), statistics.median(warm[False])
    print(f"cold build of a 3-frame coarse pour: {cold[False]:.1f} s CPU without Taichi's IR optimisation, "
          f"{cold[True]:.1f} s with it ({cold[True] / cold[False]:.1f}x)")
    for kind in ("plain", "free_surface"):
        print(f"{kind} step: {rate[False, kind]:.1f} M cells per CPU-second without, {rate[True, kind]:.1f} with "
              f"({rate[False, kind] / rate[True, kind]:.2f}x)")
    print(f"warm build: {memo_s:.1f} s CPU with memoised positions, {plain_s:.1f} s without ({plain_s / memo_s:.2f}x)")
    record(results, {
        "kernel_cold_build_cpu_s": (cold[False], "s", "CPU of a fresh process with an empty offline cache "
                                    "to a 3-frame coarse record"),
        "kernel_cold_build_speedup_no_ir_optimisation": (
            cold[True] / cold[False], "ratio", "the same cold build with Taichi's IR optimisation, same run"),
        "lbm_plain_step_no_ir_optimisation_ratio": (
            rate[False, "plain"] / rate[True, "plain"], "ratio",
            "128^3 plain step per CPU-second with Taichi's IR optimisation, same run"),
        "lbm_free_surface_step_no_ir_optimisation_ratio": (
            rate[False, "free_surface"] / rate[True, "free_surface"], "ratio",
            "128^3 free-surface step per CPU-second with Taichi's IR optimisation, same run"),
        "kernel_warm_build_cpu_s": (memo_s, "s", "CPU of a fresh process with a filled offline cache "
                                    "to a 3-frame coarse record"),
        "kernel_warm_build_speedup_memoised_positions": (
            plain_s / memo_s, "ratio", "the same warm build with Taichi's own position formatting, same run"),
    })


if __name__ == "__main__":
    main()
