"""Benchmark of the whole system: episodes of the simulated cleanup over scenes nobody tuned on.

    .venv/bin/python bench/demo.py [--episodes 20 --seed 2026 --workers 2 --out runs/bench-demo-N]
                                   [--compare]

Runs ``python -m demo bench`` (bin side random, the default planner) and prints
its figures: the fraction of reachable clamps that ended in the bin, the tables
cleared, the failures by stage, the clamps out of the arm's reach, and the wall
and simulated time per clamp.  ``--compare`` also runs the thesis' planner
(``--planner vanilla``) on the same episodes and prints both, with the edge
clamps (more than 0.7 m from the base) and the two bin sides apart.

``make bench-demo`` runs the 200 episodes of the README's table; this script
defaults to 20 so that ``make bench`` stays within the hour.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import Parser, nonnegative_int, positive_int, run  # noqa: E402
from demo.bench import BenchConfig, bench, format_summary  # noqa: E402

EDGE_M = 0.7
"""Clamps farther than this from the robot base are the table's edge (thesis section 4.3.1)."""


def breakdown(out: Path) -> dict[str, Any]:
    """Reachable clamps placed, by bin side and for the edge clamps, from the episode reports."""
    rows: dict[str, list[int]] = {"bin right": [0, 0], "bin left": [0, 0], f"edge (> {EDGE_M} m)": [0, 0]}
    for path in sorted((out / "episodes").glob("*/report.json")):
        r = json.loads(path.read_text())
        for c in r["clamp_records"]:
            if not c["reachable"]:
                continue
            keys = [f"bin {r['bin_side']}"] + ([f"edge (> {EDGE_M} m)"] if c["distance"] > EDGE_M else [])
            for k in keys:
                rows[k][0] += int(c["placed"])
                rows[k][1] += 1
    return {k: f"{a} of {b} ({100 * a / b:.1f} %)" if b else "-" for k, (a, b) in rows.items()}


def bench_demo(a: argparse.Namespace) -> int:
    out = a.out or Path(f"runs/bench-demo-{a.episodes}")
    planners = ["via", "vanilla"] if a.compare else ["via"]
    for planner in planners:
        cfg = BenchConfig(episodes=a.episodes, seed=a.seed, planner=planner)
        folder = out if planner == "via" else out.with_name(out.name + "-vanilla")
        resume = (folder / "bench.json").exists()
        summary = bench(cfg, folder, workers=a.workers, resume=resume, progress=True)
        print(format_summary(summary))
        for k, v in breakdown(folder).items():
            print(f"  {k}: {v}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench/demo.py", description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=positive_int, default=20)
    p.add_argument("--seed", type=nonnegative_int, default=2026)
    p.add_argument("--workers", type=positive_int, default=2)
    p.add_argument("--out", type=Path, default=None, help="default runs/bench-demo-<episodes>")
    p.add_argument("--compare", action="store_true", help="also run the thesis' planner on the same episodes")
    return run(p.prog, bench_demo, p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
