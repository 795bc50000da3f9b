"""5-DoF end-effector control (paper Sec. IV-A): [dx, dy, dz, dyaw, gripper] at 20 Hz.

The paper's Panda runs a robosuite OSC with five degrees of freedom: end-effector position, yaw
about the vertical axis and the gripper. ManiSkill 3.0.1 has no such mode, so we map the 5-D action
onto the 7-D `pd_ee_target_delta_pose` action [dx, dy, dz, droll, dpitch, dyaw, gripper] with roll
and pitch held at zero. The *target* variant matters: it integrates deltas on the previous target
pose, so roll and pitch never drift and a commanded displacement is reached exactly; the measured
`pd_ee_delta_pose` reaches only part of each step's command.

Frame `root_translation:root_aligned_body_rotation` (the only one allowed on the GPU): translation
along the robot-base axes, rotation about base-aligned axes through the TCP, so channel 5 is yaw
about the base's vertical axis. Scaling (normalised actions in [-1, 1]): translation 0.1 m per unit
and step; rotation 0.1 rad per unit and step; gripper +1 open, -1 closed.

Sign quirk (ManiSkill 3.0.1, pinned by tests/envs): the controller scales rotations by
`rot_lower` = -0.1, so +1 on a rotation channel rotates by -0.1 rad. `YAW_SIGN` undoes it, so +1
on our dyaw channel turns the gripper counter-clockwise (positive yaw about +z), as a robosuite
user expects.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces

FIVE_DOF_CONTROL_MODE = "pd_ee_5dof"
"""The control mode name LeagueTaskEnv accepts for the 5-DoF action."""

BASE_CONTROL_MODE = "pd_ee_target_delta_pose"
"""The ManiSkill control mode the 5-DoF action is mapped onto."""

ACTION_DIM = 5
"""[dx, dy, dz, dyaw, gripper]."""

POS_SCALE = 0.1
"""Metres of TCP displacement per unit of dx/dy/dz per control step (Panda's pos_upper)."""

YAW_SCALE = 0.1
"""Radians of yaw per unit of dyaw per control step (|Panda's rot_lower|)."""

YAW_SIGN = -1.0
"""Applied to dyaw before it reaches channel 5: ManiSkill 3.0.1 rotates by -0.1 rad for +1."""

GRIPPER_OPEN = 1.0
GRIPPER_CLOSED = -1.0


def five_dof_action_space(num_envs: int) -> tuple[spaces.Box, spaces.Box]:
    """(env, single) Box spaces in [-1, 1], following ManiSkill: the env space is the single
    space when num_envs == 1 and gains a leading num_envs dimension otherwise."""
    single = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
    if num_envs == 1:
        return single, single
    return spaces.Box(-1.0, 1.0, (num_envs, ACTION_DIM), np.float32), single


def five_dof_to_ee_delta_pose(action: torch.Tensor) -> torch.Tensor:
    """Map [N, 5] (or [5]) 5-DoF actions onto [N, 7] `pd_ee_target_delta_pose` actions.

    Values are clipped to [-1, 1] first, so the held roll/pitch channels stay exactly zero and the
    rotation norm clip of the controller only ever sees the yaw channel.
    """
    if action.shape[-1] != ACTION_DIM:
        raise ValueError(
            f"5-DoF action must have {ACTION_DIM} values [dx, dy, dz, dyaw, grip], got shape "
            f"{tuple(action.shape)}"
        )
    a = action.reshape(-1, ACTION_DIM).clamp(-1.0, 1.0)
    out = torch.zeros((a.shape[0], 7), dtype=a.dtype, device=a.device)
    out[:, :3] = a[:, :3]
    out[:, 5] = YAW_SIGN * a[:, 3]
    out[:, 6] = a[:, 4]
    return out


MAX_TARGET_LEAD = 0.15
"""Metres the controller's target TCP position may lead the actual TCP (see `limit_target_lead`)."""


def limit_target_lead(
    ee_action: torch.Tensor,
    target_pos: torch.Tensor,
    tcp_pos: torch.Tensor,
    max_lead: float = MAX_TARGET_LEAD,
) -> torch.Tensor:
    """Shorten the translation of [N, 7] `pd_ee_target_delta_pose` actions so that the new
    target position stays within `max_lead` (m, Euclidean) of the TCP (both [N, 3], base frame).

    Why: the target variant integrates deltas on the previous *target*, and when the arm cannot
    follow (IK fails at the edge of the workspace, or the hand is blocked) the target keeps
    moving: a policy pushing one way for a few steps leaves it metres away, the arm freezes
    where IK last succeeded, and undoing it takes as many steps again. A free arm lags its
    target by a few cm, so the limit only acts on a target that has already left the arm
    behind; it pulls such a target back toward the TCP by at most one step's translation (the
    action stays in [-1, 1]).
    """
    new_target = target_pos + ee_action[:, :3] * POS_SCALE
    lead = new_target - tcp_pos
    norm = torch.linalg.norm(lead, dim=-1, keepdim=True)
    scale = torch.where(norm > max_lead, max_lead / norm.clamp_min(1e-9), torch.ones_like(norm))
    limited = tcp_pos + lead * scale
    out = ee_action.clone()
    out[:, :3] = ((limited - target_pos) / POS_SCALE).clamp(-1.0, 1.0)
    return out


# ------------------------------------------------------------------------------------------
# Controller state. ManiSkill 3.0.1 keeps the targets of its PD controllers in private fields
# (`_target_pose` of the end-effector controllers, `_target_qpos` of the joint ones); these
# helpers are the one place that reads or rewrites them.


def sub_controllers(controller: Any) -> dict[str, Any]:
    """Name -> controller of an agent's (combined) controller; a single one counts as 'arm'."""
    return dict(getattr(controller, "controllers", {"arm": controller}))


def arm_target_pose(agent: Any) -> Any:
    """The arm controller's target TCP pose (a ManiSkill Pose, robot base frame, batched), or
    None where the arm controller tracks no pose target (joint-space modes, before a reset)."""
    arm = sub_controllers(agent.controller).get("arm")
    return getattr(arm, "_target_pose", None)


def gripper_target_qpos(agent: Any) -> torch.Tensor | None:
    """[N, joints] the gripper controller's finger targets, or None where it has none."""
    gripper = sub_controllers(agent.controller).get("gripper")
    return getattr(gripper, "_target_qpos", None)


def restore_gripper_target(agent: Any, target: torch.Tensor, env_idx: torch.Tensor) -> None:
    """Write saved finger targets [len(env_idx), joints] back into envs `env_idx` and push them
    to the joint drives.

    ManiSkill's state dict leaves the gripper out (its controller keeps no target state), so a
    restored state would keep the drive target of whatever ran before: a held object restored
    into a hand that was last told to open is dropped on the next step.
    """
    ctrl = sub_controllers(agent.controller).get("gripper")
    current = getattr(ctrl, "_target_qpos", None)
    if current is None:
        return
    new = current.clone()
    new[env_idx] = target.to(device=new.device, dtype=new.dtype)
    ctrl._target_qpos = new
    ctrl.set_drive_targets(new)


def gripper_hold_action(agent: Any) -> torch.Tensor:
    """[N] normalised 5-DoF gripper action that keeps the gripper's current position target."""
    ctrl = sub_controllers(agent.controller)["gripper"]
    target = getattr(ctrl, "_target_qpos", None)
    q = (target if target is not None else ctrl.qpos)[:, 0]
    low, high = float(ctrl.config.lower), float(ctrl.config.upper)
    return (2.0 * (q - low) / (high - low) - 1.0).clamp(-1.0, 1.0)


def resync_controller_targets(controller: Any, env_mask: torch.Tensor | None = None) -> None:
    """Make target-tracking controllers start from the configuration the sim is now in, in the
    envs of `env_mask` (default: all); the other envs keep their targets.

    `pd_ee_target_delta_pose` integrates actions onto its previous *target*; after a state is
    written or a joint-space motion ran, that target still describes the old arm pose and the
    first action would pull the arm back there, so it is overwritten with the measured pose.
    """
    from mani_skill.utils.structs import Pose

    for ctrl in sub_controllers(controller).values():
        if not getattr(ctrl.config, "use_target", False):
            continue
        if hasattr(ctrl, "ee_pose_at_base"):
            measured = ctrl.ee_pose_at_base
            if env_mask is None or getattr(ctrl, "_target_pose", None) is None:
                ctrl._target_pose = measured
            else:
                raw = ctrl._target_pose.raw_pose.clone()
                raw[env_mask] = measured.raw_pose[env_mask]
                ctrl._target_pose = Pose.create(raw)
        elif getattr(ctrl, "_target_qpos", None) is not None:
            if env_mask is None:
                ctrl._target_qpos = ctrl.qpos.clone()
            else:
                q = ctrl._target_qpos.clone()
                q[env_mask] = ctrl.qpos[env_mask]
                ctrl._target_qpos = q
