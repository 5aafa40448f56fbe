"""A rerun recording (.rrd) of a dataset split: what the labels mean in 3-D.

For each image (one step on the ``image`` timeline) it logs, in the world
frame (= robot base frame, z up):

- ``world/camera``: the camera pose and pinhole (a frustum in the viewer),
  with the RGB image and the label boxes drawn on it;
- ``world/points``: the depth image back-projected into the world, coloured
  from the RGB image;
- ``world/objects/<name>``: each labelled clamp's frame (axes) at ``T_world_object``.

Open it with ``rerun FILE.rrd`` (the viewer ships with rerun-sdk).

The pieces every recording of a workstation camera shares are in
:mod:`common.recording`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.recording import log_camera_view, rerun_recording
from datagen.preview import COLORS
from dataset import read_split


def write_recording(data_dir: Path, out: Path, split: str = "train", n: int = 16, max_points: int = 40000) -> Path:
    """Write the recording of the first ``n`` images of ``split`` to ``out`` (.rrd) and return its path."""
    import rerun as rr

    records = read_split(data_dir, split)
    names = records.names

    with rerun_recording(out, "tidybot-datagen") as rec:
        for step, im in enumerate(records.images[:n]):
            rec.set_time("image", sequence=step)
            cam = im.require_camera()
            log_camera_view(rec, im.rgb(), cam.depth(), cam.K, cam.T_base_camera, max_points)
            anns = im.annotations
            rec.log(
                "world/camera/image/labels",
                rr.Boxes2D(
                    array=np.asarray([a.bbox for a in anns], dtype=np.float64).reshape(-1, 4),
                    array_format=rr.Box2DFormat.XYWH,
                    labels=[names[a.category_id] for a in anns],
                    colors=[COLORS.get(a.category_id, (255, 255, 255)) for a in anns],
                ),
            )
            rec.log("world/objects", rr.Clear(recursive=True))
            for a in anns:
                To = a.require_pose()
                path = f"world/objects/{a.object_name or a.id}"
                rec.log(path, rr.Transform3D(translation=To[:3, 3], mat3x3=To[:3, :3]), rr.TransformAxes3D(0.03))
    return out
