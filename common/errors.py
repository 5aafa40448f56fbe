"""The one base class of bad-input errors, so that a CLI can tell them from bugs.

``InputError`` is what a part raises when what it was given (a flag, a file, a
folder, a value in a file) is wrong; its message names what is wrong and what
was expected, in one line.  Each part's own error (``DetectorError``,
``PoseError``, ...) derives from it.  ``SetupError`` is the other error a
command reports in one line: the machine lacks what the command needs (a
rendering device, a library).  Anything else that escapes a command is an
internal error: a bug, reported with its traceback (see :mod:`common.cli`).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message names what is wrong and what was expected, in one line."""


class SetupError(RuntimeError):
    """This machine cannot do what was asked (no usable renderer, a missing library): not a bug, one line.

    The message says what is missing and how to get it (``make setup``, a driver, an environment variable).
    """
