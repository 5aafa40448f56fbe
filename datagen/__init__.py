"""datagen: procedural workstation scenes rendered into a labelled COCO dataset.

Frames and units
----------------
- World frame = robot base frame (``panda_link0``): z up, metres; x points
  across the table away from the robot, y to the robot's left.  The table top
  is the plane ``z = workcell.TABLE_TOP_Z = 0``.
- Quaternions are scalar-first (w, x, y, z) like SAPIEN's ``Pose``; poses are
  stored as 4x4 matrices ``T_world_<frame>``.
- Cameras follow OpenCV (x right, y down, z forward); ``K`` uses the
  pixel-centre convention.  The world itself (workcell, robot, assets, scene
  sampling, physics, rendering) is :mod:`sim`'s.

Pipeline (plain data between the steps)
---------------------------------------
``sim.sampling.sample_scene`` (SceneSpec: objects, lights, views, robot joints;
PhysX settles loose objects) -> a renderer (``sim.render_sapien.SapienRenderer``: RGB,
depth, per-pixel object index) -> ``labels.view_annotations`` (RLE masks,
tight boxes, visibility) -> ``generate`` (atomic files, shards, resume, merge).

Output contract (read by :func:`dataset.read_split` alone)
----------------------------------------------------------
::

    OUT/images/<split>/<image_id:06d>.png     RGB
    OUT/depth/<split>/<image_id:06d>.png      uint16 millimetres, 0 = no reading
    OUT/annotations/<split>.json              COCO
    OUT/dataset.json                          config, seed, versions, counts, skipped

COCO ``images[]`` carry ``id``, ``file_name`` (relative to OUT), ``width``,
``height``, ``scene_id``, ``view`` (``workstation`` or ``sampled``),
``depth_file``, ``depth_scale`` (0.001), ``K`` (3x3) and ``T_world_camera``
(4x4, camera -> world).  ``annotations[]`` carry ``id`` (>= 1), ``image_id``,
``category_id``, ``bbox`` [x, y, w, h] tight on the visible mask, ``area``
(visible pixels), ``iscrowd`` 0, ``segmentation`` (compressed RLE),
``T_world_object`` (4x4), ``visib_fract`` and ``object_name``.  Categories:
1 ``clamp_on_rail`` (peg in a rail hole), 2 ``clamp_off_rail``.

Owns: turning simulated scenes into the dataset (labels, files, shards, resume,
merge, previews, recordings).  Must not: define facts about the world (those are
:mod:`sim`'s), train, detect or estimate poses.
"""
