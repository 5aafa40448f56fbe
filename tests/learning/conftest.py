"""Real data fixtures for the learning tests (skipped when ../shared/data is absent)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from learning.demonstrations import Demonstration, demonstration_from_array, transform_from_vector
from tests.conftest import shared_data


@pytest.fixture(scope="session")
def dlr_arrays() -> dict[str, np.ndarray]:
    """The 4 real DLR pick-and-place demonstrations: demonstrations (4, 1979, 8), frames (4, 2, 7)."""
    with np.load(shared_data("dlr_pick_place") / "demos.npz", allow_pickle=False) as z:
        return {k: z[k].astype(np.float64) for k in z.files}


@pytest.fixture(scope="session")
def dlr_demos(dlr_arrays: dict[str, np.ndarray]) -> list[Demonstration]:
    """DLR demonstrations with repeated timestamps dropped and frames 'object' (pick) and 'place'."""
    demos = []
    for h, (samples, frames) in enumerate(zip(dlr_arrays["demonstrations"], dlr_arrays["frames"])):
        named = {"object": transform_from_vector(frames[0]), "place": transform_from_vector(frames[1])}
        demo, _ = demonstration_from_array(samples, named, name=f"dlr_{h}")
        demos.append(demo)
    return demos


@pytest.fixture(scope="session")
def letter_g() -> np.ndarray:
    """Handwritten letter G: (13, 2, 200) cm, sampled every 0.01 s (PbDlib, GPL-3: read, never copied)."""
    return np.load(shared_data("letters") / "G.npy", allow_pickle=False)


@pytest.fixture(autouse=True, scope="module")
def single_blas_thread() -> Iterator[None]:
    """Run the learning tests with one BLAS thread.

    The learning maths is many small matrix products; on a loaded 2-core machine a
    threaded BLAS spends more time synchronising than computing (20x slower here).
    threadpoolctl ships with scikit-learn (a test-only dependency); without it this is a no-op.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
