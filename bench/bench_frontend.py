"""Kernel building: the CPU time from a fresh process to a short pour's record, with and
without the memoised source positions of pourgen.sim.taichi_frontend, in the same run.

Each measurement is its own process (Taichi builds each kernel once per process), the two
settings alternate, and the offline cache is warm for both (a first, unmeasured run fills
it), so the difference is the frontend's Python work that runs in every process.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import record, results_path_from_args  # noqa: E402

CHILD = """
import sys, tempfile, time
from pathlib import Path
if sys.argv[1] == "plain":
    import pourgen.sim.taichi_frontend as frontend
    frontend.install = lambda: None
from pourgen.config import SimConfig
from pourgen.sim.pour import Preset, simulate_variant
coarse = Preset("coarse", cells_across_cup=5, lattice_speed_limit=0.1, surface_upsample=1,
                wall_margin_cells=0.4)
start = time.process_time()
simulate_variant("mug-dog-dish-f90-fast", Path(tempfile.mkdtemp()),
                 SimConfig(arch="cpu", duration_s=0.1), preset=coarse, progress=False)
print(time.process_time() - start)
"""


def _cpu_seconds(mode: str) -> float:
    out = subprocess.run([sys.executable, "-c", CHILD, mode], check=True, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    results, _, rest = results_path_from_args()
    rounds = int(rest[rest.index("--rounds") + 1]) if "--rounds" in rest else 3
    _cpu_seconds("memo")  # fills the offline cache
    memo, plain = [], []
    for _ in range(rounds):
        memo.append(_cpu_seconds("memo"))
        plain.append(_cpu_seconds("plain"))
    m, p = statistics.median(memo), statistics.median(plain)
    print(f"fresh process to a 3-frame record: {m:.1f} s CPU with memoised positions, {p:.1f} s without "
          f"({p / m:.2f}x)")
    record(results, {"kernel_build_cpu_s": (m, "s", "CPU from a fresh process to a 3-frame coarse record"),
                     "kernel_build_speedup_memoised_positions": (
                         p / m, "ratio", "the same process with Taichi's own position formatting, same run")})


if __name__ == "__main__":
    main()
