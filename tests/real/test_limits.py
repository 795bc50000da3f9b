"""The robot interfaces check what they stream (issue 17): the samples after the first one is
replaced by the measured joints, or the spline at the controller rate, against position,
velocity, acceleration and jerk limits and the gripper range, inside `execute` itself, before
anything is sent. Limits are refused when they are not finite or not ordered."""

from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from league_ms.envs.base import REST_QPOS
from league_ms.motion.trajectory import PANDA_ACCELERATION_LIMITS, PANDA_VELOCITY_LIMITS
from league_ms.real.dry_run import RecordingRobot
from league_ms.real.errors import RobotError, TrajectoryLimitError
from league_ms.real.franka import FrankaConfig, FrankaRobot
from league_ms.real.limits import TrajectoryLimits, check_trajectory
from league_ms.real.streaming import ROBOT_LIMITS
from league_ms.real.trajectory import JointTrajectory, LimitKind
from tests.real.test_robot import _FakeFranka, grasp_trajectory

REST = REST_QPOS[:7]
DT = 0.05
NO_BOX = TrajectoryLimits(check_workspace=False)


def cruise(fraction: float = 0.9, n: int = 11, joint: int = 0) -> JointTrajectory:
    """Joint `joint` at `fraction` of its velocity limit from the first sample to the last."""
    v = fraction * PANDA_VELOCITY_LIMITS[joint]
    q = np.tile(REST, (n, 1))
    q[:, joint] += v * DT * np.arange(n)
    return JointTrajectory(np.arange(n) * DT, q, np.full(n, 0.08))


def kinds(error: TrajectoryLimitError) -> set[tuple[LimitKind, str]]:
    return {(v.kind, v.joint) for v in error.violations}


# ------------------------------------------------------------------ the 0.9x-velocity case
def test_spline_through_samples_at_0_9x_velocity_is_refused_before_moving(monkeypatch):
    tr = cruise(0.9)
    assert check_trajectory(tr, NO_BOX) == ()  # the samples pass the planning-side check
    fake = _FakeFranka(REST)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(TrajectoryLimitError, match=r"franka: 1 kHz spline of samples 0\.\.10"):
        robot.execute(tr)
    assert fake.started == 0 and fake.commands == [] and fake.gripper_calls == []
    with pytest.raises(TrajectoryLimitError) as e:
        robot.check(tr)
    (vel,) = [v for v in e.value.violations if v.kind is LimitKind.VELOCITY]
    (acc,) = [v for v in e.value.violations if v.kind is LimitKind.ACCELERATION]
    assert vel.joint == acc.joint == "panda_joint1"
    # the clamped spline overshoots: 1.23x the velocity limit, several times the acceleration's
    assert vel.value / PANDA_VELOCITY_LIMITS[0] == pytest.approx(1.23, abs=0.01)
    assert abs(acc.value) / PANDA_ACCELERATION_LIMITS[0] > 4.0
    assert "panda_joint1 joint velocity" in str(e.value) and "at t=" in str(e.value)


def test_the_same_path_slow_enough_is_streamed(monkeypatch):
    """Slowed down 4x the same samples pass at every 1 kHz command (a check that can pass)."""
    fake = _FakeFranka(REST)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    rep = robot.execute(cruise(0.9).retimed(4.0))
    cmds = np.stack(fake.commands)
    v = np.abs(np.diff(cmds, axis=0)) / 0.001
    assert (v.max(0) <= PANDA_VELOCITY_LIMITS + 1e-9).all() and rep.final_error < 1e-9


def test_dry_run_refuses_samples_whose_accelerations_exceed_the_limits():
    """The dry-run robot stands for one that streams the samples: starting at 0.9x the velocity
    limit from rest is a 39 rad/s^2 step."""
    robot = RecordingRobot(REST)
    with pytest.raises(TrajectoryLimitError, match="dry-run: streamed samples") as e:
        robot.execute(cruise(0.9))
    assert (LimitKind.ACCELERATION, "panda_joint1") in kinds(e.value)
    assert robot.trajectories == [] and np.allclose(robot.state().q, REST)
    robot.execute(cruise(0.9).retimed(4.0))  # a slower copy goes
    assert len(robot.trajectories) == 1


# ------------------------------------------------------------------ start far from the arm
def test_start_far_from_the_measured_joints_is_refused_before_moving(monkeypatch):
    fake = _FakeFranka(REST + 0.2 * np.eye(7)[3])
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(RobotError, match=r"0\.200 rad away from the arm at panda_joint4"):
        robot.execute(grasp_trajectory())
    assert fake.started == 0 and fake.commands == [] and fake.gripper_calls == []
    dry = RecordingRobot(REST + 0.2 * np.eye(7)[3])
    with pytest.raises(RobotError, match="refusing to jump"):
        dry.execute(grasp_trajectory())
    assert dry.trajectories == []


def test_start_within_tolerance_still_needs_a_feasible_spline(monkeypatch):
    """30 mrad off (inside the 0.05 rad tolerance): replacing the first knot by the measured
    joints leaves 50 ms for 30 mrad from rest, over joint 2's acceleration limit."""
    fake = _FakeFranka(REST + 0.03)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(TrajectoryLimitError) as e:
        robot.execute(grasp_trajectory())
    assert (LimitKind.ACCELERATION, "panda_joint2") in kinds(e.value)
    assert fake.started == 0 and fake.commands == [] and fake.gripper_calls == []
    # the recorded samples themselves were fine: it is the substituted start that is refused
    assert check_trajectory(grasp_trajectory(), NO_BOX) == ()


def test_arm_drifting_between_segments_is_refused_with_a_hold(monkeypatch):
    """The later segments start from the joints measured when their control starts; an arm
    pushed 30 mrad away during the grasp gets a hold command and a refusal, not a jerk."""
    fake = _FakeFranka(REST)
    module = fake.module()
    grasp = module.Gripper.grasp

    def pushed(self, *args):
        fake.q = fake.q + 0.03 * np.eye(7)[1]
        return grasp(self, *args)

    module.Gripper.grasp = pushed
    monkeypatch.setitem(sys.modules, "pylibfranka", module)
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(TrajectoryLimitError, match=r"samples 19\.\.49"):
        robot.execute(grasp_trajectory())
    assert fake.started == 2 and fake.finished[-1]
    np.testing.assert_allclose(fake.commands[-1], fake.q)  # held where it was


# ------------------------------------------------------------------ the gripper command
def test_over_wide_gripper_command_is_refused_everywhere(monkeypatch):
    tr = grasp_trajectory()
    g = np.array(tr.gripper_width)
    g[-10:] = 0.1  # opens wider than the hand can
    wide = JointTrajectory(tr.t, tr.q, g)
    (v,) = [v for v in check_trajectory(wide, NO_BOX) if v.kind is LimitKind.GRIPPER]
    assert v.value == pytest.approx(0.1) and v.limit == pytest.approx(0.08)
    assert "gripper gripper command +0.1000 m beyond the limit +0.0800 m" in v.message
    robot = RecordingRobot(REST)
    with pytest.raises(TrajectoryLimitError, match="gripper command"):
        robot.execute(wide)
    assert robot.trajectories == []
    fake = _FakeFranka(REST)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    franka = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(TrajectoryLimitError, match="gripper command"):
        franka.execute(wide)
    assert fake.started == 0 and fake.gripper_calls == []
    with pytest.raises(RobotError, match=r"gripper command 0\.1000 m outside"):
        franka._gripper(0.1)  # never clamped silently, even when called directly
    assert fake.gripper_calls == []


def test_squeezing_command_of_the_simulator_is_in_range():
    tr = grasp_trajectory()
    assert tr.gripper_width.min() == pytest.approx(-0.02)
    assert [v for v in check_trajectory(tr, NO_BOX) if v.kind is LimitKind.GRIPPER] == []


# ------------------------------------------------------------------ the jerk check
def test_jerk_is_checked_when_enabled():
    q = np.tile(REST, (12, 1))
    q[6:, 0] += 0.01  # a 10 mrad step: accelerations +4, -4 rad/s^2, a jerk of -160 rad/s^3
    tr = JointTrajectory(np.arange(12) * DT, q, np.full(12, 0.08))
    assert check_trajectory(tr, NO_BOX) == ()
    assert check_trajectory(tr, replace(NO_BOX, jerk_scale=0.03)) == ()  # 225 rad/s^3 allowed
    vs = check_trajectory(tr, replace(NO_BOX, jerk_scale=0.01))
    (j,) = [v for v in vs if v.kind is LimitKind.JERK]
    assert j.joint == "panda_joint1" and j.unit == "rad/s^3"
    assert j.value == pytest.approx(-0.01 * 2 / DT**3) and j.limit == pytest.approx(-75.0)


# ------------------------------------------------------------------ limits are validated
NAN = math.nan


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"max_velocity": (NAN,) * 7}, r"max_velocity\[0\] must be finite"),
        ({"max_acceleration": (15.0, math.inf, 10, 12.5, 15, 20, 20)}, r"max_acceleration\[1\]"),
        ({"max_jerk": (1.0,) * 6 + (-1.0,)}, r"max_jerk\[6\] \(panda_joint7\) must be > 0"),
        ({"lower": (NAN,) * 7}, r"lower\[0\] must be finite"),
        ({"upper": (-3.0,) * 7}, r"lower\[0\] \(panda_joint1\) -2.8973 must be below upper"),
        ({"velocity_scale": NAN}, "velocity_scale must be finite"),
        ({"acceleration_scale": NAN}, "acceleration_scale must be finite"),
        ({"jerk_scale": 0.0}, "jerk_scale must be finite and > 0"),
        ({"position_margin": NAN}, "position_margin must be finite"),
        ({"position_margin": 1.6}, "leaves no room"),
        ({"workspace_low": (0.1, NAN, 0.0)}, r"workspace_low\[1\] must be finite"),
        ({"workspace_low": (1.0, -0.6, 0.0)}, "workspace_low.x 1.0 must be below"),
        ({"gripper_range": (0.08, 0.0)}, "gripper_range must be"),
        ({"max_velocity": (2.0,) * 6}, "max_velocity needs 7 values"),
    ],
)
def test_limits_must_be_finite_and_ordered(change, message):
    with pytest.raises(ValueError, match=message):
        TrajectoryLimits(**change)


def test_default_robot_limits_check_accelerations_and_jerks():
    assert ROBOT_LIMITS.acceleration_scale == 1.0 and ROBOT_LIMITS.jerk_scale == 1.0
    assert FrankaConfig("x").limits == ROBOT_LIMITS
