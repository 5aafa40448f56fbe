"""dataset: the contract of the labelled data set, and its one reader.

``python -m datagen`` writes a data set; detector, pose, ``datagen show`` and
the benchmarks read it, all through :func:`read_split`, into the plain records
of :mod:`dataset.records` (detectron2-style: read in one place, checked once;
nobody downstream parses the JSON or knows the file layout).

Contract
--------
::

    DIR/images/<split>/<image_id:06d>.png     RGB (greyscale, RGBA and 16-bit files are converted)
    DIR/depth/<split>/<image_id:06d>.png      uint16, depth_scale metres per unit, 0 = no reading
    DIR/annotations/<split>.json              COCO
    DIR/dataset.json                          how it was made: config, seed, versions, counts

COCO ``images[]``: ``id``, ``file_name`` (relative to DIR), ``width``, ``height``;
datagen adds ``view`` (``workstation`` or ``sampled``), ``scene_id``,
``depth_file``, ``depth_scale``, ``K`` (3, 3; OpenCV, pixel-centre convention)
and ``T_world_camera`` (4, 4).  ``annotations[]``: ``id``, ``image_id``,
``category_id``, ``bbox`` [x, y, w, h] (pixels, pixel-edge convention);
datagen adds ``area``, ``iscrowd``, ``segmentation`` (compressed RLE of the
visible mask), ``T_world_object`` (4, 4), ``visib_fract`` and ``object_name``.
``categories[]``: ``id``, ``name``.  The world frame is the robot base frame, so
``T_world_*`` are read as ``T_base_*``.

What datagen adds is optional to the reader, so any COCO detection set can be
read; :meth:`records.ImageRecord.require_camera` and
:meth:`records.Annotation.require_pose` refuse, naming the image, where a
consumer needs it and the file lacks it.

Modules
-------
records     Category, Annotation, Camera, ImageRecord, Split (frozen dataclasses)
reader      read_split (checks the structure once; DatasetError names the fault)

Owns: the layout and the reading of a data set.  Must not: write one (datagen
does), or know what a detector or a pose estimator does with it.
"""

from dataset.reader import read_split
from dataset.records import Annotation, Camera, Category, DatasetError, ImageRecord, Split

__all__ = ["Annotation", "Camera", "Category", "DatasetError", "ImageRecord", "Split", "read_split"]
