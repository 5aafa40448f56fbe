"""Plans the arm can execute: grasp and drop candidates, skill plans, each checked end to end before it moves.

A :class:`Motion` is a TCP path with the joint path that tracks it and its time
stamps.  Nothing moves until the whole pick-lift-place sequence has one
(:meth:`Planner.cycle`): IK along every sample (so a plan that leaves the
Panda's reach midway is found before the arm moves, never during) and, with
the default planner, clearance from the workcell and from everything the
camera sees on the table (:mod:`demo.collision`).

Two planners (``DemoConfig.planner``):

``vanilla``
    the thesis' (section 3.2.3): the pick skill with via points at its ends only
    (start = the hand, end = the grasp), the place skill learned in the bin's
    frame with via points at its ends; one grasp, one drop pose, IK checked,
    nothing else.
``via`` (default)
    the fix.  Candidates are tried in order until one is executable and clear:

    1. each grasp of the clamp (:func:`grasp_candidates`: across it, then along
       it, each with the hand's two half turns), with the fingers opened only as
       far as that grasp needs, planned by the pick skill with a third via point
       at the pre-grasp pose above the clamp, at the phase where the
       demonstrations pass it, so the hand always descends straight onto the
       clamp;
    2. the same grasps reached by a joint-space move above the clamp and a
       straight descent;

    and for the carry, each drop pose over the bin (its centre first, then points
    nearer the robot, then with the hand tilted towards the robot), planned by the
    place skill learned in the *carry* frame (:func:`demo.teacher.carry_frame`)
    through a via point above the drop pose, then by the joint-space fallback.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from common.types import FloatArray
from demo import teacher
from demo.collision import Box, Scene, clamp_box, first_collision
from demo.motion import IK, Unreachable, joint_path, segment_times, solve_far, straight_line
from geometry.quaternions import exp_at, matrix_from_quaternion, quaternion_from_matrix
from geometry.transforms import invert_transform, rotation_about_axis, rotation_about_z, yaw_of
from learning.skill import Skill
from pose.grasp import FINGERTIP_REACH, HOME_TCP_YAW, PAD_HALF_WIDTH, finger_opening, grasp_of_transform
from sim import robot
from sim import workcell as wc

PLANNERS = ("via", "vanilla")
"""The planners of :class:`Planner`; see the module docstring."""
SAMPLES = 200
"""TCP samples of a skill plan."""
SAFE_HEIGHT = 0.22
"""TCP height of the joint-space fallback's transit (m): above the bin's rim with a clamp hanging below."""
DROP_MARGIN = 0.045
"""A drop point keeps this far inside the bin's inner walls (m): the clamp hangs within 4 cm of the TCP."""
DROP_TILTS_DEG = (0.0, 20.0, 35.0)
"""Tilts of the hand towards the robot tried for a drop pose out of reach with the hand vertical (deg)."""
GRASP_TILTS_DEG = (15.0, 30.0, 45.0)
"""Tilts of the hand about its closing axis tried after the top-down grasps (deg)."""
GRASP_LEANS_DEG = (15.0, 25.0)
"""Leans of the hand towards the robot base, tried last: a clamp 0.82-0.85 m out beside the bin is reached
only by a hand tilted 30-45 deg about its closing axis, which meets the bin's wall, or by one leaning in
(deg)."""
FINGER_SPARE = 0.009
"""Each open finger passes the clamp with this much to spare (m): pose error and the descent's tremor."""


@dataclass(frozen=True)
class Motion:
    """An executable path: TCP poses, the joint path that tracks them, and when each sample is reached."""

    name: str  # which planner or repair made it
    positions: FloatArray  # (n, 3) m, TCP in the base frame
    quaternions: FloatArray  # (n, 4) TCP orientation, scalar first
    joints: FloatArray  # (n, 9) rad / m
    times: FloatArray  # (n,) s from the start


@dataclass(frozen=True)
class Grasp:
    """One way to take a clamp: the TCP pose and how far each finger opens for the descent."""

    T: FloatArray  # (4, 4) T_base_tcp
    opening: float  # m per finger
    name: str  # across | along, and the half turn


@dataclass(frozen=True)
class Cycle:
    """The three motions of one pick and place, all checked before the arm moves."""

    grasp: Grasp
    pick: Motion
    lift: Motion
    place: Motion


def lifted(T: FloatArray, dz: float) -> FloatArray:
    """``T`` moved along base z by ``dz`` (m)."""
    return teacher.lifted(T, dz)


def phase_nearest(skill: Skill, p_local: FloatArray) -> float:
    """The phase in [0.05, 0.95] where the skill's learned mean passes nearest to ``p_local`` (3,) (skill frame, m)."""
    db = skill.database
    inner = (db.t > 0.05) & (db.t < 0.95)
    d = np.linalg.norm(db.mean[inner, :3] - p_local, axis=1)
    return float(db.t[inner][int(np.argmin(d))])


# ------------------------------------------------------------------ candidates
def tilted(grasp: FloatArray, degrees: float) -> FloatArray:
    """The grasp with the hand tilted by ``degrees`` about its closing axis (y_tcp), raised so that the
    lowest fingertip corner stays where the untilted fingertips were."""
    a = np.radians(degrees)
    T = grasp.copy()
    T[:3, :3] = grasp[:3, :3] @ rotation_about_axis([0.0, 1.0, 0.0], a)
    T[2, 3] += FINGERTIP_REACH * (np.cos(a) - 1.0) + PAD_HALF_WIDTH * abs(np.sin(a))
    return T


FINGER_THICKNESS = 0.0265
"""Thickness of a Panda finger along the closing axis (m), from its collision mesh."""


def fingertip_corners(T: FloatArray, opening: float) -> FloatArray:
    """The lower corners (8, 3) of both fingers in the base frame, the hand at ``T`` open by ``opening`` (m)."""
    c = [
        [sx * PAD_HALF_WIDTH, sy * (opening + t), FINGERTIP_REACH]
        for sx in (-1.0, 1.0)
        for sy in (-1.0, 1.0)
        for t in (0.0, FINGER_THICKNESS)
    ]
    return np.asarray(c) @ T[:3, :3].T + T[:3, 3]


def leaned(grasp: Grasp, degrees: float) -> Grasp:
    """The grasp with the hand's top leaning towards the robot base by ``degrees``, about the horizontal axis
    across the line from the base to the grasp, raised so that the lowest fingertip corner stays where the
    lowest one was.

    Unlike :func:`tilted`, the lean need not be about the closing axis: one finger then ends higher than the
    other (by the opening times the sine of the lean's share about the other axis).
    """
    radial = np.array([*grasp.T[:2, 3], 0.0]) / max(float(np.linalg.norm(grasp.T[:2, 3])), 1e-9)
    axis = np.cross([0.0, 0.0, 1.0], radial)
    T = grasp.T.copy()
    # about z x r by -lean, the hand's z axis (pointing down) turns away from the base: its top leans towards it
    T[:3, :3] = rotation_about_axis(axis, -np.radians(degrees)) @ grasp.T[:3, :3]
    T[2, 3] += fingertip_corners(grasp.T, grasp.opening)[:, 2].min() - fingertip_corners(T, grasp.opening)[:, 2].min()
    return replace(grasp, T=T, name=f"{grasp.name} lean {degrees:.0f}")


RAIL_CLEARANCE = 0.002
"""A finger over a rail stays this far above its top (m): the rails are where the workcell says, while the
4 mm above the clamp's own support (GraspConfig.fingertip_clearance) also covers the pose estimate's error."""
MIN_CONTACT = 0.004
"""A grasp must leave the pads this much of the clamp's height to hold (m)."""


def clear_of_supports(grasp: Grasp, T_base_object: FloatArray) -> Grasp | None:
    """The grasp raised until both fingers clear the rail top under them by :data:`RAIL_CLEARANCE`, or
    None when the raised fingertips would leave the pads less than :data:`MIN_CONTACT` of the clamp.

    A clamp beside a rail has the rail under one finger, which the clearance above the clamp's own
    support does not see.
    """
    from pose.clamp_model import clamp_model
    from pose.support import known_support_height

    T = grasp.T
    u, v = np.meshgrid(np.linspace(-PAD_HALF_WIDTH, PAD_HALF_WIDTH, 5), np.linspace(0.0, FINGER_THICKNESS, 6))
    feet = []
    for side in (1.0, -1.0):
        across = side * (grasp.opening + v.ravel())
        feet.append(T[:2, 3] + np.outer(u.ravel(), T[:2, 0]) + np.outer(across, T[:2, 1]))
    highest = float(known_support_height(np.concatenate(feet)).max())
    tip = T[2, 3] - FINGERTIP_REACH
    if tip >= highest + RAIL_CLEARANCE:
        return grasp
    raised = lifted(T, highest + RAIL_CLEARANCE - tip)
    top = float((clamp_model().points @ T_base_object[:3, :3].T + T_base_object[:3, 3])[:, 2].max())
    if top - (highest + RAIL_CLEARANCE) < MIN_CONTACT:
        return None
    return replace(grasp, T=raised, name=f"{grasp.name} raised")


def grasp_candidates(T_base_object: FloatArray, support_z: float) -> list[Grasp]:
    """The grasps of a clamp in the order they are tried: top-down across it, then along it, each with the
    half turn of the hand nearest the home yaw first; then the same tilted by :data:`GRASP_TILTS_DEG` about
    the closing axis (the hand leans away from a bin wall or a neighbour, or towards a robot far away);
    last, leaning towards the base by :data:`GRASP_LEANS_DEG` (:func:`leaned`)."""
    upright = []
    for lengthwise in (False, True):
        for k in (0, 1):
            T = grasp_of_transform(
                T_base_object, support_z, reference_yaw=HOME_TCP_YAW + k * np.pi, lengthwise=lengthwise
            )
            opening = finger_opening(T_base_object, T, FINGER_SPARE)
            upright.append(Grasp(T, opening, f"{'along' if lengthwise else 'across'}{'/turned' if k else ''}"))
    out = list(upright)
    for tilt in GRASP_TILTS_DEG:
        for sign in (1.0, -1.0):
            out += [Grasp(tilted(g.T, sign * tilt), g.opening, f"{g.name} tilt {sign * tilt:+.0f}") for g in upright]
    out += [leaned(g, lean) for lean in GRASP_LEANS_DEG for g in upright]
    return [c for g in out if (c := clear_of_supports(g, T_base_object)) is not None]


def grasp_reachable(ik: IK, T_base_object: FloatArray, support_z: float) -> bool:
    """True when some grasp of the clamp and its pre-grasp pose have IK solutions from home."""
    for grasp in grasp_candidates(T_base_object, support_z):
        q_above, ok = solve_far(ik, lifted(grasp.T, teacher.APPROACH_HEIGHT), robot.HOME_QPOS)
        if ok and ik(grasp.T, q_above)[1]:
            return True
    return False


def drop_candidates(T_base_bin: FloatArray) -> list[FloatArray]:
    """TCP poses (4, 4) over the bin where the clamp may be let go, in the order they are tried.

    The bin's centre first; then points towards the robot base, as far as
    :data:`DROP_MARGIN` inside the inner walls; each with the hand vertical, then
    tilted towards the robot by :data:`DROP_TILTS_DEG` (a far bin is reached with a
    tilted hand, and the clamp still falls straight down into it).
    """
    sx, sy, _ = wc.BIN_SIZE
    half = np.array([sx / 2 - wc.BIN_WALL - DROP_MARGIN, sy / 2 - wc.BIN_WALL - DROP_MARGIN])
    centre = T_base_bin[:3, 3]
    toward = -centre[:2] / max(float(np.linalg.norm(centre[:2])), 1e-9)  # towards the robot base
    R_bin = T_base_bin[:2, :2]
    local = R_bin.T @ toward  # the same direction in the bin's axes
    scale = float(np.min(half / np.maximum(np.abs(local), 1e-9)))
    axis = np.array([-toward[1], toward[0], 0.0])  # horizontal, across the way to the robot
    out = []
    for tilt in DROP_TILTS_DEG:
        for f in (0.0, 0.5, 1.0):
            T = teacher.drop_pose(T_base_bin)
            T[:2, 3] = centre[:2] + R_bin @ (f * scale * local)
            T[:3, :3] = rotation_about_axis(axis, np.radians(tilt)) @ T[:3, :3]
            out.append(T)
    return out


def drop_in_carry(place: Skill, T_drop: FloatArray, T_start: FloatArray) -> FloatArray:
    """``T_drop`` or its half turn about the hand's z axis, whichever is nearer the learned end orientation.

    The hand is symmetric under that half turn and the clamp falls the same
    either way; the one closer to the demonstrations' end orientation in the
    carry frame keeps the KMP well inside its tangent space.
    """
    frame_inv = invert_transform(teacher.carry_frame(T_start, T_drop))
    x_end = matrix_from_quaternion(exp_at(place.q_ref, place.database.mean[-1:, 3:6])[0])[:2, 0]
    learned = float(np.arctan2(x_end[1], x_end[0]))
    flipped = T_drop.copy()
    flipped[:3, :3] = T_drop[:3, :3] @ rotation_about_z(np.pi)
    return max((T_drop, flipped), key=lambda T: float(np.cos(yaw_of(frame_inv @ T) - learned)))


def join(name: str, parts: list[Motion]) -> Motion:
    """One motion from consecutive parts (each part's first sample repeats the previous one's last)."""
    times, t0 = [parts[0].times], float(parts[0].times[-1])
    for m in parts[1:]:
        times.append(m.times[1:] + t0)
        t0 = float(times[-1][-1]) if len(m.times) > 1 else t0
    return Motion(
        name,
        np.concatenate([parts[0].positions] + [m.positions[1:] for m in parts[1:]]),
        np.concatenate([parts[0].quaternions] + [m.quaternions[1:] for m in parts[1:]]),
        np.concatenate([parts[0].joints] + [m.joints[1:] for m in parts[1:]]),
        np.concatenate(times),
    )


# --------------------------------------------------------------------- planner
class Planner:
    """Plans pick-and-place cycles with the learned skills, checking each candidate before the arm moves.

    Parameters
    ----------
    ik : the arm's inverse kinematics, ``ik(T_base_tcp, q_init) -> (q, ok)``.
    skills : ``pick`` (frame ``approach``), ``place`` (frame ``carry``), ``place_bin`` (frame ``bin``).
    name : one of :data:`PLANNERS`.
    T_bin : (4, 4) the bin's pose (part of the workcell, like the rails).
    """

    def __init__(self, ik: IK, skills: dict[str, Skill], name: str, T_bin: FloatArray) -> None:
        if name not in PLANNERS:
            raise ValueError(f"planner {name!r}: expected one of {', '.join(PLANNERS)}")
        self.ik, self.skills, self.name, self.T_bin = ik, skills, name, T_bin
        self.scene: Scene | None = None
        self.failures: list[str] = []  # why the candidates of the last cycle were refused

    def motion(self, name: str, positions: FloatArray, quaternions: FloatArray, q_start: FloatArray, nominal: float,
               opening: float, carried: Box | None = None) -> Motion:  # fmt: skip
        """The motion along a TCP path with the fingers at ``opening``: IK everywhere, then clearance (the
        default planner); :class:`Unreachable` naming the first problem otherwise."""
        path = joint_path(self.ik, positions, quaternions, q_start)
        path[:, robot.ARM_JOINTS :] = opening
        if self.scene is not None:
            hit = first_collision(self.scene, path, carried=carried)
            if hit:
                raise Unreachable(f"{name}: {hit}")
        return Motion(name, positions, quaternions, path, segment_times(path, positions, nominal))

    def transit(self, name: str, q_start: FloatArray, T_start: FloatArray, T_goal: FloatArray, descend: float,
                opening: float, carried: Box | None = None) -> Motion:  # fmt: skip
        """Rise to :data:`SAFE_HEIGHT`, move in joint space above ``T_goal``, then descend straight onto it."""
        up = lifted(T_start, max(0.0, SAFE_HEIGHT - T_start[2, 3]))
        above = lifted(T_goal, descend)
        rise = self.motion(name, *straight_line(T_start, up, 20), q_start, 0.8, opening, carried)
        down = self.descent(name, above, T_goal, rise.joints[-1], opening, carried)
        q_above = down.joints[0]
        joints = np.linspace(rise.joints[-1], q_above, 60)
        tcp = [robot.tcp_pose(q) for q in joints]
        positions = np.array([T[:3, 3] for T in tcp])
        if positions[:, 2].min() < min(up[2, 3], above[2, 3]) - 0.05:
            raise Unreachable(f"{name}: the joint-space transit dips towards the table")
        if self.scene is not None and (hit := first_collision(self.scene, joints, carried=carried)):
            raise Unreachable(f"{name}: {hit}")
        quats = np.array([quaternion_from_matrix(T[:3, :3]) for T in tcp])
        middle = Motion(name, positions, quats, joints, segment_times(joints, positions, 2.0))
        return join(name, [rise, middle, down])

    def descent(self, name: str, above: FloatArray, T_goal: FloatArray, q_from: FloatArray, opening: float,
                carried: Box | None = None) -> Motion:  # fmt: skip
        """The straight descent from ``above`` onto ``T_goal``, tracked from the top (IK of ``above`` from
        ``q_from`` or the seeds, each sample from the one before), or else from the bottom up (IK of the goal
        first, each sample above from the one below, then run downwards): near the edge of the reach the
        goal's own solution may lie on the one branch that reaches the top; :class:`Unreachable` (the top's
        reason) when neither works."""
        positions, quaternions = straight_line(above, T_goal, 25)
        q_above, ok = solve_far(self.ik, above, q_from)
        top = Unreachable(f"{name}: no IK solution above the goal (TCP at {np.round(above[:3, 3], 3).tolist()} m)")
        if ok:
            try:
                return self.motion(name, positions, quaternions, q_above, 1.0, opening, carried)
            except Unreachable as exc:
                top = exc
        q_goal, ok = solve_far(self.ik, T_goal, q_from)
        if not ok:
            raise top
        try:
            rising = self.motion(name, positions[::-1], quaternions[::-1], q_goal, 1.0, opening, carried)
        except Unreachable:
            raise top from None
        joints = rising.joints[::-1].copy()
        return Motion(name, positions, quaternions, joints, segment_times(joints, positions, 1.0))

    # ------------------------------------------------------------------ pick
    def pick_motions(
        self, grasps: list[Grasp], T_start: FloatArray, q_start: FloatArray
    ) -> Iterator[tuple[Grasp, Motion]]:
        """Pick motions that passed every check, with the grasp each ends in (refusals go to ``failures``)."""
        pick = self.skills["pick"]
        options = [("vanilla", grasps[0])] if self.name == "vanilla" else []
        if self.name == "via":
            options = [("skill", g) for g in grasps] + [("joint", g) for g in grasps]
        for kind, grasp in options:
            try:
                if kind == "joint":
                    yield (
                        grasp,
                        self.transit("joint", q_start, T_start, grasp.T, teacher.APPROACH_HEIGHT, grasp.opening),
                    )
                    continue
                vias = []
                if kind == "skill":  # straight down onto the clamp from the pre-grasp pose
                    s = phase_nearest(pick, np.array([0.0, 0.0, teacher.APPROACH_HEIGHT]))
                    vias.append((s, lifted(grasp.T, teacher.APPROACH_HEIGHT)))
                frame = teacher.approach_frame(grasp.T)
                plan = pick.plan(frame, T_start, grasp.T, SAMPLES, via_poses=vias, covariances=False)
                yield (
                    grasp,
                    self.motion(kind, plan.positions, plan.quaternions, q_start, float(plan.t[-1]), grasp.opening),
                )
            except Unreachable as exc:
                self.failures.append(f"pick {kind} {grasp.name}: {exc}")

    # ----------------------------------------------------------------- place
    def place_motions(self, T_start: FloatArray, q_start: FloatArray, carried: Box) -> Iterator[Motion]:
        """Place motions from the lifted pose that passed every check (refusals go to ``failures``)."""
        held = float(q_start[robot.ARM_JOINTS])
        if self.name == "vanilla":
            drop = teacher.drop_pose(self.T_bin)
            plan = self.skills["place_bin"].plan(self.T_bin, T_start, drop, SAMPLES, covariances=False)
            try:
                yield self.motion("vanilla", plan.positions, plan.quaternions, q_start, float(plan.t[-1]), held)
            except Unreachable as exc:
                self.failures.append(f"place vanilla: {exc}")
            return
        place = self.skills["place"]
        drops = [drop_in_carry(place, T, T_start) for T in drop_candidates(self.T_bin)]
        s = phase_nearest(place, np.array([0.0, 0.0, 0.04]))
        for k, drop in enumerate(drops):
            frame = teacher.carry_frame(T_start, drop)
            plan = place.plan(frame, T_start, drop, SAMPLES, via_poses=[(s, lifted(drop, 0.04))], covariances=False)
            try:
                yield self.motion("skill", plan.positions, plan.quaternions, q_start, float(plan.t[-1]), held, carried)
            except Unreachable as exc:
                self.failures.append(f"place skill drop {k}: {exc}")
        for k, drop in enumerate(drops):
            try:
                yield self.transit("joint", q_start, T_start, drop, 0.04, held, carried)
            except Unreachable as exc:
                self.failures.append(f"place joint drop {k}: {exc}")

    # ----------------------------------------------------------------- cycle
    def cycle(self, T_base_object: FloatArray, support_z: float, T_tcp: FloatArray, q_now: FloatArray,
              scene: Scene | None = None, dz: float = 0.0, turn_first: bool = False) -> Cycle:  # fmt: skip
        """The first executable pick, lift and place of a clamp estimated at ``T_base_object``.

        ``scene`` is what the motion must keep clear of (the default planner; the vanilla one ignores it);
        ``dz`` moves every grasp along base z (a retry's corrected height); ``turn_first`` tries the other
        half turn of the hand first.  Raises :class:`Unreachable` with the reasons when nothing is executable.
        """
        self.scene = scene if self.name == "via" else None
        self.failures = []
        grasps = [replace(g, T=lifted(g.T, dz)) for g in grasp_candidates(T_base_object, support_z)]
        if turn_first:  # the other half turn of every grasp first
            grasps = sorted(grasps, key=lambda g: "/turned" not in g.name)
        for grasp, pick in self.pick_motions(grasps, T_tcp, q_now):
            up = lifted(grasp.T, teacher.LIFT_HEIGHT)
            held = max(0.0, grasp.opening - FINGER_SPARE - 0.002)
            carried = clamp_box(invert_transform(grasp.T) @ T_base_object)  # rides on the TCP from here on
            try:
                lift = self.motion("lift", *straight_line(grasp.T, up, 30), pick.joints[-1], 1.2, held)
            except Unreachable as exc:
                self.failures.append(f"lift {grasp.name}: {exc}")
                continue
            for place in self.place_motions(up, lift.joints[-1], carried):
                return Cycle(grasp, pick, lift, place)
        raise Unreachable("; ".join(self.failures[-3:]) or "no candidate")
