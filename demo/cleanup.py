"""The cleanup loop: look, choose a clamp, plan the whole pick and place, act, look again.

What the robot knows comes from the camera (through the calibration, the
detector and the pose estimator) and from its own joints (the finger opening
tells it whether it holds something).  The simulator's ground truth is read
only by :mod:`demo.accounting`, to tell the report what happened.

One attempt (:meth:`Cleanup.attempt`):

1. look from home: detections above ``min_score``, and weaker ones down to
   ``confirm_score`` when the pose fit confirms them (:func:`plausible`); a
   detection whose depth points do not fit the clamp model, or where the
   fitted clamp would hide surfaces the camera sees (a smaller object), is
   refused either way.  Looks remember each other: a strong detection where an
   earlier look kept a clamp needs only a looser fit (depth noise varies from
   look to look), and a weak one that fits as well as a strong one must is taken
   too where the look before saw such a fit or where an earlier look kept a clamp.
   A detection refused where an earlier look kept a clamp is fitted again in
   the resting pose kept there (:meth:`Cleanup.in_kept_pose`);
2. the target is the clamp nearest the robot base (the arm then never reaches
   over an unpicked clamp), skipping clamps given up;
3. a doubtful target (a weak detection, or one fitted as loosely as false
   detections are: :func:`needs_check`) is checked first by the camera on
   the hand, held 35 cm above it (:meth:`Cleanup.checked`): from close by a
   clamp's points fit the model to 1.0-1.4 mm, a capsule's, a box's or a
   cone's to 1.6 mm or worse (:func:`checks_out`).  A target the check
   refuses is given up without an attempt;
4. the whole pick, lift and place is planned and checked by IK
   (:func:`demo.planning.plan_cycle`) before the arm moves;
5. grasp, lift, carry, release; then home, out of the camera's view.

Before the table is called clear, one more look detects in zoomed windows of
the picture as well (:meth:`detector.Detector.detect_zoomed`): it finds small,
far clamps the whole picture misses.
Then the hand holds its own depth camera over what the workstation camera
cannot see: the band a bin between it and the table hides, and the table
behind the tall objects on it (:meth:`Cleanup.look_where_hidden`,
:mod:`demo.blind_spot`); what fits a clamp there is picked, and the hand looks
again until it finds nothing.  Its pose
comes from the arm's kinematics and the camera's mount on the hand (not
calibrated: :data:`sim.workcell.WRIST_CAMERA_OFFSET`).

A grasp that closes on nothing also marks its estimate's resting pose as
missed at that place: a later estimate there in a missed pose is fitted again
in the other resting poses, and taken when that fit is plausible
(:meth:`Cleanup.in_other_pose`).

A clamp that was missed is retried differently, never identically: each
further try of the same clamp (the estimate within :data:`SAME_CLAMP_M`)
starts from the next entry of :data:`RETRIES`: lower, then the other half
turn of the hand, then both.  After :data:`MAX_TRIES` tries, or when no plan
is executable twice, the clamp is given up.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import shapely.geometry as sg

from demo import accounting, collision, planning
from demo.accounting import Watch
from demo.blind_spot import NEAR_VIEWS, VIEW_HEIGHT, Region, blind_spot, objects_in, shadows, view_pose, views_of
from demo.motion import Unreachable, joint_path, segment_times, solve_far, straight_line
from demo.perception import Known
from demo.records import Attempt, LookFrame
from pose.records import ObjectPose
from sim import robot
from sim.workcell import BIN_WALL
from sim.world import World

SAME_CLAMP_M = 0.02
"""Estimates this close to an earlier target are the same clamp again (m)."""
RETRIES = ((0.0, False), (-0.003, False), (0.0, True), (-0.003, True))
"""Per try of one clamp: (grasp height change m, other half turn of the hand first)."""
MAX_TRIES = len(RETRIES)
"""Tries of one clamp before it is given up."""
GRIPPER_EMPTY = 0.002
"""Finger opening (m per finger) below which the closed hand holds nothing."""
RELEASE_DEPENETRATION = 0.5
"""Fastest PhysX may push one object out of another while the hand lets go of a clamp (m/s)
(:meth:`sim.world.World.limit_depenetration`)."""
ATTEMPT_BUDGET_S = 60.0
"""Simulated seconds an attempt may take before it counts as a timeout."""
CHECK_RADIUS_M = 0.04
"""The hand checks a doubtful target within this distance of its estimate (m)."""


@dataclass(frozen=True)
class LookConfig:
    """Which detections the robot acts on."""

    min_score: float = 0.5  # detections at or above this score are taken when their pose fits
    confirm_score: float = 0.2  # ... and down to this one when the fit is also good (a second look)
    max_residual: float = 0.0025  # RMS distance of the depth points to the fitted clamp surface, m
    min_inliers: float = 0.68  # fraction of the depth points within 3 mm of the fitted clamp surface
    min_points: int = 25  # depth points on the object
    confirm_residual: float = 0.0018  # the stricter residual a weak detection must meet, m
    confirm_inliers: float = 0.8  # ... and the stricter fraction of points on the surface
    max_fit_score: float = 0.011  # pose fit score (m: truncated distance + see-through penalty) of a clamp, at most
    track_residual: float = 0.003  # a strong detection where an earlier look kept a clamp: the looser residual, m
    track_inliers: float = 0.6  # ... and the looser fraction of points on the surface
    track_fit_score: float = 0.014  # ... and the looser fit score (a far clamp's wanders about 0.011 with the noise)
    near_residual: float = 0.0015  # seen from the hand (35 cm away): a clamp's points fit to 1.0-1.3 mm, m ...
    near_inliers: float = 0.92  # ... 96-100 % of them on the surface
    near_length_mm: float = 32.0  # ... and seen whole, they span 34-43 mm along the clamp's x (a sphere 28)
    check_residual: float = 0.0016  # a target fitted this loosely (false detections: 1.74-2.3 mm) is checked ...
    check_inliers: float = 0.86  # ... by the hand: clamps 0.89-1.0 of their points on the surface, others <= 0.84
    check_fit_score: float = 0.0105  # a target with this fit score is checked too (seed 2044's two attempts at
    # non-clamps, strong detections fitted to 1.2 and 1.6 mm: 0.0108 and 0.0112; 1.3 % of the attempts at clamps)
    clamp_length_mm: tuple[float, float] = (40.0, 45.0)  # a patch this long along the clamp's x (seen whole) ...
    clamp_section_mm: float = 27.0  # ... and at most this across is a clamp the resting poses do not explain


def fit_summary(pose: ObjectPose) -> dict[str, float]:
    """How well an estimate's depth points fit the clamp: RMS residual (m), points, fit score (m)."""
    return {
        "residual": round(float(pose.residual), 6),
        "points": float(pose.n_points),
        "fit_score": round(float(pose.info.get("fit_score", float("nan"))), 6),
    }


def fits(pose: ObjectPose, cfg: LookConfig, residual: float, inliers: float, fit_score: float | None = None) -> bool:
    """True when the depth points fit the clamp model: enough points, RMS residual (m), inlier fraction and
    fit score (m; ``cfg.max_fit_score`` unless given)."""
    limit = cfg.max_fit_score if fit_score is None else fit_score
    see_through = float(pose.info.get("fit_score", 0.0)) > limit
    return (
        pose.n_points >= cfg.min_points
        and not see_through
        and pose.residual <= residual
        and pose.info["inliers"] >= inliers
    )


def plausible(pose: ObjectPose, cfg: LookConfig, kept_here: bool = False, fitted_here: bool = False) -> bool:
    """True when a detection's depth points fit the clamp model well enough to act on it.

    ``kept_here``: an earlier look kept a clamp at this place; ``fitted_here``: the look before saw a
    detection at this place that fits as well as a strong detection must.  A weak detection at such a
    place has been confirmed once already: it is held to a strong detection's fit, not to the stricter one.
    """
    if pose.score >= cfg.min_score:
        if kept_here:
            return fits(pose, cfg, cfg.track_residual, cfg.track_inliers, cfg.track_fit_score)
        return fits(pose, cfg, cfg.max_residual, cfg.min_inliers)
    if kept_here or fitted_here:
        return fits(pose, cfg, cfg.max_residual, cfg.min_inliers)
    return fits(pose, cfg, cfg.confirm_residual, cfg.confirm_inliers)


def seen_whole(pose: ObjectPose, cfg: LookConfig) -> bool:
    """True when an estimate from the camera on the hand fits a clamp as one seen whole from close by does:
    the residual and inlier fraction of ``cfg.near_*``, its points spanning ``cfg.near_length_mm`` along the
    clamp's x (a sphere the clamp model is fitted to spans less; its width depends on how it lies)."""
    length = pose.info.get("extent_mm", (0.0,))[0]
    return bool(
        pose.residual <= cfg.near_residual and pose.info["inliers"] >= cfg.near_inliers and length >= cfg.near_length_mm
    )


def checks_out(pose: ObjectPose, cfg: LookConfig) -> bool:
    """True when an estimate from the camera on the hand, held over a doubtful target, fits a clamp: the
    residual of ``cfg.near_residual`` and the inlier fraction of ``cfg.check_inliers``.  Unlike
    :func:`seen_whole` it asks for no length: a clamp standing on its end shows the hand only its end."""
    return bool(pose.residual <= cfg.near_residual and pose.info["inliers"] >= cfg.check_inliers)


def spans_a_clamp(pose: ObjectPose, cfg: LookConfig) -> bool:
    """True when an estimate's points span a clamp seen whole: ``cfg.clamp_length_mm`` along the clamp's x,
    at most ``cfg.clamp_section_mm`` across.  A clamp propped against something lies in none of its resting
    poses and fits as badly as a distractor does (2.0-3.8 mm), but shows its size (41.5-43 x 22-26 mm)."""
    x, y, z = pose.info.get("extent_mm", (0.0, 0.0, 0.0))
    lo, hi = cfg.clamp_length_mm
    return bool(lo <= x <= hi and max(y, z) <= cfg.clamp_section_mm)


def needs_check(pose: ObjectPose, cfg: LookConfig) -> bool:
    """True when a workstation camera's estimate is doubtful enough for the hand to check it first: a weak
    detection, or one whose points fit the clamp no better than ``cfg.check_residual``, or whose fit scores
    ``cfg.check_fit_score`` or worse (the camera sees through much of the fitted clamp)."""
    loose = pose.residual >= cfg.check_residual or float(pose.info.get("fit_score", 0.0)) >= cfg.check_fit_score
    return bool(pose.score < cfg.min_score or loose)


def near(p: np.ndarray, places: list[np.ndarray]) -> bool:
    """True when the point (3,) lies within :data:`SAME_CLAMP_M` of one of ``places`` (m)."""
    return any(np.linalg.norm(q - p) < SAME_CLAMP_M for q in places)


@dataclass
class Memory:
    """What the robot remembers between attempts: its targets and how often it tried each."""

    tried: list[tuple[np.ndarray, int]] = field(default_factory=list)  # (position (3,), tries)
    given_up: list[np.ndarray] = field(default_factory=list)
    missed: list[tuple[np.ndarray, str]] = field(default_factory=list)  # (position, resting pose of a missed grasp)
    unplanned: list[np.ndarray] = field(default_factory=list)  # where no plan could be executed

    def tries(self, p: np.ndarray) -> int:
        return max((n for q, n in self.tried if np.linalg.norm(q - p) < SAME_CLAMP_M), default=0)

    def note(self, p: np.ndarray) -> None:
        n = self.tries(p)
        self.tried = [(q, k) for q, k in self.tried if np.linalg.norm(q - p) >= SAME_CLAMP_M]
        self.tried.append((p.copy(), n + 1))
        if n + 1 >= MAX_TRIES:
            self.give_up(p)

    def give_up(self, p: np.ndarray) -> None:
        self.given_up.append(p.copy())

    def abandoned(self, p: np.ndarray) -> bool:
        return near(p, self.given_up)

    def note_unplanned(self, p: np.ndarray) -> None:
        """No plan of the clamp at ``p`` (3,) could be executed: it is tried once more, from the next look's
        estimate and the next entry of :data:`RETRIES`, then given up."""
        if near(p, self.unplanned):
            self.give_up(p)
        self.unplanned.append(p.copy())
        self.note(p)

    def note_miss(self, p: np.ndarray, resting: str) -> None:
        self.missed.append((p.copy(), resting))

    def missed_poses(self, p: np.ndarray) -> set[str]:
        """The resting poses of the grasps that closed on nothing at ``p`` (3,)."""
        return {r for q, r in self.missed if np.linalg.norm(q - p) < SAME_CLAMP_M}


HandLook = tuple[Any, np.ndarray, np.ndarray, list[ObjectPose], list[bool]]
"""One look of the camera on the hand: (capture, K (3, 3), T_base_camera (4, 4), estimates, kept)."""


class Cleanup:
    """Clears the table of one :class:`World` with the learned skills."""

    def __init__(self, world: World, perception: Any, skills: dict[str, Any], planner: str, look: LookConfig) -> None:
        self.world, self.perception, self.skills = world, perception, skills
        self.look_cfg = look
        self.T_bin = world.pose_of("bin")  # the bin's place is part of the workcell, like the rails
        self.planner = planning.Planner(world.solve_ik, skills, planner, self.T_bin)
        self.workcell = collision.workcell_boxes(self.T_bin)
        self.bin_boxes = collision.bin_boxes(self.T_bin)  # its depth points are left to these boxes
        self.memory = Memory()
        self.targeted: set[str] = set()  # true clamps aimed at (accounting only)
        self.refused: set[str] = set()  # true clamps the hand's check refused (accounting only)
        self.confirmed_places: list[np.ndarray] = []  # where the hand's check saw a clamp (3,), m
        self.frames: list[LookFrame] = []  # per look, for the picture and the recording
        self.looks: list[dict[str, Any]] = []  # per look, what was seen against the truth (for the report)
        self.kept_places: list[np.ndarray] = []  # where any look kept a clamp estimate (3,), m
        self.kept_resting: list[str] = []  # ... and the resting pose it was fitted in, place by place
        self.fitted_places: list[np.ndarray] = []  # where the last look saw a detection that fits well, m
        self.doubted = False  # the last look refused a strong detection where an earlier one kept a clamp
        self.known: Known | None = None  # what the last look kept, reused where its pixels did not change
        self.blind_clear = False  # the hand's looks where the camera cannot see found nothing (or there is none)
        self.looked_empty: list[Region] = []  # where the hand looked (or could not) and found nothing
        self.seen_frame = -1  # the frame of the look the targets come from (its depth points are the obstacles)

    # ------------------------------------------------------------- looking
    def look(self, zoomed: bool = False) -> list[ObjectPose]:
        """Clamp estimates from one capture at home, refused when their points do not fit a clamp;
        ``zoomed``: detected in zoomed windows of the picture too (small, far clamps)."""
        capture = self.world.capture()
        poses, skipped = self.perception.estimate_detailed(capture, self.look_cfg.confirm_score, zoomed, self.known)
        cfg = self.look_cfg
        places = [p.T_base_object[:3, 3] for p in poses]
        ok = [plausible(p, cfg, near(q, self.kept_places), near(q, self.fitted_places)) for p, q in zip(poses, places)]
        for i, (p, q) in enumerate(zip(poses, places)):
            if not ok[i] and (again := self.in_kept_pose(p, q, capture)) is not None:
                poses[i], ok[i] = again, True
            elif ok[i] and (other := self.in_other_pose(p, q, capture)) is not None:
                poses[i] = other
        places = [p.T_base_object[:3, 3] for p in poses]
        kept = [p for p, k in zip(poses, ok) if k]
        self.kept_places += [q for q, k in zip(places, ok) if k]
        self.kept_resting += [str(p.info.get("resting_pose", "")) for p, k in zip(poses, ok) if k]
        self.fitted_places = [
            q
            for p, q, k in zip(poses, places, ok)
            if not k and fits(p, cfg, cfg.max_residual, cfg.min_inliers) and self.on_table(q)
        ]
        self.doubted = any(  # a strong detection refused where an earlier look kept a clamp
            not k and p.score >= cfg.min_score and near(q, self.kept_places) and self.on_table(q)
            for p, q, k in zip(poses, places, ok)
        )
        self.known = Known(capture.rgb, tuple(kept))
        self.record(capture, self.perception.calib.K, self.perception.calib.T_base_camera, poses, ok, skipped)
        self.seen_frame = len(self.frames) - 1
        return [p for p in kept if self.on_table(p.T_base_object[:3, 3])]

    def record(
        self, capture: Any, K: np.ndarray, T_base_camera: np.ndarray, poses: list[ObjectPose], ok: list[bool],
        skipped: list[Any], **summary: Any,
    ) -> None:  # fmt: skip
        """Note one look for the report (its estimates against the truth, plus ``summary``) and for the
        picture and the recording (the capture through the camera the robot knows, ``K`` (3, 3) and
        ``T_base_camera`` (4, 4); its estimates kept and refused)."""
        self.looks.append({**accounting.look_summary(poses, ok, skipped, self.world), **summary})
        self.frames.append(
            LookFrame(
                rgb=capture.rgb,
                depth=capture.depth,
                K=K,
                T_base_camera=T_base_camera,
                poses=[p for p, k in zip(poses, ok) if k],
                refused=[p for p, k in zip(poses, ok) if not k],
                truth={n: self.world.pose_of(n) for n in self.world.on_table()},
            )
        )

    def in_kept_pose(self, pose: ObjectPose, place: np.ndarray, capture: Any) -> ObjectPose | None:
        """A refused estimate fitted again in the resting pose an earlier look kept at its place, when that
        fit is plausible there; None otherwise (nothing kept here, or it still does not fit)."""
        d = [float(np.linalg.norm(q - place)) for q in self.kept_places]
        if not d or min(d) >= SAME_CLAMP_M or not self.on_table(place):
            return None
        return self.confirmed(self.perception.refit_as(pose, capture, (self.kept_resting[int(np.argmin(d))],)))

    def in_other_pose(self, pose: ObjectPose, place: np.ndarray, capture: Any) -> ObjectPose | None:
        """A kept estimate fitted again without the resting poses whose grasps closed on nothing at its place,
        when it is in one of them and another fits plausibly; None otherwise."""
        missed = self.memory.missed_poses(place)
        if str(pose.info.get("resting_pose")) not in missed:
            return None
        return self.confirmed(self.perception.refit_without(pose, capture, missed))

    def confirmed(self, refit: ObjectPose | None) -> ObjectPose | None:
        """A refit estimate at a place where a clamp was kept, when it fits plausibly there; else None."""
        return refit if refit is not None and plausible(refit, self.look_cfg, kept_here=True) else None

    def hidden_regions(self) -> list[Region]:
        """Where the workstation camera cannot see (:mod:`demo.blind_spot`): the band behind the bin and the
        shadows of what stands on the table in the last look, gathered into views (:func:`views_of`), less
        what the hand looked at before and found empty."""
        regions = [r for r in [blind_spot(self.T_bin, self.perception.calib.T_base_camera)] if r is not None]
        if self.frames:
            f = self.frames[self.seen_frame]
            regions += shadows(f.depth, f.K, f.T_base_camera, self.T_bin)
        fresh = [r for r in regions if not any(e.contains(r.representative_point()) for e in self.looked_empty)]
        return views_of(fresh)

    def look_where_hidden(self) -> list[ObjectPose]:
        """Clamp estimates from the camera on the hand, held over each of the :meth:`hidden_regions` in turn
        until one shows something that fits a clamp as tightly as a weak detection must, and as a clamp seen
        whole from close by does (:func:`seen_whole`); the hand home again after; [] when none does."""
        cfg = self.look_cfg

        def keep(p: ObjectPose) -> bool:
            return plausible(p, cfg) and seen_whole(p, cfg) and self.on_table(p.T_base_object[:3, 3])

        for region in self.hidden_regions():
            found = self.hand_look(region, keep)
            if found is not None:
                self.record(*found, [], camera="wrist")
                kept = [p for p, k in zip(found[3], found[4]) if k]
                if kept:
                    self.seen_frame = len(self.frames) - 1  # the targets come from this look: its points, obstacles
                    return kept
            self.looked_empty.append(region)
        return []

    def checked(self, target: ObjectPose) -> bool:
        """True when the camera on the hand, held over ``target``, sees a clamp there (:func:`checks_out` or
        :func:`spans_a_clamp`, anywhere within :data:`CHECK_RADIUS_M`: an estimate from afar may be that far
        off), sees nothing there at all (the view missed it: no evidence against the target), or cannot get
        there to look."""
        p = target.T_base_object[:3, 3]
        region = sg.Point(float(p[0]), float(p[1])).buffer(CHECK_RADIUS_M)
        found = self.hand_look(region, lambda x: checks_out(x, self.look_cfg) or spans_a_clamp(x, self.look_cfg))
        if found is None:
            return True
        ok = any(found[4]) or not found[3]
        clamp, dist = accounting.nearest(p, self.world.clamp_poses(), set(self.world.on_table()))
        if ok:
            self.confirmed_places.append(p.copy())
        elif dist <= accounting.FALSE_DETECTION_M:
            self.refused.add(clamp)  # accounting only: a clamp the check took for something else
        self.record(*found, [], camera="check", target=[round(float(v), 4) for v in p], confirmed=ok)
        return ok

    def doubted_target(self, target: ObjectPose) -> bool:
        """True when the hand should check ``target`` (:func:`needs_check`) and has not confirmed a clamp
        at its place before."""
        return needs_check(target, self.look_cfg) and not near(target.T_base_object[:3, 3], self.confirmed_places)

    def view_path(self, region: Region) -> np.ndarray | None:
        """Joint path (60, 9) from here to the first view of ``region`` the arm reaches without a collision,
        from :data:`~demo.blind_spot.VIEW_HEIGHT` straight above, then :data:`~demo.blind_spot.NEAR_VIEWS`;
        None when it reaches none."""
        q0 = self.world.qpos()
        for distance, tilt in ((VIEW_HEIGHT, 0.0), *NEAR_VIEWS):
            q, ok = solve_far(self.world.solve_ik, view_pose(region, distance, tilt), q0)
            path = np.linspace(q0, q, 60)
            if ok and not collision.first_collision(collision.Scene(self.workcell, np.zeros((0, 3))), path):
                return path
        return None

    def hand_look(self, region: Region, keep: Any) -> HandLook | None:
        """What stands above the table in ``region`` (base frame xy, m), seen by the camera on the hand held
        above it, the hand home again after: (capture, K (3, 3), T_base_camera (4, 4), estimates, kept), an
        estimate kept when ``keep(estimate)``; None when the hand cannot get there without a collision."""
        world = self.world
        path = self.view_path(region)
        if path is None:
            return None
        world.follow(path, segment_times(path, np.zeros((60, 3)), 2.0))
        world.settle(0.3)
        capture = world.capture_wrist()
        T_base_camera = world.wrist_camera_pose()  # the arm's own kinematics and the camera's mount
        self.go_home()
        seen = self.perception.through(capture.K, T_base_camera)
        dets = objects_in(region, capture.depth, capture.K, T_base_camera, self.T_bin)
        poses = [p for p in seen.refit(dets, capture) if p is not None]
        # a patch that fits badly is fitted again on its dark pixels alone: a clamp touching a coloured object
        # makes one patch with it (a dark object's patch stays whole: split, a capsule's halves fit a clamp)
        bad = [i for i, p in enumerate(poses) if not keep(p)]
        again = seen.on_dark_pixels([(poses[i], dets[poses[i].detection_index]) for i in bad], capture)
        for i, p in zip(bad, again):
            poses[i] = p
        kept = [bool(keep(p)) for p in poses]
        self.known = None  # the next look is the workstation camera's again: nothing to compare with
        return capture, capture.K, T_base_camera, poses, kept

    def on_table(self, p: np.ndarray) -> bool:
        """True when an estimated position (3,) is a clamp still to clear: not in the bin, not given up."""
        return not self.world.over_bin(p, margin=-BIN_WALL) and not self.memory.abandoned(p)

    # -------------------------------------------------------------- acting
    def go_home(self) -> None:
        """Rise above the bin's rim, then back to the home joints, out of the camera's way."""
        world = self.world
        T = world.tcp_pose()
        if T[2, 3] < planning.SAFE_HEIGHT:
            rise = straight_line(T, planning.lifted(T, planning.SAFE_HEIGHT - T[2, 3]), 20)
            try:
                path = joint_path(world.solve_ik, *rise, world.qpos())
                world.follow(path, segment_times(path, rise[0], 0.8))
            except Unreachable:
                pass  # rare near the edge of the workspace; the joint-space move home starts lower then
        q0 = world.qpos()
        path = np.linspace(q0, robot.HOME_QPOS, 50)
        world.follow(path, segment_times(path, np.zeros((50, 3)), 1.0))
        world.settle(0.3)

    def execute(self, cycle: planning.Cycle, watch: Watch) -> bool:
        """Grasp, lift, carry and let go, filling the ground-truth snapshots of ``watch`` on the way; False
        when the closed hand held nothing (then it opens again and does not lift)."""
        world = self.world
        world.set_gripper(cycle.grasp.opening)
        world.follow(cycle.pick.joints, cycle.pick.times)
        world.settle(0.3)
        world.set_gripper(robot.FINGER_CLOSED)
        world.settle(0.6)
        watch.closed = world.clamp_poses()
        if self.holding_nothing():
            world.set_gripper(robot.FINGER_OPEN)
            world.settle(0.3)
            return False
        world.follow(cycle.lift.joints, cycle.lift.times)
        watch.lifted = world.clamp_poses()
        world.follow(cycle.place.joints, cycle.place.times)
        world.settle(0.2)
        watch.tcp_at_release = world.tcp_pose()[:3, 3]
        watch.at_release = world.clamp_poses()
        world.limit_depenetration(RELEASE_DEPENETRATION)
        world.set_gripper(robot.FINGER_OPEN)
        world.settle(1.0)
        world.limit_depenetration(None)
        return True

    def holding_nothing(self) -> bool:
        """The robot's own sense: the fingers closed all the way."""
        return bool(np.all(self.world.qpos()[robot.ARM_JOINTS :] < GRIPPER_EMPTY))

    # ------------------------------------------------------------- attempt
    def choose(self, poses: list[ObjectPose]) -> ObjectPose:
        """The estimate nearest the robot base."""
        return min(poses, key=lambda p: float(np.hypot(*p.T_base_object[:2, 3])))

    def attempt(self, target: ObjectPose) -> Attempt:
        """Plan and execute one pick and place of ``target``; the report's account of it."""
        world = self.world
        t_wall, t_sim = time.perf_counter(), world.time
        if self.known is not None:
            self.known = self.known.without(target)  # perceived again after the attempt, whatever happened
        p = target.T_base_object[:3, 3]
        tries = self.memory.tries(p)
        dz, flip = RETRIES[min(tries, len(RETRIES) - 1)]
        watch = Watch(world.clamp_poses(), set(world.on_table()))
        plan_name, detail, failed = "", f"try {tries + 1}" if tries else "", False
        support_z = float(target.info.get("support_z", p[2]))
        frame = self.frames[self.seen_frame]
        scene = collision.Scene(
            self.workcell,
            collision.obstacle_points(
                frame.depth, frame.K, frame.T_base_camera, target.T_base_object, known=self.bin_boxes
            ),
        )
        try:
            cycle = self.planner.cycle(
                target.T_base_object, support_z, world.tcp_pose(), world.qpos(), scene, dz=dz, turn_first=flip
            )
        except Unreachable:
            failed, detail = True, " | ".join(f[:100] for f in self.planner.failures[:16])
            self.memory.note_unplanned(p)
        if not failed:
            plan_name = f"{cycle.grasp.name} {cycle.pick.name} / {cycle.place.name}"
            plans = {"pick": cycle.pick.positions, "place": cycle.place.positions}
            self.frames[self.seen_frame] = replace(frame, plans=plans)
            if not self.execute(cycle, watch):
                self.memory.note_miss(p, str(target.info.get("resting_pose")))
            else:  # what the check confirmed here is gone: whatever is seen here next is checked afresh
                self.confirmed_places = [q for q in self.confirmed_places if not near(q, [p])]
            self.memory.note(p)
            self.go_home()
        watch.after = world.clamp_poses()
        watch.in_bin_after = {n for n in world.clamp_names() if world.in_bin(n)}
        watch.sim_seconds = world.time - t_sim
        outcome, name, disturbed = accounting.classify(watch, target.T_base_object, failed, ATTEMPT_BUDGET_S)
        if name != "none":
            self.targeted.add(name)
        err_mm, err_deg = float("nan"), float("nan")
        if name != "none":
            err_mm, err_deg = accounting.pose_errors(target.T_base_object, watch.before[name])
        return Attempt(
            target=name,
            category=str(target.category_id),
            score=round(float(target.score), 3),
            position_error_mm=round(err_mm, 2),
            yaw_error_deg=round(err_deg, 2),
            outcome=outcome,
            plan=plan_name,
            detail=detail,
            disturbed=disturbed,
            fit=fit_summary(target),
            seconds=round(world.time - t_sim, 2),
            wall_seconds=round(time.perf_counter() - t_wall, 2),
        )

    def run(self, max_attempts: int, progress: bool = False) -> list[Attempt]:
        """Attempts until nothing is left to try or ``max_attempts`` ran out; a target the hand's check
        refuses (:meth:`checked`) is given up without an attempt."""
        attempts: list[Attempt] = []
        refused = 0
        self.go_home()
        while len(attempts) < max_attempts and refused < max_attempts:
            poses = self.look()
            if not poses and (self.fitted_places or self.doubted):
                poses = self.look()  # detections that may be clamps: a second look takes them or not
            if not poses:
                poses = self.look(zoomed=True)  # before the table is called clear: the small, far clamps
            from_hand = not poses and not self.blind_clear
            if from_hand:
                poses = self.look_where_hidden()  # ... and what the bin and tall objects hide from the camera
                self.blind_clear = not poses
            if not poses:
                break
            target = self.choose(poses)
            if not from_hand and self.doubted_target(target) and not self.checked(target):
                self.memory.give_up(target.T_base_object[:3, 3])
                refused += 1
                if progress:
                    print(f"demo: the hand's check refused a detection (score {target.score:.2f})", flush=True)
                continue
            attempts.append(self.attempt(target))
            if progress:
                a = attempts[-1]
                print(
                    f"demo: attempt {len(attempts)}: {a.target} (score {a.score:.2f}, error "
                    f"{a.position_error_mm:.1f} mm / {a.yaw_error_deg:.1f} deg, {a.plan or 'no plan'}) -> {a.outcome}",
                    flush=True,
                )
        return attempts
