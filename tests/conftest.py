"""Shared fixtures: paths to the project's bundled configs and the shared external data."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _shared_data() -> Path:
    # CI lays shared/ beside the clone; a developer checkout has it at ../shared too.
    for cand in (REPO.parent / "shared" / "data", REPO.parent.parent / "shared" / "data",
                 Path("/work/shared/data")):
        if cand.is_dir():
            return cand
    raise RuntimeError("shared/data not found beside the repository")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return _shared_data()


@pytest.fixture(scope="session")
def configs_dir() -> Path:
    return REPO / "configs"
