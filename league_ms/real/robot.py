"""The robot side of the real loop: one protocol, a simulator stand-in, a dry-run recorder and a
Franka Emika Panda through pylibfranka.

`RobotInterface` is all the loop needs: the arm's joint positions and gripper state (to sync the
simulator before a skill) and `execute(trajectory)` (to run the skill's recorded joint
trajectory open-loop). Every implementation refuses a trajectory that does not start where the
arm is, so a stale trajectory can never yank the arm across the workspace.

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
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from league_ms.real.errors import MissingDependencyError, RobotError
from league_ms.real.trajectory import F64, JointTrajectory

GRIPPER_MAX_WIDTH = 0.08
"""Franka Hand / ManiSkill Panda fully open finger distance (m)."""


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
        from league_ms.envs.skill_env import make_task_env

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

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        import torch

        from league_ms.real.recording import arm_qpos

        cfg = self.config
        q_now = arm_qpos(self.env)
        check_start(self.name, trajectory, q_now, cfg.start_tolerance)
        dt = float(self.env.control_timestep)
        n = max(1, int(np.ceil(trajectory.duration / dt - 1e-9)))
        times = trajectory.t[0] + np.minimum(np.arange(1, n + 1) * dt, trajectory.duration)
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
    ) -> None:
        self._q = np.asarray(q, dtype=np.float64).reshape(7).copy()
        self._width = float(gripper_width)
        self._command = float(gripper_width)
        self.start_tolerance = start_tolerance
        self.trajectories: list[JointTrajectory] = []

    def state(self) -> RobotState:
        return RobotState(self._q, self._width, self._command)

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        check_start(self.name, trajectory, self._q, self.start_tolerance)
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

    def execute(self, trajectory: JointTrajectory) -> ExecutionReport:
        cfg = self.config
        check_start(self.name, trajectory, self.state().q, cfg.start_tolerance)
        worst, events = 0.0, 0
        for seg in split_at_gripper_events(trajectory, cfg.gripper_event_threshold):
            if seg.stop > seg.start:
                worst = max(worst, self._stream(trajectory, seg.start, seg.stop))
            if seg.gripper is not None:
                self._gripper(seg.gripper)
                events += 1
        final = float(np.abs(self.state().q - trajectory.end).max())
        return ExecutionReport(
            self.name, len(trajectory), trajectory.duration, worst, final, events
        )

    def _stream(self, trajectory: JointTrajectory, start: int, stop: int) -> float:
        """Samples start..stop through a clamped C2 spline from the measured start, at 1 kHz.

        The spline has zero velocity at both ends and continuous accelerations, so the commanded
        positions have bounded jerk at every 1 ms cycle (libfranka rejects discontinuities).
        """
        from scipy.interpolate import CubicSpline

        fr = self._fr
        t = trajectory.t[start : stop + 1] - trajectory.t[start]
        q = np.array(trajectory.q[start : stop + 1])
        try:
            control = self.robot.start_joint_position_control(fr.ControllerMode.JointImpedance)
            state, _ = control.readOnce()
            q[0] = np.asarray(state.q, dtype=np.float64)  # continue exactly from the arm
            spline = CubicSpline(t, q, bc_type="clamped")
            elapsed, worst = 0.0, 0.0
            while True:
                state, period = control.readOnce()
                elapsed += float(period.to_sec())
                target = spline(min(elapsed, t[-1]))
                worst = max(worst, float(np.abs(np.asarray(state.q) - target).max()))
                command = fr.JointPositions(target.tolist())
                done = elapsed >= t[-1]
                if done:
                    command.motion_finished = True
                control.writeOnce(command)
                if done:
                    return worst
        except Exception as e:
            self._stop()
            raise RobotError(
                f"franka: joint position control failed in samples {start}..{stop} "
                f"(t={trajectory.t[start]:.2f}..{trajectory.t[stop]:.2f} s): {e}"
            ) from e

    def _gripper(self, width: float) -> None:
        cfg = self.config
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
    "ExecutionReport",
    "FrankaConfig",
    "FrankaRobot",
    "RecordingRobot",
    "RobotInterface",
    "RobotState",
    "SimRobot",
    "SimRobotConfig",
    "check_start",
    "split_at_gripper_events",
)
