"""Shared test fixtures and helpers."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data(name: str) -> Path:
    """Path of a data set in ../shared/data, or skip the test when it is absent (a user's clone has none)."""
    path = SHARED_DATA / name
    if not path.exists():
        pytest.skip(f"{path} is absent (reference data lives beside the project, not in it)")
    return path
