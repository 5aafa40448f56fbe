"""A rerun recording (.rrd) of a dataset split: what the labels mean in 3-D.

For each image (one step on the ``image`` timeline) it logs, in the world
frame (= robot base frame, z up):

- ``world/camera``: the camera pose and pinhole (a frustum in the viewer),
  with the RGB image and the label boxes drawn on it;
- ``world/points``: the depth image back-projected into the world, coloured
  from the RGB image;
- ``world/objects/<name>``: each labelled clamp's frame (axes) at ``T_world_object``.

Open it with ``rerun FILE.rrd`` (the viewer ships with rerun-sdk).

:func:`recording` and :func:`log_camera_view` are the pieces every recording
of a workstation camera shares (the demo's too).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from datagen.io import TMP_PREFIX, read_depth_png, read_rgb, read_split
from datagen.preview import COLORS
from geometry.camera import depth_to_points
from geometry.transforms import transform_points


@contextmanager
def recording(out: Path, application_id: str) -> Iterator[Any]:
    """A rerun recording stream that saves to ``out`` (.rrd) atomically, with ``world`` declared z up.

    The stream writes under a temporary name that is moved into place when the
    block ends without an error, and removed otherwise.
    """
    import rerun as rr

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{TMP_PREFIX}{out.name}")
    rec = rr.RecordingStream(application_id)
    rec.save(str(tmp))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    done = False
    try:
        yield rec
        rec.flush()
        done = True
    finally:
        rec.disconnect()
        if done:
            tmp.replace(out)
        else:
            tmp.unlink(missing_ok=True)


def log_camera_view(
    rec: Any, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray, max_points: int = 40000
) -> None:
    """Log a camera view: ``world/camera`` (pose, pinhole, image) and ``world/points`` (its depth in the world).

    ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) m along the optical axis (0 = no
    reading), ``K`` (3, 3), ``T_world_camera`` (4, 4); at most ``max_points``
    evenly spaced points, coloured from the image.
    """
    import rerun as rr

    T = np.asarray(T_world_camera, dtype=np.float64)
    h, w = rgb.shape[:2]
    rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    rec.log("world/camera/image", rr.Pinhole(image_from_camera=K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF))
    rec.log("world/camera/image", rr.Image(rgb))
    pts, pix = depth_to_points(depth, K)
    if len(pts) > max_points:
        keep = np.linspace(0, len(pts) - 1, max_points).astype(int)
        pts, pix = pts[keep], pix[keep]
    rec.log("world/points", rr.Points3D(transform_points(T, pts), colors=rgb[pix[:, 0], pix[:, 1]], radii=0.0015))


def write_recording(data_dir: Path, out: Path, split: str = "train", n: int = 16, max_points: int = 40000) -> Path:
    """Write the recording of the first ``n`` images of ``split`` to ``out`` (.rrd) and return its path."""
    import rerun as rr

    coco, by_image = read_split(data_dir, split)
    names = {c["id"]: c["name"] for c in coco["categories"]}

    with recording(out, "tidybot-datagen") as rec:
        for step, im in enumerate(coco["images"][:n]):
            rec.set_time("image", sequence=step)
            rgb = read_rgb(data_dir / im["file_name"])
            depth = read_depth_png(data_dir / im["depth_file"], im["depth_scale"])
            log_camera_view(rec, rgb, depth, np.asarray(im["K"]), np.asarray(im["T_world_camera"]), max_points)
            anns = by_image.get(im["id"], [])
            rec.log(
                "world/camera/image/labels",
                rr.Boxes2D(
                    array=np.asarray([a["bbox"] for a in anns], dtype=np.float64).reshape(-1, 4),
                    array_format=rr.Box2DFormat.XYWH,
                    labels=[names[a["category_id"]] for a in anns],
                    colors=[COLORS.get(a["category_id"], (255, 255, 255)) for a in anns],
                ),
            )
            rec.log("world/objects", rr.Clear(recursive=True))
            for a in anns:
                To = np.asarray(a["T_world_object"])
                path = f"world/objects/{a.get('object_name', a['id'])}"
                rec.log(path, rr.Transform3D(translation=To[:3, 3], mat3x3=To[:3, :3]), rr.TransformAxes3D(0.03))
    return out
