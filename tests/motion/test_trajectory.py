"""Time parameterisation: limits hold, samples stay on the checked polyline, endpoints are exact."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from league_ms.motion.trajectory import (
    PANDA_ACCELERATION_LIMITS,
    PANDA_VELOCITY_LIMITS,
    TrajectoryConfig,
    TrajectoryError,
    time_parameterize,
)


def _dense(traj, dt=1e-3):
    times = np.arange(0.0, traj.duration + dt, dt)
    return times, np.stack([traj.position(t) for t in times])


waypoints = st.lists(
    st.lists(st.floats(-2.5, 2.5), min_size=7, max_size=7), min_size=2, max_size=5
).map(np.array)


@settings(max_examples=20, deadline=None)
@given(waypoints, st.floats(0.1, 1.0), st.floats(0.1, 1.0))
def test_limits_respected_and_endpoints_exact(q, vs, acc):
    cfg = TrajectoryConfig(velocity_scale=vs, acceleration_scale=acc)
    traj = time_parameterize(q, cfg)
    dt = 2e-3
    _, pos = _dense(traj, dt)
    vel = np.diff(pos, axis=0) / dt
    assert np.all(np.abs(vel) <= PANDA_VELOCITY_LIMITS * vs * 1.01 + 1e-6)
    accel = np.diff(vel, axis=0) / dt
    # finite differences smear the acceleration jumps over one step: compare a 3-step average
    smooth = (accel[:-2] + accel[1:-1] + accel[2:]) / 3
    assert np.all(np.abs(smooth) <= PANDA_ACCELERATION_LIMITS * acc * 1.05 + 1e-3)
    np.testing.assert_allclose(traj.position(0.0), q[0])
    np.testing.assert_allclose(traj.samples[-1], q[-1], atol=1e-12)
    assert traj.duration >= 0 and np.all(traj.segment_durations >= 0)


def test_samples_lie_on_the_polyline_and_stop_at_waypoints():
    q = np.array([[0.0] * 7, [1.0, 0.5, 0, 0, 0, 0, 0], [1.0, 0.5, -0.8, 0, 0, 0.3, 0]])
    traj = time_parameterize(q)
    starts = np.concatenate([[0.0], np.cumsum(traj.segment_durations)])
    for i in range(2):
        a, b = q[i], q[i + 1]
        for t in np.linspace(starts[i], starts[i + 1], 20):
            p = traj.position(t)
            s = np.dot(p - a, b - a) / np.dot(b - a, b - a)
            assert -1e-9 <= s <= 1 + 1e-9
            np.testing.assert_allclose(p, a + s * (b - a), atol=1e-9)
    for t in starts:  # rest at every waypoint: zero velocity there
        v = (traj.position(t + 1e-4) - traj.position(max(t - 1e-4, 0.0))) / 2e-4
        assert np.abs(v).max() < 0.05


def test_duration_matches_the_slowest_joint():
    q = np.zeros((2, 7))
    q[1, 1] = 2.0  # joint 2 only: v = 2.175 * 0.5, a = 7.5 * 0.5
    traj = time_parameterize(q, TrajectoryConfig(velocity_scale=0.5, acceleration_scale=0.5))
    v, a = 2.175 * 0.5, 7.5 * 0.5
    assert traj.duration == pytest.approx(2.0 / v + v / a)
    assert len(traj.samples) == int(np.ceil(traj.duration / 0.05))


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(TrajectoryError, match="velocity_scale"):
        TrajectoryConfig(velocity_scale=0.0)
    with pytest.raises(TrajectoryError, match="waypoints"):
        time_parameterize(np.zeros((3, 6)))
