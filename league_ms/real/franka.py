"""`FrankaRobot`: a Franka Emika Panda through pylibfranka.

pylibfranka's external control loop (`start_joint_position_control`, `readOnce`/`writeOnce` at
1 kHz) follows a clamped C2 spline through the samples, segment by segment, and the Franka
Hand's `grasp`/`move` act at the gripper command changes between segments. Every segment's 1 kHz
commands are checked before the arm moves and again from the joints measured when it starts
(`league_ms.real.streaming`). pylibfranka is optional (the `real` extra) and imported only when
a `FrankaRobot` is made.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from league_ms.real.errors import MissingDependencyError, RobotError, TrajectoryLimitError
from league_ms.real.limits import TrajectoryLimits
from league_ms.real.robot import ExecutionReport, RobotState
from league_ms.real.streaming import ROBOT_LIMITS, check_start, check_stream, substitute_start
from league_ms.real.trajectory import GRIPPER_MAX_WIDTH, JointTrajectory


def _import_pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError as e:
        raise MissingDependencyError(
            "FrankaRobot needs pylibfranka, which is not installed; install the real-robot "
            "extra: pip install -e '.[real]' (or pip install pylibfranka; Ubuntu 22.04/24.04, "
            "a real-time kernel is recommended)"
        ) from e
    return pylibfranka


@dataclass(frozen=True)
class FrankaConfig:
    """Connection and safety settings of a Franka Emika Panda (FCI)."""

    ip: str
    """Robot (controller) IP address or hostname."""
    start_tolerance: float = 0.05
    """Largest allowed distance (rad, any joint) between the trajectory start and the arm."""
    gripper_event_threshold: float = 0.002
    """A gripper command change larger than this (m) between samples is a grasp/open event."""
    gripper_speed: float = 0.05
    """Finger speed for grasp and move (m/s)."""
    grasp_force: float = 40.0
    """Grasp force (N)."""
    grasp_epsilon: float = 0.08
    """Inner/outer width tolerance of a grasp (m): any object width counts as grasped."""
    torque_thresholds: tuple[float, ...] = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    """Collision reflex thresholds per joint (Nm), lower = upper (libfranka's example values)."""
    force_thresholds: tuple[float, ...] = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
    """Cartesian collision reflex thresholds (N, Nm)."""
    use_gripper: bool = True
    """Connect to the Franka Hand."""
    limits: TrajectoryLimits = ROBOT_LIMITS
    """What the 1 kHz joint position commands (the spline of each segment) must respect."""
    control_period: float = 0.001
    """The controller rate the spline is checked at (s; libfranka's 1 kHz loop)."""


@dataclass(frozen=True)
class _Segment:
    """Samples [start, stop] of a trajectory, then an optional gripper command."""

    start: int
    stop: int
    gripper: float | None


def split_at_gripper_events(trajectory: JointTrajectory, threshold: float) -> list[_Segment]:
    """Arm segments between gripper command changes: the hand is not part of the 1 kHz loop,
    so the arm stops, the gripper acts (blocking), then the arm goes on."""
    g = trajectory.gripper_width
    cuts = [k for k in range(1, len(g)) if abs(g[k] - g[k - 1]) > threshold]
    segments, start = [], 0
    for k in cuts:
        segments.append(_Segment(start, k - 1, float(g[k])))
        start = k - 1
    segments.append(_Segment(start, len(g) - 1, None))
    return segments


class FrankaRobot:
    """A Franka Emika Panda through pylibfranka (joint impedance, external control loop)."""

    name = "franka"

    def __init__(self, config: FrankaConfig) -> None:
        self._fr = _import_pylibfranka()
        self.config = config
        fr = self._fr
        try:
            self.robot = fr.Robot(config.ip)
            t, f = list(config.torque_thresholds), list(config.force_thresholds)
            self.robot.set_collision_behavior(t, t, f, f)
            self.gripper = fr.Gripper(config.ip) if config.use_gripper else None
        except Exception as e:  # pylibfranka raises NetworkException, CommandException, ...
            raise RobotError(f"franka at {config.ip}: cannot connect: {e}") from e
        self._command = self._width()

    def _width(self) -> float:
        if self.gripper is None:
            return GRIPPER_MAX_WIDTH
        return float(self.gripper.read_once().width)

    def state(self) -> RobotState:
        q = np.asarray(self.robot.read_once().q, dtype=np.float64)
        return RobotState(q, self._width(), self._command)

    def segment_stream(
        self, trajectory: JointTrajectory, start: int, stop: int, q0: ArrayLike
    ) -> tuple[Any, JointTrajectory]:
        """Samples start..stop as `_stream` sends them: a clamped C2 spline whose first knot is
        the measured joints `q0` (its time 0 is the segment's start), and that spline sampled at
        the controller rate (the commands), timed on the trajectory's clock."""
        from scipy.interpolate import CubicSpline

        t = trajectory.t[start : stop + 1] - trajectory.t[start]
        q = np.array(trajectory.q[start : stop + 1])
        q[0] = np.asarray(q0, dtype=np.float64).reshape(-1)  # continue exactly from the arm
        spline = CubicSpline(t, q, bc_type="clamped")
        dt = self.config.control_period
        n = int(np.ceil(t[-1] / dt - 1e-9))
        times = np.minimum(np.arange(n + 1) * dt, t[-1])
        # the gripper does not move inside a segment (split_at_gripper_events): its command is
        # the one in force over the segment
        g = np.full(n + 1, trajectory.gripper_width[stop])
        t0 = trajectory.t[start]
        return spline, JointTrajectory(t0 + np.arange(n + 1) * dt, spline(times), g)

    def _segments(self, trajectory: JointTrajectory) -> list[_Segment]:
        return split_at_gripper_events(trajectory, self.config.gripper_event_threshold)

    def check(self, trajectory: JointTrajectory) -> None:
        """Every segment's 1 kHz commands before the arm moves: the first from the measured
        joints, the later ones from the planned sample they start at (`_stream` re-checks each
        from the joints measured when it starts). Gripper commands within range."""
        cfg = self.config
        q = self.state().q
        check_start(self.name, trajectory, q, cfg.start_tolerance)
        check_stream(
            self.name,
            substitute_start(trajectory, q),
            replace(cfg.limits, acceleration_scale=None, jerk_scale=None),
            "trajectory samples",
        )  # position, velocity, gripper and box of the samples
        for seg in self._segments(trajectory):
            if seg.stop > seg.start:
                start_q = q if seg.start == 0 else trajectory.q[seg.start]
                _, stream = self.segment_stream(trajectory, seg.start, seg.stop, start_q)
                check_stream(self.name, stream, cfg.limits, self._what(trajectory, seg))

    @staticmethod
    def _what(trajectory: JointTrajectory, seg: _Segment) -> str:
        t0, t1 = trajectory.t[seg.start], trajectory.t[seg.stop]
        return f"1 kHz spline of samples {seg.start}..{seg.stop} (t={t0:.2f}..{t1:.2f} s)"

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        self.check(trajectory)
        worst, events = 0.0, 0
        for seg in self._segments(trajectory):
            if seg.stop > seg.start:
                worst = max(worst, self._stream(trajectory, seg))
            if seg.gripper is not None:
                self._gripper(seg.gripper)
                events += 1
        final = float(np.abs(self.state().q - trajectory.end).max())
        return ExecutionReport(
            self.name, len(trajectory), trajectory.duration, worst, final, events
        )

    def _stream(self, trajectory: JointTrajectory, seg: _Segment) -> float:
        """One segment through a clamped C2 spline from the measured start, at 1 kHz.

        The spline has zero velocity at both ends and continuous accelerations; its commands at
        the controller rate are checked (from the joints measured as control starts) before the
        first one is written. A missed cycle evaluates the same spline at the later time, so its
        velocity over that period is the spline's too.
        """
        fr = self._fr
        start, stop = seg.start, seg.stop
        try:
            control = self.robot.start_joint_position_control(fr.ControllerMode.JointImpedance)
            state, _ = control.readOnce()
            measured = np.asarray(state.q, dtype=np.float64)
            spline, stream = self.segment_stream(trajectory, start, stop, measured)
            try:
                check_stream(self.name, stream, self.config.limits, self._what(trajectory, seg))
            except TrajectoryLimitError:
                # the arm drifted since `check`: end the motion where it is, then refuse
                hold = fr.JointPositions(measured.tolist())
                hold.motion_finished = True
                control.writeOnce(hold)
                raise
            duration = stream.duration
            elapsed, worst = 0.0, 0.0
            while True:
                state, period = control.readOnce()
                elapsed += float(period.to_sec())
                target = spline(min(elapsed, duration))
                worst = max(worst, float(np.abs(np.asarray(state.q) - target).max()))
                command = fr.JointPositions(target.tolist())
                done = elapsed >= duration
                if done:
                    command.motion_finished = True
                control.writeOnce(command)
                if done:
                    return worst
        except TrajectoryLimitError:
            raise
        except Exception as e:
            self._stop()
            raise RobotError(
                f"franka: joint position control failed in samples {start}..{stop} "
                f"(t={trajectory.t[start]:.2f}..{trajectory.t[stop]:.2f} s): {e}"
            ) from e

    def _gripper(self, width: float) -> None:
        cfg = self.config
        lo, hi = cfg.limits.gripper_range
        if not lo - 1e-9 <= width <= hi + 1e-9:  # `check` refused it already; never clamp
            raise RobotError(f"franka: gripper command {width:.4f} m outside [{lo}, {hi}] m")
        if self.gripper is None:
            return
        current = self._width()
        try:
            if width < current - 1e-3:
                self.gripper.grasp(
                    max(width, 0.0),
                    cfg.gripper_speed,
                    cfg.grasp_force,
                    cfg.grasp_epsilon,
                    cfg.grasp_epsilon,
                )
            else:
                self.gripper.move(min(width, GRIPPER_MAX_WIDTH), cfg.gripper_speed)
        except Exception as e:
            raise RobotError(f"franka: gripper command to {width:.3f} m failed: {e}") from e
        self._command = width

    def _stop(self) -> None:
        with contextlib.suppress(Exception):  # best effort: an error is being reported already
            self.robot.stop()

    def close(self) -> None:
        self._stop()
