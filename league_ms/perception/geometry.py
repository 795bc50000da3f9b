"""Rigid-transform helpers shared by the perception modules (numpy, float64, 4x4 homogeneous).

Naming: `T_a_b` maps coordinates in frame b to frame a (the pose of b in a), so chains read
left to right: `T_base_obj = T_base_cam @ T_cam_tag @ T_tag_obj`. Quaternions are [w, x, y, z]
like `sapien.Pose` and ManiSkill's `Pose`.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]

ROTATION_TOLERANCE = 1e-3
"""Largest |R^T R - I| entry accepted as a rotation (configs are typed with ~4 decimals)."""


def make_transform(rotation: ArrayLike, translation: ArrayLike) -> F64:
    """4x4 transform from a 3x3 rotation and a 3-vector translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=np.float64)
    T[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return T


def invert(T: ArrayLike) -> F64:
    """Inverse of a rigid transform (uses R^T rather than a general matrix inverse)."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def rotation_problem(R: ArrayLike, tol: float = ROTATION_TOLERANCE) -> str | None:
    """Why `R` is not a proper rotation matrix, or None when it is one."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        return f"rotation must be 3x3, got shape {R.shape}"
    if not np.all(np.isfinite(R)):
        return "rotation has non-finite entries"
    dev = float(np.abs(R.T @ R - np.eye(3)).max())
    if dev > tol:
        return f"rotation is not orthonormal (max |R^T R - I| = {dev:.3g} > {tol:g})"
    if np.linalg.det(R) < 0:
        return "rotation has determinant -1 (a reflection, not a rotation)"
    return None


def transform_problem(T: ArrayLike, tol: float = ROTATION_TOLERANCE) -> str | None:
    """Why `T` is not a rigid 4x4 transform, or None when it is one."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        return f"transform must be 4x4, got shape {T.shape}"
    if not np.all(np.isfinite(T)):
        return "transform has non-finite entries"
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
        return f"last row must be [0, 0, 0, 1], got {T[3].tolist()}"
    return rotation_problem(T[:3, :3], tol)


def project_to_rotation(R: ArrayLike) -> F64:
    """Closest rotation matrix (SVD), used to clean averaged or typed-in rotations."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def rot_x(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_angle_deg(Ra: ArrayLike, Rb: ArrayLike) -> float:
    """Angle of the relative rotation Ra^T Rb, in degrees (0..180)."""
    Ra, Rb = np.asarray(Ra, dtype=np.float64), np.asarray(Rb, dtype=np.float64)
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def pose_distance(Ta: ArrayLike, Tb: ArrayLike) -> tuple[float, float]:
    """(translation distance in metres, rotation angle in degrees) between two poses."""
    Ta, Tb = np.asarray(Ta, dtype=np.float64), np.asarray(Tb, dtype=np.float64)
    return float(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3])), rotation_angle_deg(Ta[:3, :3], Tb[:3, :3])


def quat_to_matrix(q_wxyz: ArrayLike) -> F64:
    """Rotation matrix of a unit quaternion [w, x, y, z] (normalised here)."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: ArrayLike) -> F64:
    """Unit quaternion [w, x, y, z] with w >= 0 of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q) / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def pose_from_pq(p: ArrayLike, q_wxyz: ArrayLike) -> F64:
    """4x4 transform from a position and a [w, x, y, z] quaternion."""
    return make_transform(quat_to_matrix(q_wxyz), p)


def pq_from_pose(T: ArrayLike) -> tuple[F64, F64]:
    """(position, [w, x, y, z] quaternion) of a 4x4 transform, e.g. for `sapien.Pose(p, q)`."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, 3].copy(), matrix_to_quat(T[:3, :3])


def average_rotations(rotations: Sequence[ArrayLike], weights: ArrayLike | None = None) -> F64:
    """Chordal-L2 mean rotation: the principal eigenvector of sum w q q^T (Markley et al. 2007).

    Insensitive to the q / -q sign ambiguity, unlike averaging quaternion components.
    """
    qs = np.stack([matrix_to_quat(R) for R in rotations])
    w = np.ones(len(qs)) if weights is None else np.asarray(weights, dtype=np.float64)
    M = (qs * w[:, None]).T @ qs
    _, vecs = np.linalg.eigh(M)
    return quat_to_matrix(vecs[:, -1])


def average_poses(poses: Sequence[ArrayLike], weights: ArrayLike | None = None) -> F64:
    """Weighted mean position and chordal mean rotation of several poses."""
    Ts = np.stack([np.asarray(T, dtype=np.float64) for T in poses])
    w = np.ones(len(Ts)) if weights is None else np.asarray(weights, dtype=np.float64)
    t = (Ts[:, :3, 3] * w[:, None]).sum(0) / w.sum()
    return make_transform(average_rotations(list(Ts[:, :3, :3]), w), t)


def transform_from_rvec_tvec(rvec: ArrayLike, tvec: ArrayLike) -> F64:
    """4x4 transform from OpenCV's Rodrigues vector and translation."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return make_transform(R, np.asarray(tvec, dtype=np.float64).reshape(3))


def rvec_tvec_from_transform(T: ArrayLike) -> tuple[F64, F64]:
    """OpenCV (rvec, tvec), each shaped (3, 1), of a 4x4 transform."""
    T = np.asarray(T, dtype=np.float64)
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    return rvec.reshape(3, 1), T[:3, 3].reshape(3, 1).copy()


def transform_points(T: ArrayLike, points: ArrayLike) -> F64:
    """Apply a 4x4 transform to an (N, 3) array of points."""
    T = np.asarray(T, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return P @ T[:3, :3].T + T[:3, 3]


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> F64:
    """Pose of an OpenCV optical frame (x right, y down, z forward) at `eye` looking at `target`."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"look_at: viewing direction {z.tolist()} is parallel to up {up}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)
