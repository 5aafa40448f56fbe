"""A worker for tests/common/test_scaleout.py; a module of its own, so that a spawned worker imports it."""

from __future__ import annotations

import os

AT_IMPORT = os.environ.get("TIDYBOT_POOL_PROBE")
"""The variable as this module saw it when it was imported: before any initializer of the pool ran."""


class EnvProbe:
    """Reports the probe variable at import time and now."""

    def work(self, job: int) -> tuple[int, str | None, str | None]:
        return job, AT_IMPORT, os.environ.get("TIDYBOT_POOL_PROBE")
