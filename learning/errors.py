"""The one exception type for bad learning input."""

from __future__ import annotations

from common.errors import InputError


class LearningError(InputError):
    """Bad input: a demonstration or skill file, a frame name or a flag that cannot work, named in one line.

    The CLI prints it as ``python -m learning COMMAND: error: <message>`` and exits with status 2.  It is a
    ``ValueError``, so the library's documented ``ValueError`` still holds.
    """
