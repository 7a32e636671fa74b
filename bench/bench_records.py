"""Index appends: time per append against a plain file write of the same bytes, same run."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import record, results_path_from_args  # noqa: E402

from pourgen.records import DatasetIndex  # noqa: E402


def main() -> None:
    results, _, _ = results_path_from_args()
    n = 300
    with tempfile.TemporaryDirectory() as tmp:
        index = DatasetIndex(Path(tmp))
        start = time.perf_counter()
        for i in range(n):
            index.append({"render_id": f"r{i:05d}", "sim_id": "s", "frames": 450, "path": f"renders/r{i:05d}"})
        atomic = (time.perf_counter() - start) / n
        plain_path = Path(tmp) / "plain.jsonl"
        data = index.path.read_bytes()
        start = time.perf_counter()
        for _ in range(n):
            plain_path.write_bytes(data)
        plain = (time.perf_counter() - start) / n
    print(f"index append: {atomic * 1e3:.2f} ms at {n} entries; plain write {plain * 1e3:.3f} ms")
    record(results, {"index_append_ms_at_300": (atomic * 1e3, "ms", "one append at 300 entries (fsync+rename)"),
                     "index_append_vs_plain_write": (atomic / plain, "ratio",
                                                     "plain unsynced write of the same file")})


if __name__ == "__main__":
    main()
