"""Synthetic scene snapshots (no simulator) shared by the motion tests."""

from __future__ import annotations

import numpy as np

from league_ms.motion.robot_model import default_panda_urdf
from league_ms.motion.scene_model import ObstacleShape, SceneSnapshot, ShapeKind

REST_Q = np.array([0.0, np.pi / 8, 0.0, -5 * np.pi / 8, 0.0, 3 * np.pi / 4, np.pi / 4])
"""ManiSkill's Panda rest keyframe: TCP at (0.615, 0, 0.170) in the base frame, pointing down."""
OPEN = np.array([0.04, 0.04])
"""Finger joints fully open."""
TABLE = ObstacleShape(
    "table",
    ShapeKind.BOX,
    np.array([[1, 0, 0, 0.495], [0, 1, 0, 0], [0, 0, 1, -0.46], [0, 0, 0, 1.0]]),
    np.array([0.6045, 1.209, 0.4598]),
)
"""ManiSkill's TableSceneBuilder table in the base frame of a robot at x = -0.615 (top at z=0)."""


def box(owner: str, center, half) -> ObstacleShape:
    pose = np.eye(4)
    pose[:3, 3] = center
    return ObstacleShape(owner, ShapeKind.BOX, pose, np.asarray(half, dtype=float))


def snapshot(shapes, arm_q=REST_Q, held: str | None = None, finger_q=OPEN) -> SceneSnapshot:
    return SceneSnapshot(
        env_idx=0,
        urdf_path=str(default_panda_urdf()),
        base_pose=np.eye(4),
        arm_qpos=np.asarray(arm_q, dtype=float),
        finger_qpos=np.asarray(finger_q, dtype=float),
        shapes=tuple(shapes),
        held=held,
    )
