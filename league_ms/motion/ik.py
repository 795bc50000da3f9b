"""Approach target poses and damped least-squares IK for the Panda TCP.

`approach_pose` turns an object (or placement) pose into the pose the primitive moves the TCP to:
`height` above it (0.04 m in the paper), gripper pointing straight down, fingers' closing axis
yawed like the object. IK (closed-loop, Levenberg-Marquardt-damped, joint limits enforced by
projection) starts from the current configuration (short motions, continuity with the skill) and
then from seeded random restarts; each converged solution is returned so the caller can drop the
ones in collision.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from league_ms.constants import APPROACH_HEIGHT
from league_ms.motion.robot_model import PandaModel

_GRIPPER_DOWN = np.diag([1.0, -1.0, -1.0])
"""TCP orientation at yaw 0: z (approach axis) along world -z, x along world +x (rest pose)."""


@dataclass(frozen=True)
class IKConfig:
    """Seeds, iterations and tolerances of the approach IK."""

    num_random_seeds: int = 16
    """Random restarts tried after the current configuration, if needed."""
    max_solutions: int = 1
    """Stop after this many distinct accepted solutions per target (yaw alternative)."""
    max_iters: int = 150
    """CLIK iterations per seed."""
    position_tolerance: float = 1e-4
    """Converged when the TCP is within this distance (m) of the target..."""
    angle_tolerance: float = 1e-3
    """...and within this angle (rad)."""
    damping: float = 1e-4
    """Levenberg-Marquardt damping of the least-squares step (stabilises near singularities)."""
    max_step: float = 0.3
    """Largest joint change (rad) per iteration; keeps the linearisation honest."""
    stall_iters: int = 10
    """Give up a seed after this many iterations without a 1 % error decrease."""
    seed: int = 0
    """Seed of the random restarts (reproducible plans)."""


def object_yaw(object_pose: np.ndarray) -> float:
    """Yaw (rad) of an object's x axis projected onto the world xy-plane."""
    rot = np.asarray(object_pose)[:3, :3]
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def approach_pose(
    object_pose: np.ndarray, yaw: float | None = None, height: float = APPROACH_HEIGHT
) -> np.ndarray:
    """[4, 4] TCP pose `height` m above `object_pose`, gripper down, yaw aligned with the object.

    `object_pose` is a [4, 4] pose in the env frame; `yaw` (rad) defaults to the object's own yaw.
    """
    obj = np.asarray(object_pose, dtype=float)
    yaw = object_yaw(obj) if yaw is None else float(yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = np.eye(4)
    out[:3, :3] = rz @ _GRIPPER_DOWN
    out[:3, 3] = obj[:3, 3] + np.array([0.0, 0.0, height])
    return out


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(position error in m, rotation error in degrees) between two [4, 4] poses."""
    dp = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return dp, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def solve_ik(
    robot: PandaModel,
    target: np.ndarray,
    finger_q: np.ndarray,
    seeds: list[np.ndarray],
    config: IKConfig | None = None,
    accept: Callable[[np.ndarray], bool] | None = None,
) -> tuple[list[np.ndarray], int]:
    """Arm configurations whose TCP reaches `target` ([4, 4], robot base frame).

    Seeds are tried in order; converged solutions are kept if `accept` (e.g. collision-free)
    approves them, and the search stops after `config.max_solutions` accepted ones. Returns the
    accepted solutions and the number of distinct converged ones (accepted or not), which tells
    "out of reach" (0) from "reachable but rejected".
    """
    cfg = config or IKConfig()
    model, data = robot.model, robot.model.createData()
    goal = pin.SE3(np.ascontiguousarray(target[:3, :3]), np.ascontiguousarray(target[:3, 3]))
    solutions: list[np.ndarray] = []
    converged: list[np.ndarray] = []
    for seed_q in seeds:
        q_arm = np.clip(np.asarray(seed_q, dtype=float), robot.lower, robot.upper)
        best = np.inf
        stalled = 0
        for _ in range(cfg.max_iters):
            q = robot.full_q(q_arm, finger_q)
            pin.framesForwardKinematics(model, data, q)
            current_to_goal = data.oMf[robot.tcp_frame_id].actInv(goal)
            err = pin.log6(current_to_goal).vector
            if (
                np.linalg.norm(err[:3]) < cfg.position_tolerance
                and np.linalg.norm(err[3:]) < cfg.angle_tolerance
            ):
                if all(np.abs(q_arm - c).max() > 1e-3 for c in converged):
                    converged.append(q_arm.copy())
                    if accept is None or accept(q_arm):
                        solutions.append(q_arm.copy())
                break
            size = float(np.linalg.norm(err))
            stalled = stalled + 1 if size > 0.99 * best else 0
            best = min(best, size)
            if stalled >= cfg.stall_iters:  # stuck at a joint limit or a local minimum
                break
            jac = pin.computeFrameJacobian(model, data, q, robot.tcp_frame_id, pin.LOCAL)
            jac = -pin.Jlog6(current_to_goal.inverse()) @ jac[:, robot.arm_q_idx]
            step = -jac.T @ np.linalg.solve(jac @ jac.T + cfg.damping * np.eye(6), err)
            largest = np.abs(step).max()
            if largest > cfg.max_step:
                step *= cfg.max_step / largest
            q_arm = np.clip(q_arm + step, robot.lower, robot.upper)
        if len(solutions) >= cfg.max_solutions:
            break
    return solutions, len(converged)


def ik_seeds(
    robot: PandaModel, current: np.ndarray, config: IKConfig | None = None
) -> list[np.ndarray]:
    """The current configuration first, then `num_random_seeds` uniform samples within limits."""
    cfg = config or IKConfig()
    rng = np.random.default_rng(cfg.seed)
    rand = rng.uniform(robot.lower, robot.upper, size=(cfg.num_random_seeds, len(robot.lower)))
    return [np.asarray(current, dtype=float), *rand]
