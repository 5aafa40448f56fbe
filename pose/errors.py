"""The one exception type for bad pose-estimation input."""

from __future__ import annotations

from common.errors import InputError


class PoseError(InputError):
    """Bad input: the message is one line naming what is wrong and what was expected.

    The CLI prints it as ``python -m pose COMMAND: error: <message>`` and exits with status 2.
    """
