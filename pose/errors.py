"""The one exception type for bad pose-estimation input."""

from __future__ import annotations


class PoseError(ValueError):
    """Bad input: the message is one line naming what is wrong and what was expected.

    The CLI prints it as ``pose: error: <message>`` and exits with status 2.
    """
