"""Joint trajectories sent to a robot: the type, the limit checks, JSON/CSV export.

The real loop runs each skill in the synchronised simulator, records the arm's joint positions
at every control step (`league_ms.real.recording`) and sends that time-parameterised trajectory
open-loop to the robot (paper Sec. IV-E). Nothing reaches a robot before `check_trajectory`
has passed it against joint position limits, joint velocity (and optionally acceleration and
jerk) limits, the gripper command range and a TCP workspace box; every violation is reported
with the joint (or TCP axis) and the time at which it happens, so a refused trajectory says
exactly what would have gone wrong. A robot interface checks once more what it will *stream*
(league_ms.real.robot: its samples after the first one is replaced by the measured joints, or
the spline it sends at the controller rate), with accelerations and jerks always on.

The module is numpy-only (plus pinocchio for the workspace check), so a robot-side process can
load and check trajectory files without SAPIEN or torch.
"""

from __future__ import annotations

import csv
import enum
import io
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from league_ms.motion.trajectory import PANDA_ACCELERATION_LIMITS, PANDA_VELOCITY_LIMITS
from league_ms.real.errors import TrajectoryFormatError, TrajectoryLimitError

F64 = NDArray[np.float64]

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
"""Arm joint names, in the order of every [.., 7] array here."""

PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
"""rad, Franka Emika Panda datasheet (equal to ManiSkill's panda_v2.urdf)."""
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
"""rad, Franka Emika Panda datasheet (equal to ManiSkill's panda_v2.urdf)."""
PANDA_JERK_LIMITS = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
"""rad/s^3, Franka Emika Panda datasheet (libfranka refuses a command stream beyond them)."""

GRIPPER_MIN_COMMAND = -0.02
"""m: the most negative finger distance the simulator commands ("close with force"; ManiSkill's
Panda gripper targets each finger in [-0.01, 0.04] m)."""
GRIPPER_MAX_WIDTH = 0.08
"""m: Franka Hand / ManiSkill Panda fully open finger distance."""

FORMAT_VERSION = 1
"""Version written into trajectory JSON files."""


def _frozen(a: ArrayLike) -> F64:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """Arm joint positions over time, with the gripper command at each sample.

    Samples are the positions the arm should pass through at the given times (rest at the ends
    is the executor's job). `gripper_width` is the commanded distance between the fingers in
    metres; values below the object's width squeeze it (the simulator commands -0.02 m, i.e.
    "close with force"), so a robot maps a decreasing command to a grasp and an increasing one
    to an opening move.
    """

    t: F64
    """[T] seconds, strictly increasing."""
    q: F64
    """[T, 7] arm joint positions (rad), `joint_names` order."""
    gripper_width: F64
    """[T] commanded finger distance (m)."""
    joint_names: tuple[str, ...] = PANDA_JOINTS
    meta: Mapping[str, Any] = field(default_factory=dict)
    """Free-form provenance (task, ground operator, step, sim seed), written to the files."""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        q = np.asarray(self.q, dtype=np.float64)
        g = np.asarray(self.gripper_width, dtype=np.float64).reshape(-1)
        n = len(self.joint_names)
        if q.ndim != 2 or q.shape[1] != n:
            raise TrajectoryFormatError(
                f"JointTrajectory.q must be [T, {n}] ({', '.join(self.joint_names)}), got shape "
                f"{q.shape}"
            )
        if len(t) < 1 or len(t) != len(q) or len(g) != len(q):
            raise TrajectoryFormatError(
                f"JointTrajectory needs T >= 1 samples with t [{len(t)}], q [{len(q)}] and "
                f"gripper_width [{len(g)}] of equal length"
            )
        for name, arr in (("t", t), ("q", q), ("gripper_width", g)):
            bad = np.argwhere(~np.isfinite(arr))
            if len(bad):
                raise TrajectoryFormatError(
                    f"JointTrajectory.{name} has a non-finite value at index {bad[0].tolist()}"
                )
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise TrajectoryFormatError(
                f"JointTrajectory.t must increase strictly: t[{k}]={t[k]:.4f} s, "
                f"t[{k + 1}]={t[k + 1]:.4f} s"
            )
        object.__setattr__(self, "t", _frozen(t))
        object.__setattr__(self, "q", _frozen(q))
        object.__setattr__(self, "gripper_width", _frozen(g))
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "meta", dict(self.meta))

    # ------------------------------------------------------------------------------ queries
    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def start(self) -> F64:
        return self.q[0]

    @property
    def end(self) -> F64:
        return self.q[-1]

    def velocities(self) -> F64:
        """[T-1, 7] finite-difference joint velocities (rad/s) of consecutive samples."""
        if len(self) < 2:
            return np.zeros((0, self.q.shape[1]))
        return np.diff(self.q, axis=0) / np.diff(self.t)[:, None]

    def accelerations(self) -> F64:
        """[T-2, 7] finite-difference joint accelerations (rad/s^2) at the inner samples."""
        if len(self) < 3:
            return np.zeros((0, self.q.shape[1]))
        v = self.velocities()
        mid = 0.5 * (self.t[1:] + self.t[:-1])
        return np.diff(v, axis=0) / np.diff(mid)[:, None]

    def jerks(self) -> F64:
        """[T-3, 7] finite-difference joint jerks (rad/s^3), at samples 2 .. T-2."""
        if len(self) < 4:
            return np.zeros((0, self.q.shape[1]))
        return np.diff(self.accelerations(), axis=0) / np.diff(self.t[1:-1])[:, None]

    def position(self, time: float) -> F64:
        """Joint positions at `time` (linear between samples, clamped to the ends)."""
        return np.array([np.interp(time, self.t, self.q[:, j]) for j in range(self.q.shape[1])])

    def gripper_at(self, time: float) -> float:
        """The gripper command in force at `time`: sample k+1's command applies on the way from
        sample k to it (that is how it was recorded), i.e. the first sample at or after `time`."""
        k = int(np.searchsorted(self.t, time - 1e-9, side="left"))
        return float(self.gripper_width[min(k, len(self) - 1)])

    def retimed(self, scale: float) -> JointTrajectory:
        """The same path `scale` times slower (velocities / scale, accelerations / scale^2)."""
        if not scale > 0:
            raise TrajectoryFormatError(f"retimed: scale must be positive, got {scale}")
        t = self.t[0] + (self.t - self.t[0]) * scale
        return JointTrajectory(
            t, self.q, self.gripper_width, self.joint_names, {**self.meta, "time_scale": scale}
        )

    # ------------------------------------------------------------------------------ export
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "league_ms.joint_trajectory",
            "version": FORMAT_VERSION,
            "joint_names": list(self.joint_names),
            "units": {"t": "s", "q": "rad", "gripper_width": "m"},
            "t": self.t.tolist(),
            "q": self.q.tolist(),
            "gripper_width": self.gripper_width.tolist(),
            "meta": _jsonable(self.meta),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "<dict>") -> JointTrajectory:
        if data.get("format") != "league_ms.joint_trajectory":
            raise TrajectoryFormatError(f"{where}: not a league_ms joint trajectory")
        if data.get("version") != FORMAT_VERSION:
            raise TrajectoryFormatError(
                f"{where}: format version {data.get('version')!r}, this reader knows "
                f"{FORMAT_VERSION}"
            )
        try:
            return cls(
                np.asarray(data["t"], dtype=np.float64),
                np.asarray(data["q"], dtype=np.float64),
                np.asarray(data["gripper_width"], dtype=np.float64),
                tuple(data["joint_names"]),
                dict(data.get("meta", {})),
            )
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, TrajectoryFormatError):
                raise TrajectoryFormatError(f"{where}: {e}") from None
            raise TrajectoryFormatError(f"{where}: malformed trajectory: {e!r}") from None

    def to_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def from_json(cls, path: str | Path) -> JointTrajectory:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise TrajectoryFormatError(f"{path}: cannot read trajectory JSON: {e}") from None
        return cls.from_dict(data, str(path))

    def to_csv(self, path: str | Path) -> Path:
        """One row per sample: t, the joints (rad), gripper_width (m)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", *self.joint_names, "gripper_width"])
        for k in range(len(self)):
            q = (f"{x:.9f}" for x in self.q[k])
            w.writerow([f"{self.t[k]:.6f}", *q, f"{self.gripper_width[k]:.6f}"])
        path.write_text(buf.getvalue())
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> JointTrajectory:
        path = Path(path)
        try:
            rows = list(csv.reader(path.read_text().splitlines()))
        except OSError as e:
            raise TrajectoryFormatError(f"{path}: cannot read trajectory CSV: {e}") from None
        if not rows or rows[0][:1] != ["t"] or rows[0][-1:] != ["gripper_width"]:
            raise TrajectoryFormatError(f"{path}: header must be t, <joints...>, gripper_width")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=np.float64)
        except ValueError as e:
            raise TrajectoryFormatError(f"{path}: non-numeric value: {e}") from None
        if data.ndim != 2 or data.shape[1] != len(rows[0]):
            raise TrajectoryFormatError(f"{path}: rows do not match the header's columns")
        return cls(data[:, 0], data[:, 1:-1], data[:, -1], tuple(rows[0][1:-1]))


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


# ---------------------------------------------------------------------------------- limits
class LimitKind(enum.Enum):
    """Which limit a trajectory violates."""

    POSITION = "joint position"
    VELOCITY = "joint velocity"
    ACCELERATION = "joint acceleration"
    JERK = "joint jerk"
    GRIPPER = "gripper command"
    WORKSPACE = "TCP workspace"
    START = "start configuration"


@dataclass(frozen=True)
class LimitViolation:
    """The worst violation of one limit by one joint (or TCP axis), and when it first happens."""

    kind: LimitKind
    joint: str
    """Joint name, or `tcp.x` / `tcp.y` / `tcp.z` for the workspace."""
    time: float
    """Trajectory time (s) of the first sample over the limit."""
    worst_time: float
    """Trajectory time (s) of the worst sample."""
    value: float
    """The worst value (rad, rad/s, rad/s^2, rad/s^3 or m)."""
    limit: float
    """The limit it crosses."""
    samples: int
    """How many samples violate this limit."""
    unit: str

    @property
    def message(self) -> str:
        if self.kind is LimitKind.START:
            return (
                f"{self.joint} trajectory starts at {self.value:+.4f} rad but the robot is at "
                f"{self.limit:+.4f} rad (beyond the start tolerance) at t={self.time:.3f} s"
            )
        return (
            f"{self.joint} {self.kind.value} {self.value:+.4f} {self.unit} beyond the limit "
            f"{self.limit:+.4f} {self.unit} at t={self.time:.3f} s (worst at t="
            f"{self.worst_time:.3f} s, {self.samples} sample(s))"
        )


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
    20 Hz simulator trajectory (a PD-tracked arm) reach about 1.7x the datasheet accelerations
    at the simulator's speed, so enable this together with a time scale >= 1.5 (accelerations
    shrink with its square) before a real robot. Robot interfaces check what they stream with
    accelerations on whatever this says (league_ms.real.robot.ROBOT_LIMITS)."""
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
