"""Command line: ``python -m datagen --out DIR ...`` generates; ``python -m datagen show DIR`` previews."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from common.cli import Parser, fractions, int_in, nonnegative_int, positive_int, run_command
from datagen.config import GenConfig
from datagen.generate import RENDERERS, generate
from sim.sampling import ViewConfig
from sim.workcell import CameraModel


def generate_parser() -> Parser:
    p = Parser(prog="python -m datagen", description="Render a labelled synthetic workstation dataset.")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--scenes", type=positive_int, default=120, help="number of scenes")
    p.add_argument(
        "--views", type=positive_int, default=10, help="camera views per scene (view 0 = workstation camera)"
    )
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--width", type=int_in(16, 4096), default=640, help="image width in pixels (16..4096)")
    p.add_argument("--height", type=int_in(16, 4096), default=480, help="image height in pixels (16..4096)")
    p.add_argument("--workers", type=positive_int, default=1, help="local processes, one SAPIEN scene each")
    p.add_argument(
        "--splits",
        type=fractions(3, "0.8,0.1,0.1"),
        default=(0.8, 0.1, 0.1),
        help="train,val,test fractions (by scene), summing to 1",
    )
    p.add_argument("--depth-noise", choices=["none", "kinect"], default="none")
    p.add_argument(
        "--renderer", choices=RENDERERS, default="sapien", help="sapien (Vulkan) or pyrender (OpenGL through EGL)"
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="shard scenes over Ray: local (a private instance), auto, or HOST:PORT; --workers actors",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a dataset made with other arguments")
    p.add_argument("--preview", action="store_true", help="also write OUT/preview.png (a contact sheet)")
    return p


def show_parser() -> Parser:
    p = Parser(prog="python -m datagen show", description="Draw a dataset's labels on a contact sheet.")
    p.add_argument("data", type=Path)
    p.add_argument("--split", default="train")
    p.add_argument("--n", type=positive_int, default=16, help="images on the sheet")
    p.add_argument(
        "--out", type=Path, default=None, help="sheet PNG (default DATA/preview.png); the .rrd recording goes beside it"
    )
    return p


def cmd_show(a: argparse.Namespace) -> int:
    from datagen.preview import write_contact_sheet
    from datagen.recording import write_recording

    sheet = write_contact_sheet(a.data, a.out or a.data / "preview.png", a.split, a.n)
    rrd = write_recording(a.data, sheet.with_suffix(".rrd"), a.split, a.n)
    print(f"datagen: wrote {sheet} and {rrd} (open it with: rerun {rrd})")
    return 0


def cmd_generate(a: argparse.Namespace) -> int:
    cfg = GenConfig(
        scenes=a.scenes,
        views=a.views,
        seed=a.seed,
        splits=a.splits,
        depth_noise=a.depth_noise,
        renderer=a.renderer,
        view=ViewConfig(camera=CameraModel(width=a.width, height=a.height)),
    )
    if a.ray is not None:
        from datagen.scaleout import check_address, ray_executor

        check_address(a.ray)
        meta = generate(cfg, a.out, workers=a.workers, overwrite=a.overwrite, executor=ray_executor(a.ray))
    else:
        meta = generate(cfg, a.out, workers=a.workers, overwrite=a.overwrite)
    c = meta["counts"]
    print(
        "datagen: "
        + ", ".join(f"{s}: {c[s]['images']} images / {c[s]['annotations']} labels" for s in c)
        + f" -> {a.out}"
    )
    if a.preview:
        from datagen.preview import write_contact_sheet

        print(f"datagen: wrote {write_contact_sheet(a.out, a.out / 'preview.png')}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (see common.cli: 2 bad input, 1 a bug)."""
    return run_command(argv, (generate_parser, cmd_generate), show=(show_parser, cmd_show))


if __name__ == "__main__":
    raise SystemExit(main())
