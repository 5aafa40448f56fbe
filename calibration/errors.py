"""The one exception type for bad calibration input."""

from __future__ import annotations


class CalibrationError(ValueError):
    """Bad or insufficient input: the message is one line naming what is wrong and what was expected.

    The CLI prints it as ``calibration: error: <message>`` and exits with status 2.
    """
