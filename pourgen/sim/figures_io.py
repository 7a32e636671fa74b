"""How the validation cases write their tables and plots: CSV at nine significant digits,
matplotlib without a display."""

import csv
from pathlib import Path


def write_csv(path: Path, header: list[str], rows) -> None:
    """A CSV of ``rows`` under ``header`` (floats at nine significant digits)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in r])


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
