"""The robot side of the real loop: one protocol, a simulator stand-in, a dry-run recorder and a
Franka Emika Panda through pylibfranka.

`RobotInterface` is all the loop needs: the arm's joint positions and gripper state (to sync the
simulator before a skill) and `execute(trajectory)` (to run the skill's recorded joint
trajectory open-loop). Every implementation refuses a trajectory that does not start where the
arm is, so a stale trajectory can never yank the arm across the workspace, and `execute` itself
checks what the implementation will *stream* (`check(trajectory)`, also callable beforehand):
the samples after the first one is replaced by the measured joints, or the spline sampled at the
controller rate, against position, velocity, acceleration and jerk limits and the gripper
range (`ROBOT_LIMITS` unless configured). A trajectory that passes `check_trajectory` can still
be refused here: a clamped spline through samples at 0.9x the velocity limit peaks at 1.23x.

- `SimRobot`: a second ManiSkill env acts as the real robot (tests, `--source sim`). It tracks
  the trajectory with joint position + velocity targets (`pd_joint_pos_vel`): the velocity
  feed-forward removes most of the PD lag, so the stand-in reproduces the motion the planning
  simulator recorded (measured: 0.04 rad worst tracking error on a 6-step StackAtTarget plan).
- `RecordingRobot`: no hardware; joints jump to each trajectory's end (dry runs from images).
- `FrankaRobot`: pylibfranka's external control loop (`start_joint_position_control`,
  `readOnce`/`writeOnce` at 1 kHz) on a C2 spline through the samples, and the Franka Hand's
  `grasp`/`move` at the gripper command changes. pylibfranka is optional (the `real` extra)
  and imported only when a `FrankaRobot` is made.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from league_ms.real.errors import MissingDependencyError, RobotError, TrajectoryLimitError
from league_ms.real.trajectory import (
    F64,
    GRIPPER_MAX_WIDTH,
    JointTrajectory,
    LimitKind,
    TrajectoryLimits,
    check_trajectory,
)

ROBOT_LIMITS = TrajectoryLimits(acceleration_scale=1.0, jerk_scale=1.0)
"""What a robot interface checks its streamed samples against by default: the Panda datasheet's
position, velocity, acceleration and jerk limits (libfranka aborts a motion mid-way beyond them),
the gripper range and the TCP box."""

WORKSPACE_STRIDE = 10
"""A 1 kHz stream's TCP box check uses every 10th sample (100 Hz) and the last: forward
kinematics per millisecond would cost more than the motion, and 10 ms of a motion inside the
velocity limits moves the TCP by millimetres."""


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
        only samples within the robot's limits; nothing moves."""
        ...

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport: ...

    def close(self) -> None: ...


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


# ------------------------------------------------------------------------------- simulator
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
        from league_ms.real.recording import finger_qpos

        return float(finger_qpos(self.env).sum())

    def state(self) -> RobotState:
        from league_ms.real.recording import arm_qpos

        return RobotState(arm_qpos(self.env), self._measured_width(), self._command)

    def _gripper_action(self, width: float) -> float:
        ctrl = self.env.agent.controller.controllers["gripper"]
        low, high = float(ctrl.config.lower), float(ctrl.config.upper)
        return float(np.clip(2.0 * (width / 2.0 - low) / (high - low) - 1.0, -1.0, 1.0))

    def _times(self, trajectory: JointTrajectory) -> tuple[float, F64]:
        dt = float(self.env.control_timestep)
        n = max(1, int(np.ceil(trajectory.duration / dt - 1e-9)))
        return dt, trajectory.t[0] + np.minimum(np.arange(1, n + 1) * dt, trajectory.duration)

    def stream(self, trajectory: JointTrajectory) -> JointTrajectory:
        """The targets `execute` sends, one per control step, from the arm's joints now."""
        from league_ms.real.recording import arm_qpos

        dt, times = self._times(trajectory)
        q = np.stack([arm_qpos(self.env), *(trajectory.position(t) for t in times)])
        g = [trajectory.gripper_width[0], *(trajectory.gripper_at(t) for t in times)]
        return JointTrajectory(np.arange(len(q)) * dt, q, g, trajectory.joint_names)

    def check(self, trajectory: JointTrajectory) -> None:
        from league_ms.real.recording import arm_qpos

        check_start(self.name, trajectory, arm_qpos(self.env), self.config.start_tolerance)
        check_stream(self.name, self.stream(trajectory), self.config.limits, "position targets")

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        import torch

        from league_ms.real.recording import arm_qpos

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
            action = np.concatenate([target, vel, [self._gripper_action(width)]])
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


# ------------------------------------------------------------------------------- dry run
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


# ------------------------------------------------------------------------------- Franka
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
        the measured joints `q0`, and that spline sampled at the controller rate (the commands)."""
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
        return spline, JointTrajectory(np.arange(n + 1) * dt, spline(times), g)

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
            duration = float(stream.t[-1])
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


__all__: Sequence[str] = (
    "ROBOT_LIMITS",
    "ExecutionReport",
    "FrankaConfig",
    "FrankaRobot",
    "RecordingRobot",
    "RobotInterface",
    "RobotState",
    "SimRobot",
    "SimRobotConfig",
    "check_start",
    "check_stream",
    "split_at_gripper_events",
)
