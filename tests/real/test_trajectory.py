"""JointTrajectory: validation, export round trips, retiming, and the limit checks that must
refuse a trajectory (naming joint and time) before anything is sent."""

from __future__ import annotations

import json

import numpy as np
import pytest

from league_ms.envs.base import REST_QPOS
from league_ms.motion.robot_model import load_panda_model
from league_ms.real.errors import TrajectoryFormatError, TrajectoryLimitError
from league_ms.real.limits import (
    PANDA_LOWER,
    PANDA_UPPER,
    TrajectoryLimits,
    check_trajectory,
    require_within_limits,
    tcp_positions,
)
from league_ms.real.trajectory import PANDA_JOINTS, JointTrajectory, LimitKind

REST = REST_QPOS[:7]
DT = 0.05


def line(delta: np.ndarray, n: int = 21, dt: float = DT, start: np.ndarray = REST):
    """A straight joint-space move from `start` by `delta` in n samples."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return JointTrajectory(np.arange(n) * dt, start + s * delta, np.full(n, 0.08))


def test_limits_match_the_simulated_panda():
    model = load_panda_model()
    np.testing.assert_allclose(PANDA_LOWER, model.lower, atol=1e-6)
    np.testing.assert_allclose(PANDA_UPPER, model.upper, atol=1e-6)


def test_validation_names_the_problem():
    q = np.tile(REST, (3, 1))
    with pytest.raises(TrajectoryFormatError, match=r"q must be \[T, 7\]"):
        JointTrajectory([0, 1, 2], q[:, :6], [0, 0, 0])
    with pytest.raises(TrajectoryFormatError, match="equal length"):
        JointTrajectory([0, 1], q, [0, 0, 0])
    with pytest.raises(TrajectoryFormatError, match=r"t\[1\]=0.1000 s, t\[2\]=0.1000 s"):
        JointTrajectory([0, 0.1, 0.1], q, [0, 0, 0])
    bad = q.copy()
    bad[1, 3] = np.nan
    with pytest.raises(TrajectoryFormatError, match=r"q has a non-finite value at index \[1, 3\]"):
        JointTrajectory([0, 1, 2], bad, [0, 0, 0])


def test_json_and_csv_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    tr = JointTrajectory(
        np.arange(7) * DT,
        REST + 0.01 * rng.standard_normal((7, 7)),
        np.r_[np.full(3, 0.08), np.full(4, -0.02)],
        meta={"operator": "Pick(cube1, table)", "step": 2, "arr": np.arange(2)},
    )
    back = JointTrajectory.from_json(tr.to_json(tmp_path / "a.json"))
    np.testing.assert_array_equal(back.q, tr.q)
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.gripper_width, tr.gripper_width)
    assert back.meta == {"operator": "Pick(cube1, table)", "step": 2, "arr": [0, 1]}
    data = json.loads((tmp_path / "a.json").read_text())
    assert data["joint_names"] == list(PANDA_JOINTS) and data["units"]["q"] == "rad"
    csv_back = JointTrajectory.from_csv(tr.to_csv(tmp_path / "a.csv"))
    np.testing.assert_allclose(csv_back.q, tr.q, atol=1e-9)
    np.testing.assert_allclose(csv_back.gripper_width, tr.gripper_width, atol=1e-6)
    header = (tmp_path / "a.csv").read_text().splitlines()[0]
    assert header == "t," + ",".join(PANDA_JOINTS) + ",gripper_width"
    (tmp_path / "bad.json").write_text(json.dumps({**data, "version": 99}))
    with pytest.raises(TrajectoryFormatError, match="format version 99"):
        JointTrajectory.from_json(tmp_path / "bad.json")
    (tmp_path / "bad.csv").write_text("t,a,gripper_width\n0,x,0\n")
    with pytest.raises(TrajectoryFormatError, match="non-numeric"):
        JointTrajectory.from_csv(tmp_path / "bad.csv")


def test_derivatives_interpolation_retiming_and_gripper_timing():
    delta = np.array([0.5, 0, 0, 0, 0, 0, 0])
    tr = line(delta, n=11)
    np.testing.assert_allclose(tr.velocities()[:, 0], 0.05 / DT)
    np.testing.assert_allclose(tr.accelerations(), 0.0, atol=1e-9)
    np.testing.assert_allclose(tr.position(0.125), REST + 0.25 * delta)
    np.testing.assert_allclose(tr.position(99.0), tr.end)
    slow = tr.retimed(2.0)
    assert slow.duration == pytest.approx(2 * tr.duration)
    np.testing.assert_allclose(slow.velocities(), tr.velocities() / 2)
    np.testing.assert_array_equal(slow.q, tr.q)
    g = JointTrajectory([0.0, 0.05, 0.1], np.tile(REST, (3, 1)), [0.08, -0.02, -0.02])
    # sample k+1's command applies on the way from sample k to it
    assert g.gripper_at(0.0) == 0.08 and g.gripper_at(0.01) == -0.02 and g.gripper_at(9) == -0.02


def test_a_slow_move_from_rest_passes():
    tr = line(np.array([0.2, -0.1, 0.1, 0.2, 0.0, -0.1, 0.3]))
    assert check_trajectory(tr) == ()
    require_within_limits(tr, start=REST)


def test_joint_limit_violation_names_joint_and_time():
    start = REST.copy()
    start[3] = -0.3  # joint 4 upper limit is -0.0698 rad
    tr = line(np.array([0, 0, 0, 0.5, 0, 0, 0]), n=41, start=start)
    (v,) = [v for v in check_trajectory(tr) if v.kind is LimitKind.POSITION]
    assert v.joint == "panda_joint4"
    first = int(np.flatnonzero(tr.q[:, 3] > PANDA_UPPER[3] - 0.01)[0])
    assert v.time == pytest.approx(tr.t[first]) and v.worst_time == pytest.approx(tr.t[-1])
    assert v.value == pytest.approx(0.2) and v.limit == pytest.approx(PANDA_UPPER[3] - 0.01)
    with pytest.raises(TrajectoryLimitError, match=r"panda_joint4 joint position .* at t=") as e:
        require_within_limits(tr, where="Pick(cube1, table)")
    assert "Pick(cube1, table)" in str(e.value) and e.value.violations[0].joint == "panda_joint4"


def test_velocity_violation_names_joint_and_time():
    q = np.tile(REST, (6, 1))
    q[3:, 5] += 0.2  # a 0.2 rad jump of joint 6 between t=0.10 and t=0.15 s: 4 rad/s
    tr = JointTrajectory(np.arange(6) * DT, q, np.full(6, 0.08))
    vs = check_trajectory(tr)
    assert [(v.kind, v.joint) for v in vs] == [(LimitKind.VELOCITY, "panda_joint6")]
    assert vs[0].time == pytest.approx(0.15) and vs[0].value == pytest.approx(4.0)
    assert "panda_joint6 joint velocity +4.0000 rad/s" in vs[0].message
    assert "at t=0.150 s" in vs[0].message
    # the same jump, ten times slower, is fine
    assert check_trajectory(tr.retimed(10.0)) == ()


def test_acceleration_check_is_optional():
    n = 21
    s = (np.arange(n) >= 10).astype(float)  # velocity jumps from 0 to 1 rad/s at t = 0.5 s
    q = REST + np.cumsum(s)[:, None] * DT * np.eye(7)[0]
    tr = JointTrajectory(np.arange(n) * DT, q, np.full(n, 0.08))
    assert check_trajectory(tr) == ()  # accelerations are not checked by default
    vs = check_trajectory(tr, TrajectoryLimits(acceleration_scale=0.5))
    assert [(v.kind, v.joint) for v in vs] == [(LimitKind.ACCELERATION, "panda_joint1")]
    assert vs[0].value == pytest.approx(20.0) and vs[0].limit == pytest.approx(7.5)


def test_workspace_violation_names_the_tcp_axis_and_time():
    down = np.array([0.0, 0.55, 0.0, 0.35, 0.0, -0.2, 0.0])  # pitches the TCP into the table
    tr = line(down, n=31)
    z = tcp_positions(tr.q, tr.gripper_width)[:, 2]
    assert z[0] > 0.1 and z.min() < 0.0
    vs = [v for v in check_trajectory(tr) if v.kind is LimitKind.WORKSPACE]
    assert [v.joint for v in vs] == ["tcp.z"]
    assert vs[0].time == pytest.approx(tr.t[int(np.flatnonzero(z < 0.0)[0])])
    assert vs[0].value == pytest.approx(z.min(), abs=1e-9)
    assert check_trajectory(tr, TrajectoryLimits(check_workspace=False)) == ()


def test_start_mismatch_is_refused():
    tr = line(np.zeros(7), n=3)
    here = REST.copy()
    here[1] += 0.2
    with pytest.raises(TrajectoryLimitError, match="panda_joint2 trajectory starts at"):
        require_within_limits(tr, start=here, start_tolerance=0.05)
    require_within_limits(tr, start=here, start_tolerance=0.25)
