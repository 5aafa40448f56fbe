"""Rerun recordings: the file appears whole when the block ends, and not at all when it raises."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from common.files import OutputExistsError
from common.recording import log_camera_view, rerun_recording


def test_a_recording_is_written_whole_or_not_at_all(tmp_path: Path) -> None:
    K = np.array([[50.0, 0.0, 3.5], [0.0, 50.0, 2.5], [0.0, 0.0, 1.0]])
    out = tmp_path / "view.rrd"
    with rerun_recording(out, "tidybot-test") as rec:
        log_camera_view(rec, np.zeros((6, 8, 3), np.uint8), np.full((6, 8), 0.5), K, np.eye(4))
        assert not out.exists()  # still under its temporary name
    assert out.stat().st_size > 100 and sorted(p.name for p in tmp_path.iterdir()) == ["view.rrd"]
    with pytest.raises(OutputExistsError):
        with rerun_recording(out, "tidybot-test", overwrite=False):
            pass
    with pytest.raises(RuntimeError, match="boom"):
        with rerun_recording(tmp_path / "failed.rrd", "tidybot-test") as rec:
            rec.log("world/x", rr.Points3D([[0.0, 0.0, 0.0]]))
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["view.rrd"]
