"""Small batched pose helpers (wxyz quaternions, leading batch dims) shared by tasks and skills."""

from __future__ import annotations

from typing import Any

import torch


def quat_apply(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v [..., 3] by unit quaternions q [..., 4] (wxyz)."""
    w, xyz = q[..., :1], q[..., 1:]
    t = 2.0 * torch.cross(xyz, v, dim=-1)
    return v + w * t + torch.cross(xyz, t, dim=-1)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b of wxyz quaternions [..., 4]."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def local_x_axis(q: torch.Tensor) -> torch.Tensor:
    """The body x axis [..., 3] of orientations q [..., 4] (wxyz), without building matrices."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)), dim=-1
    )


def yaw_of(q: torch.Tensor) -> torch.Tensor:
    """Heading about +z: the angle of the body x axis projected onto the xy plane."""
    ax = local_x_axis(q)
    return torch.atan2(ax[..., 1], ax[..., 0])


def yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    """wxyz quaternions [..., 4] of pure rotations about +z."""
    h = 0.5 * yaw
    zeros = torch.zeros_like(h)
    return torch.stack((torch.cos(h), zeros, zeros, torch.sin(h)), dim=-1)


def turn_xy(v: torch.Tensor, turn: torch.Tensor) -> torch.Tensor:
    """[N, 2] vectors turned by `turn` [N] (rad) about +z."""
    c, s = torch.cos(turn), torch.sin(turn)
    return torch.stack((c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]), -1)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi)."""
    return torch.remainder(a + torch.pi, 2.0 * torch.pi) - torch.pi


def nearest_symmetric_yaw(
    current: torch.Tensor, reference: torch.Tensor, period: float
) -> torch.Tensor:
    """The yaw equal to `reference` modulo `period` closest to `current` (grasp symmetry).

    A cube can be grasped every pi/2, a peg (grasped across its width) every pi; picking the
    closest symmetric yaw keeps wrist rotations small.
    """
    return reference + torch.round((current - reference) / period) * period


def reduce_angle(turn: torch.Tensor, period: float) -> torch.Tensor:
    """The rotation equivalent to `turn` modulo `period` with the smallest magnitude."""
    return turn - torch.round(turn / period) * period


WRIST_CENTRE_OFFSET = 0.25 * torch.pi
"""TCP yaw minus the heading of the TCP from the robot base when the Panda's last joint is at
the middle of its range (at the rest pose: yaw 0, heading 0, joint 7 at pi/4); the yaw moves
opposite to joint 7, whose range is +-2.9 rad."""


def wrist_neutral_yaw(yaw: torch.Tensor, period: float, point: torch.Tensor) -> torch.Tensor:
    """Of the yaws equal to `yaw` modulo `period`, the one nearest the wrist-centred yaw at
    `point` [N, 3] (base frame): its heading from the robot base + WRIST_CENTRE_OFFSET.

    Every skill's yaw then lies within period / 2 of the wrist's centre, so the turns between
    skills (which take the short way) never cross its limits. Choosing relative to the current
    yaw instead lets successive skills wind the last joint onto a limit.
    """
    centre = torch.atan2(point[:, 1], point[:, 0]) + WRIST_CENTRE_OFFSET
    return nearest_symmetric_yaw(centre, yaw, period)


def compose(frame: torch.Tensor, local: Any) -> torch.Tensor:
    """[N, 7] poses `frame` [N, 7] (position + wxyz) followed by a constant `local` pose
    (a sapien.Pose, or a [7] tensor on frame's device, which saves a host copy per call).

    The same as ManiSkill's `Pose * Pose` at a fifth of its cost (it runs on every step)."""
    if not isinstance(local, torch.Tensor):  # a sapien.Pose
        local = pose_tensor(local, frame.device)
    n = frame.shape[0]
    pos = frame[:, :3] + quat_apply(frame[:, 3:], local[:3].expand(n, 3))
    return torch.cat([pos, quat_multiply(frame[:, 3:], local[3:].expand(n, 4))], dim=-1)


def pose_tensor(pose: Any, device: torch.device | str) -> torch.Tensor:
    """[7] position + wxyz of a sapien.Pose (anything with `p` and `q`) on `device`."""
    return torch.tensor([*pose.p, *pose.q], dtype=torch.float32, device=device)


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    """Inverse rotation of unit wxyz quaternions [..., 4]."""
    return q * torch.tensor([1.0, -1.0, -1.0, -1.0], device=q.device, dtype=q.dtype)


def to_local(frame: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Points [..., 3] expressed in frames [..., 7] (position + wxyz), broadcasting."""
    rel = points - frame[..., :3]
    q = quat_conjugate(frame[..., 3:]).expand(*rel.shape[:-1], 4)
    return quat_apply(q, rel)


def from_local(frame: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """Points given in frames [..., 7] (offset [..., 3] or [3]) back in the parent frame."""
    off = offset.expand(*frame.shape[:-1], 3)
    return frame[..., :3] + quat_apply(frame[..., 3:], off)


def body_z_axis(q: torch.Tensor) -> torch.Tensor:
    """The body z axis [..., 3] of orientations q [..., 4] (wxyz)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)), dim=-1
    )
