"""Outcome types of the transition motion primitive: a status enum instead of -1 / None / prints.

A plan either succeeds with a collision-checked, time-parameterised joint path, or says which stage
failed and why (`MotionResult.message` names the stage, the env and, for collisions, the colliding
pair), so the league loop can log the failure and still run the skill from wherever the arm is.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from league_ms.motion.trajectory import Trajectory


class MotionError(RuntimeError):
    """The primitive was misused (unsupported env/robot, bad request); not a planning failure."""


class MotionStatus(enum.Enum):
    """Why a motion plan was or was not produced."""

    SUCCESS = "success"
    """A collision-free path was found, simplified, densely re-checked and time-parameterised."""
    IK_FAILED = "ik_failed"
    """No IK seed converged to the approach pose within joint limits (target out of reach)."""
    START_IN_COLLISION = "start_in_collision"
    """The current configuration already collides (without padding) with the scene or itself."""
    GOAL_IN_COLLISION = "goal_in_collision"
    """IK converged, but every solution collides (the target lies inside or next to an obstacle)."""
    NO_PATH = "no_path"
    """The planner finished without a valid path (or every path failed the dense re-check)."""
    TIMEOUT = "timeout"
    """The planner's time limit ran out before it found a path."""

    @property
    def ok(self) -> bool:
        return self is MotionStatus.SUCCESS


@dataclass
class MotionTimings:
    """Wall-clock seconds per stage of one plan (`collision`: the share in collision checks)."""

    ik: float = 0.0
    """IK over all seeds and yaw alternatives, including the goal collision checks."""
    plan: float = 0.0
    """OMPL `solve` (search only)."""
    simplify: float = 0.0
    """Path simplification (shortcutting, vertex reduction)."""
    check: float = 0.0
    """Dense re-check of the final path."""
    collision: float = 0.0
    """Time inside the collision checker over all stages (a subset of the others)."""
    collision_calls: int = 0
    """Number of collision-checker calls over all stages."""

    @property
    def plan_and_simplify(self) -> float:
        return self.plan + self.simplify

    @property
    def total(self) -> float:
        return self.ik + self.plan + self.simplify + self.check


@dataclass
class MotionResult:
    """A motion plan for one env: status, path and trajectory (both None unless SUCCESS)."""

    status: MotionStatus
    """Outcome of planning."""
    message: str
    """Human-readable explanation naming the stage and what went wrong (empty on success)."""
    env_idx: int = 0
    """Which env of a batched ManiSkill env this plan belongs to."""
    path: np.ndarray | None = None
    """[n_waypoints, 7] arm joint waypoints (start first, goal last) after simplification."""
    trajectory: Trajectory | None = None
    """Time-parameterised `path` sampled at the control frequency."""
    goal_qpos: np.ndarray | None = None
    """[7] the IK solution the path ends in."""
    target_pose: np.ndarray | None = None
    """[4, 4] env-frame TCP pose the plan ends in: the requested pose, or on success the
    requested pose turned about its approach axis by the gripper symmetry (yaw + pi)."""
    timings: MotionTimings = field(default_factory=MotionTimings)
    """Per-stage timings."""

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def path_length(self) -> float:
        """Joint-space length of the path in radians (0 when there is no path)."""
        if self.path is None or len(self.path) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())


@dataclass
class ExecutionReport:
    """What happened when a plan was executed in the simulator for one env."""

    env_idx: int
    """Env index within the batched env."""
    status: MotionStatus
    """Status of the executed plan (non-SUCCESS plans are not executed: that env held still)."""
    reached: bool
    """The TCP ended within the position and angle tolerances of the target pose."""
    position_error: float
    """Final TCP position error in metres (nan when the plan failed)."""
    angle_error: float
    """Final TCP orientation error in degrees (nan when the plan failed)."""
    steps: int
    """Control steps this env spent moving (trajectory plus settling)."""
    qpos_trace: np.ndarray
    """[n_steps + 1, 7] measured arm joint positions, before the first step and after each step."""
