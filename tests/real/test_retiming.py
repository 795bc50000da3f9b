"""The loop slows a trajectory down where the robot's own check refuses it (issue 17): a recorded
segment too fast for the Panda's accelerations is stretched, only there, until the robot's check
passes, and the robot is then given exactly the samples that passed; what slowing down cannot
fix is refused at once."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from league_ms.envs.base import REST_QPOS
from league_ms.motion.trajectory import PANDA_ACCELERATION_LIMITS
from league_ms.real.dry_run import RecordingRobot
from league_ms.real.errors import TrajectoryLimitError
from league_ms.real.loop import LoopStatus, RealLoop, RealLoopConfig
from league_ms.real.retiming import RETIMABLE, fit_to_robot
from league_ms.real.skill_run import SkillRun
from league_ms.real.streaming import ROBOT_LIMITS, check_stream, substitute_start
from league_ms.real.trajectory import JointTrajectory, LimitKind

REST = REST_QPOS[:7]
DT = 0.05
BURST = range(10, 13)
"""Sample intervals of `too_fast`'s burst."""


def too_fast() -> JointTrajectory:
    """20 Hz samples from rest back to rest: joint 2 creeps up at 0.2 rad/s, then jumps to 2 rad/s
    (inside its 2.175 rad/s limit) for three samples. Twice slower, the jump is 9 rad/s^2
    against the datasheet's 7.5."""
    steps = np.zeros(20)
    steps[5:10] = 0.01
    steps[BURST.start : BURST.stop] = 0.1
    steps[13:17] = 0.01
    q = np.tile(REST, (21, 1))
    q[1:, 1] -= np.cumsum(steps)
    return JointTrajectory(np.arange(21) * DT, q, np.full(21, 0.08), meta={"operator": "Pick"})


class SpyRobot(RecordingRobot):
    """The dry-run robot (the samples as sent, from its joints), keeping what it was asked."""

    def __init__(self) -> None:
        super().__init__(REST)
        self.checked: list[JointTrajectory] = []
        self.refused: list[TrajectoryLimitError] = []

    def check(self, trajectory: JointTrajectory) -> None:
        self.checked.append(trajectory)
        try:
            super().check(trajectory)
        except TrajectoryLimitError as e:
            self.refused.append(e)
            raise


def test_too_fast_segment_is_stretched_only_there_until_the_robot_passes_it():
    robot = SpyRobot()
    with pytest.raises(TrajectoryLimitError) as e:
        robot.check(too_fast().retimed(2.0))
    (acc,) = e.value.violations
    assert (acc.kind, acc.joint) == (LimitKind.ACCELERATION, "panda_joint2")
    assert abs(acc.value) == pytest.approx(9.0)
    assert abs(acc.limit) == PANDA_ACCELERATION_LIMITS[1]
    refused = len(robot.refused)
    fit = fit_to_robot(too_fast(), robot.check, time_scale=2.0)
    tr = fit.trajectory
    robot.check(tr)  # passes
    np.testing.assert_array_equal(tr.q, too_fast().q)  # the same path, only retimed
    np.testing.assert_array_equal(tr.gripper_width, too_fast().gripper_width)
    assert tr.meta["time_scale"] == 2.0 and tr.meta["stretch"] == pytest.approx(fit.stretch, 1e-4)
    slowed = set(np.flatnonzero(fit.stretch > 1.0))
    assert slowed and slowed <= set(range(BURST.start - 3, BURST.stop + 3))
    # the smallest stretch: the acceleration ratio's square root (sqrt(9 / 7.5) = 1.095), +1 %
    assert fit.max_stretch == pytest.approx(np.sqrt(9.0 / 7.5) * 1.01, rel=0.05)
    assert fit.max_stretch < 1.5 and tr.duration < 2.0 * too_fast().duration + 0.3
    assert fit.checks == len(robot.refused) - refused + 1 == 2  # one refusal, one stretch


def test_the_loop_streams_exactly_the_retimed_samples_the_robot_passed(monkeypatch):
    """Through `RealLoop`: the simulated step records `too_fast`; the loop retimes it until the
    robot's check passes and executes that trajectory object, which `execute` checks again."""
    op = SimpleNamespace(
        name="Pick", objects=(), add_effects=frozenset(), delete_effects=frozenset()
    )
    env = SimpleNamespace(num_envs=1, goal_holds=lambda: [False])
    env.unwrapped = env
    robot = SpyRobot()
    loop = RealLoop(env, {}, None, None, robot, None, RealLoopConfig(max_steps=1, time_scale=2.0))
    monkeypatch.setattr(loop, "perceive", lambda: (SimpleNamespace(objects={}), None))
    monkeypatch.setattr(
        "league_ms.real.loop.sync", lambda *a, **k: SimpleNamespace(atoms=frozenset(), summary=list)
    )
    monkeypatch.setattr(loop, "_plan", lambda: [op])
    run = SkillRun(op, True, "ok", 20, 20, too_fast(), frozenset(), frozenset())
    monkeypatch.setattr(loop.runner, "run", lambda *a, **k: run)
    report = loop.run()
    assert report.status is LoopStatus.MAX_STEPS, report.error
    step = report.steps[0]
    sent = step.retiming.trajectory
    assert robot.refused, "the robot refused the trajectory at the time scale alone"
    assert robot.trajectories == [sent]  # what it executed ...
    assert robot.checked[-1] is sent  # ... is what the robot's check passed (execute's own)
    assert robot.checked[-2] is sent  # ... and what the loop had it check before
    check_stream("dry-run", substitute_start(sent, REST), ROBOT_LIMITS)  # no raise
    assert step.retiming.max_stretch > 1.0 and step.to_dict()["retiming"]["checks"] >= 2
    assert step.execution.duration == pytest.approx(sent.duration)


def test_what_slowing_down_cannot_fix_is_refused_at_once():
    robot = SpyRobot()
    tr = too_fast()
    q = np.array(tr.q)
    q[-3:, 3] = -0.05  # joint 4 beyond its upper limit (-0.0698) at the end
    bad = JointTrajectory(tr.t, q, tr.gripper_width)
    with pytest.raises(TrajectoryLimitError) as e:
        fit_to_robot(bad, robot.check, time_scale=2.0)
    assert LimitKind.POSITION in {v.kind for v in e.value.violations}
    assert len(robot.checked) == 1 and robot.trajectories == []


def test_too_fast_beyond_max_stretch_is_the_robot_refusal():
    robot = SpyRobot()
    with pytest.raises(TrajectoryLimitError, match="dry-run: streamed samples") as e:
        fit_to_robot(too_fast(), robot.check, time_scale=0.25, max_stretch=1.5)
    assert {v.kind for v in e.value.violations} <= set(RETIMABLE)
    assert robot.trajectories == [] and len(robot.checked) < 50


def test_a_skill_ending_mid_motion_is_slowed_into_the_sim_robots_stop(stack_world):
    """The slow tests' failure: a skill whose effects hold with joint 2 still moving at 0.83 rad/s
    (seed 0's first Pick). Twice slower the samples pass, but SimRobot sends one target per
    50 ms control step and then holds: a 8.3 rad/s^2 stop. The loop's retiming slows the last
    intervals only, and SimRobot executes what its check passed."""
    w = stack_world
    w.real.env.reset(seed=3)
    robot = w.real
    q0 = robot.state().q.copy()
    n = 21
    q = np.tile(q0, (n, 1))
    q[:, 1] -= np.cumsum(np.r_[0.0, np.linspace(0.0, 0.83, n - 1)]) * DT  # speeding up
    tr = JointTrajectory(np.arange(n) * DT, q, np.full(n, 0.08), meta={"operator": "Pick"})
    RecordingRobot(q0).check(tr.retimed(2.0))  # the samples themselves pass
    with pytest.raises(TrajectoryLimitError, match="sim: position targets") as e:
        robot.check(tr.retimed(2.0))
    (stop,) = e.value.violations
    assert (stop.kind, stop.joint) == (LimitKind.ACCELERATION, "panda_joint2")
    assert stop.time == pytest.approx(tr.retimed(2.0).t[-1])  # the last target, then holding
    fit = fit_to_robot(tr, robot.check, time_scale=2.0)
    slowed = np.flatnonzero(fit.stretch > 1.0)
    assert len(slowed) and slowed.min() >= n - 5 and 1.0 < fit.max_stretch < 1.5
    rep = robot.execute(fit.trajectory)
    assert rep.duration == pytest.approx(fit.trajectory.duration) and rep.final_error < 0.01
    w.real.env.reset(seed=3)
