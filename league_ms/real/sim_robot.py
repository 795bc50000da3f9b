"""`SimRobot`: a second ManiSkill env standing in for the real robot (tests, `--source sim`).

It tracks the trajectory with joint position + velocity targets (`pd_joint_pos_vel`), one per
control step: the velocity feed-forward removes most of the PD lag, so the stand-in reproduces
the motion the planning simulator recorded. Those targets are what it checks before moving
(`league_ms.real.streaming`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from league_ms.real.errors import RobotError
from league_ms.real.limits import TrajectoryLimits
from league_ms.real.recording import arm_qpos, finger_qpos, gripper_action
from league_ms.real.robot import ExecutionReport, RobotState
from league_ms.real.streaming import ROBOT_LIMITS, check_start, check_stream
from league_ms.real.trajectory import F64, JointTrajectory


@dataclass(frozen=True)
class SimRobotConfig:
    """How the simulated stand-in executes trajectories."""

    settle_steps: int = 5
    """Control steps holding the final target after the motion (the arm comes to rest)."""
    start_tolerance: float = 0.05
    """Largest allowed distance (rad, any joint) between the trajectory start and the arm."""
    velocity_feedforward: bool = True
    """Send finite-difference joint velocities with the position targets (less PD lag)."""
    limits: TrajectoryLimits = ROBOT_LIMITS
    """What the position targets it sends (one per control step) must respect."""


class SimRobot:
    """A ManiSkill env (num_envs = 1) in `pd_joint_pos_vel` mode standing in for the robot."""

    CONTROL_MODE = "pd_joint_pos_vel"
    name = "sim"

    def __init__(self, env: Any, config: SimRobotConfig | None = None) -> None:
        base = env.unwrapped
        if base.num_envs != 1:
            raise RobotError(f"SimRobot stands in for one robot; env has {base.num_envs} envs")
        if base.agent.control_mode != self.CONTROL_MODE:
            raise RobotError(
                f"SimRobot needs an env made with control_mode={self.CONTROL_MODE!r}, got "
                f"{base.agent.control_mode!r}"
            )
        self.env = base
        self.config = config or SimRobotConfig()
        self._command = self._measured_width()

    @classmethod
    def make(
        cls,
        task_id: str,
        seed: int,
        config: SimRobotConfig | None = None,
        reset_options: dict[str, Any] | None = None,
        **env_kwargs: Any,
    ) -> SimRobot:
        """A fresh task env reset with `seed` (and `reset_options`) as the "real" scene."""
        from league_ms.envs.factory import make_task_env

        env = make_task_env(task_id, control_mode=cls.CONTROL_MODE, **env_kwargs)
        env.reset(seed=seed, options=reset_options or {})
        return cls(env, config)

    def _measured_width(self) -> float:
        return float(finger_qpos(self.env).sum())

    def state(self) -> RobotState:
        return RobotState(arm_qpos(self.env), self._measured_width(), self._command)

    def _times(self, trajectory: JointTrajectory) -> tuple[float, F64]:
        dt = float(self.env.control_timestep)
        n = max(1, int(np.ceil(trajectory.duration / dt - 1e-9)))
        return dt, trajectory.t[0] + np.minimum(np.arange(1, n + 1) * dt, trajectory.duration)

    def stream(self, trajectory: JointTrajectory) -> JointTrajectory:
        """The targets `execute` sends, one per control step, from the arm's joints now, timed
        as they are sent (a control step each) on the trajectory's clock: a violation's time is
        the trajectory time it happens at."""
        dt, times = self._times(trajectory)
        q = np.stack([arm_qpos(self.env), *(trajectory.position(t) for t in times)])
        g = [trajectory.gripper_width[0], *(trajectory.gripper_at(t) for t in times)]
        t = trajectory.t[0] + np.arange(len(q)) * dt
        return JointTrajectory(t, q, g, trajectory.joint_names)

    def check(self, trajectory: JointTrajectory) -> None:
        check_start(self.name, trajectory, arm_qpos(self.env), self.config.start_tolerance)
        check_stream(self.name, self.stream(trajectory), self.config.limits, "position targets")

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        import torch

        cfg = self.config
        self.check(trajectory)
        dt, times = self._times(trajectory)
        n = len(times)
        prev = trajectory.start
        worst = 0.0
        events, last_cmd = 0, self._command
        dev = self.env.device
        for k in range(n + cfg.settle_steps):
            moving = k < n
            target = trajectory.position(times[k]) if moving else trajectory.end
            vel = (target - prev) / dt if moving and cfg.velocity_feedforward else np.zeros(7)
            width = trajectory.gripper_at(times[k]) if moving else trajectory.gripper_width[-1]
            if abs(width - last_cmd) > 1e-4:
                events += 1
                last_cmd = width
            action = np.concatenate([target, vel, [gripper_action(self.env, width)]])
            self.env.step(torch.as_tensor(action, dtype=torch.float32, device=dev)[None])
            if moving:
                worst = max(worst, float(np.abs(arm_qpos(self.env) - target).max()))
            prev = target
        self._command = float(trajectory.gripper_width[-1])
        final = float(np.abs(arm_qpos(self.env) - trajectory.end).max())
        return ExecutionReport(
            self.name, len(trajectory), trajectory.duration, worst, final, events
        )

    def close(self) -> None:
        self.env.close()
