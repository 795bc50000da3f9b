"""The checks every robot backend runs on what it is about to send the arm.

`check_trajectory` judges a trajectory's samples; a robot sends something else: the samples with
the first one replaced by the measured joints (`substitute_start`), or position targets at its
own control rate (a spline, an interpolation). `check_stream` judges that stream, at rest before
and after, against `ROBOT_LIMITS` (accelerations and jerks on: libfranka aborts a motion mid-way
beyond them), and `check_start` refuses a trajectory that does not begin where the arm is, so a
stale trajectory can never yank the arm across the workspace.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from league_ms.real.errors import RobotError, TrajectoryLimitError
from league_ms.real.limits import TrajectoryLimits, check_trajectory
from league_ms.real.trajectory import JointTrajectory, LimitKind

ROBOT_LIMITS = TrajectoryLimits(acceleration_scale=1.0, jerk_scale=1.0)
"""What a robot interface checks its streamed samples against by default: the Panda datasheet's
position, velocity, acceleration and jerk limits (libfranka aborts a motion mid-way beyond them),
the gripper range and the TCP box."""

WORKSPACE_STRIDE = 10
"""A 1 kHz stream's TCP box check uses every 10th sample (100 Hz) and the last: forward
kinematics per millisecond would cost more than the motion, and 10 ms of a motion inside the
velocity limits moves the TCP by millimetres."""


def check_start(robot: str, trajectory: JointTrajectory, q: ArrayLike, tolerance: float) -> None:
    """Raise `RobotError` unless the trajectory starts within `tolerance` rad of `q`."""
    dev = np.abs(trajectory.start - np.asarray(q, dtype=np.float64))
    if dev.max() > tolerance:
        j = int(np.argmax(dev))
        raise RobotError(
            f"{robot}: trajectory starts {dev[j]:.3f} rad away from the arm at "
            f"{trajectory.joint_names[j]} (tolerance {tolerance} rad); refusing to jump"
        )


def check_stream(
    robot: str, stream: JointTrajectory, limits: TrajectoryLimits, what: str = "streamed samples"
) -> None:
    """Raise `TrajectoryLimitError` (naming the robot, joint and time) unless the samples a robot
    is about to send respect `limits`.

    The arm is at rest before the first sample and after the last (it was measured standing and
    is left holding the end), so the stream is checked with one resting sample on each side: a
    trajectory that starts at full speed is the acceleration step it is. A dense stream's
    workspace box is checked at `WORKSPACE_STRIDE` (its joint limits at every sample).
    """
    stream = _at_rest(stream)
    dense = len(stream) > 4 * WORKSPACE_STRIDE and limits.check_workspace
    violations = list(check_trajectory(stream, replace(limits, check_workspace=not dense)))
    if dense:
        keep = np.unique(np.r_[np.arange(0, len(stream), WORKSPACE_STRIDE), len(stream) - 1])
        coarse = JointTrajectory(
            stream.t[keep], stream.q[keep], stream.gripper_width[keep], stream.joint_names
        )
        violations += [
            v
            for v in check_trajectory(coarse, limits)
            if v.kind is LimitKind.WORKSPACE  # the joint limits were checked densely above
        ]
    if violations:
        raise TrajectoryLimitError(violations, f"{robot}: {what}")


def _at_rest(stream: JointTrajectory) -> JointTrajectory:
    """`stream` with its first and last samples repeated one period before and after."""
    if len(stream) < 2:
        return stream
    t = stream.t
    return JointTrajectory(
        np.r_[t[0] - (t[1] - t[0]), t, t[-1] + (t[-1] - t[-2])],
        np.vstack([stream.q[:1], stream.q, stream.q[-1:]]),
        np.r_[stream.gripper_width[0], stream.gripper_width, stream.gripper_width[-1]],
        stream.joint_names,
    )


def substitute_start(trajectory: JointTrajectory, q: ArrayLike) -> JointTrajectory:
    """The trajectory as a robot sends it: its first sample replaced by the measured joints."""
    qs = np.array(trajectory.q)
    qs[0] = np.asarray(q, dtype=np.float64).reshape(-1)
    return JointTrajectory(
        trajectory.t, qs, trajectory.gripper_width, trajectory.joint_names, trajectory.meta
    )
