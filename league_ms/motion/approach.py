"""Planning half of the approach primitive: IK + OMPL for one snapshot, and a worker pool.

Everything here is SAPIEN- and torch-free, so `PlanningPool` workers (spawned processes) import
only pinocchio, coal and OMPL and start in about a second. `primitive` adds the simulator side.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from league_ms.constants import APPROACH_HEIGHT
from league_ms.motion.collision import CollisionChecker, CollisionConfig
from league_ms.motion.ik import IKConfig, ik_seeds, solve_ik
from league_ms.motion.planner import PlannerConfig, plan_joint_path, seed_ompl
from league_ms.motion.result import MotionError, MotionResult, MotionStatus, MotionTimings
from league_ms.motion.robot_model import load_panda_model
from league_ms.motion.scene_model import SceneSnapshot
from league_ms.motion.trajectory import TrajectoryConfig, time_parameterize


@dataclass(frozen=True)
class ApproachConfig:
    """Everything that shapes one approach: target, IK, collision views, planner, execution."""

    height: float = APPROACH_HEIGHT
    """Metres above the object/placement position (paper: 0.04 m)."""
    yaw_symmetry: int = 2
    """Gripper yaws tried: yaw + k * 2 pi / yaw_symmetry (2: a parallel gripper is symmetric)."""
    ik: IKConfig = field(default_factory=IKConfig)
    """IK seeds and tolerances."""
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    """Padding and relax regions of the collision checker."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """OMPL planner, time limit, simplification."""
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    """Velocity/acceleration scaling and the control period."""
    position_tolerance: float = 0.005
    """An executed approach counts as reached within this TCP position error (m)..."""
    angle_tolerance: float = 3.0
    """...and this TCP orientation error (degrees)."""
    settle_steps: int = 30
    """Max control steps holding the final target while the PD controller converges."""
    joint_control_mode: str = "pd_joint_pos"
    """ManiSkill control mode used to execute joint targets."""

    def __post_init__(self) -> None:
        if self.yaw_symmetry < 1:
            raise MotionError(f"yaw_symmetry={self.yaw_symmetry} must be >= 1")


@dataclass(frozen=True)
class ApproachRequest:
    """One env's planning problem: its scene snapshot and the TCP target in the env frame."""

    scene: SceneSnapshot
    """Scene and robot state of the env."""
    target_pose: np.ndarray
    """[4, 4] TCP target in the env frame (see `ik.approach_pose`)."""


def _yaw_alternatives(target: np.ndarray, symmetry: int) -> list[np.ndarray]:
    """The target rotated about its own approach (z) axis by multiples of 2 pi / symmetry."""
    out = []
    for k in range(symmetry):
        a = 2.0 * np.pi * k / symmetry
        rz = np.eye(4)
        rz[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        out.append(target @ rz)
    return out


def plan_approach(request: ApproachRequest, config: ApproachConfig | None = None) -> MotionResult:
    """Plan one approach motion; never raises for planning failures, returns a status instead."""
    cfg = config or ApproachConfig()
    scene = request.scene
    robot = load_panda_model(scene.urdf_path)
    checker = CollisionChecker(robot, scene, cfg.collision)
    timings = MotionTimings()
    target_world = np.asarray(request.target_pose, dtype=float)
    t0 = time.perf_counter()

    def finish(result: MotionResult) -> MotionResult:
        result.timings.collision = checker.seconds
        result.timings.collision_calls = checker.calls
        result.target_pose = target_world
        result.env_idx = scene.env_idx
        return result

    start = np.asarray(scene.arm_qpos, dtype=float)
    if not checker.is_valid(start, padded=False):
        pairs = checker.colliding_pairs(start, "relaxed")
        return finish(
            MotionResult(
                MotionStatus.START_IN_COLLISION,
                f"env {scene.env_idx}: start configuration collides: {pairs}",
                timings=timings,
            )
        )
    target_base = scene.world_to_base(target_world)
    seeds = ik_seeds(robot, start, cfg.ik)
    goals: list[np.ndarray] = []
    goal_poses: list[np.ndarray] = []  # env-frame TCP pose each goal reaches
    n_converged = 0
    rejected: np.ndarray | None = None

    def collision_free(q: np.ndarray) -> bool:
        nonlocal rejected
        ok = checker.is_valid(q, padded=False)
        if not ok and rejected is None:
            rejected = q.copy()
        return ok

    for alt in _yaw_alternatives(target_base, cfg.yaw_symmetry):
        sols, conv = solve_ik(robot, alt, scene.finger_qpos, seeds, cfg.ik, collision_free)
        n_converged += conv
        goals += sols
        goal_poses += [scene.base_pose @ alt] * len(sols)
    timings.ik = time.perf_counter() - t0
    p = np.round(target_world[:3, 3], 3).tolist()
    if n_converged == 0:
        return finish(
            MotionResult(
                MotionStatus.IK_FAILED,
                f"env {scene.env_idx}: no IK solution within joint limits for TCP target {p} "
                f"({len(seeds)} seeds x {cfg.yaw_symmetry} yaws)",
                timings=timings,
            )
        )
    if not goals:
        assert rejected is not None
        pairs = checker.colliding_pairs(rejected)
        return finish(
            MotionResult(
                MotionStatus.GOAL_IN_COLLISION,
                f"env {scene.env_idx}: all {n_converged} IK solutions for TCP target {p} "
                f"collide, e.g. {pairs}",
                timings=timings,
            )
        )
    result = plan_joint_path(checker, start, goals, cfg.planner, timings)
    if not result.ok:
        result.message = f"env {scene.env_idx}: {result.message}"
        return finish(result)
    assert result.path is not None and result.goal_qpos is not None
    result.trajectory = time_parameterize(result.path, cfg.trajectory)
    reached = min(range(len(goals)), key=lambda i: float(np.abs(goals[i] - result.goal_qpos).max()))
    finish(result)
    result.target_pose = goal_poses[reached]  # the yaw alternative the path ends in
    return result


# ----------------------------------------------------------------------------- worker pool


def _worker_init(seed: int) -> None:
    seed_ompl(seed)
    load_panda_model()


def _plan_in_worker(request: ApproachRequest, config: ApproachConfig) -> MotionResult:
    return plan_approach(request, config)


class PlanningPool:
    """Plans approaches in worker processes (one plan per env); `workers=0` plans inline.

    Workers use the `spawn` start method: they import only the SAPIEN-free planning modules, and
    no simulator or CUDA state is forked. Reuse one pool across calls; spawning costs ~1-2 s.
    """

    def __init__(self, config: ApproachConfig | None = None, workers: int = 0, seed: int = 0):
        self.config = config or ApproachConfig()
        self.workers = workers
        self._pool: cf.ProcessPoolExecutor | None = None
        if workers > 0:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=workers,
                mp_context=mp.get_context("spawn"),
                initializer=_worker_init,
                initargs=(seed,),
            )
        else:
            seed_ompl(seed)

    def submit(self, requests: Sequence[ApproachRequest]) -> list[cf.Future[MotionResult]]:
        """Start planning every request; inline pools return already-completed futures."""
        futures: list[cf.Future[MotionResult]] = []
        for req in requests:
            if self._pool is not None:
                futures.append(self._pool.submit(_plan_in_worker, req, self.config))
            else:
                fut: cf.Future[MotionResult] = cf.Future()
                fut.set_result(plan_approach(req, self.config))
                futures.append(fut)
        return futures

    def map(self, requests: Sequence[ApproachRequest]) -> list[MotionResult]:
        return [f.result() for f in self.submit(requests)]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> PlanningPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def plan_approaches(
    requests: Sequence[ApproachRequest], config: ApproachConfig | None = None, workers: int = 0
) -> list[MotionResult]:
    """Plan one approach per request, with `workers` processes (0: inline)."""
    with PlanningPool(config, workers) as pool:
        return pool.map(requests)
