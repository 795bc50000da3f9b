"""Record the joint trajectory a simulator env executes, at every control step.

The executor steps the (wrapped) env, while transition primitives step the unwrapped env
directly and even switch its control mode; so, like `league_ms.league.video.record_frames`, the
recorder hooks the one place every step passes through, the unwrapped env's `step`. What it
records is the *measured* arm configuration after each step (the motion the PD-controlled arm
really performed, which is what the robot must reproduce) and the gripper's commanded target.
The readers it records with, and `gripper_action` (the inverse of `gripper_command_width`),
serve the sync and `SimRobot` too.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from league_ms.real.trajectory import PANDA_JOINTS, JointTrajectory


def arm_qpos(env: Any, env_idx: int = 0) -> np.ndarray:
    """[7] measured arm joints of one env, in `PANDA_JOINTS` order."""
    robot = env.unwrapped.agent.robot
    names = [j.name for j in robot.get_active_joints()]
    q = robot.get_qpos()[env_idx].detach().cpu().numpy().astype(np.float64)
    return q[[names.index(j) for j in PANDA_JOINTS]]


def finger_qpos(env: Any, env_idx: int = 0) -> np.ndarray:
    """[2] measured finger joints (m each) of one env."""
    robot = env.unwrapped.agent.robot
    names = [j.name for j in robot.get_active_joints()]
    q = robot.get_qpos()[env_idx].detach().cpu().numpy().astype(np.float64)
    return q[[names.index(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]]


def gripper_command_width(env: Any, env_idx: int = 0) -> float:
    """The gripper controller's current target as a finger distance (m; may be negative).

    ManiSkill's Panda gripper targets each finger in [-0.01, 0.04] m (below 0 squeezes), so
    the distance command is twice the per-finger target.
    """
    ctrl = env.unwrapped.agent.controller.controllers["gripper"]
    target = getattr(ctrl, "_target_qpos", None)
    if target is None:
        return float(finger_qpos(env, env_idx).sum())
    return 2.0 * float(target[env_idx, 0])


def gripper_action(env: Any, width: float) -> float:
    """The normalised gripper action channel ([-1, 1]) that commands a finger distance (m)."""
    ctrl = env.unwrapped.agent.controller.controllers["gripper"]
    low, high = float(ctrl.config.lower), float(ctrl.config.upper)
    return float(np.clip(2.0 * (width / 2.0 - low) / (high - low) - 1.0, -1.0, 1.0))


@dataclass
class TrajectoryRecorder:
    """Samples (time, arm joints, gripper command) of one env; see `record_trajectory`."""

    env: Any
    env_idx: int = 0
    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    gripper: list[float] = field(default_factory=list)

    def sample(self) -> None:
        dt = float(self.env.unwrapped.control_timestep)
        self.t.append(len(self.t) * dt)
        self.q.append(arm_qpos(self.env, self.env_idx))
        self.gripper.append(gripper_command_width(self.env, self.env_idx))

    @property
    def steps(self) -> int:
        return max(0, len(self.t) - 1)

    def truncate(self, steps: int) -> None:
        """Keep the samples of the first `steps` steps (and the one before them)."""
        del self.t[steps + 1 :], self.q[steps + 1 :], self.gripper[steps + 1 :]

    def trajectory(self, **meta: Any) -> JointTrajectory:
        """What was recorded so far (the first sample is the state before the first step)."""
        return JointTrajectory(
            np.asarray(self.t), np.stack(self.q), np.asarray(self.gripper), PANDA_JOINTS, meta
        )


@contextlib.contextmanager
def record_trajectory(env: Any, env_idx: int = 0) -> Iterator[TrajectoryRecorder]:
    """Record env `env_idx` after every step of `env` for as long as the context is open."""
    base = env.unwrapped
    original = base.step
    rec = TrajectoryRecorder(env, env_idx)

    def step(action: Any) -> Any:
        out = original(action)
        rec.sample()
        return out

    rec.sample()
    base.step = step
    try:
        yield rec
    finally:
        del base.step  # the instance attribute shadowed the class' method
