"""The robot the real loop drives: one protocol, and the state and report it exchanges.

`RobotInterface` is all the loop needs: the arm's joint positions and gripper state (to sync the
simulator before a skill) and `execute(trajectory)` (to run the skill's recorded joint
trajectory open-loop). Every implementation refuses a trajectory that does not start where the
arm is, and `execute` itself checks what the implementation will *stream* (`check(trajectory)`,
also callable beforehand; `league_ms.real.streaming`). A trajectory that passes
`check_trajectory` can still be refused there: a clamped spline through samples close to the
velocity limit overshoots it between them (tests/real/test_limits.py pins one).

The implementations, one module each:

- `league_ms.real.sim_robot.SimRobot`: a second ManiSkill env acts as the real robot (tests,
  `--source sim`).
- `league_ms.real.dry_run.RecordingRobot`: no hardware; joints jump to each trajectory's end
  (dry runs from images).
- `league_ms.real.franka.FrankaRobot`: a Franka Emika Panda through pylibfranka (optional, the
  `real` extra).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from league_ms.real.errors import RobotError
from league_ms.real.trajectory import F64, JointTrajectory


@dataclass(frozen=True, eq=False)
class RobotState:
    """What the sync needs from the robot before a skill."""

    q: F64
    """[7] arm joint positions (rad)."""
    gripper_width: float
    """Measured distance between the fingers (m)."""
    gripper_command: float
    """The last commanded finger distance (m; below the measured width = squeezing)."""

    def __post_init__(self) -> None:
        q = np.array(self.q, dtype=np.float64).reshape(-1)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise RobotError(f"RobotState.q must be 7 finite joint positions, got {self.q!r}")
        q.setflags(write=False)
        object.__setattr__(self, "q", q)

    @property
    def gripper_closed(self) -> bool:
        """The gripper was commanded to close onto (or past) what it holds."""
        return self.gripper_command < self.gripper_width - 1e-3


@dataclass(frozen=True)
class ExecutionReport:
    """How a trajectory went on a robot."""

    robot: str
    samples: int
    """Trajectory samples executed."""
    duration: float
    """Seconds of commanded motion."""
    max_tracking_error: float
    """Largest |q_measured - q_commanded| over joints and control steps (rad; nan if unknown)."""
    final_error: float
    """|q_measured - q_end| max over joints after the motion (rad; nan if unknown)."""
    gripper_events: int = 0
    """Gripper commands issued (grasp / open)."""


@runtime_checkable
class RobotInterface(Protocol):
    """The robot the real loop drives."""

    name: str

    def state(self) -> RobotState: ...

    def check(self, trajectory: JointTrajectory) -> None:
        """Raise (RobotError, TrajectoryLimitError) unless `execute(trajectory)` would stream
        only samples within the robot's limits; nothing moves. Violations are timed on the
        trajectory's clock (the loop slows the trajectory down where they happen,
        `league_ms.real.retiming`)."""
        ...

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport: ...

    def close(self) -> None: ...
