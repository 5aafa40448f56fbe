"""``python -m demo``: the end-to-end simulated workstation cleanup (see demo.pipeline).

``python -m demo bench ...`` runs many episodes of the whole task (see demo.bench).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from demo.pipeline import DemoConfig, run


def error(message: str) -> int:
    print(f"demo: error: {message}", file=sys.stderr)
    return 2


def parse_clamps(text: str) -> tuple[int, int]:
    """``"5-7"`` -> (5, 7); ValueError naming what was expected otherwise."""
    try:
        lo, _, hi = text.partition("-")
        n_min, n_max = int(lo), int(hi or lo)
    except ValueError:
        raise ValueError(f"--clamps expects MIN-MAX like 5-7, got {text!r}") from None
    if not 1 <= n_min <= n_max <= 12:
        raise ValueError(f"--clamps must satisfy 1 <= MIN <= MAX <= 12, got {text}")
    return n_min, n_max


def main_demo(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m demo", description=__doc__)
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="run folder (default runs/demo)")
    p.add_argument("--seed", type=int, default=DemoConfig.seed)
    p.add_argument("--clamps", default=f"{DemoConfig.min_clamps}-{DemoConfig.max_clamps}", help="MIN-MAX clamps")
    p.add_argument("--weights", default="", help="detector weights (default: the shipped ones)")
    p.add_argument("--calibration-poses", type=int, default=DemoConfig.calibration_poses)
    p.add_argument("--max-attempts", type=int, default=DemoConfig.max_attempts, help="0: twice the clamps, plus 2")
    a = p.parse_args(argv)
    try:
        n_min, n_max = parse_clamps(a.clamps)
    except ValueError as exc:
        return error(str(exc))
    if a.weights and not Path(a.weights).is_file():
        return error(f"--weights {a.weights} does not exist")
    if a.calibration_poses < 4:
        return error(f"--calibration-poses must be >= 4, got {a.calibration_poses}")
    if a.max_attempts < 0:
        return error(f"--max-attempts must be >= 0, got {a.max_attempts}")
    cfg = DemoConfig(
        seed=a.seed,
        min_clamps=n_min,
        max_clamps=n_max,
        weights=a.weights,
        calibration_poses=a.calibration_poses,
        max_attempts=a.max_attempts,
    )
    from demo.report import format_report

    report = run(cfg, a.out)
    print(format_report(report))
    rrd = a.out / "demo.rrd"
    print(f"demo: wrote {a.out / 'report.json'}, {a.out / 'demo.png'} and {rrd} (open it with: rerun {rrd})")
    return 0


def main_bench(argv: list[str]) -> int:
    from demo.bench import BIN_CHOICES, BenchConfig, BenchError, bench, format_summary
    from demo.planning import PLANNERS

    p = argparse.ArgumentParser(prog="python -m demo bench", description="many episodes of the whole task")
    p.add_argument("--episodes", type=int, default=BenchConfig.episodes)
    p.add_argument("--seed", type=int, default=BenchConfig.seed)
    p.add_argument("--out", type=Path, required=True, help="bench folder")
    p.add_argument("--workers", type=int, default=1, help="worker processes (local, or Ray actors with --ray)")
    p.add_argument("--ray", metavar="ADDRESS", help="local | auto | HOST:PORT: run the episodes on Ray actors")
    p.add_argument("--bin-side", default=BenchConfig.bin_side, help=f"one of {', '.join(BIN_CHOICES)}")
    p.add_argument("--planner", default=BenchConfig.planner, help=f"one of {', '.join(PLANNERS)}")
    p.add_argument("--clamps", default=f"{BenchConfig.min_clamps}-{BenchConfig.max_clamps}", help="MIN-MAX clamps")
    p.add_argument("--calibration-poses", type=int, default=BenchConfig.calibration_poses)
    p.add_argument("--no-progress", action="store_true")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue the bench in --out")
    again.add_argument("--overwrite", action="store_true", help="replace the bench in --out")
    a = p.parse_args(argv)
    try:
        n_min, n_max = parse_clamps(a.clamps)
        cfg = BenchConfig(a.episodes, a.seed, a.bin_side, a.planner, n_min, n_max, a.calibration_poses)
        executor = None
        if a.ray is not None:
            from common.scaleout import check_address
            from demo.bench import ray_executor

            check_address(a.ray)
            executor = ray_executor(a.ray)
        summary = bench(cfg, a.out, a.workers, executor, a.resume, a.overwrite, progress=not a.no_progress)
    except (BenchError, ValueError) as exc:
        return error(str(exc))
    print(format_summary(summary))
    print(f"demo bench: wrote {a.out / 'bench.json'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["bench"]:
        return main_bench(args[1:])
    return main_demo(args)


if __name__ == "__main__":
    raise SystemExit(main())
