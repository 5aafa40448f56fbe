"""The one command-line house: argument parsing, flag validators and what an error does, for every CLI.

Every ``main`` has the same shape::

    def main(argv: Sequence[str] | None = None) -> int:
        parser = build_parser()                   # a common.cli.Parser
        args = parser.parse_args(argv)            # usage errors: one line, exit status 2
        return run(f"{parser.prog} {args.command}", COMMANDS[args.command], args)

Exit statuses and what the user sees on stderr:

====  =====================================================================================
0     done
1     an internal error (a bug): the traceback, then
      ``PROG: internal error (a bug, please report it with the traceback above): TYPE: MESSAGE``
2     a usage error (``PROG: error: MESSAGE (see --help)``), bad input or a machine that
      cannot do the work (``PROG: error: MESSAGE``), one line, nothing written
130   interrupted (Ctrl-C): ``PROG: interrupted``
====  =====================================================================================

What counts as bad input (exit 2, one line) is exactly:

- :class:`common.errors.InputError` and its subclasses: every part's own error
  (``DetectorError``, ``CalibrationError``, ``PoseError``, ``LearningError``,
  ``DatagenError``, ``BenchError``, ``dataset.DatasetError``, ``ScaleOutError``,
  ``UnreadableImage``) and the flag validators' :class:`BadValue`;
- :class:`common.files.OutputExistsError` (an output that exists without ``--overwrite``);
- the file-system errors that name a path: ``FileNotFoundError``,
  ``FileExistsError``, ``PermissionError``, ``IsADirectoryError`` and
  ``NotADirectoryError``.  A command touches the paths its user named (inputs,
  outputs, their folders); the toolkit's own files (shipped weights, assets) are
  checked where they are read, with a message of their own, so one of these
  escaping a command is about the user's paths.  They print as
  ``STRERROR: FILENAME`` when they carry a file name, else their message;
- :class:`common.errors.SetupError` (``sim``'s ``RenderDeviceError`` and
  ``PyrenderUnavailable``): no usable renderer or library.  Not the user's
  arguments and not a bug, so one line, exit 2, as ``datagen`` always did;
- an ``OSError`` of a full disk, an exceeded quota or a read-only file system
  (``ENOSPC``, ``EDQUOT``, ``EROFS``): the place the user chose cannot take the output.

Everything else, a plain ``ValueError``, ``TypeError``, ``KeyError``,
``RuntimeError``, any other ``OSError`` ..., is an internal error.  A
``BrokenPipeError`` on stdout (the reader of ``| head`` went away after the
outputs were written) ends quietly with status 1, as Python's documentation
advises; on anything else it is an internal error.

The validators (``type=`` of ``add_argument``) parse one flag's text and raise
:class:`BadValue`, which argparse reports as ``PROG: error: argument --FLAG:
MESSAGE (see --help)``; called outside argparse they raise the same
:class:`BadValue`, an :class:`InputError` that :func:`run` reports with exit
status 2.  Checks of several values together (a MIN-MAX range, split fractions
that sum to one, an image size) are validators too, so that a bad value is
refused before any work starts.

Imports nothing of the toolkit but :mod:`common.errors` and :mod:`common.files`.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from common.errors import InputError, SetupError
from common.files import OutputExistsError

EXIT_OK = 0
EXIT_BUG = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 1
"""The reader of stdout went away: quiet, but not a success (Python's documentation on SIGPIPE)."""

PATH_ERRORS: tuple[type[OSError], ...] = (
    FileNotFoundError,
    FileExistsError,
    PermissionError,
    IsADirectoryError,
    NotADirectoryError,
)
"""File-system errors about a path: bad input (see the module docstring)."""
FULL_OR_READ_ONLY = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)
"""``OSError`` numbers of a place that cannot take the output: bad input."""
BAD_INPUT: tuple[type[BaseException], ...] = (InputError, OutputExistsError, SetupError, *PATH_ERRORS)
"""What :func:`run` reports in one line with exit status 2 (besides :data:`FULL_OR_READ_ONLY`)."""
BUG_LINE = "internal error (a bug, please report it with the traceback above)"


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) collapsed to one space."""
    return " ".join(text.split())


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, ``PROG: error: MESSAGE (see --help)``, with exit status 2.

    Subcommand parsers made by ``add_subparsers().add_parser`` are of the same class.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} (see --help)\n")


# ------------------------------------------------------------------- errors
def is_bad_input(exc: BaseException) -> bool:
    """True for what :func:`run` reports as bad input (exit status 2), see the module docstring."""
    if isinstance(exc, BAD_INPUT):
        return True
    return isinstance(exc, OSError) and exc.errno in FULL_OR_READ_ONLY


def describe(exc: BaseException) -> str:
    """One line for an error: an ``OSError`` with a file name as ``STRERROR: FILENAME``, else its message."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename is not None:
        text = f"{exc.strerror}: {os.fsdecode(exc.filename)}"
        if exc.filename2 is not None:
            text += f" -> {os.fsdecode(exc.filename2)}"
        return text
    return one_line(str(exc)) or type(exc).__name__


def _stdout_is_gone() -> bool:
    """True when stdout is a pipe or socket whose reader has gone away (poll reports an error or hang-up)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    try:
        import select

        poller = select.poll()
    except (ImportError, AttributeError):  # no poll(): assume the pipe was stdout
        return True
    poller.register(fd, select.POLLOUT)
    return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))


def run(prog: str, fn: Callable[..., int | None], *args: Any, **kwargs: Any) -> int:
    """Call ``fn(*args, **kwargs)`` and return the command's exit status (see the module docstring).

    ``fn`` returns an exit status or None (0).  Bad input prints ``PROG: error: MESSAGE``
    (2), an internal error its traceback and ``PROG: internal error ...: TYPE: MESSAGE``
    (1), Ctrl-C ``PROG: interrupted`` (130).  ``SystemExit`` passes through.
    """
    try:
        status = fn(*args, **kwargs)
        return EXIT_OK if status is None else int(status)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError as exc:
        if not _stdout_is_gone():
            return _internal(prog, exc)
        # the reader of our stdout went away (`| head`); what remains to print goes nowhere
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except Exception as exc:
        if is_bad_input(exc):
            print(f"{prog}: error: {describe(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _internal(prog, exc)


Command = tuple[Callable[[], argparse.ArgumentParser], Callable[[argparse.Namespace], int | None]]
"""A command: the function that builds its parser, and the function that runs it on the parsed arguments."""


def run_command(argv: Sequence[str] | None, default: Command, **named: Command) -> int:
    """Run the ``named`` command given as ``argv``'s first word (its parser sees the rest), else ``default``.

    For CLIs whose main command has no name (``python -m demo`` beside ``python -m demo bench``).
    """
    args = sys.argv[1:] if argv is None else list(argv)
    name = args[0] if args and args[0] in named else None
    build, fn = default if name is None else named[name]
    parser = build()
    return run(parser.prog, fn, parser.parse_args(args if name is None else args[1:]))


def _internal(prog: str, exc: BaseException) -> int:
    traceback.print_exception(exc, file=sys.stderr)
    message = one_line(str(exc))
    print(f"{prog}: {BUG_LINE}: {type(exc).__name__}{': ' + message if message else ''}", file=sys.stderr)
    return EXIT_BUG


# --------------------------------------------------------------- validators
class BadValue(InputError, argparse.ArgumentTypeError):
    """A flag's value is malformed or out of range.

    argparse reports it, prefixed with the flag (``argument --scenes: ...``); outside argparse it is an
    :class:`InputError` like any other.
    """


def _fmt(v: float) -> str:
    return f"{v:g}"


def _int(text: str, expected: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        raise BadValue(f"expected {expected}, got {text!r}") from None


def _float(text: str, expected: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise BadValue(f"expected {expected}, got {text!r}") from None
    if not math.isfinite(v):
        raise BadValue(f"expected {expected}, got {text!r}")
    return v


def _int_bounds(lo: int | None, hi: int | None) -> str:
    if lo is not None and hi is not None:
        return f"an integer in {lo}..{hi}"
    if lo is not None:
        return f"an integer >= {lo}"
    if hi is not None:
        return f"an integer <= {hi}"
    return "an integer"


def int_in(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """Validator of an integer in ``lo..hi`` (both included; None: unbounded on that side)."""
    expected = _int_bounds(lo, hi)

    def check(text: str) -> int:
        v = _int(text, expected)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise BadValue(f"expected {expected}, got {text!r}")
        return v

    check.__name__ = f"int_in({lo}, {hi})"
    return check


integer = int_in()
"""Any integer (seeds): ``expected an integer, got 'x'``."""
positive_int = int_in(1)
"""An integer >= 1 (counts, epochs, workers, threads, batch sizes)."""
nonnegative_int = int_in(0)
"""An integer >= 0 (counts where 0 means none or automatic)."""


def float_in(
    lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False
) -> Callable[[str], float]:
    """Validator of a finite number in ``[lo, hi]`` (``lo_open`` / ``hi_open``: that end excluded; None: unbounded)."""
    if lo is not None and hi is not None:
        expected = f"a number in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    elif lo is not None:
        expected = f"a number {'>' if lo_open else '>='} {_fmt(lo)}"
    elif hi is not None:
        expected = f"a number {'<' if hi_open else '<='} {_fmt(hi)}"
    else:
        expected = "a finite number"

    def check(text: str) -> float:
        v = _float(text, expected)
        low = lo is not None and (v <= lo if lo_open else v < lo)
        high = hi is not None and (v >= hi if hi_open else v > hi)
        if low or high:
            raise BadValue(f"expected {expected}, got {text!r}")
        return v

    check.__name__ = f"float_in({lo}, {hi})"
    return check


number = float_in()
"""Any finite number: ``expected a finite number, got 'nan'``."""
positive_float = float_in(0.0, lo_open=True)
"""A finite number > 0 (sizes, lengths, scales)."""
nonnegative_float = float_in(0.0)
"""A finite number >= 0 (noise levels, tolerances, weights)."""
fraction = float_in(0.0, 1.0)
"""A number in [0, 1] (probabilities, thresholds, shares)."""


def int_range(lo: int, hi: int, example: str = "") -> Callable[[str], tuple[int, int]]:
    """Validator of ``MIN-MAX`` (or ``N`` for ``N-N``) with ``lo <= MIN <= MAX <= hi``; returns ``(MIN, MAX)``."""
    expected = f"MIN-MAX with {lo} <= MIN <= MAX <= {hi} (like {example or f'{lo}-{hi}'})"

    def check(text: str) -> tuple[int, int]:
        first, dash, second = text.strip().partition("-")
        try:
            n_min = int(first)
            n_max = int(second) if dash else n_min
        except ValueError:
            raise BadValue(f"expected {expected}, got {text!r}") from None
        if not lo <= n_min <= n_max <= hi:
            raise BadValue(f"expected {expected}, got {text!r}")
        return n_min, n_max

    check.__name__ = f"int_range({lo}, {hi})"
    return check


def fractions(n: int, example: str) -> Callable[[str], tuple[float, ...]]:
    """Validator of ``n`` comma-separated fractions in [0, 1] that sum to one (within 1e-6), e.g. train,val,test."""
    expected = f"{n} comma-separated fractions in [0, 1] that sum to 1 (like {example})"

    def check(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(p) for p in text.split(","))
        except ValueError:
            raise BadValue(f"expected {expected}, got {text!r}") from None
        if len(values) != n or not all(0.0 <= v <= 1.0 for v in values):
            raise BadValue(f"expected {expected}, got {text!r}")
        if abs(math.fsum(values) - 1.0) > 1e-6:
            raise BadValue(f"expected {expected}, got {text!r} (sum {_fmt(math.fsum(values))})")
        return values

    check.__name__ = f"fractions({n})"
    return check


def image_size(lo: int = 1, hi: int = 16384) -> Callable[[str], tuple[int, int]]:
    """Validator of ``WIDTHxHEIGHT`` (or ``W,H``, or ``SIZE`` for a square) in pixels, each in ``lo..hi``.

    Returns ``(width, height)``.
    """
    expected = f"WIDTHxHEIGHT or SIZE in pixels, each in {lo}..{hi} (like 640x480)"

    def check(text: str) -> tuple[int, int]:
        parts = text.lower().replace(",", "x").split("x")
        try:
            values = [int(p) for p in parts]
        except ValueError:
            raise BadValue(f"expected {expected}, got {text!r}") from None
        if len(values) not in (1, 2) or not all(lo <= v <= hi for v in values):
            raise BadValue(f"expected {expected}, got {text!r}")
        return values[0], values[-1]

    check.__name__ = f"image_size({lo}, {hi})"
    return check


def int_list(lo: int | None = None, hi: int | None = None, allow_empty: bool = False) -> Callable[[str], list[int]]:
    """Validator of comma-separated integers, each in ``lo..hi`` (``allow_empty``: ``""`` gives ``[]``)."""
    each = int_in(lo, hi)
    bounds = _int_bounds(lo, hi).removeprefix("an integer")
    expected = f"comma-separated integers{',' + ' each' + bounds if bounds else ''}"

    def check(text: str) -> list[int]:
        parts = [p for p in text.split(",") if p.strip()]
        if not parts and not allow_empty:
            raise BadValue(f"expected {expected}, got {text!r}")
        try:
            return [each(p) for p in parts]
        except BadValue:
            raise BadValue(f"expected {expected}, got {text!r}") from None

    check.__name__ = f"int_list({lo}, {hi})"
    return check


def name_list(choices: Sequence[str], upper: bool = False) -> Callable[[str], tuple[str, ...]]:
    """Validator of a comma-separated, non-empty subset of ``choices`` (``upper``: matched in upper case)."""
    expected = f"a comma-separated subset of {','.join(choices)}"

    def check(text: str) -> tuple[str, ...]:
        names = tuple(p.strip().upper() if upper else p.strip() for p in text.split(",") if p.strip())
        unknown = [n for n in names if n not in choices]
        if unknown or not names:
            got = f"; unknown: {','.join(unknown)}" if unknown else f", got {text!r}"
            raise BadValue(f"expected {expected}{got}")
        return names

    check.__name__ = "name_list"
    return check
