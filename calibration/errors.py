"""The one exception type for bad calibration input."""

from __future__ import annotations

from common.errors import InputError


class CalibrationError(InputError):
    """Bad or insufficient input: the message is one line naming what is wrong and what was expected.

    The CLI prints it as ``python -m calibration COMMAND: error: <message>`` and exits with status 2.
    """
