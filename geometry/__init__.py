"""geometry: the one place that owns rotation, rigid-transform and camera maths.

Every other package imports from here; nobody re-derives a quaternion product,
a transform inverse or a pinhole projection elsewhere.

Notation and conventions (shared by the whole toolkit)
------------------------------------------------------
- World frame = robot base frame: z up, metres, seconds.
- Quaternions are unit and scalar-first, ``q = (w, x, y, z)``, as SAPIEN's
  ``Pose``.  ``q`` and ``-q`` are the same rotation.
- ``T_a_b`` is the 4x4 homogeneous transform mapping coordinates in frame ``b``
  into frame ``a``: ``p_a = T_a_b @ p_b``.  Hence ``T_a_c = T_a_b @ T_b_c`` and
  ``T_b_a = invert_transform(T_a_b)``.
- Conversions are named ``<target>_from_<source>``.
- Camera frames follow OpenCV: x right, y down, z forward (optical axis).
  Pixel ``(u, v)`` has its origin at the centre of the top-left pixel;
  ``u = fx * X / Z + cx``, ``v = fy * Y / Z + cy``.

Modules
-------
quaternions
    product, conjugate, log/exp maps, geodesic distance, sign continuity,
    conversion to and from rotation matrices.
transforms
    rigid 4x4 transforms: validation, composition helpers, inverse, pose
    conversions, yaw about the world z axis; rotation matrices: about an axis,
    frames from an exact axis and a hinted one (Gram-Schmidt), the smallest
    rotation between two directions, the nearest rotation (SVD), roll-pitch-yaw
    (URDF: extrinsic x, y, z, ``R = Rz Ry Rx``); rotation and translation errors
    (degrees, millimetres); per-axis standard deviations carried into a rotated frame.
camera
    pinhole intrinsics, projection, back-projection, depth images to points,
    look-at camera poses, OpenGL <-> OpenCV camera frame conversion,
    pixel-centre <-> pixel-edge intrinsics and pixels, pixels of a resized image.

This package must not import any simulator, renderer or learning library;
numpy and scipy only.
"""
