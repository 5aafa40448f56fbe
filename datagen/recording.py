"""A rerun recording (.rrd) of a dataset split: what the labels mean in 3-D.

For each image (one step on the ``image`` timeline) it logs, in the world
frame (= robot base frame, z up):

- ``world/camera``: the camera pose and pinhole (a frustum in the viewer),
  with the RGB image and the label boxes drawn on it;
- ``world/points``: the depth image back-projected into the world, coloured
  from the RGB image;
- ``world/objects/<name>``: each labelled clamp's frame (axes) at ``T_world_object``.

Open it with ``rerun FILE.rrd`` (the viewer ships with rerun-sdk).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.io import read_depth_png, read_rgb, read_split
from datagen.preview import COLORS
from geometry.camera import depth_to_points
from geometry.transforms import transform_points


def write_recording(data_dir: Path, out: Path, split: str = "train", n: int = 16, max_points: int = 40000) -> Path:
    """Write the recording of the first ``n`` images of ``split`` to ``out`` (.rrd) and return its path."""
    import rerun as rr

    coco, by_image = read_split(data_dir, split)
    names = {c["id"]: c["name"] for c in coco["categories"]}

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".tmp-{out.name}")
    rec = rr.RecordingStream("tidybot-datagen")
    rec.save(str(tmp))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for step, im in enumerate(coco["images"][:n]):
        rec.set_time("image", sequence=step)
        rgb = read_rgb(data_dir / im["file_name"])
        depth = read_depth_png(data_dir / im["depth_file"], im["depth_scale"])
        K = np.asarray(im["K"])
        T = np.asarray(im["T_world_camera"])
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        rec.log(
            "world/camera/image",
            rr.Pinhole(image_from_camera=K, resolution=[im["width"], im["height"]], camera_xyz=rr.ViewCoordinates.RDF),
        )
        rec.log("world/camera/image", rr.Image(rgb))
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
        pts, pix = depth_to_points(depth, K)
        if len(pts) > max_points:
            keep = np.linspace(0, len(pts) - 1, max_points).astype(int)
            pts, pix = pts[keep], pix[keep]
        rec.log("world/points", rr.Points3D(transform_points(T, pts), colors=rgb[pix[:, 0], pix[:, 1]], radii=0.0015))
        rec.log("world/objects", rr.Clear(recursive=True))
        for a in anns:
            To = np.asarray(a["T_world_object"])
            path = f"world/objects/{a.get('object_name', a['id'])}"
            rec.log(path, rr.Transform3D(translation=To[:3, 3], mat3x3=To[:3, :3]), rr.TransformAxes3D(0.03))
    rec.flush()
    rec.disconnect()
    tmp.replace(out)
    return out
