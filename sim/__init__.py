"""sim: the simulated workstation that every part of the toolkit shares.

Frames and units
----------------
- World frame = robot base frame (``panda_link0``): z up, metres, seconds; x
  points across the table away from the robot, y to the robot's left.  The
  table top is the plane ``z = workcell.TABLE_TOP_Z = 0``.
- Quaternions are scalar-first (w, x, y, z) like SAPIEN's ``Pose``; poses are
  4x4 matrices ``T_world_<frame>``.
- Cameras follow OpenCV (x right, y down, z forward); ``K`` uses the
  pixel-centre convention.  The SAPIEN/OpenGL conversions live in
  :mod:`sim.render_sapien`; all maths in :mod:`geometry`.

Modules
-------
- ``workcell``: dimensions of the table, rails, bin, object zones, the
  workstation camera (:class:`workcell.CameraModel`) and the camera on the hand;
- ``robot``: the Franka Panda (URDF, forward kinematics, IK, gripper, home);
- ``assets``: meshes (clamp, rails, bin, distractors) and textures;
- ``records``: the scene records (:class:`records.SceneSpec`,
  :class:`records.ObjectSpec`, ...) and the labelled :class:`records.Category`;
- ``sampling``: the seeded scene sampler (:func:`sampling.sample_scene`);
- ``physics``: PhysX settling of loose objects;
- ``render_sapien``, ``render_pyrender``, ``vulkan``: SAPIEN and pyrender scene
  building and rendering (RGB, depth, object ids), lavapipe set-up;
- ``depth_noise``: the depth sensor's noise model;
- ``masks``: an object's silhouette in a view without occlusion (:func:`masks.amodal_mask`);
- ``world``: the live world of the demo and the recorder: PhysX with the
  Panda's joint drives and fingers, the workstation camera and the one on the hand,
  clamps that move.

Owns: facts about the world and how to simulate it.  Must not: write datasets
(``datagen``), train or detect (``detector``), estimate poses (``pose``), plan or
learn (``demo``, ``learning``).  Nothing in ``sim`` imports those packages.
"""
