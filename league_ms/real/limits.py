"""The limits a joint trajectory must respect before it is sent, and the check against them.

Nothing reaches a robot before `check_trajectory` has passed it against joint position limits,
joint velocity (and optionally acceleration and jerk) limits, the gripper command range and a
TCP workspace box (`TrajectoryLimits`, Franka Emika Panda datasheet values by default); every
violation comes back as a `LimitViolation` with the joint (or TCP axis) and the time at which
it happens, and `require_within_limits` raises them together with a start-pose check. A robot
interface checks once more what it will *stream* (`league_ms.real.streaming`), on these same
limits with accelerations and jerks on.

numpy only, plus pinocchio for the workspace check's forward kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from league_ms.motion.trajectory import PANDA_ACCELERATION_LIMITS, PANDA_VELOCITY_LIMITS
from league_ms.real.errors import TrajectoryFormatError, TrajectoryLimitError
from league_ms.real.trajectory import (
    F64,
    GRIPPER_MAX_WIDTH,
    GRIPPER_MIN_COMMAND,
    PANDA_JOINTS,
    JointTrajectory,
    LimitKind,
    LimitViolation,
)

PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
"""rad, Franka Emika Panda datasheet (equal to ManiSkill's panda_v2.urdf)."""
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
"""rad, Franka Emika Panda datasheet (equal to ManiSkill's panda_v2.urdf)."""
PANDA_JERK_LIMITS = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
"""rad/s^3, Franka Emika Panda datasheet (libfranka refuses a command stream beyond them)."""


@dataclass(frozen=True)
class TrajectoryLimits:
    """Limits a trajectory must respect before it is sent (Franka Emika Panda by default)."""

    lower: tuple[float, ...] = PANDA_LOWER
    """Joint position lower limits (rad)."""
    upper: tuple[float, ...] = PANDA_UPPER
    """Joint position upper limits (rad)."""
    position_margin: float = 0.01
    """Keep this far (rad) inside the position limits: the arm tracks with some overshoot."""
    max_velocity: tuple[float, ...] = tuple(PANDA_VELOCITY_LIMITS.tolist())
    """Joint velocity limits (rad/s), datasheet values."""
    velocity_scale: float = 1.0
    """Fraction of `max_velocity` allowed."""
    max_acceleration: tuple[float, ...] = tuple(PANDA_ACCELERATION_LIMITS.tolist())
    """Joint acceleration limits (rad/s^2), datasheet values."""
    acceleration_scale: float | None = None
    """Fraction of `max_acceleration` allowed; None skips the check. Finite differences of a
    20 Hz simulator trajectory (a PD-tracked arm) exceed the datasheet accelerations at the
    simulator's speed, so enable this together with a time scale that brings them inside
    (accelerations shrink with its square) before a real robot. Robot interfaces check what
    they stream with accelerations on whatever this says (league_ms.real.streaming.ROBOT_LIMITS)."""
    max_jerk: tuple[float, ...] = PANDA_JERK_LIMITS
    """Joint jerk limits (rad/s^3), datasheet values."""
    jerk_scale: float | None = None
    """Fraction of `max_jerk` allowed; None skips the check (as for accelerations)."""
    gripper_range: tuple[float, float] = (GRIPPER_MIN_COMMAND, GRIPPER_MAX_WIDTH)
    """Allowed gripper commands (m): what the simulator can command, nothing wider than the
    fully open hand."""
    workspace_low: tuple[float, float, float] = (0.1, -0.6, 0.0)
    """Lower corner of the box (robot base frame, m) the TCP must stay in; z = 0 is the table
    top in every task here (the base stands on the table plane)."""
    workspace_high: tuple[float, float, float] = (0.95, 0.6, 0.8)
    """Upper corner of that box."""
    check_workspace: bool = True
    """Check the TCP box (forward kinematics of the ManiSkill Panda model)."""

    def __post_init__(self) -> None:
        # Every comparison below is written `not (ok)`: a NaN limit makes `lo >= hi` False too,
        # which used to switch a check off silently instead of refusing the limits.
        sizes = {
            "lower": 7,
            "upper": 7,
            "max_velocity": 7,
            "max_acceleration": 7,
            "max_jerk": 7,
            "gripper_range": 2,
            "workspace_low": 3,
            "workspace_high": 3,
        }
        for name, size in sizes.items():
            try:
                values = tuple(float(x) for x in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(
                    f"TrajectoryLimits.{name} must be {size} numbers, got {getattr(self, name)!r}"
                ) from None
            if len(values) != size:
                raise ValueError(
                    f"TrajectoryLimits.{name} needs {size} values, got {len(values)}: {values}"
                )
            bad = [i for i, x in enumerate(values) if not np.isfinite(x)]
            if bad:
                raise ValueError(
                    f"TrajectoryLimits.{name}[{bad[0]}] must be finite, got {values[bad[0]]}"
                )
            object.__setattr__(self, name, values)
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            values = getattr(self, name)
            bad = [i for i, x in enumerate(values) if not x > 0]
            if bad:
                raise ValueError(
                    f"TrajectoryLimits.{name}[{bad[0]}] ({PANDA_JOINTS[bad[0]]}) must be > 0, "
                    f"got {values[bad[0]]}"
                )
        for j, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if not lo < hi:
                raise ValueError(
                    f"TrajectoryLimits: lower[{j}] ({PANDA_JOINTS[j]}) {lo} must be below "
                    f"upper[{j}] {hi}"
                )
        m = self.position_margin
        if not (np.isfinite(m) and m >= 0):
            raise ValueError(f"TrajectoryLimits.position_margin must be finite and >= 0: {m}")
        narrow = min(hi - lo for lo, hi in zip(self.lower, self.upper, strict=True))
        if not 2 * m < narrow:
            raise ValueError(
                f"TrajectoryLimits.position_margin {m} leaves no room inside a joint range of "
                f"{narrow:.4f} rad"
            )
        if not (np.isfinite(self.velocity_scale) and self.velocity_scale > 0):
            raise ValueError(
                f"TrajectoryLimits.velocity_scale must be finite and > 0: {self.velocity_scale}"
            )
        for name in ("acceleration_scale", "jerk_scale"):
            scale = getattr(self, name)
            if scale is not None and not (np.isfinite(scale) and scale > 0):
                raise ValueError(
                    f"TrajectoryLimits.{name} must be finite and > 0, or None: {scale}"
                )
        lo, hi = self.gripper_range
        if not lo < hi:
            raise ValueError(f"TrajectoryLimits.gripper_range must be (low, high), got {(lo, hi)}")
        for axis, lo, hi in zip("xyz", self.workspace_low, self.workspace_high, strict=True):
            if not lo < hi:
                raise ValueError(
                    f"TrajectoryLimits: workspace_low.{axis} {lo} must be below workspace_high."
                    f"{axis} {hi}"
                )


def _violations(
    kind: LimitKind,
    names: tuple[str, ...],
    times: F64,
    values: F64,
    low: F64 | None,
    high: F64 | None,
    unit: str,
) -> list[LimitViolation]:
    """Per column of `values` [T, J]: the first and the worst sample outside [low, high]."""
    out = []
    for j, name in enumerate(names):
        col = values[:, j]
        over = np.zeros(len(col))
        limit_of = np.zeros(len(col))
        if high is not None:
            over = np.maximum(over, col - high[j])
            limit_of = np.where(col > high[j], high[j], limit_of)
        if low is not None:
            below = low[j] - col
            limit_of = np.where(below > over, low[j], limit_of)
            over = np.maximum(over, below)
        bad = np.flatnonzero(over > 0)
        if len(bad) == 0:
            continue
        worst = int(bad[np.argmax(over[bad])])
        out.append(
            LimitViolation(
                kind,
                name,
                float(times[bad[0]]),
                float(times[worst]),
                float(col[worst]),
                float(limit_of[worst]),
                len(bad),
                unit,
            )
        )
    return out


def tcp_positions(q: ArrayLike, gripper_width: ArrayLike | None = None) -> F64:
    """[T, 3] TCP positions in the robot base frame (ManiSkill's Panda model, pinocchio)."""
    from league_ms.motion.robot_model import load_panda_model

    model = load_panda_model()
    Q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
    g = np.zeros(len(Q)) if gripper_width is None else np.asarray(gripper_width).reshape(-1)
    fingers = np.clip(g / 2.0, 0.0, 0.04)
    return np.stack(
        [model.tcp_pose(Q[k], np.array([fingers[k], fingers[k]]))[:3, 3] for k in range(len(Q))]
    )


def check_trajectory(
    trajectory: JointTrajectory, limits: TrajectoryLimits | None = None
) -> tuple[LimitViolation, ...]:
    """Every limit the trajectory violates (empty when it may be sent)."""
    lim = limits or TrajectoryLimits()
    tr = trajectory
    if tr.joint_names != PANDA_JOINTS:
        raise TrajectoryFormatError(
            f"check_trajectory: joints {tr.joint_names} are not the Panda's {PANDA_JOINTS}"
        )
    names = tr.joint_names
    m = lim.position_margin
    out = _violations(
        LimitKind.POSITION,
        names,
        tr.t,
        tr.q,
        np.asarray(lim.lower) + m,
        np.asarray(lim.upper) - m,
        "rad",
    )
    if len(tr) >= 2:
        vmax = np.asarray(lim.max_velocity) * lim.velocity_scale
        out += _violations(
            LimitKind.VELOCITY, names, tr.t[1:], tr.velocities(), -vmax, vmax, "rad/s"
        )
    if lim.acceleration_scale is not None and len(tr) >= 3:
        amax = np.asarray(lim.max_acceleration) * lim.acceleration_scale
        out += _violations(
            LimitKind.ACCELERATION, names, tr.t[1:-1], tr.accelerations(), -amax, amax, "rad/s^2"
        )
    if lim.jerk_scale is not None and len(tr) >= 4:
        jmax = np.asarray(lim.max_jerk) * lim.jerk_scale
        out += _violations(LimitKind.JERK, names, tr.t[2:-1], tr.jerks(), -jmax, jmax, "rad/s^3")
    g_lo, g_hi = lim.gripper_range
    out += _violations(
        LimitKind.GRIPPER,
        ("gripper",),
        tr.t,
        tr.gripper_width[:, None],
        np.array([g_lo - 1e-9]),
        np.array([g_hi + 1e-9]),
        "m",
    )
    if lim.check_workspace:
        tcp = tcp_positions(tr.q, tr.gripper_width)
        out += _violations(
            LimitKind.WORKSPACE,
            ("tcp.x", "tcp.y", "tcp.z"),
            tr.t,
            tcp,
            np.asarray(lim.workspace_low),
            np.asarray(lim.workspace_high),
            "m",
        )
    return tuple(out)


def require_within_limits(
    trajectory: JointTrajectory,
    limits: TrajectoryLimits | None = None,
    start: ArrayLike | None = None,
    start_tolerance: float = 0.05,
    where: str = "trajectory",
) -> None:
    """Raise `TrajectoryLimitError` unless the trajectory passes `check_trajectory` and, given
    the robot's current joints `start`, begins within `start_tolerance` rad of them."""
    violations = list(check_trajectory(trajectory, limits))
    if start is not None:
        start = np.asarray(start, dtype=np.float64).reshape(-1)
        dev = trajectory.start - start
        for j in np.flatnonzero(np.abs(dev) > start_tolerance):
            violations.append(
                LimitViolation(
                    LimitKind.START,
                    trajectory.joint_names[j],
                    float(trajectory.t[0]),
                    float(trajectory.t[0]),
                    float(trajectory.start[j]),
                    float(start[j]),
                    1,
                    "rad",
                )
            )
    if violations:
        raise TrajectoryLimitError(violations, where)
