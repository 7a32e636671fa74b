import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from train_synthetic import write_synthetic_dataset  # noqa: E402


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory) -> Path:
    """16 sequences of 24 frames at 64 x 48, every 4th without liquid."""
    return write_synthetic_dataset(tmp_path_factory.mktemp("synthetic"), sequences=16, frames=24,
                                   width=64, height=48, seed=0)
