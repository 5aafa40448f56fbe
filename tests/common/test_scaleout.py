"""The local pool: workers start with the environment they are given, and the driver's is left alone."""

from __future__ import annotations

import os

import pytest

from common.scaleout import run_pool
from tests.common.pool_probe import EnvProbe


def test_pool_workers_start_with_their_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    # BLAS and OpenMP read their thread counts when they load, which is while the worker unpickles its
    # class, before any initializer: the variable must be there from the process's start
    monkeypatch.delenv("TIDYBOT_POOL_PROBE", raising=False)
    got = sorted(r for _, r in run_pool(EnvProbe, (), [0, 1], 2, {"TIDYBOT_POOL_PROBE": "7"}))
    assert got == [(0, "7", "7"), (1, "7", "7")]
    assert "TIDYBOT_POOL_PROBE" not in os.environ
