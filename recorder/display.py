"""The Information Display: log lines to a ring buffer (the GUI), the terminal and a rerun recording.

The session's rerun recording shows the workstation camera (at
:attr:`RecorderConfig.rerun_image_hz`), the TCP path, the recorded
demonstrations' paths and the log as text.
"""

from __future__ import annotations

import sys
import threading
from collections import deque
from typing import Any, TextIO

import numpy as np

from common.types import FloatArray

RING = 300
"""Log lines kept for the GUI."""


class InformationDisplay:
    """Where the recorder tells what happens."""

    def __init__(self, terminal: TextIO | None = sys.stdout, rec: Any = None) -> None:
        self.lines: deque[dict[str, Any]] = deque(maxlen=RING)
        self.seq = 0
        self.terminal = terminal
        self.rec = rec
        self.lock = threading.Lock()

    def log(self, now: float, source: str, text: str, level: str = "info") -> None:
        """One log line at simulated time ``now`` (s) from ``source``."""
        with self.lock:
            self.seq += 1
            self.lines.append({"seq": self.seq, "t": round(now, 3), "source": source, "level": level, "text": text})
        if self.terminal is not None:
            print(f"[{now:8.3f} s] {source:>8}: {text}", file=self.terminal, flush=True)
        if self.rec is not None:
            import rerun as rr

            self.rec.set_time("sim", duration=now)
            self.rec.log("log", rr.TextLog(f"{source}: {text}", level="WARN" if level == "warn" else "INFO"))

    def recent(self, n: int = 100) -> list[dict[str, Any]]:
        """The last ``n`` lines, oldest first."""
        with self.lock:
            return list(self.lines)[-n:]

    def tcp(self, now: float, p: FloatArray) -> None:
        """The TCP position (3,) now, into the recording."""
        if self.rec is not None:
            import rerun as rr

            self.rec.set_time("sim", duration=now)
            self.rec.log("world/tcp", rr.Points3D([np.asarray(p)], radii=0.005))

    def camera(self, now: float, capture: Any) -> None:
        """A workstation camera capture into the recording."""
        if self.rec is not None:
            from common.recording import log_camera_view

            self.rec.set_time("sim", duration=now)
            log_camera_view(self.rec, capture.rgb, capture.depth, capture.K, capture.T_world_camera, max_points=5000)

    def path(self, name: str, positions: FloatArray) -> None:
        """A recorded demonstration's path (n, 3) into the recording."""
        if self.rec is not None:
            import rerun as rr

            self.rec.log(f"world/demonstrations/{name}", rr.LineStrips3D([np.asarray(positions)]), static=True)
