"""The CLI house: one-line usage errors, exit statuses by kind of error, the flag validators' exact verdicts."""

from __future__ import annotations

import errno
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from common.cli import (
    BUG_LINE,
    BadValue,
    Parser,
    describe,
    float_in,
    fraction,
    fractions,
    image_size,
    int_in,
    int_list,
    int_range,
    integer,
    name_list,
    nonnegative_float,
    nonnegative_int,
    number,
    positive_float,
    positive_int,
    run,
    run_command,
)
from common.errors import InputError, SetupError
from common.files import OutputExistsError

REPO = Path(__file__).resolve().parents[2]


def raising(exc: BaseException) -> Callable[[], None]:
    def fn() -> None:
        raise exc

    return fn


def stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


# ------------------------------------------------------------------- run()
def test_a_return_value_is_the_exit_status() -> None:
    assert run("p", lambda: None) == 0
    assert run("p", lambda: 3) == 3
    assert run("p", lambda a, b=0: a + b, 1, b=2) == 3


@pytest.mark.parametrize(
    ("exc", "line"),
    [
        (InputError("--scenes must be\n  >= 1, got 0"), "prog x: error: --scenes must be >= 1, got 0"),
        (BadValue("expected an integer >= 1, got '0'"), "prog x: error: expected an integer >= 1, got '0'"),
        (OutputExistsError("o.json already exists; pass --overwrite"),
         "prog x: error: o.json already exists; pass --overwrite"),
        (FileNotFoundError(errno.ENOENT, "No such file or directory", "/in/a.png"),
         "prog x: error: No such file or directory: /in/a.png"),
        (PermissionError(errno.EACCES, "Permission denied", "/out"), "prog x: error: Permission denied: /out"),
        (IsADirectoryError("--out o is a folder, expected a file path"),
         "prog x: error: --out o is a folder, expected a file path"),
        (NotADirectoryError(errno.ENOTDIR, "Not a directory", "f/sub"), "prog x: error: Not a directory: f/sub"),
        (FileExistsError(errno.EEXIST, "File exists", "a", None, "b"), "prog x: error: File exists: a -> b"),
        (SetupError("no Vulkan device; run make setup"), "prog x: error: no Vulkan device; run make setup"),
        (OSError(errno.ENOSPC, "No space left on device", "/out/x"), "prog x: error: No space left on device: /out/x"),
        (InputError(""), "prog x: error: InputError"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_with_status_2(capsys: pytest.CaptureFixture[str], exc: BaseException, line: str) -> None:
    assert run("prog x", raising(exc)) == 2
    assert stderr_lines(capsys) == [line]


def test_every_part_error_is_bad_input() -> None:
    from calibration.errors import CalibrationError
    from common.scaleout import ScaleOutError
    from datagen.generate import DatagenError
    from demo.bench import BenchError
    from detector.config import DetectorError
    from learning.errors import LearningError
    from pose.errors import PoseError
    from sim.render_pyrender import PyrenderUnavailable
    from sim.vulkan import RenderDeviceError

    for cls in (CalibrationError, ScaleOutError, DatagenError, BenchError, DetectorError, LearningError, PoseError):
        assert issubclass(cls, InputError), cls
    for setup in (RenderDeviceError, PyrenderUnavailable):
        assert issubclass(setup, SetupError), setup


def bug() -> None:
    values = {"a": 1}
    raise ValueError(f"cannot happen: {values}\nsecond line")


@pytest.mark.parametrize(
    ("fn", "last"),
    [
        (bug, f"p: {BUG_LINE}: ValueError: cannot happen: {{'a': 1}} second line"),
        (raising(KeyError("key")), f"p: {BUG_LINE}: KeyError: 'key'"),
        (raising(RuntimeError("oops")), f"p: {BUG_LINE}: RuntimeError: oops"),
        (raising(AssertionError()), f"p: {BUG_LINE}: AssertionError"),
        (raising(OSError(errno.EIO, "Input/output error")), f"p: {BUG_LINE}: OSError: [Errno 5] Input/output error"),
    ],
)
def test_an_internal_error_prints_the_traceback_and_exits_1(
    capsys: pytest.CaptureFixture[str], fn: Callable[[], None], last: str
) -> None:
    assert run("p", fn) == 1
    lines = stderr_lines(capsys)
    assert lines[0] == "Traceback (most recent call last):"
    assert lines[-1] == last
    if fn is bug:
        assert any('raise ValueError(f"cannot happen: {values}\\nsecond line")' in ln for ln in lines)


def test_ctrl_c_exits_130_and_system_exit_passes(capsys: pytest.CaptureFixture[str]) -> None:
    assert run("p", raising(KeyboardInterrupt())) == 130
    assert stderr_lines(capsys) == ["p: interrupted"]
    with pytest.raises(SystemExit) as exc:
        run("p", raising(SystemExit(4)))
    assert exc.value.code == 4


def test_a_broken_pipe_not_on_stdout_is_a_bug(capsys: pytest.CaptureFixture[str]) -> None:
    assert run("p", raising(BrokenPipeError(errno.EPIPE, "Broken pipe"))) == 1
    assert stderr_lines(capsys)[-1] == f"p: {BUG_LINE}: BrokenPipeError: [Errno 32] Broken pipe"


def test_a_reader_that_goes_away_ends_the_command_quietly() -> None:
    script = textwrap.dedent(
        """
        from common.cli import run

        def talk():
            for i in range(10_000_000):
                print(f"line {i}")

        raise SystemExit(run("p", talk))
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()  # `| head -1`
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 1
    assert err == ""


# ------------------------------------------------------------------ Parser
def test_usage_errors_are_one_line_with_status_2(capsys: pytest.CaptureFixture[str]) -> None:
    p = Parser(prog="python -m x")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("go")
    s.add_argument("--n", type=positive_int, required=True)
    for argv, line in (
        (["go", "--n", "0"], "python -m x go: error: argument --n: expected an integer >= 1, got '0' (see --help)"),
        (["go"], "python -m x go: error: the following arguments are required: --n (see --help)"),
        (["stop"], "python -m x: error: argument command: invalid choice: 'stop' (choose from 'go') (see --help)"),
    ):
        with pytest.raises(SystemExit) as exc:
            p.parse_args(argv)
        assert exc.value.code == 2
        assert stderr_lines(capsys) == [line]
    assert p.parse_args(["go", "--n", "3"]).n == 3


# -------------------------------------------------------------- validators
ACCEPT: list[tuple[Callable[[str], Any], str, Any]] = [
    (integer, "-7", -7),
    (positive_int, "1", 1),
    (nonnegative_int, "0", 0),
    (int_in(4, 12), "12", 12),
    (int_in(None, 3), "-100", -100),
    (number, "-2.5", -2.5),
    (positive_float, "1e-9", 1e-9),
    (nonnegative_float, "0", 0.0),
    (fraction, "1", 1.0),
    (fraction, "0", 0.0),
    (int_range(1, 12, "5-7"), "5-7", (5, 7)),
    (int_range(1, 12, "5-7"), "4", (4, 4)),
    (fractions(3, "0.8,0.1,0.1"), "0.8,0.1,0.1", (0.8, 0.1, 0.1)),
    (fractions(3, "0.8,0.1,0.1"), "0,0,1", (0.0, 0.0, 1.0)),
    (image_size(16, 4096), "640x480", (640, 480)),
    (image_size(16, 4096), "640,480", (640, 480)),
    (image_size(16, 4096), "320", (320, 320)),
    (int_list(1), "1,2", [1, 2]),
    (int_list(allow_empty=True), "", []),
    (name_list(("TSAI", "PARK"), upper=True), "tsai, PARK", ("TSAI", "PARK")),
]

REJECT: list[tuple[Callable[[str], Any], str, str]] = [
    (integer, "1.5", "expected an integer, got '1.5'"),
    (positive_int, "0", "expected an integer >= 1, got '0'"),
    (positive_int, "two", "expected an integer >= 1, got 'two'"),
    (nonnegative_int, "-1", "expected an integer >= 0, got '-1'"),
    (int_in(4, 12), "3", "expected an integer in 4..12, got '3'"),
    (int_in(None, 3), "4", "expected an integer <= 3, got '4'"),
    (number, "nan", "expected a finite number, got 'nan'"),
    (positive_float, "0", "expected a number > 0, got '0'"),
    (positive_float, "inf", "expected a number > 0, got 'inf'"),
    (nonnegative_float, "-0.1", "expected a number >= 0, got '-0.1'"),
    (fraction, "1.01", "expected a number in [0, 1], got '1.01'"),
    (fraction, "x", "expected a number in [0, 1], got 'x'"),
    (float_in(0, 255), "256", "expected a number in [0, 255], got '256'"),
    (float_in(0, 1, hi_open=True), "1", "expected a number in [0, 1), got '1'"),
    (int_range(1, 12, "5-7"), "7-5", "expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got '7-5'"),
    (int_range(1, 12, "5-7"), "0-3", "expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got '0-3'"),
    (int_range(1, 12, "5-7"), "x", "expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got 'x'"),
    (fractions(3, "0.8,0.1,0.1"), "0.5,0.5",
     "expected 3 comma-separated fractions in [0, 1] that sum to 1 (like 0.8,0.1,0.1), got '0.5,0.5'"),
    (fractions(3, "0.8,0.1,0.1"), "0.5,-0.1,0.6",
     "expected 3 comma-separated fractions in [0, 1] that sum to 1 (like 0.8,0.1,0.1), got '0.5,-0.1,0.6'"),
    (fractions(3, "0.8,0.1,0.1"), "8,1,1",
     "expected 3 comma-separated fractions in [0, 1] that sum to 1 (like 0.8,0.1,0.1), got '8,1,1'"),
    (fractions(3, "0.8,0.1,0.1"), "0.5,0.6,0.1",
     "expected 3 comma-separated fractions in [0, 1] that sum to 1 (like 0.8,0.1,0.1), got '0.5,0.6,0.1' (sum 1.2)"),
    (image_size(16, 4096), "8", "expected WIDTHxHEIGHT or SIZE in pixels, each in 16..4096 (like 640x480), got '8'"),
    (image_size(16, 4096), "64x4x",
     "expected WIDTHxHEIGHT or SIZE in pixels, each in 16..4096 (like 640x480), got '64x4x'"),
    (int_list(1), "1,0", "expected comma-separated integers, each >= 1, got '1,0'"),
    (int_list(1), "", "expected comma-separated integers, each >= 1, got ''"),
    (name_list(("TSAI", "PARK"), upper=True), "TSAI,FOO",
     "expected a comma-separated subset of TSAI,PARK; unknown: FOO"),
]  # fmt: skip


@pytest.mark.parametrize(("check", "text", "value"), ACCEPT)
def test_validators_accept(check: Callable[[str], Any], text: str, value: Any) -> None:
    assert check(text) == value


@pytest.mark.parametrize(("check", "text", "message"), REJECT)
def test_validators_reject_with_one_message(check: Callable[[str], Any], text: str, message: str) -> None:
    with pytest.raises(BadValue) as exc:
        check(text)
    assert str(exc.value) == message
    assert isinstance(exc.value, InputError)  # outside argparse: bad input for run()


def test_describe_keeps_a_message_and_formats_a_file_error() -> None:
    assert describe(InputError("a\n b")) == "a b"
    assert describe(FileNotFoundError(errno.ENOENT, "No such file or directory", "x.json")) == (
        "No such file or directory: x.json"
    )


def test_run_command_picks_the_named_command_or_the_default(capsys: pytest.CaptureFixture[str]) -> None:
    def parser(prog: str) -> Callable[[], Parser]:
        def build() -> Parser:
            p = Parser(prog=prog)
            p.add_argument("--n", type=positive_int, default=1)
            return p

        return build

    seen: list[tuple[str, int]] = []
    default = (parser("tool"), lambda a: seen.append(("tool", a.n)))
    show = (parser("tool show"), lambda a: seen.append(("show", a.n)))
    assert run_command(["--n", "3"], default, show=show) == 0
    assert run_command(["show", "--n", "4"], default, show=show) == 0
    assert seen == [("tool", 3), ("show", 4)]
    with pytest.raises(SystemExit) as exc:
        run_command(["show", "--n", "0"], default, show=show)
    assert exc.value.code == 2 and capsys.readouterr().err.startswith("tool show: error: argument --n:")
