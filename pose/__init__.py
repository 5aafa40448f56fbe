"""pose: from detections and depth to clamp poses in the robot base frame, with orientation, and grasps.

What it owns: the box-centre baseline of the reference thesis (section 3.3.3), the
robust depth + model method, grasp and approach poses for the demo, evaluation
against the labels, pictures, and ``python -m pose estimate|eval``.  It reads the
workcell and the clamp model from ``sim`` (never redefines them), all
rotation and camera maths from ``geometry``, detections from ``detector`` (at run
time, only with ``--weights``) and ``T_base_camera`` from ``calibration``; it must
not touch other packages' files or outputs, and never modifies a dataset.

Frames and notation (``T_a_b`` maps frame-b coordinates into frame a, ``p_a = T_a_b p_b``; metres, radians)
----------------------------------------------------------------------------------------------------------
base
    The robot base frame = the world frame of the dataset, z up; the table top is the
    plane ``z = TABLE_TOP_Z = 0`` and the rail tops ``z = RAIL_HEIGHT = 0.012`` over
    the rails (``sim.workcell``).
camera
    OpenCV (x right, y down, z forward); ``K`` maps it to pixels, ``T_base_camera``
    is its pose (the hand-eye calibration, or the dataset's ``T_world_camera``).
object
    The clamp frame of ``sim.assets`` (origin at the centre of the base block's
    bottom face, x along the long axis towards the taller lever, z up out of the base);
    ``T_base_object`` is what :func:`estimate` returns and what the labels give.
support
    A frame on the plane the clamp rests on, z along its normal (the identity
    rotation for the known, horizontal table and rails).
tcp
    ``panda_grasptarget``, z out of the hand, fingers closing along y (:mod:`pose.grasp`).

Equations
---------
Pixel ``(u, v)`` with depth ``Z`` back-projects to ``p_c = Z K^-1 [u, v, 1]^T`` and
``p_b = T_base_camera p_c`` (Eqs. 3.13-3.15 of the thesis).  ``center`` applies this
to the floor of the box centre (Eqs. 3.10-3.12).  ``robust`` models the clamp as
resting on a support plane in one of its resting poses ``(R_s, z_s)``
(:mod:`pose.clamp_model`), so its pose has three unknowns:

    T_base_object = T_base_support [Rz(yaw) R_s | (t_x, t_y, z_s)],

estimated from the box's depth points that are not table or rail: the robust centre
of the points corrected for the camera seeing only the near surface, yaw from the
points' principal axis (the lever end's height breaks the half-turn symmetry), and
ICP against the clamp mesh's visible surface (:mod:`pose.icp`).  Yaw is the
heading of the clamp's x axis about base z, ``atan2(R_10, R_00)``.

Modules
-------
errors      PoseError, the one exception for bad input.
config      one frozen dataclass per component, with commented defaults.
records     Detection, ObjectPose, Skipped, DepthView.
estimate    ``estimate`` / ``estimate_detailed``: the library call and its input checks.
baseline    the thesis's box-centre back-projection (``center``, ``center_table``).
points      box pixels, back-projection of a box, depth-continuity clustering.
support     known table and rails, RANSAC support planes.
clamp_model the clamp's surface samples and resting poses.
icp         visibility, ICP on the support plane (x, y, yaw), fit covariance.
robust      the robust method (``robust``, ``robust_noicp``).
grasp       ``grasp_pose`` and ``approach_pose`` (top-down, for the Panda).
masks       a detection's dark pixels as its object mask (the clamps are black).
pipeline    running methods over a split (read by :func:`dataset.read_split`) with ground-truth or detector boxes.
evaluate    matching, errors, the error table.
pictures    PNG overlays and a rerun recording.
cli         ``python -m pose estimate`` and ``python -m pose eval``.
"""

from pose.errors import PoseError
from pose.estimate import METHODS, estimate, estimate_detailed
from pose.grasp import approach_pose, grasp_pose
from pose.records import Detection, ObjectPose, Skipped

__all__ = [
    "METHODS",
    "Detection",
    "ObjectPose",
    "PoseError",
    "Skipped",
    "approach_pose",
    "estimate",
    "estimate_detailed",
    "grasp_pose",
]
