"""Planning: grasp and drop candidates, and whole cycles checked by IK and clearance before the arm moves."""

from __future__ import annotations

import numpy as np
import pytest

from demo import planning, teacher
from demo.collision import Scene, workcell_boxes
from demo.motion import Unreachable
from demo.skills import Skills, teach
from geometry.transforms import rotation_about_z, transform_from
from pose.clamp_model import clamp_model
from pose.grasp import FINGERTIP_REACH
from sim import robot
from sim import workcell as wc

RAIL_TOP = wc.TABLE_TOP_Z + wc.RAIL_HEIGHT


def test_grasp_candidates_come_across_then_along_then_tilted() -> None:
    T = transform_from(rotation_about_z(0.3), [0.5, 0.1, RAIL_TOP])
    grasps = planning.grasp_candidates(T, RAIL_TOP)
    names = [g.name for g in grasps]
    assert names[:4] == ["across", "across/turned", "along", "along/turned"]
    assert len(grasps) == 4 * (1 + 2 * len(planning.GRASP_TILTS_DEG) + len(planning.GRASP_LEANS_DEG))
    assert [g.name for g in grasps[-4:]] == [f"{n} lean {planning.GRASP_LEANS_DEG[-1]:.0f}" for n in names[:4]]
    for g in grasps:
        tilt = np.degrees(np.arccos(-g.T[2, 2]))  # the hand points down, tilted at most the largest tilt
        assert tilt <= max(planning.GRASP_TILTS_DEG) + 1e-6
        tips = g.T[2, 3] - FINGERTIP_REACH * g.T[2, 2] * -1
        assert tips >= RAIL_TOP - 1e-9
    # across the 20 mm width, the fingers open 10 mm plus the spare; along the 40 mm length, 20 mm plus it
    assert grasps[0].opening == pytest.approx(0.010 + planning.FINGER_SPARE, abs=5e-4)
    assert grasps[2].opening == pytest.approx(0.020 + planning.FINGER_SPARE, abs=5e-4)


def test_a_leaned_grasp_turns_the_hand_towards_the_base_and_keeps_the_lowest_fingertip() -> None:
    T = transform_from(rotation_about_z(2.776), [0.676, -0.482, wc.TABLE_TOP_Z + 0.017])
    for g in planning.grasp_candidates(T, wc.TABLE_TOP_Z)[:4]:
        lean = planning.leaned(g, 15.0)
        radial = np.array([*g.T[:2, 3], 0.0]) / np.linalg.norm(g.T[:2, 3])
        # the hand's z axis (down) turns 15 deg away from the base, in the vertical plane through it
        assert np.degrees(np.arccos(lean.T[:3, 2] @ g.T[:3, 2])) == pytest.approx(15.0, abs=1e-9)
        assert lean.T[:3, 2] @ radial == pytest.approx(np.sin(np.radians(15.0)), abs=1e-12)
        low = planning.fingertip_corners(g.T, g.opening)[:, 2].min()
        assert planning.fingertip_corners(lean.T, g.opening)[:, 2].min() == pytest.approx(low, abs=1e-12)
        np.testing.assert_allclose(lean.T[:2, 3], g.T[:2, 3], atol=1e-15)
        assert lean.name == f"{g.name} lean 15" and lean.opening == g.opening


def test_a_finger_over_a_rail_raises_the_grasp_of_a_clamp_beside_it() -> None:
    # a clamp on its side (20 mm tall) 2 cm from rail 1, its long axis along the rail: the fingers,
    # closing across it, reach over the rail
    side = next(r for r in clamp_model().resting if r.name.endswith("down-y") and abs(r.R[2, 1]) > 0.99)
    x = wc.RAIL_X[1] - wc.RAIL_WIDTH / 2 - 0.02
    T = transform_from(rotation_about_z(np.pi / 2) @ side.R, [x, 0.0, side.z])
    across = planning.grasp_candidates(T, wc.TABLE_TOP_Z)[0]
    assert across.name == "across raised"
    assert across.T[2, 3] - FINGERTIP_REACH == pytest.approx(RAIL_TOP + planning.RAIL_CLEARANCE, abs=1e-12)
    # far from the rails nothing is raised
    free = transform_from(rotation_about_z(np.pi / 2) @ side.R, [0.5, 0.47, side.z])  # beyond the rails' ends
    assert planning.grasp_candidates(free, wc.TABLE_TOP_Z)[0].name == "across"
    # raised so far that the pads would keep less than MIN_CONTACT of the clamp: not offered
    low = planning.Grasp(across.T.copy(), across.opening, "low")
    low.T[2, 3] = wc.TABLE_TOP_Z + FINGERTIP_REACH + 0.004
    shallow = T.copy()
    shallow[2, 3] -= 0.006  # the same clamp sunk 6 mm: only 14 mm of it above the table
    assert planning.clear_of_supports(low, T) is not None
    assert planning.clear_of_supports(low, shallow) is None


def test_drop_candidates_stay_inside_the_bin_and_lean_towards_the_robot() -> None:
    T_bin = transform_from(rotation_about_z(0.1), [0.55, 0.62, wc.TABLE_TOP_Z])
    drops = planning.drop_candidates(T_bin)
    assert len(drops) == 3 * len(planning.DROP_TILTS_DEG)
    np.testing.assert_allclose(drops[0][:3, 3], T_bin[:3, 3] + [0, 0, teacher.DROP_HEIGHT], atol=1e-12)
    inner = np.array(wc.BIN_SIZE[:2]) / 2 - wc.BIN_WALL - planning.DROP_MARGIN
    for D in drops:
        local = T_bin[:2, :2].T @ (D[:2, 3] - T_bin[:2, 3])
        assert np.all(np.abs(local) <= inner + 1e-9)
        up = -D[:3, 2]
        assert up[2] > 0.75 and np.dot(up[:2], -T_bin[:2, 3]) >= -1e-9  # the wrist leans towards the base
    assert np.linalg.norm(drops[2][:2, 3]) < np.linalg.norm(drops[0][:2, 3])


@pytest.fixture(scope="module")
def skills(tmp_path_factory: pytest.TempPathFactory) -> Skills:
    return teach(tmp_path_factory.mktemp("skills"), teacher.TeacherConfig(n_demos=4, seed=3))


@pytest.mark.slow
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_a_cycle_for_either_bin_side_passes_ik_and_clearance(skills: Skills, side: float) -> None:
    ik = robot.ik_solver()
    T_bin = transform_from(np.eye(3), [0.48, side * 0.62, wc.TABLE_TOP_Z])
    planner = planning.Planner(ik, skills.as_dict(), "via", T_bin)
    T = transform_from(rotation_about_z(0.5), [0.55, 0.15, RAIL_TOP])
    scene = Scene(workcell_boxes(T_bin), np.zeros((0, 3)))
    home = robot.tcp_pose(robot.HOME_QPOS)
    cycle = planner.cycle(T, RAIL_TOP, home, robot.HOME_QPOS, scene)
    for m in (cycle.pick, cycle.lift, cycle.place):
        assert len(m.joints) == len(m.times) == len(m.positions)
        assert np.all(np.diff(m.times) > 0)
    np.testing.assert_allclose(cycle.pick.positions[-1], cycle.grasp.T[:3, 3], atol=2e-3)
    assert cycle.place.positions[-1][2] == pytest.approx(teacher.DROP_HEIGHT, abs=0.02)
    assert np.sign(cycle.place.positions[-1][1]) == side
    # a wall of boxes over the whole table leaves nothing executable, and says why
    wall = Scene(
        workcell_boxes(T_bin),
        np.array([[x, y, 0.05] for x in np.arange(0.2, 0.8, 0.01) for y in np.arange(-0.3, 0.4, 0.01)]),
    )
    with pytest.raises(Unreachable):
        planner.cycle(T, RAIL_TOP, home, robot.HOME_QPOS, wall)
    assert planner.failures and all("touches" in f or "IK" in f for f in planner.failures)


@pytest.mark.slow
def test_a_far_clamp_beside_the_bin_is_reached_by_a_hand_leaning_towards_the_base(skills: Skills) -> None:
    # seed 2037, episode 43: a clamp on its side 0.83 m out, 2 cm beyond the corner of the bin; every
    # top-down or tilted grasp is out of reach or meets the bin's wall
    rest = next(r for r in clamp_model().resting if r.name == "table1_down+z")
    T = transform_from(rotation_about_z(2.776) @ rest.R, [0.676, -0.482, wc.TABLE_TOP_Z + rest.z])
    T_bin = transform_from(rotation_about_z(-0.1305), [0.5254, -0.6207, wc.TABLE_TOP_Z])
    planner = planning.Planner(robot.ik_solver(), skills.as_dict(), "via", T_bin)
    scene = Scene(workcell_boxes(T_bin), np.zeros((0, 3)))
    cycle = planner.cycle(T, wc.TABLE_TOP_Z, robot.tcp_pose(robot.HOME_QPOS), robot.HOME_QPOS, scene)
    assert "lean" in cycle.grasp.name
    assert not any("lean" in f.split(":")[0] for f in planner.failures[:4])  # the upright ones failed first
    np.testing.assert_allclose(robot.tcp_pose(cycle.pick.joints[-1])[:3, 3], cycle.grasp.T[:3, 3], atol=2e-3)
    # the descent is straight down onto the grasp
    down = cycle.pick.positions[-20:]
    np.testing.assert_allclose(down[:, :2], np.repeat(cycle.grasp.T[None, :2, 3], 20, axis=0), atol=1e-6)
    assert np.all(np.diff(down[:, 2]) < 0)
