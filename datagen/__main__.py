"""Command line: ``python -m datagen --out DIR ...`` generates; ``python -m datagen show DIR`` previews."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datagen.config import GenConfig
from datagen.generate import RENDERERS, DatasetError, generate
from sim.render_pyrender import PyrenderUnavailable
from sim.sampling import ViewConfig
from sim.vulkan import RenderDeviceError
from sim.workcell import CameraModel


def _splits(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three comma-separated fractions like 0.8,0.1,0.1, got {text!r}"
        ) from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated fractions like 0.8,0.1,0.1, got {text!r}")
    return vals  # type: ignore[return-value]


def generate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m datagen", description="Render a labelled synthetic workstation dataset."
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--scenes", type=int, default=120, help="number of scenes")
    p.add_argument("--views", type=int, default=10, help="camera views per scene (view 0 = workstation camera)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--workers", type=int, default=1, help="local processes, one SAPIEN scene each")
    p.add_argument("--splits", type=_splits, default=(0.8, 0.1, 0.1), help="train,val,test fractions (by scene)")
    p.add_argument("--depth-noise", choices=["none", "kinect"], default="none")
    p.add_argument("--renderer", default="sapien", help="sapien (Vulkan) or pyrender (OpenGL through EGL)")
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="shard scenes over Ray: local (a private instance), auto, or HOST:PORT; --workers actors",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a dataset made with other arguments")
    p.add_argument("--preview", action="store_true", help="also write OUT/preview.png (a contact sheet)")
    return p


def show_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m datagen show", description="Draw a dataset's labels on a contact sheet."
    )
    p.add_argument("data", type=Path)
    p.add_argument("--split", default="train")
    p.add_argument("--n", type=int, default=16)
    p.add_argument(
        "--out", type=Path, default=None, help="sheet PNG (default DATA/preview.png); the .rrd recording goes beside it"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        if argv[:1] == ["show"]:
            from datagen.preview import write_contact_sheet

            a = show_parser().parse_args(argv[1:])
            if a.n < 1:
                raise DatasetError(f"--n must be >= 1, got {a.n}")
            from datagen.recording import write_recording

            sheet = write_contact_sheet(a.data, a.out or a.data / "preview.png", a.split, a.n)
            rrd = write_recording(a.data, sheet.with_suffix(".rrd"), a.split, a.n)
            print(f"datagen: wrote {sheet} and {rrd} (open it with: rerun {rrd})")
            return 0
        a = generate_parser().parse_args(argv)
        cfg = GenConfig(
            scenes=a.scenes,
            views=a.views,
            seed=a.seed,
            splits=a.splits,
            depth_noise=a.depth_noise,
            renderer=a.renderer,
            view=ViewConfig(camera=CameraModel(width=a.width, height=a.height)),
        )
        if a.renderer not in RENDERERS:
            raise DatasetError(f"--renderer {a.renderer!r} is not available; expected one of {', '.join(RENDERERS)}")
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
    except (DatasetError, FileNotFoundError, ValueError, RenderDeviceError, PyrenderUnavailable) as exc:
        print(f"datagen: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
