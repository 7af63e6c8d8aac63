"""Shared fixtures: where the BROAD trials are (``../shared/data/broad`` beside the repository,
or ``$POLNAV_BROAD_DIR``); tests that need them skip with the reason when they are absent."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _broad_dir() -> Path:
    return Path(os.environ.get("POLNAV_BROAD_DIR") or REPO.parent / "shared" / "data" / "broad")


#: The BROAD trial files found (empty when the data is absent), for parametrized tests.
BROAD_TRIALS = sorted(_broad_dir().glob("*.mat"))


@pytest.fixture(scope="session")
def broad_dir() -> Path:
    """The directory of the BROAD trials; skips the test when it holds none."""
    if not BROAD_TRIALS:
        pytest.skip(f"BROAD data not found in {_broad_dir()} (set POLNAV_BROAD_DIR, or put the trials in "
                    "../shared/data/broad beside the repository)")
    return _broad_dir()
