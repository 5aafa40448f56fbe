"""``python -m demo``: the end-to-end simulated workstation cleanup (see demo.pipeline)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from demo.pipeline import DemoConfig, run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m demo", description=__doc__)
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="run folder (default runs/demo)")
    p.add_argument("--seed", type=int, default=DemoConfig.seed)
    p.add_argument("--clamps", default=f"{DemoConfig.min_clamps}-{DemoConfig.max_clamps}", help="MIN-MAX clamps")
    p.add_argument("--weights", default="", help="detector weights (default: the shipped ones)")
    p.add_argument("--calibration-poses", type=int, default=DemoConfig.calibration_poses)
    p.add_argument("--max-attempts", type=int, default=DemoConfig.max_attempts)
    a = p.parse_args(argv)
    try:
        lo, _, hi = a.clamps.partition("-")
        n_min, n_max = int(lo), int(hi or lo)
    except ValueError:
        print(f"demo: error: --clamps expects MIN-MAX like 5-7, got {a.clamps!r}", file=sys.stderr)
        return 2
    if not 1 <= n_min <= n_max <= 12:
        print(f"demo: error: --clamps must satisfy 1 <= MIN <= MAX <= 12, got {a.clamps}", file=sys.stderr)
        return 2
    if a.weights and not Path(a.weights).is_file():
        print(f"demo: error: --weights {a.weights} does not exist", file=sys.stderr)
        return 2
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


if __name__ == "__main__":
    raise SystemExit(main())
