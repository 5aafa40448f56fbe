"""Command line: ``python -m learning fit | predict | plot``.

::

    python -m learning fit --demos DIR --out skill.npz [--frame object] [--components 10] ...
    python -m learning predict --model skill.npz --object-pose X Y Z QW QX QY QZ \\
        [--start X Y Z QW QX QY QZ] [--end X Y Z QW QX QY QZ] [--n 100] --out traj.csv
    python -m learning plot --demos DIR --out fig.png [--rrd traj.rrd] [--frame object]

Bad input ends with one line ``python -m learning <command>: error: ...`` on
stderr and exit status 2 (a bug: its traceback, exit status 1; see
:mod:`common.cli`); outputs are written atomically and never replace an
existing file without ``--overwrite``.

``predict`` writes a CSV with header ``t,x,y,z,qw,qx,qy,qz,cov_00,cov_01,...,cov_55``:
time (s), TCP position (m) and quaternion in the base frame, then the upper
triangle (row-major, 21 values) of the 6 x 6 pose covariance (see
:class:`learning.skill.Plan`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from common.cli import (
    Parser,
    int_in,
    nonnegative_float,
    nonnegative_int,
    number,
    positive_float,
    positive_int,
    run,
)
from common.files import atomic_write, check_writable
from common.types import FloatArray
from learning.demonstrations import Demonstration, read_demonstrations, transform_from_vector
from learning.errors import LearningError
from learning.skill import Plan, SkillConfig, learn
from learning.skill_file import load_skill, save_skill

TRIU = np.triu_indices(6)
PLAN_COLUMNS = ["t", "x", "y", "z", "qw", "qx", "qy", "qz"] + [f"cov_{i}{j}" for i, j in zip(*TRIU)]


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    d = SkillConfig()
    p.add_argument("--frame", default=d.frame, help=f"skill frame from the demo metadata, or 'base' ({d.frame})")
    at_least_2 = int_in(2)
    p.add_argument("--components", type=positive_int, default=d.n_components, help=f"GMM components ({d.n_components})")
    p.add_argument(
        "--samples", type=at_least_2, default=d.n_samples, help=f"samples per demo after DTW, >= 2 ({d.n_samples})"
    )
    p.add_argument("--window", type=nonnegative_float, default=d.window, help="DTW band half-width in samples (none)")
    p.add_argument(
        "--w-rot", type=nonnegative_float, default=d.w_rot, help=f"DTW rotation weight, m^2/rad^2 ({d.w_rot})"
    )
    p.add_argument("--init", choices=("kmeans", "time"), default=d.init, help=f"GMM initialisation ({d.init})")
    p.add_argument(
        "--tol", type=nonnegative_float, default=d.tol, help=f"EM log-likelihood gain to stop at ({d.tol:g})"
    )
    p.add_argument("--max-iter", type=positive_int, default=d.max_iter, help=f"most EM iterations ({d.max_iter})")
    p.add_argument(
        "--reg-covar", type=nonnegative_float, default=d.reg_covar, help=f"GMM covariance ridge ({d.reg_covar:g})"
    )
    p.add_argument("--seed", type=nonnegative_int, default=d.random_state, help=f"k-means seed ({d.random_state})")
    p.add_argument("--database-size", type=at_least_2, default=d.n_database, help=f"GMR phases, >= 2 ({d.n_database})")
    p.add_argument(
        "--length-scale", type=positive_float, default=d.length_scale, help=f"KMP length scale ({d.length_scale})"
    )
    p.add_argument("--lambda-mean", type=positive_float, default=d.lambda_mean, help=f"KMP lambda ({d.lambda_mean})")
    p.add_argument("--lambda-cov", type=positive_float, default=d.lambda_cov, help=f"KMP lambda_c ({d.lambda_cov})")
    p.add_argument(
        "--via-variance",
        type=nonnegative_float,
        default=d.via_variance,
        help=f"via covariance ({d.via_variance:g} I)",
    )


def config_from(args: argparse.Namespace) -> SkillConfig:
    return dataclasses.replace(
        SkillConfig(),
        frame=args.frame,
        n_components=args.components,
        n_samples=args.samples,
        window=args.window,
        w_rot=args.w_rot,
        init=args.init,
        tol=args.tol,
        max_iter=args.max_iter,
        reg_covar=args.reg_covar,
        random_state=args.seed,
        n_database=args.database_size,
        length_scale=args.length_scale,
        lambda_mean=args.lambda_mean,
        lambda_cov=args.lambda_cov,
        via_variance=args.via_variance,
    )


def build_parser() -> Parser:
    parser = Parser(
        prog="python -m learning", description="Learn pose trajectories from demonstrations (DTW, GMM/GMR, KMP)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    fit = sub.add_parser("fit", help="learn a skill file from a folder of demonstrations")
    fit.add_argument("--demos", required=True, help="folder of <stem>.csv + <stem>.json demonstrations")
    fit.add_argument("--out", required=True, help="skill file to write (.npz)")
    fit.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    add_config_arguments(fit)
    pred = sub.add_parser("predict", help="plan a base-frame trajectory from a skill file")
    pred.add_argument("--model", required=True, help="skill file (.npz) written by 'fit'")
    pred.add_argument("--object-pose", nargs=7, type=number, metavar="V", help="T_base_<frame>: x y z qw qx qy qz")
    pred.add_argument("--start", nargs=7, type=number, metavar="V", help="start TCP pose in the base frame")
    pred.add_argument("--end", nargs=7, type=number, metavar="V", help="end TCP pose in the base frame")
    pred.add_argument("--n", type=int_in(2), default=100, help="number of samples, >= 2 (100)")
    pred.add_argument("--out", required=True, help="trajectory CSV to write")
    pred.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    plot = sub.add_parser("plot", help="draw the thesis figures (PNG) and a rerun recording")
    plot.add_argument("--demos", required=True, help="folder of demonstrations")
    plot.add_argument("--out", required=True, help="PNG to write")
    plot.add_argument("--rrd", help="also write a rerun recording of the 3-D trajectories here")
    plot.add_argument("--overwrite", action="store_true", help="replace existing output files")
    add_config_arguments(plot)
    return parser


def read_demos(folder: str) -> list[Demonstration]:
    demos, dropped = read_demonstrations(folder)
    for d, n in zip(demos, dropped):
        if n:
            print(f"{d.name}: dropped {n} repeated timestamps", file=sys.stderr)
    return demos


def run_fit(args: argparse.Namespace) -> int:
    check_writable(args.out, args.overwrite)
    with tqdm(total=3, desc="fit", unit="step", disable=None, file=sys.stderr) as bar:
        demos = read_demos(args.demos)
        bar.update()
        learned = learn(demos, config_from(args))
        bar.update()
        path = save_skill(args.out, learned.skill, args.overwrite)
        bar.update()
    gmm = learned.gmm
    state = "converged" if gmm.converged_ else "stopped at max_iter"
    print(
        f"{len(demos)} demonstrations -> skill in frame '{learned.skill.frame}': GMM {gmm.n_components} components, "
        f"{gmm.n_iter_} EM iterations ({state}), mean log-likelihood {gmm.score(learned.data):.3f}; wrote {path}"
    )
    return 0


def plan_rows(plan: Plan) -> np.ndarray:
    """Rows (n, 29) of a trajectory CSV (see the module docstring)."""
    cov = plan.covariances[:, TRIU[0], TRIU[1]]
    return np.concatenate([plan.t[:, None], plan.positions, plan.quaternions, cov], axis=1)


def pose_flag(values: Sequence[float] | None, flag: str) -> FloatArray | None:
    """The transform (4, 4) of a 7-number pose flag, None when it was not given."""
    if values is None:
        return None
    try:
        return transform_from_vector(values, flag)
    except ValueError as err:  # a quaternion that is not of unit length
        raise LearningError(str(err)) from None


def run_predict(args: argparse.Namespace) -> int:
    check_writable(args.out, args.overwrite)
    skill = load_skill(args.model)
    if args.object_pose is None and skill.frame != "base":
        raise LearningError(f"--object-pose is required: the skill is in frame '{skill.frame}'")
    T = pose_flag(args.object_pose, "--object-pose")
    start, end = pose_flag(args.start, "--start"), pose_flag(args.end, "--end")
    plan = skill.plan(np.eye(4) if T is None else T, start, end, args.n)
    with atomic_write(args.out, args.overwrite, "w") as f:
        np.savetxt(f, plan_rows(plan), delimiter=",", fmt="%.17g", header=",".join(PLAN_COLUMNS), comments="")
    print(f"planned {len(plan.t)} poses over {plan.t[-1]:.3f} s in the base frame; wrote {args.out}")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from learning.plots import record, save_figure

    check_writable(args.out, args.overwrite)
    if args.rrd:
        check_writable(args.rrd, args.overwrite)
    demos = read_demos(args.demos)
    learned = learn(demos, config_from(args))
    save_figure(learned, args.out, args.overwrite)
    msg = f"wrote {args.out}"
    if args.rrd:
        record(learned, demos, args.rrd, args.overwrite)
        msg += f" and {args.rrd}"
    print(msg)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (see common.cli: 0 ok, 2 bad input, 1 a bug, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    command = {"fit": run_fit, "predict": run_predict, "plot": run_plot}[args.command]
    return run(f"{parser.prog} {args.command}", command, args)
