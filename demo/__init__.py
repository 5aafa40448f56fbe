"""demo: the end-to-end simulated workstation cleanup that ``make demo`` runs.

It wires the toolkit's parts together the way a user would: it calibrates the
workstation camera (calibration), teaches and learns the pick and place skills
(learning, from the simulated teacher's demonstrations), sees the table
through the detector and the pose estimator (detector, pose), and executes
adapted trajectories on the simulated Panda (:mod:`sim`: the workcell, the
robot and the live world, PhysX contacts and a real parallel gripper).  It counts a success only when
the simulation shows the clamp inside the bin.

Modules
-------
teacher     simulated kinesthetic demonstrations of picking and placing
skills      demonstrations -> skill files (learning.fit_skill)
perception  calibration through the calibration CLI; detector + pose estimation
motion      TCP paths -> IK joint paths with speed limits
pipeline    the cleanup loop and its report
report      the printed table, the before/after PNG and the rerun recording
planning    grasp and drop candidates, IK and clearance along the whole path
collision   boxes of the workcell and of what the camera sees
cleanup     the perceive-plan-act loop, retries and memory
blind_spot  the table a bin hides from the workstation camera; the look into it from the hand
accounting  one outcome per attempt, one reason per clamp left on the table
bench       many episodes on a pool or Ray, resumable

Frames: the world frame is the robot base frame (z up, metres); every pose is
a 4x4 ``T_base_<frame>``.  The demo owns no maths and no file formats of its
own beyond report.json; ground truth is used only to report errors.
"""
