"""``python -m demo``: the end-to-end simulated workstation cleanup (see demo.pipeline).

``python -m demo bench ...`` runs many episodes of the whole task (see demo.bench).
Bad input: one line, exit status 2; a bug: its traceback, exit status 1 (see common.cli).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from common.cli import BadValue, Parser, int_in, int_range, nonnegative_int, positive_int, run_command
from common.errors import InputError
from demo import pipeline
from demo.pipeline import DemoConfig

CLAMPS = int_range(1, 12, "5-7")
"""--clamps MIN-MAX: clamps on the table (at most 12 fit the workcell's zones)."""
CALIBRATION_POSES = int_in(4)
"""--calibration-poses: the hand-eye calibration needs at least 4 poses."""


def demo_parser() -> Parser:
    p = Parser(prog="python -m demo", description=__doc__)
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="run folder (default runs/demo)")
    p.add_argument("--seed", type=nonnegative_int, default=DemoConfig.seed)
    p.add_argument(
        "--clamps", type=CLAMPS, default=f"{DemoConfig.min_clamps}-{DemoConfig.max_clamps}", help="MIN-MAX clamps"
    )
    p.add_argument("--weights", default="", help="detector weights (default: the shipped ones)")
    p.add_argument("--calibration-poses", type=CALIBRATION_POSES, default=DemoConfig.calibration_poses)
    p.add_argument(
        "--max-attempts", type=nonnegative_int, default=DemoConfig.max_attempts, help="0: twice the clamps, plus 2"
    )
    p.add_argument(
        "--skill",
        type=skill_file,
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="use a skill file (e.g. pick=pick.npz from python -m learning fit) instead of the taught skill",
    )
    return p


def skill_file(text: str) -> tuple[str, str]:
    """``NAME=FILE`` of --skill, the file existing."""
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise BadValue(f"expected NAME=FILE like pick=pick.npz, got {text!r}")
    if not Path(path).is_file():
        raise BadValue(f"{path} does not exist")
    return name, path


def cmd_demo(a: argparse.Namespace) -> int:
    from demo.report import format_report

    if a.weights and not Path(a.weights).is_file():
        raise InputError(f"--weights {a.weights} does not exist")
    n_min, n_max = a.clamps
    cfg = DemoConfig(
        seed=a.seed,
        min_clamps=n_min,
        max_clamps=n_max,
        weights=a.weights,
        calibration_poses=a.calibration_poses,
        max_attempts=a.max_attempts,
        skill_files=tuple(a.skill),
    )
    report = pipeline.run(cfg, a.out)
    print(format_report(report))
    rrd = a.out / "demo.rrd"
    print(f"demo: wrote {a.out / 'report.json'}, {a.out / 'demo.png'} and {rrd} (open it with: rerun {rrd})")
    return 0


def bench_parser() -> Parser:
    from demo.bench import BIN_CHOICES, BenchConfig
    from demo.planning import PLANNERS

    p = Parser(prog="python -m demo bench", description="many episodes of the whole task")
    p.add_argument("--episodes", type=positive_int, default=BenchConfig.episodes)
    p.add_argument("--seed", type=nonnegative_int, default=BenchConfig.seed)
    p.add_argument("--out", type=Path, required=True, help="bench folder")
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes (local, or Ray actors with --ray)")
    p.add_argument("--ray", metavar="ADDRESS", help="local | auto | HOST:PORT: run the episodes on Ray actors")
    p.add_argument("--bin-side", choices=BIN_CHOICES, default=BenchConfig.bin_side)
    p.add_argument("--planner", choices=PLANNERS, default=BenchConfig.planner)
    p.add_argument(
        "--clamps", type=CLAMPS, default=f"{BenchConfig.min_clamps}-{BenchConfig.max_clamps}", help="MIN-MAX clamps"
    )
    p.add_argument("--calibration-poses", type=CALIBRATION_POSES, default=BenchConfig.calibration_poses)
    p.add_argument("--no-progress", action="store_true")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue the bench in --out")
    again.add_argument("--overwrite", action="store_true", help="replace the bench in --out")
    return p


def cmd_bench(a: argparse.Namespace) -> int:
    from demo.bench import BenchConfig, bench, format_summary

    n_min, n_max = a.clamps
    cfg = BenchConfig(a.episodes, a.seed, a.bin_side, a.planner, n_min, n_max, a.calibration_poses)
    executor = None
    if a.ray is not None:
        from common.scaleout import check_address
        from demo.bench import ray_executor

        check_address(a.ray)
        executor = ray_executor(a.ray)
    summary = bench(cfg, a.out, a.workers, executor, a.resume, a.overwrite, progress=not a.no_progress)
    print(format_summary(summary))
    print(f"demo bench: wrote {a.out / 'bench.json'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (see common.cli: 2 bad input, 1 a bug, 130 interrupted)."""
    return run_command(argv, (demo_parser, cmd_demo), bench=(bench_parser, cmd_bench))


if __name__ == "__main__":
    raise SystemExit(main())
