"""The dataset's reader: a split's COCO file and its annotations by image (see the package docstring)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_split(data_dir: Path, split: str) -> tuple[dict[str, Any], dict[int, list[dict[str, Any]]]]:
    """A split's COCO file and its annotations grouped by image id; FileNotFoundError names a missing split."""
    ann_path = data_dir / "annotations" / f"{split}.json"
    if not ann_path.exists():
        raise FileNotFoundError(f"no split {split!r} in {data_dir} (missing {ann_path})")
    coco = json.loads(ann_path.read_text())
    by_image: dict[int, list[dict[str, Any]]] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    return coco, by_image
