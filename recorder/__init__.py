"""The demonstration recorder: the thesis' recording framework (section 3.1.1) around the simulated Panda.

Five subsystems, each a small abstract interface with one implementation for
the live simulated workstation (:class:`sim.world.World`):

- the Data Logger FSM (:mod:`recorder.logger`): samples ``T_base_tcp`` and the
  gripper opening at a fixed rate in simulated time and saves demonstrations in
  the learning package's file format (:mod:`learning.demonstrations`);
- the Robot Event Handler FSM (:mod:`recorder.robot`): hold (position
  control), teach (an admittance controller: a virtual hand wrench at the TCP
  moves the arm through joint drive targets from the Jacobian), prepare (go to
  the start pose), reset (home), open / close the gripper;
- the User Input Handler (:mod:`recorder.inputs`): one thread-safe queue of
  events and hand wrenches from the web GUI, the keyboard, a SpaceMouse and
  scripts, mapped by configuration (:class:`recorder.config.InputMapping`);
- the Information Display (:mod:`recorder.display`): log lines to a ring
  buffer (the GUI), the terminal and a rerun recording of the session;
- the Demo Recorder (:mod:`recorder.session`) that builds and connects them;
  :mod:`recorder.app` runs one headless from a script, :mod:`recorder.web`
  serves it as a web page (Starlette + uvicorn) with its HTTP API.

At prepare the clamps' and the bin's frames come from the workstation camera
(:mod:`recorder.vision`: the demo's calibration, detector and pose estimation);
the ground truth is written beside them for reporting only.

Notation: world frame = robot base frame, z up, metres, seconds; quaternions
scalar-first ``(w, x, y, z)``; a hand wrench is ``(fx, fy, fz, tx, ty, tz)`` in
N and N m in the base frame, applied at the TCP.

Owns: ``recorder/`` and what it writes under the chosen output folder.  Must
not touch: the world's scene description, the learning package's file format
(it uses its writer), the shipped detector weights; it never acts on ground
truth (the truth is only reported).
"""
