"""Rigid-transform helpers: quaternions, averaging, look_at."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from league_ms.perception.geometry import (
    average_poses,
    average_rotations,
    invert,
    look_at,
    make_transform,
    matrix_to_quat,
    pose_from_pq,
    pq_from_pose,
    quat_to_matrix,
    rotation_angle_deg,
    rotation_problem,
    transform_problem,
)

vec3 = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


def rodrigues(v) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(v, dtype=np.float64))[0]


@settings(max_examples=60, deadline=None)
@given(vec3, vec3)
def test_quaternion_round_trip_and_inverse(rv, t):
    R = rodrigues(rv)
    q = matrix_to_quat(R)
    assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-9)
    T = make_transform(R, t)
    p, q2 = pq_from_pose(T)
    np.testing.assert_allclose(pose_from_pq(p, q2), T, atol=1e-9)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-9)


def test_average_rotations_ignores_quaternion_sign_and_rejects_nothing():
    base = rodrigues([0.3, -0.2, 2.9])  # near 180 deg: quaternions of nearby samples flip sign
    samples = [base @ rodrigues(np.array(d) * 0.02) for d in [(1, 0, 0), (-1, 0, 0), (0, 1, 0)]]
    samples.append(base @ rodrigues([0, -0.02, 0]))
    mean = average_rotations(samples)
    assert rotation_angle_deg(mean, base) < 0.05
    T = average_poses([make_transform(R, [i, 0, 0]) for i, R in enumerate(samples)])
    np.testing.assert_allclose(T[:3, 3], [1.5, 0, 0])


def test_rotation_and_transform_problems():
    assert rotation_problem(np.eye(3)) is None
    assert "3x3" in rotation_problem(np.eye(4))
    assert "determinant" in rotation_problem(np.diag([1.0, 1.0, -1.0]))
    assert "orthonormal" in rotation_problem(np.eye(3) * 1.01)
    bad = np.eye(4)
    bad[3, 0] = 1.0
    assert "last row" in transform_problem(bad)
    assert transform_problem(np.eye(4)) is None


def test_look_at_is_an_optical_frame():
    T = look_at([0.5, -0.3, 0.4], [0.0, 0.0, 0.0])
    z = T[:3, 2]
    np.testing.assert_allclose(z, -np.array([0.5, -0.3, 0.4]) / np.linalg.norm([0.5, -0.3, 0.4]))
    assert T[2, 1] < 0  # image y (down) points down in the world
    assert transform_problem(T) is None
