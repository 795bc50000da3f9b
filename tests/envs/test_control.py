"""5-DoF action mapping: pure mapping checks and the measured effect on the simulated Panda."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs import control
from league_ms.envs.geometry import local_x_axis, yaw_of


def test_mapping_places_channels_and_flips_yaw() -> None:
    a = torch.tensor([[0.1, -0.2, 0.3, 0.5, -1.0], [1.0, 1.0, -1.0, -0.25, 1.0]])
    out = control.five_dof_to_ee_delta_pose(a)
    assert out.shape == (2, 7)
    torch.testing.assert_close(out[:, :3], a[:, :3])
    assert torch.all(out[:, 3:5] == 0)  # roll and pitch held
    torch.testing.assert_close(out[:, 5], control.YAW_SIGN * a[:, 3])
    torch.testing.assert_close(out[:, 6], a[:, 4])


def test_mapping_clips_and_batches_single_actions() -> None:
    out = control.five_dof_to_ee_delta_pose(torch.tensor([3.0, -3.0, 0.0, 2.0, 0.0]))
    assert out.shape == (1, 7)
    assert out.abs().max() <= 1.0
    with pytest.raises(ValueError, match="5 values"):
        control.five_dof_to_ee_delta_pose(torch.zeros(1, 7))


def test_action_space_is_five_dof() -> None:
    batched, single = control.five_dof_action_space(3)
    assert batched.shape == (3, 5) and single.shape == (5,)
    assert control.five_dof_action_space(1)[0].shape == (5,)  # ManiSkill's num_envs == 1 rule
    assert np.all(single.low == -1) and np.all(single.high == 1)


@pytest.fixture(scope="module")
def env():
    e = gym.make("StackAtTarget-v0", obs_mode="state", render_backend="none")
    yield e
    e.close()


def _tcp(env):
    u = env.unwrapped
    return u.step_state().tcp


def test_yaw_channel_turns_counter_clockwise_and_holds_tilt(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    assert u.control_mode == control.FIVE_DOF_CONTROL_MODE
    assert env.action_space.shape == (5,)
    before = _tcp(env)
    z_axis_before = _z_axis(before[:, 3:])
    a = torch.tensor([[0.0, 0.0, 0.0, 1.0, 1.0]])
    for _ in range(5):
        env.step(a)
    for _ in range(10):  # let the target-based controller converge
        env.step(torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]]))
    after = _tcp(env)
    dyaw = float(yaw_of(after[:, 3:]) - yaw_of(before[:, 3:]))
    assert dyaw == pytest.approx(5 * control.YAW_SCALE, abs=0.03)  # +1 -> +0.1 rad per step
    tilt = torch.arccos((_z_axis(after[:, 3:]) * z_axis_before).sum(-1).clamp(-1, 1))
    assert float(tilt) < 0.02  # roll and pitch held
    torch.testing.assert_close(after[:, :3], before[:, :3], atol=5e-3, rtol=0)


def test_translation_channels_move_point_one_metre_per_unit(env) -> None:
    env.reset(seed=1)
    before = _tcp(env)[:, :3]
    for _ in range(2):
        env.step(torch.tensor([[0.0, 0.5, -0.5, 0.0, 1.0]]))
    for _ in range(10):
        env.step(torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]]))
    moved = _tcp(env)[:, :3] - before
    expected = torch.tensor([[0.0, 2 * 0.5 * control.POS_SCALE, -2 * 0.5 * control.POS_SCALE]])
    torch.testing.assert_close(moved, expected, atol=4e-3, rtol=0)


def test_target_lead_limit_leaves_a_following_target_alone_and_caps_a_runaway() -> None:
    act = torch.zeros((3, 7))
    act[:, 0] = 1.0  # +0.1 m along x
    tcp = torch.zeros((3, 3))
    target = torch.tensor([[0.02, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.2, 0.0]])
    out = control.limit_target_lead(act, target, tcp)
    torch.testing.assert_close(out[0], act[0])  # new target 12 cm ahead: untouched
    new_target = target + out[:, :3] * control.POS_SCALE
    lead = torch.linalg.norm(new_target - tcp, dim=-1)
    # 40 cm ahead: pulled back by one full step (to 20 cm; the cap is approached, not jumped to)
    assert float(lead[1]) == pytest.approx(0.2, abs=1e-6)
    assert float(lead[2]) == pytest.approx(control.MAX_TARGET_LEAD, abs=1e-6)
    assert bool((out.abs() <= 1.0).all()) and torch.equal(out[:, 3:], act[:, 3:])


def test_pushing_into_the_table_does_not_run_the_target_away(env) -> None:
    u = env.unwrapped
    env.reset(seed=2)
    for _ in range(40):  # the table stops the hand; without the limit the target sinks 4 m
        env.step(torch.tensor([[0.0, 0.0, -1.0, 0.0, 1.0]]))
    arm = u.agent.controller.controllers["arm"]
    lead = torch.linalg.norm(control.arm_target_pose(u.agent).p - arm.ee_pose_at_base.p, dim=-1)
    assert float(lead) <= control.MAX_TARGET_LEAD + 1e-4
    before = _tcp(env)[:, :3]
    for _ in range(5):  # so going back up responds within two steps (not forty)
        env.step(torch.tensor([[0.0, 0.0, 1.0, 0.0, 1.0]]))
    assert float(_tcp(env)[0, 2] - before[0, 2]) > 0.1


def test_controller_targets_are_read_and_resynced(env) -> None:
    u = env.unwrapped
    env.reset(seed=4)
    for _ in range(9):  # down into the table: the target leads the blocked hand
        env.step(torch.tensor([[0.0, 0.0, -1.0, 0.0, -1.0]]))
    tcp = u.agent.controller.controllers["arm"].ee_pose_at_base.p
    target = control.arm_target_pose(u.agent)
    assert float(torch.linalg.norm(target.p - tcp)) > 0.05
    assert torch.allclose(control.gripper_target_qpos(u.agent), torch.tensor(-0.01), atol=1e-6)
    control.resync_controller_targets(u.agent.controller)
    assert torch.allclose(control.arm_target_pose(u.agent).p, tcp, atol=1e-6)


def test_full_modes_stay_available() -> None:
    e = gym.make(
        "StackAtTarget-v0",
        obs_mode="state",
        render_backend="none",
        control_mode="pd_joint_delta_pos",
    )
    try:
        assert e.unwrapped.control_mode == "pd_joint_delta_pos"
        assert e.action_space.shape == (8,)
        e.reset(seed=0)
        e.step(e.action_space.sample())
    finally:
        e.close()


def _z_axis(q: torch.Tensor) -> torch.Tensor:
    # z axis = x axis of the frame rotated by -90 deg about y; compute directly from q instead
    w, x, y, z = q.unbind(-1)
    return torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), dim=-1)


def test_local_axes_agree_with_rotation_matrices() -> None:
    from mani_skill.utils.geometry.rotation_conversions import quaternion_to_matrix

    q = torch.nn.functional.normalize(
        torch.randn(16, 4, generator=torch.Generator().manual_seed(0)), dim=-1
    )
    m = quaternion_to_matrix(q)
    torch.testing.assert_close(local_x_axis(q), m[..., :, 0], atol=1e-5, rtol=0)
    torch.testing.assert_close(_z_axis(q), m[..., :, 2], atol=1e-5, rtol=0)
