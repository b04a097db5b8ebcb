import os
from pathlib import Path

import pytest

# Small dense problems: OpenBLAS threads only add overhead and noise.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture
def shared_dir() -> Path:
    """The read-only ../shared folder; tests that need it skip when it is absent."""
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} is absent (validation data is not part of the repository)")
    return SHARED
