"""Joint trajectories sent to a robot: the type, its timing, JSON/CSV files, and the record of a
limit it violates.

The real loop runs each skill in the synchronised simulator, records the arm's joint positions
at every control step (`league_ms.real.recording`) and sends that time-parameterised trajectory
open-loop to the robot (paper Sec. IV-E). `JointTrajectory` is that trajectory: samples,
finite-difference velocities / accelerations / jerks, interpolation, retiming and the files a
robot-side process reads. The checks live elsewhere (`league_ms.real.limits` before anything is
sent, `league_ms.real.streaming` on what a robot will stream); `LimitViolation` is what they
report, one limit crossed by one joint (or TCP axis) at a time, so a refused trajectory says
exactly what would have gone wrong.

The module is numpy-only, so a robot-side process can load trajectory files without SAPIEN or
torch.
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

from league_ms.real.errors import TrajectoryFormatError

F64 = NDArray[np.float64]

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
"""Arm joint names, in the order of every [.., 7] array here."""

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

    def stretched(self, factors: ArrayLike) -> JointTrajectory:
        """The same samples with interval k (sample k to k+1) lasting `factors[k]` times longer:
        a path slowed down where it is too fast, and only there (`meta` is kept as it is)."""
        f = np.asarray(factors, dtype=np.float64).reshape(-1)
        if len(f) != max(0, len(self) - 1) or not np.all(np.isfinite(f) & (f > 0)):
            raise TrajectoryFormatError(
                f"stretched: need {len(self) - 1} finite positive factors, got {f.tolist()}"
            )
        t = self.t[0] + np.r_[0.0, np.cumsum(np.diff(self.t) * f)]
        return JointTrajectory(t, self.q, self.gripper_width, self.joint_names, self.meta)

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


# ------------------------------------------------------------------------------ violations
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
