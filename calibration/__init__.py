"""calibration: chessboard intrinsics and eye-to-hand calibration of the workstation camera.

The workstation camera is fixed in the world; the robot carries a chessboard
plate rigidly fixed to its hand.  Each image is paired with the robot's TCP
pose, and the calibration recovers where the camera sits in the robot's world.

Frames and notation (``T_a_b`` maps coordinates in frame b into frame a,
``p_a = T_a_b @ p_b``; metres; see ``geometry``)
--------------------------------------------------------------------------------
base
    The robot base frame = the world frame (z up).
gripper
    The frame whose pose the robot reports for each image: in the simulated
    workcell the TCP link ``panda_grasptarget`` (``sim.robot.TCP_LINK``).
camera
    The OpenCV camera frame of the workstation camera (x right, y down, z forward).
board
    The chessboard frame: origin at the first inner corner, x along a row of
    inner corners (``cols`` of them), y along a column (``rows``), z = x cross y
    pointing into the board, away from its printed face.  The outer square
    diagonal to corner 0 is black.

T_base_camera
    The camera's pose in the base frame: the answer of the hand-eye
    calibration, read by ``pose/`` and the demo through :func:`load_handeye`.
T_base_gripper
    The robot's reported pose for each image (``robot_poses.json``).
T_gripper_board
    The fixed mounting of the board on the gripper (estimated jointly).
T_camera_board
    The board's pose seen by the camera in one image (PnP).

Eye-to-hand closes the loop ``T_base_camera @ T_camera_board_i = T_base_gripper_i @ T_gripper_board``.

Modules
-------
errors       CalibrationError, the one exception for bad input.
board        the chessboard model (size, object points, square colours).
corners      image listing/reading, corner detection, canonical corner order.
intrinsics   cv2.calibrateCamera with per-view errors and outlier flagging.
board_pose   per-image board poses: solvePnP cross-checked with pycolmap.
handeye      every OpenCV hand-eye solver, the known traps, consistency residuals.
refine       joint least-squares refinement of T_base_camera and T_gripper_board.
io           JSON files (camera.json, robot_poses.json, samples.json, handeye.json), atomic writes.
viz          reprojection overlays (PNG) and a rerun recording.
poses        reachable, collision-free, diverse board poses for simulated capture.
render       the SAPIEN scene for simulated capture (workcell, robot, plate, camera).
capture      ``capture-sim``: images, robot_poses.json and ground_truth.json.
cli          the ``python -m calibration`` subcommands.

This package owns only calibration.  It reads the workcell and robot from
``sim`` (never redefines them) and all rotation/camera maths from
``geometry``; it must not touch other packages' files or outputs.
"""

from calibration.errors import CalibrationError
from calibration.io import load_handeye

__all__ = ["CalibrationError", "load_handeye"]
