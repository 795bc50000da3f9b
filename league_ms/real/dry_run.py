"""`RecordingRobot`: the robot of a dry run, with no hardware behind it.

It keeps every trajectory it is given and "arrives" at each one's end, so the loop can run from
recorded images or a simulated camera; it refuses what the robot it stands for would (the
samples as sent from its joints, `league_ms.real.streaming`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from league_ms.real.limits import TrajectoryLimits
from league_ms.real.robot import ExecutionReport, RobotState
from league_ms.real.streaming import ROBOT_LIMITS, check_start, check_stream, substitute_start
from league_ms.real.trajectory import GRIPPER_MAX_WIDTH, JointTrajectory


class RecordingRobot:
    """No hardware: keeps every trajectory it is given and "arrives" at each one's end."""

    name = "dry-run"

    def __init__(
        self,
        q: ArrayLike,
        gripper_width: float = GRIPPER_MAX_WIDTH,
        start_tolerance: float = 0.05,
        limits: TrajectoryLimits = ROBOT_LIMITS,
    ) -> None:
        self._q = np.asarray(q, dtype=np.float64).reshape(7).copy()
        self._width = float(gripper_width)
        self._command = float(gripper_width)
        self.start_tolerance = start_tolerance
        self.limits = limits
        """A dry run refuses what the robot it stands for would (its samples, from its joints)."""
        self.trajectories: list[JointTrajectory] = []

    def state(self) -> RobotState:
        return RobotState(self._q, self._width, self._command)

    def check(self, trajectory: JointTrajectory) -> None:
        check_start(self.name, trajectory, self._q, self.start_tolerance)
        check_stream(self.name, substitute_start(trajectory, self._q), self.limits)

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        self.check(trajectory)
        self.trajectories.append(trajectory)
        self._q = trajectory.end.copy()
        self._command = float(trajectory.gripper_width[-1])
        self._width = float(np.clip(self._command, 0.0, GRIPPER_MAX_WIDTH))
        events = int(np.sum(np.abs(np.diff(trajectory.gripper_width)) > 1e-4))
        return ExecutionReport(self.name, len(trajectory), trajectory.duration, 0.0, 0.0, events)

    def close(self) -> None:
        pass
