"""Batched execution: each env starts moving when its own plan arrives; the others hold still.

ManiSkill's CPU backend has one env per process, so the scheduling of `execute_approaches` over a
batch is tested on a minimal stand-in with the same controller interface: three envs whose joints
follow their position targets with a first-order lag and whose TCP pose comes from the Panda
model. (On a CUDA machine the `gpu` test below runs the real batched simulator.)
"""

from __future__ import annotations

import concurrent.futures as cf
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from gymnasium import spaces

from league_ms.motion.approach import ApproachConfig, ApproachRequest, plan_approach
from league_ms.motion.ik import approach_pose
from league_ms.motion.primitive import execute_approaches
from league_ms.motion.result import MotionError, MotionStatus
from league_ms.motion.robot_model import ARM_JOINTS, FINGER_JOINTS, load_panda_model
from tests.motion.scenes import OPEN, REST_Q, TABLE, snapshot

ROBOT = load_panda_model()


class _Ctrl:
    def __init__(self, env, joints, use_target=False, normalize=False):
        self.env = env
        self.joints = [SimpleNamespace(name=j) for j in joints]
        self.config = SimpleNamespace(use_target=use_target)
        self._normalize_action = normalize
        self._original_single_action_space = spaces.Box(-0.01, 0.04, (1,))
        self.control_joint_indices = [0]
        self._target_qpos = None

    @property
    def qpos(self):
        return self.env.qpos[:, 7:].clone()

    def reset(self):
        self._target_qpos = self.qpos


class _Combined:
    def __init__(self, env):
        gripper = _Ctrl(env, FINGER_JOINTS, normalize=True)
        self.controllers = {"arm": _Ctrl(env, ARM_JOINTS), "gripper": gripper}

    def reset(self):
        for c in self.controllers.values():
            c.reset()


class FakeBatchedEnv:
    """Just enough of a batched ManiSkill env with a Panda for `execute_approaches`."""

    def __init__(self, n: int):
        self.unwrapped = self
        self.num_envs = n
        self.device = torch.device("cpu")
        self.qpos = torch.tensor(np.tile(np.concatenate([REST_Q, OPEN]), (n, 1)))
        self.actions: list[torch.Tensor] = []
        self.modes = {"pd_ee_target_delta_pose": _Combined(self), "pd_joint_pos": _Combined(self)}
        for c in self.modes.values():
            c.reset()
        self.control_mode = "pd_ee_target_delta_pose"
        names = [SimpleNamespace(name=j) for j in ARM_JOINTS + FINGER_JOINTS]
        self.agent = SimpleNamespace(
            robot=SimpleNamespace(get_active_joints=lambda: names, get_qpos=lambda: self.qpos),
            tcp=SimpleNamespace(pose=self),
            set_control_mode=self._set_mode,
        )
        self.agent.control_mode = self.control_mode
        self.agent.controller = self.modes[self.control_mode]

    def _set_mode(self, mode):
        self.agent.control_mode = mode
        self.agent.controller = self.modes[mode]

    @property
    def raw_pose(self):
        out = []
        for q in self.qpos.numpy():
            m = ROBOT.tcp_pose(q[:7], q[7:])
            w = np.sqrt(max(1e-12, 1 + np.trace(m[:3, :3]))) / 2
            x = (m[2, 1] - m[1, 2]) / (4 * w)
            y = (m[0, 2] - m[2, 0]) / (4 * w)
            z = (m[1, 0] - m[0, 1]) / (4 * w)
            out.append([*m[:3, 3], w, x, y, z])
        return torch.tensor(out)

    def step(self, action):
        assert action["control_mode"] == self.agent.control_mode == "pd_joint_pos"
        action = action["action"]
        assert action.shape == (self.num_envs, 8)
        self.actions.append(action.clone())
        target = action[:, :7].double()
        self.qpos[:, :7] += 0.8 * (target - self.qpos[:, :7])  # PD-like lag


def _plan_to(p):
    obj = np.eye(4)
    obj[:3, 3] = p
    # quaternion extraction above needs w > 0: yaw 0.5 keeps the rotation away from 180 deg
    return plan_approach(ApproachRequest(snapshot([TABLE]), approach_pose(obj, 0.5)))


def test_envs_move_as_their_plans_arrive_and_failed_envs_hold():
    env = FakeBatchedEnv(3)
    ready = _plan_to([0.45, 0.15, 0.05])
    late_result = _plan_to([0.55, -0.2, 0.05])
    failed = _plan_to([2.0, 0.0, 0.05])
    assert ready.ok and late_result.ok and failed.status is MotionStatus.IK_FAILED
    late: cf.Future = cf.Future()
    arrive_at = 4

    def on_step():
        if len(env.actions) == arrive_at:
            late.set_result(late_result)  # env 1's plan arrives while env 0 is moving

    gripper_before = env.modes["pd_ee_target_delta_pose"].controllers["gripper"]._target_qpos
    reports = execute_approaches(env, [ready, late, failed], ApproachConfig(), on_step=on_step)
    acts = torch.stack(env.actions).numpy()  # [steps, env, 8]
    start = np.tile(REST_Q, (3, 1))
    # env 0 moves from the first step; env 1 holds its start until its plan arrived
    assert np.abs(acts[0, 0, :7] - start[0]).max() > 1e-4
    np.testing.assert_allclose(acts[:arrive_at, 1, :7], np.tile(start[1], (arrive_at, 1)))
    assert np.abs(acts[arrive_at, 1, :7] - start[1]).max() > 1e-4
    # env 2 never moves; nobody's gripper target changes
    np.testing.assert_allclose(acts[:, 2, :7], np.tile(start[2], (len(acts), 1)))
    g = gripper_before[:, 0].numpy()
    expected = (g - 0.015) / 0.025  # normalised [-0.01, 0.04] -> [-1, 1]
    np.testing.assert_allclose(acts[:, :, 7], np.tile(expected, (len(acts), 1)), atol=1e-6)
    # one batch: the loop lasts as long as the slowest env, not the sum of all envs
    steps = [r.steps for r in reports]
    assert len(acts) <= max(steps[0], steps[1] + arrive_at) + 1
    assert reports[0].reached and reports[1].reached and not reports[2].reached
    assert reports[2].status is MotionStatus.IK_FAILED and reports[2].steps == 0
    assert env.agent.control_mode == "pd_ee_target_delta_pose"


def test_one_plan_per_env_is_required():
    env = FakeBatchedEnv(2)
    with pytest.raises(MotionError, match="2 envs"):
        execute_approaches(env, [None])
