"""IK, planning and failure statuses on synthetic scenes (no simulator)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from league_ms.motion.approach import (
    ApproachConfig,
    ApproachRequest,
    plan_approach,
    plan_approaches,
)
from league_ms.motion.collision import CollisionChecker
from league_ms.motion.ik import IKConfig, approach_pose, ik_seeds, object_yaw, pose_error, solve_ik
from league_ms.motion.planner import PlannerConfig, plan_joint_path
from league_ms.motion.result import MotionError, MotionStatus
from league_ms.motion.robot_model import load_panda_model
from tests.motion.scenes import OPEN, REST_Q, TABLE, box, snapshot

ROBOT = load_panda_model()
WALL = box("wall", [0.5, 0.0, 0.2], [0.15, 0.02, 0.2])
START = REST_Q + np.array([-0.5, 0, 0, 0, 0, 0, 0])
"""Start on the -y side of the wall."""


def target(p, yaw=0.0, height=0.04):
    obj = np.eye(4)
    obj[:3, 3] = p
    return approach_pose(obj, yaw, height)


AROUND_WALL = ApproachRequest(snapshot([TABLE, WALL], START), target([0.5, 0.25, 0.02]))
"""From one side of the wall to 4 cm above a point on the other side."""


def test_approach_pose_points_the_gripper_down_above_the_object():
    obj = np.eye(4)
    c, s = np.cos(0.7), np.sin(0.7)
    obj[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    obj[:3, 3] = [0.4, 0.1, 0.02]
    pose = approach_pose(obj)
    np.testing.assert_allclose(pose[:3, 3], [0.4, 0.1, 0.06])
    np.testing.assert_allclose(pose[:3, 2], [0, 0, -1], atol=1e-12)  # approach axis down
    assert object_yaw(pose) == pytest.approx(0.7)
    rest = ROBOT.tcp_pose(REST_Q, OPEN)[:3, :3]  # yaw 0 is ManiSkill's rest orientation
    np.testing.assert_allclose(rest, target([0, 0, 0])[:3, :3], atol=1e-9)


def test_ik_reaches_the_pose_within_joint_limits():
    rng = np.random.default_rng(0)
    for _ in range(10):
        goal = target([rng.uniform(0.35, 0.7), rng.uniform(-0.3, 0.3), 0.02], rng.uniform(-3, 3))
        sols, n = solve_ik(ROBOT, goal, OPEN, ik_seeds(ROBOT, REST_Q))
        assert sols and n >= 1
        q = sols[0]
        assert np.all(q >= ROBOT.lower) and np.all(q <= ROBOT.upper)
        dp, da = pose_error(ROBOT.tcp_pose(q, OPEN), goal)
        assert dp < 2e-4 and da < 0.1


def test_plan_goes_around_a_wall_and_passes_the_dense_check():
    snap = snapshot([TABLE, WALL], START)
    res = plan_approach(ApproachRequest(snap, target([0.5, 0.25, 0.02])))
    assert res.status is MotionStatus.SUCCESS, res.message
    assert res.path is not None and res.trajectory is not None
    np.testing.assert_allclose(res.path[0], START)
    dp, da = pose_error(ROBOT.tcp_pose(res.path[-1], OPEN), res.target_pose)
    assert dp < 1e-3 and da < 0.1
    checker = CollisionChecker(ROBOT, snap)
    assert checker.first_invalid_state(res.path) is None
    assert checker.first_invalid_state(res.trajectory.samples) is None
    # the straight line would hit the wall: the planner really had to go around
    assert checker.first_invalid_state(np.stack([START, res.path[-1]])) is not None
    t = res.timings
    assert t.plan > 0 and t.collision_calls > 0 and 0 < t.collision < t.total


@pytest.mark.parametrize("planner", ["BKPIECE1", "KPIECE1", "AORRTC"])
def test_other_ompl_planners_work(planner):
    cfg = ApproachConfig(planner=PlannerConfig(planner=planner, time_limit=5.0))
    res = plan_approach(AROUND_WALL, cfg)
    assert res.status is MotionStatus.SUCCESS, res.message


def test_target_inside_an_obstacle_is_goal_in_collision():
    res = plan_approach(ApproachRequest(snapshot([TABLE, WALL], START), target([0.5, 0.0, 0.15])))
    assert res.status is MotionStatus.GOAL_IN_COLLISION
    assert "wall" in res.message and res.path is None


def test_target_below_the_table_top_is_goal_in_collision():
    res = plan_approach(ApproachRequest(snapshot([TABLE], START), target([0.5, 0.2, -0.1])))
    assert res.status is MotionStatus.GOAL_IN_COLLISION and "table" in res.message


def test_unreachable_target_is_ik_failed():
    res = plan_approach(ApproachRequest(snapshot([TABLE], START), target([2.0, 0.0, 0.02])))
    assert res.status is MotionStatus.IK_FAILED
    assert "[2.0, 0.0, 0.06]" in res.message


@pytest.mark.parametrize("limit", [0.0, 1e-9, 1e-4])
def test_near_zero_time_limit_is_timeout(limit):
    cfg = ApproachConfig(planner=PlannerConfig(time_limit=limit))
    res = plan_approach(AROUND_WALL, cfg)
    assert res.status is MotionStatus.TIMEOUT, res.message
    assert res.path is None


def test_start_in_collision_is_reported_with_the_pair():
    hand = ROBOT.tcp_pose(START, OPEN)[:3, 3] + np.array([0.0, 0.0, 0.1])
    snap = snapshot([TABLE, box("intruder", hand, [0.02] * 3)], START)
    res = plan_approach(ApproachRequest(snap, target([0.5, 0.25, 0.02])))
    assert res.status is MotionStatus.START_IN_COLLISION
    assert "intruder" in res.message and "panda_hand" in res.message


def test_worker_pool_matches_inline_planning():
    snaps = [snapshot([TABLE, WALL], START), snapshot([TABLE], START)]
    reqs = [ApproachRequest(s, target([0.5, 0.25, 0.02])) for s in snaps]
    reqs.append(ApproachRequest(snaps[1], target([2.0, 0.0, 0.0])))
    reqs = [
        dataclasses.replace(r, scene=dataclasses.replace(r.scene, env_idx=i))
        for i, r in enumerate(reqs)
    ]
    pooled = plan_approaches(reqs, workers=2)
    inline = plan_approaches(reqs, workers=0)
    assert [r.status for r in pooled] == [r.status for r in inline]
    assert [r.status for r in pooled] == [MotionStatus.SUCCESS] * 2 + [MotionStatus.IK_FAILED]
    assert [r.env_idx for r in pooled] == [0, 1, 2]
    for r in pooled[:2]:
        checker = CollisionChecker(ROBOT, reqs[r.env_idx].scene)
        assert checker.first_invalid_state(r.path) is None


def test_configs_reject_bad_values():
    with pytest.raises(MotionError, match="unknown OMPL planner"):
        PlannerConfig(planner="BiTRRT")
    with pytest.raises(MotionError, match="deadlocks"):
        PlannerConfig(planner="PRM")
    with pytest.raises(MotionError, match="yaw_symmetry"):
        ApproachConfig(yaw_symmetry=0)
    assert IKConfig().max_solutions >= 1


def test_dense_check_failures_are_replanned_with_dense_edge_checks():
    """Edge checks ~6 rad apart let the first path cut through a 2 mm wall; the re-plans don't."""
    wall = box("wall", [0.6, 0.0, 0.3], [0.3, 0.001, 0.3])
    a, b = REST_Q.copy(), REST_Q.copy()
    a[0], b[0] = -0.5, 0.5
    snap = snapshot([TABLE, wall], a)
    coarse = PlannerConfig(resolution=0.5, replans=0, time_limit=5.0)
    once = plan_joint_path(CollisionChecker(ROBOT, snap), a, [b], coarse)
    assert once.status is MotionStatus.NO_PATH and "dense re-check" in once.message
    repaired = dataclasses.replace(coarse, replans=4)
    checker = CollisionChecker(ROBOT, snap)
    res = plan_joint_path(checker, a, [b], repaired)
    assert res.status is MotionStatus.SUCCESS, res.message
    assert checker.first_invalid_state(res.path) is None
