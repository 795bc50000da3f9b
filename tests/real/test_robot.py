"""Robot interfaces: the dry-run recorder, the simulated stand-in reproducing a recorded skill,
and the Franka implementation driven against a stand-in of pylibfranka's documented API."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
import torch

from league_ms.envs.base import REST_QPOS
from league_ms.envs.factory import make_task_env
from league_ms.envs.primitives import ScriptedPrimitive
from league_ms.league.skills import scripted_skills
from league_ms.motion.trajectory import PANDA_VELOCITY_LIMITS
from league_ms.real.dry_run import RecordingRobot
from league_ms.real.errors import MissingDependencyError, RobotError
from league_ms.real.franka import FrankaConfig, FrankaRobot, split_at_gripper_events
from league_ms.real.recording import record_trajectory
from league_ms.real.robot import RobotInterface
from league_ms.real.sim_robot import SimRobot
from league_ms.real.trajectory import JointTrajectory

REST = REST_QPOS[:7]


def grasp_trajectory(n_move: int = 20, n_hold: int = 10) -> JointTrajectory:
    """Move joint 1 by 0.2 rad, close the gripper, move back, open it."""
    n = 2 * n_move + 2 * n_hold
    q = np.tile(REST, (n, 1))
    ramp = np.linspace(0.0, 0.2, n_move)
    q[:n_move, 0] += ramp
    q[n_move : n_move + n_hold, 0] += 0.2
    q[n_move + n_hold : 2 * n_move + n_hold, 0] += ramp[::-1]
    g = np.full(n, 0.08)
    g[n_move : 2 * n_move + n_hold] = -0.02
    return JointTrajectory(np.arange(n) * 0.05, q, g)


def test_split_at_gripper_events():
    tr = grasp_trajectory()
    segs = split_at_gripper_events(tr, 0.002)
    assert [(s.start, s.stop, s.gripper) for s in segs] == [
        (0, 19, -0.02),
        (19, 49, 0.08),
        (49, 59, None),
    ]


def test_recording_robot_follows_trajectories_and_refuses_jumps():
    robot = RecordingRobot(REST)
    assert isinstance(robot, RobotInterface)
    tr = grasp_trajectory()
    rep = robot.execute(tr)
    assert rep.samples == len(tr) and rep.gripper_events == 2
    np.testing.assert_allclose(robot.state().q, tr.end)
    far = JointTrajectory([0.0, 0.05], np.tile(tr.end + 0.3 * np.eye(7)[2], (2, 1)), [0.08] * 2)
    with pytest.raises(RobotError, match=r"0\.300 rad away from the arm at panda_joint3"):
        robot.execute(far)
    assert robot.trajectories == [tr]


# ------------------------------------------------------------------------------- SimRobot
def test_sim_robot_reproduces_a_recorded_pick():
    """The skill recorded in one env, replayed open-loop (2x slower) on an identical second
    env, grasps the same cube."""
    env = make_task_env("StackAtTarget-v0")
    env.reset(seed=1, options={"blocking": False})
    robot = SimRobot.make("StackAtTarget-v0", 1, reset_options={"blocking": False})
    np.testing.assert_allclose(robot.state().q, REST + 0.0, atol=0.1)
    op = next(o for o in env.ground_operators if str(o) == "Pick(cube1, table)")
    ids, mask = env.ground_operator_ids(op), torch.tensor([True])
    skill = scripted_skills(env)["Pick"]
    with record_trajectory(env) as rec:
        ScriptedPrimitive("Pick", 0.04)(env, ids, mask)
        skill.reset(env, mask)
        for _ in range(60):
            env.step(skill.act(env, ids, mask))
            if bool(env.effects_hold(op)[0]):
                break
    assert bool(env.effects_hold(op)[0])
    tr = rec.trajectory(operator=str(op))
    assert tr.gripper_width.min() < 0 < tr.gripper_width[0]  # it closed during the recording
    rep = robot.execute(tr.retimed(2.0))
    assert rep.max_tracking_error < 0.05 and rep.final_error < 0.01
    assert rep.gripper_events == 1
    state = robot.env.symbolic_state(0)
    assert {str(a) for a in state} >= {"Holding(cube1)"}
    cube = robot.env.scene.actors["cube1"].pose.p[0]
    recorded = env.scene.actors["cube1"].pose.p[0]
    assert float(cube[2]) > 0.025  # off the table (On(cube1, table) has a 5 mm band)
    assert float(torch.linalg.norm(cube - recorded)) < 0.005
    assert robot.state().gripper_closed
    with pytest.raises(RobotError, match="refusing to jump"):
        robot.execute(tr)  # starts at the rest pose, the arm is up with the cube
    robot.close()
    env.close()


# ------------------------------------------------------------------------------- Franka
class _FakeFranka:
    """The documented pylibfranka surface the FrankaRobot uses, simulating a perfect arm."""

    def __init__(self, q0: np.ndarray) -> None:
        self.q = np.array(q0, dtype=float)
        self.width = 0.08
        self.commands: list[np.ndarray] = []
        self.finished: list[bool] = []
        self.gripper_calls: list[tuple] = []
        self.started = 0
        self.collision = None

    def module(self) -> types.ModuleType:
        fake = self
        mod = types.ModuleType("pylibfranka")

        class Duration:
            def to_sec(self) -> float:
                return 0.001

        class State:
            def __init__(self, q):
                self.q = np.array(q)

        class JointPositions:
            def __init__(self, q):
                self.q = list(q)
                self.motion_finished = False

        class ActiveControl:
            def readOnce(self):
                return State(fake.q), Duration()

            def writeOnce(self, cmd):
                fake.commands.append(np.array(cmd.q))
                fake.finished.append(cmd.motion_finished)
                fake.q = np.array(cmd.q)

        class ControllerMode:
            JointImpedance = "joint_impedance"
            CartesianImpedance = "cartesian_impedance"

        class Robot:
            def __init__(self, ip):
                self.ip = ip

            def set_collision_behavior(self, lt, ut, lf, uf):
                fake.collision = (lt, ut, lf, uf)

            def read_once(self):
                return State(fake.q)

            def start_joint_position_control(self, mode):
                assert mode == ControllerMode.JointImpedance
                fake.started += 1
                return ActiveControl()

            def stop(self):
                pass

        class GripperState:
            def __init__(self, width):
                self.width = width

        class Gripper:
            def __init__(self, ip):
                pass

            def read_once(self):
                return GripperState(fake.width)

            def grasp(self, width, speed, force, epsilon_inner, epsilon_outer):
                fake.gripper_calls.append(("grasp", width, force))
                fake.width = 0.04
                return True

            def move(self, width, speed):
                fake.gripper_calls.append(("move", width))
                fake.width = width
                return True

        for cls in (Duration, JointPositions, ControllerMode, Robot, Gripper):
            setattr(mod, cls.__name__, cls)
        return mod


def test_franka_without_pylibfranka_raises_missing_dependency(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfranka", None)  # import fails like a missing package
    with pytest.raises(MissingDependencyError, match=r"pip install -e '\.\[real\]'"):
        FrankaRobot(FrankaConfig("172.16.0.2"))


def test_franka_streams_a_smooth_joint_trajectory_and_grasps(monkeypatch):
    fake = _FakeFranka(REST + 0.001)  # 1 mrad off the recorded start: continued smoothly
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    assert fake.collision is not None
    tr = grasp_trajectory()
    rep = robot.execute(tr)
    assert fake.started == 3  # one control session per segment between gripper events
    assert [c[0] for c in fake.gripper_calls] == ["grasp", "move"]
    assert rep.gripper_events == 2 and rep.robot == "franka"
    cmds = np.stack(fake.commands)
    # 1 kHz commands: continuous, inside the velocity limits, ending exactly at the end
    steps = np.abs(np.diff(cmds, axis=0)) / 0.001
    assert (steps.max(0) < PANDA_VELOCITY_LIMITS).all()
    np.testing.assert_allclose(cmds[-1], tr.end, atol=1e-9)
    np.testing.assert_allclose(cmds[0], REST + 0.001, atol=1e-4)
    assert sum(fake.finished) == fake.started and fake.finished[-1]
    assert rep.final_error < 1e-9


def test_franka_refuses_a_far_start_before_moving(monkeypatch):
    fake = _FakeFranka(REST + 0.2)
    monkeypatch.setitem(sys.modules, "pylibfranka", fake.module())
    robot = FrankaRobot(FrankaConfig("172.16.0.2"))
    with pytest.raises(RobotError, match="refusing to jump"):
        robot.execute(grasp_trajectory())
    assert fake.started == 0 and fake.commands == [] and fake.gripper_calls == []
