import os
from pathlib import Path

import pytest

DEV_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "dev.npz"


@pytest.fixture(scope="session")
def dev_dataset():
    """The shared rendered development dataset (36x48 px, 16x16 lights)."""
    if not DEV_DATA.exists():
        pytest.skip(f"development data not found at {DEV_DATA}")
    from relume.store import load_dataset

    return load_dataset(DEV_DATA)
