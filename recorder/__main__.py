"""``python -m recorder``: record demonstrations with the simulated Panda, from a script or the web GUI.

python -m recorder script --script FILE.json --out DIR [--seed S]     (alias: record)
python -m recorder gui [--port 8765] [--seed S] [--out DIR]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from common.cli import Parser, int_in, integer, positive_int, run
from recorder.config import RecorderConfig

D = RecorderConfig()


def build_parser() -> Parser:
    """The recorder's command line."""
    p = Parser(prog="python -m recorder", description="Record demonstrations with the simulated Panda.")
    sub = p.add_subparsers(dest="command", required=True)
    for name in ("script", "record"):
        s = sub.add_parser(name, help="run a script of timed events and hand motions, headless")
        s.add_argument("--script", required=True, type=Path, help="JSON script (see recorder/scripts/pick.json)")
        s.add_argument("--out", required=True, type=Path, help="folder of the demonstrations (created)")
        add_common(s)
    g = sub.add_parser("gui", help="serve the recorder's web page")
    g.add_argument("--port", type=int_in(1, 65535), default=8765, help="TCP port, 1..65535 (8765)")
    g.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    g.add_argument(
        "--out", type=Path, default=Path("runs/recorder"), help="folder of the demonstrations (runs/recorder)"
    )
    add_common(g)
    k = sub.add_parser("skills", help="fit the demo's skill files (pick, place, place_bin) from recorded folders")
    k.add_argument("--pick", required=True, type=Path, help="folder of recorded pick demonstrations")
    k.add_argument("--place", required=True, type=Path, help="folder of recorded place demonstrations")
    k.add_argument("--out", required=True, type=Path, help="folder of the skill files (demo.skills.load_skills)")
    k.add_argument("--overwrite", action="store_true", help="replace existing skill files")
    return p


def add_common(p: Parser) -> None:
    """Flags of every command."""
    p.add_argument("--seed", type=integer, default=D.seed, help=f"the demo scene's seed ({D.seed})")
    p.add_argument(
        "--calibration-poses", type=positive_int, default=D.calibration_poses,
        help=f"chessboard poses of the camera calibration ({D.calibration_poses})",
    )  # fmt: skip
    p.add_argument("--calibration", type=Path, default=None, help="calibration folder (default: OUT/calibration)")
    p.add_argument(
        "--mapping", type=Path, default=None, help="input mapping JSON (fields of recorder.config.InputMapping)"
    )


def config_of(args: object) -> RecorderConfig:
    """The session's configuration from the flags."""
    from recorder.config import load_mapping
    from recorder.inputs import EVENTS

    cfg = replace(D, seed=args.seed, calibration_poses=args.calibration_poses)  # type: ignore[attr-defined]
    if args.mapping is not None:  # type: ignore[attr-defined]
        cfg = replace(cfg, mapping=load_mapping(args.mapping, EVENTS))  # type: ignore[attr-defined]
    return cfg


def cmd_script(args: object) -> int:
    """Run a script into ``--out``."""
    from recorder.app import run_script_session
    from recorder.inputs import load_script

    script = load_script(args.script)  # type: ignore[attr-defined]
    out: Path = args.out  # type: ignore[attr-defined]
    saved = run_script_session(config_of(args), script, out, args.calibration)  # type: ignore[attr-defined]
    print(f"saved {len(saved)} demonstration(s) into {out}: {', '.join(p.name for p in saved) or 'none'}")
    return 0


def cmd_gui(args: object) -> int:
    """Serve the web GUI until Ctrl-C."""
    from recorder.web import serve

    serve(config_of(args), args.out, args.calibration, args.host, args.port)  # type: ignore[attr-defined]
    return 0


def cmd_skills(args: object) -> int:
    """Fit the skill files."""
    from recorder.skills import fit_recorded_skills

    paths = fit_recorded_skills(args.pick, args.place, args.out, args.overwrite)  # type: ignore[attr-defined]
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit status 0, 2 for bad input (one line), 1 for a bug."""
    parser = build_parser()
    args = parser.parse_args(argv)
    fn = {"gui": cmd_gui, "skills": cmd_skills}.get(args.command, cmd_script)
    return run(f"{parser.prog} {args.command}", fn, args)


if __name__ == "__main__":
    sys.exit(main())
