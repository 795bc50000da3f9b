"""The approach primitive in the simulator: reaches the pose, collision-free, touching nothing.

StackCube-v1 (two cubes on the table) and the drawer scene (an articulation whose links are
modelled at their current joint positions). Every executed joint trace is re-checked with the
collision model at 1 cm resolution against the snapshot taken before the motion.
"""

from __future__ import annotations

import gymnasium as gym
import mani_skill.envs  # noqa: F401 (registers StackCube-v1)
import numpy as np
import pytest
import torch

from league_ms.motion.approach import ApproachConfig, plan_approach
from league_ms.motion.collision import CollisionChecker
from league_ms.motion.primitive import ApproachPrimitive, approach_requests, execute_approaches
from league_ms.motion.result import MotionStatus
from league_ms.motion.robot_model import load_panda_model
from league_ms.motion.scene_model import pose_to_matrix, snapshot_scene
from tests.motion import drawer_scene

POS_TOL, ANGLE_TOL = 0.005, 3.0


def _poses(env) -> dict[str, np.ndarray]:
    """Every actor pose and every articulation's qpos (except the robot's)."""
    base = env.unwrapped
    out = {k: a.pose.raw_pose[0].numpy().copy() for k, a in base.scene.actors.items()}
    for k, art in base.scene.articulations.items():
        if k != base.agent.robot.name:
            out[k] = art.get_qpos()[0].numpy().copy()
    return out


def _assert_untouched(before, after, moved_ok=()):
    for k, v in before.items():
        if k in moved_ok:
            continue
        if len(v) == 7:  # actor pose: position within 1 mm, orientation within ~0.1 deg
            assert np.linalg.norm(after[k][:3] - v[:3]) < 1e-3, k
            assert abs(abs(float(np.dot(after[k][3:], v[3:]))) - 1) < 1e-6, k
        else:  # articulation joints
            np.testing.assert_allclose(after[k], v, atol=1e-3, err_msg=k)


def _check_approach(env, prim, target, **kw):
    """Plan + execute; assert reach, collision-free trace, untouched scene; return the plan."""
    snap = snapshot_scene(env, held=kw.get("held"))
    before = _poses(env)
    fingers = env.unwrapped.agent.robot.get_qpos()[0, 7:].numpy().copy()
    mode = env.unwrapped.agent.control_mode
    plans, reports = prim(env, target, **kw)
    plan, rep = plans[0], reports[0]
    assert plan.status is MotionStatus.SUCCESS, plan.message
    assert rep.reached and rep.position_error < POS_TOL and rep.angle_error < ANGLE_TOL, rep
    checker = CollisionChecker(load_panda_model(snap.urdf_path), snap)
    assert len(rep.qpos_trace) == rep.steps + 1 > 2
    bad = checker.first_invalid_state(rep.qpos_trace)
    assert bad is None, checker.colliding_pairs(bad)
    _assert_untouched(before, _poses(env), moved_ok=[kw["held"]] if kw.get("held") else [])
    np.testing.assert_allclose(
        env.unwrapped.agent.robot.get_qpos()[0, 7:].numpy(), fingers, atol=2e-3
    )
    assert env.unwrapped.agent.control_mode == mode
    return plan


def _assert_skill_mode_holds(env):
    """After the primitive, zero 5-DoF-style actions keep the TCP still (targets were resynced)."""
    base = env.unwrapped
    tcp = base.agent.tcp.pose.raw_pose[0, :3].clone()
    for _ in range(5):
        base.step(torch.zeros((1, 7)))
    assert torch.linalg.norm(base.agent.tcp.pose.raw_pose[0, :3] - tcp) < 1e-3


@pytest.fixture(scope="module")
def stack_env():
    env = gym.make(
        "StackCube-v1",
        obs_mode="state",
        render_backend="none",
        robot_uids="panda",
        control_mode="pd_ee_target_delta_pose",
    )
    yield env
    env.close()


@pytest.fixture(scope="module")
def prim():
    p = ApproachPrimitive(ApproachConfig())
    yield p
    p.close()


@pytest.mark.parametrize(("seed", "target"), [(0, "cubeA"), (1, "cubeB")])
def test_stackcube_approach(stack_env, prim, seed, target):
    stack_env.reset(seed=seed)
    plan = _check_approach(stack_env, prim, target)
    cube = pose_to_matrix(stack_env.unwrapped.scene.actors[target].pose.raw_pose[0].numpy())
    tcp = stack_env.unwrapped.agent.tcp.pose.raw_pose[0].numpy()
    np.testing.assert_allclose(tcp[:3], cube[:3, 3] + [0, 0, 0.04], atol=POS_TOL)
    assert plan.timings.plan_and_simplify < 0.5
    _assert_skill_mode_holds(stack_env)


def test_failed_plan_holds_the_robot_still(stack_env):
    stack_env.reset(seed=2)
    base = stack_env.unwrapped
    far = np.eye(4)[None].repeat(1, 0)
    far[0, :3, 3] = [1.5, 0.0, 0.02]
    req = approach_requests(stack_env, far)[0]
    plan = plan_approach(req)
    assert plan.status is MotionStatus.IK_FAILED
    q0 = base.agent.robot.get_qpos()[0].numpy().copy()
    (rep,) = execute_approaches(stack_env, [plan])
    assert rep.status is MotionStatus.IK_FAILED and not rep.reached and rep.steps == 0
    np.testing.assert_allclose(base.agent.robot.get_qpos()[0].numpy(), q0, atol=1e-6)


def test_object_inside_the_hand_is_start_in_collision(stack_env, prim):
    stack_env.reset(seed=3)
    base = stack_env.unwrapped
    hand = base.agent.robot.links_map["panda_hand"].pose.raw_pose.clone()
    base.cubeB.set_pose(hand)  # teleported into the hand, not yet pushed out by physics
    plan = prim.plan(stack_env, "cubeA")[0]
    assert plan.status is MotionStatus.START_IN_COLLISION
    assert "cubeB" in plan.message and "panda_hand" in plan.message


def test_carry_a_grasped_cube_over_the_other(stack_env, prim):
    """Grasp cubeA (scripted), then approach the place on cubeB with cubeA attached to the hand."""
    stack_env.reset(seed=4)
    base = stack_env.unwrapped
    _check_approach(stack_env, prim, "cubeA")

    def move(dz, grip, steps):
        for _ in range(steps):
            base.step(torch.tensor([[0.0, 0.0, dz, 0.0, 0.0, 0.0, grip]]))

    move(-0.04, 1.0, 10)  # down 4 cm (a unit action moves the target 0.1 m)
    move(0.0, -1.0, 10)  # close
    move(0.05, -1.0, 10)  # lift 5 cm
    assert base.agent.is_grasping(base.cubeA)[0]
    # the placement position (where cubeA's centre goes) is on top of cubeB
    place = pose_to_matrix(base.cubeB.pose.raw_pose[0].numpy())
    place[2, 3] += 0.04
    plan = _check_approach(stack_env, prim, place[None], held="cubeA")
    assert base.agent.is_grasping(base.cubeA)[0]  # the gripper kept its target while moving
    assert plan.ok


@pytest.fixture(scope="module")
def drawer_env():
    env = gym.make(
        drawer_scene.ENV_ID,
        obs_mode="state",
        render_backend="none",
        control_mode="pd_ee_target_delta_pose",
    )
    yield env
    env.close()


def test_drawer_scene_approach_cube_next_to_the_cabinet(drawer_env, prim):
    drawer_env.reset(seed=0)
    _check_approach(drawer_env, prim, "cube")
    _assert_skill_mode_holds(drawer_env)


def test_drawer_scene_approach_into_the_open_drawer(drawer_env, prim):
    """Place position inside the opened drawer: the links' current joint positions matter."""
    drawer_env.reset(seed=1)
    base = drawer_env.unwrapped
    base.cabinet.set_qpos(torch.tensor([[-0.15, 0.0]]))
    drawer = pose_to_matrix(base.cabinet.links_map["drawer"].pose.raw_pose[0].numpy())
    place = drawer.copy()
    place[:3, 3] += [-0.06, 0.0, -0.01]  # over the part of the drawer out of the carcass
    _check_approach(drawer_env, prim, place[None])


def test_drawer_front_blocks_the_goal_only_when_open(drawer_env, prim):
    """Fingertips 1 cm into where the open drawer's front panel is (free space when shut)."""
    spot = np.eye(4)
    spot[:3, 3] = [-0.108, 0.2, 0.03]  # TCP 0.04 above: z = 0.07, fingertips at 0.06
    drawer_env.reset(seed=1)
    shut = prim.plan(drawer_env, spot[None])[0]
    assert shut.status is MotionStatus.SUCCESS, shut.message
    drawer_env.unwrapped.cabinet.set_qpos(torch.tensor([[-0.15, 0.0]]))
    opened = prim.plan(drawer_env, spot[None])[0]
    assert opened.status is MotionStatus.GOAL_IN_COLLISION
    assert "cabinet/drawer" in opened.message
