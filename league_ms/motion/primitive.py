"""The transition motion primitive (paper Sec. III-B): plan and execute an approach motion.

Before a skill's policy takes over, the gripper is brought `height` (0.04 m) above the object or
placement position the ground operator names, pointing down, yaw-aligned. One approach is:

1. `snapshot_scene`: read the env's collision scene (picklable, SAPIEN-free from here on);
2. `plan_approach`: IK (several seeds, yaw symmetry of the parallel gripper), start/goal checks,
   OMPL search, simplification, dense re-check, time parameterisation -> `MotionResult`;
3. `execute_approaches`: switch the agent to `pd_joint_pos`, feed one joint target per control
   step (20 Hz), settle, restore the previous (5-DoF skill) control mode with its targets resynced.

Batched envs: one snapshot and one plan per env. `PlanningPool` plans in worker processes and
returns futures; `execute_approaches` accepts those futures and starts moving each env as soon as
its own plan arrives, so the batched (GPU) simulator only waits for envs that are still planning
(the others hold their joint targets). Envs whose plan failed hold still and report the failure.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from league_ms.motion.collision import CollisionChecker, CollisionConfig
from league_ms.motion.ik import IKConfig, approach_pose, ik_seeds, pose_error, solve_ik
from league_ms.motion.planner import PlannerConfig, plan_joint_path, seed_ompl
from league_ms.motion.result import (
    ExecutionReport,
    MotionError,
    MotionResult,
    MotionStatus,
    MotionTimings,
)
from league_ms.motion.robot_model import ARM_JOINTS, load_panda_model
from league_ms.motion.scene_model import SceneSnapshot, pose_to_matrix, snapshot_scene
from league_ms.motion.trajectory import TrajectoryConfig, time_parameterize


@dataclass(frozen=True)
class ApproachConfig:
    """Everything that shapes one approach: target, IK, collision views, planner, execution."""

    height: float = 0.04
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


# ----------------------------------------------------------------------------- targets


def entity_pose(env: Any, name: str, env_idx: int) -> np.ndarray:
    """[4, 4] env-frame pose of an actor (`name`) or articulation link (`articulation/link`)."""
    scene = env.unwrapped.scene
    if name in scene.actors:
        struct = scene.actors[name]
    else:
        art_name, _, link_name = name.partition("/")
        art = scene.articulations.get(art_name)
        links = {link.name: link for link in art.links} if art is not None else {}
        if link_name not in links:
            raise MotionError(f"no actor or articulation link named {name!r} in the scene")
        struct = links[link_name]
    idx = np.flatnonzero(struct._scene_idxs.cpu().numpy() == env_idx)
    if len(idx) == 0:
        raise MotionError(f"{name!r} does not exist in env {env_idx}")
    return pose_to_matrix(struct.pose.raw_pose[int(idx[0])].detach().cpu().numpy())


def approach_requests(
    env: Any,
    target: str | np.ndarray,
    config: ApproachConfig | None = None,
    yaw: float | None = None,
    held: str | None = None,
    ignore: Collection[str] = (),
    env_ids: Sequence[int] | None = None,
) -> list[ApproachRequest]:
    """One request per env: approach `height` above `target` (an entity name or [n, 4, 4] poses).

    With a name, the target pose is that actor's or link's pose; with poses, `target[i]` is
    env i's object/placement pose. `yaw` overrides the object's yaw.
    """
    cfg = config or ApproachConfig()
    n = env.unwrapped.num_envs
    ids = list(range(n)) if env_ids is None else list(env_ids)
    out = []
    for i in ids:
        obj = entity_pose(env, target, i) if isinstance(target, str) else np.asarray(target)[i]
        goal = approach_pose(obj, yaw, cfg.height)
        out.append(ApproachRequest(snapshot_scene(env, i, held=held, ignore=ignore), goal))
    return out


# ----------------------------------------------------------------------------- execution


def _sub_controllers(controller: Any) -> dict[str, Any]:
    return dict(getattr(controller, "controllers", {"arm": controller}))


def _is_arm(ctrl: Any) -> bool:
    return any(j.name == ARM_JOINTS[0] for j in getattr(ctrl, "joints", []))


def _hold_action(ctrl: Any) -> torch.Tensor:
    """Action that keeps a non-arm (gripper) joint-position controller at its current target."""
    target = ctrl._target_qpos
    if target is None:
        target = ctrl.qpos
    idx = getattr(ctrl, "control_joint_indices", None)
    target = target[:, idx] if idx is not None else target
    if getattr(ctrl, "_normalize_action", False):
        space = ctrl._original_single_action_space
        low = torch.as_tensor(space.low, device=target.device, dtype=target.dtype)
        high = torch.as_tensor(space.high, device=target.device, dtype=target.dtype)
        target = (target - 0.5 * (high + low)) / (0.5 * (high - low))
    return target.float()


def _resync_targets(controller: Any) -> None:
    """Make target-tracking arm controllers start from the measured pose after the approach."""
    for ctrl in _sub_controllers(controller).values():
        if not _is_arm(ctrl) or not getattr(ctrl.config, "use_target", False):
            continue
        if hasattr(ctrl, "ee_pose_at_base"):
            ctrl._target_pose = ctrl.ee_pose_at_base
        elif hasattr(ctrl, "_target_qpos"):
            ctrl._target_qpos = ctrl.qpos.clone()


def _arm_qpos(agent: Any) -> np.ndarray:
    names = [j.name for j in agent.robot.get_active_joints()]
    qpos = agent.robot.get_qpos().detach().cpu().numpy()
    return qpos[:, [names.index(j) for j in ARM_JOINTS]].astype(float)


class _EnvRun:
    """Execution state of one env inside the batched loop."""

    def __init__(self, env_idx: int, plan: MotionResult | cf.Future[MotionResult] | None):
        self.env_idx = env_idx
        self.future = plan if isinstance(plan, cf.Future) else None
        self.result: MotionResult | None = None if self.future else plan
        self.samples: np.ndarray | None = None
        self.cursor = 0
        self.settle = 0
        self.done = False
        self.trace: list[np.ndarray] = []
        if self.future is None:
            self._start()

    def _start(self) -> None:
        if self.result is None or not self.result.ok or self.result.trajectory is None:
            self.done = True
        else:
            self.samples = self.result.trajectory.samples

    def poll(self) -> None:
        if self.future is not None and self.future.done():
            self.result = self.future.result()
            self.future = None
            self._start()

    @property
    def moving(self) -> bool:
        return self.samples is not None and not self.done


def execute_approaches(
    env: Any,
    plans: Sequence[MotionResult | cf.Future[MotionResult] | None],
    config: ApproachConfig | None = None,
    on_step: Callable[[], None] | None = None,
) -> list[ExecutionReport]:
    """Execute one plan (or future plan) per env in the simulator through joint-position targets.

    Steps `env.unwrapped` (wrappers such as a 5-DoF action wrapper are bypassed) in
    `config.joint_control_mode`, one trajectory sample per control step, then holds the final
    target until the TCP is within tolerance (at most `settle_steps`). Envs without a plan yet,
    with a failed plan, or already finished hold their joint targets. The previous control mode
    is restored afterwards and target-tracking controllers are resynced to the measured pose.
    """
    cfg = config or ApproachConfig()
    base = env.unwrapped
    agent = base.agent
    n = base.num_envs
    if len(plans) != n:
        raise MotionError(f"got {len(plans)} plans for {n} envs; pass None for envs not moving")
    runs = [_EnvRun(i, p) for i, p in enumerate(plans)]
    prev_mode = agent.control_mode
    prev_ctrls = _sub_controllers(agent.controller)
    agent.set_control_mode(cfg.joint_control_mode)
    try:
        # A controller created on the fly has no targets yet; every target is overwritten below
        # with absolute joint positions (arm) or the previous mode's targets (gripper).
        agent.controller.reset()
        new_ctrls = _sub_controllers(agent.controller)
        extra = {
            k: _hold_action(prev_ctrls.get(k, c)) for k, c in new_ctrls.items() if not _is_arm(c)
        }
        targets = _arm_qpos(agent)
        current = targets.copy()
        while True:
            for r in runs:
                r.poll()
            pending = [r.future for r in runs if r.future is not None]
            if not any(r.moving for r in runs):
                if not pending:
                    break
                cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                continue
            for r in runs:
                if not r.moving:
                    continue
                assert r.samples is not None and r.result is not None
                if not r.trace:
                    r.trace.append(current[r.env_idx].copy())
                if r.cursor < len(r.samples):
                    targets[r.env_idx] = r.samples[r.cursor]
                    r.cursor += 1
                else:
                    r.settle += 1
            arm = torch.as_tensor(targets, dtype=torch.float32, device=base.device)
            parts = [arm if k not in extra else extra[k].to(base.device) for k in new_ctrls]
            base.step(torch.cat(parts, dim=1))
            if on_step is not None:
                on_step()
            current = _arm_qpos(agent)
            tcp = agent.tcp.pose.raw_pose.detach().cpu().numpy()
            for r in runs:
                if not r.moving:
                    continue
                assert r.result is not None and r.samples is not None
                r.trace.append(current[r.env_idx].copy())
                if r.cursor < len(r.samples):
                    continue
                dp, da = pose_error(pose_to_matrix(tcp[r.env_idx]), r.result.target_pose)
                close = dp < 0.2 * cfg.position_tolerance and da < 0.2 * cfg.angle_tolerance
                if close or r.settle >= cfg.settle_steps:
                    r.done = True
    finally:
        agent.set_control_mode(prev_mode)
        _resync_targets(agent.controller)
    tcp = agent.tcp.pose.raw_pose.detach().cpu().numpy()
    reports = []
    for r in runs:
        res = r.result
        if res is None or not res.ok:
            status = res.status if res is not None else MotionStatus.NO_PATH
            trace = np.asarray(r.trace or [current[r.env_idx]])
            reports.append(ExecutionReport(r.env_idx, status, False, np.nan, np.nan, 0, trace))
            continue
        dp, da = pose_error(pose_to_matrix(tcp[r.env_idx]), res.target_pose)
        reached = dp <= cfg.position_tolerance and da <= cfg.angle_tolerance
        steps = max(0, len(r.trace) - 1)
        reports.append(
            ExecutionReport(r.env_idx, res.status, reached, dp, da, steps, np.asarray(r.trace))
        )
    return reports


class ApproachPrimitive:
    """Snapshot, plan (optionally in worker processes) and execute approaches for all envs."""

    def __init__(self, config: ApproachConfig | None = None, workers: int = 0, seed: int = 0):
        self.config = config or ApproachConfig()
        self.pool = PlanningPool(self.config, workers, seed)

    def plan(
        self,
        env: Any,
        target: str | np.ndarray,
        yaw: float | None = None,
        held: str | None = None,
        ignore: Collection[str] = (),
    ) -> list[MotionResult]:
        """Plan (without executing) one approach per env."""
        return self.pool.map(approach_requests(env, target, self.config, yaw, held, ignore))

    def __call__(
        self,
        env: Any,
        target: str | np.ndarray,
        yaw: float | None = None,
        held: str | None = None,
        ignore: Collection[str] = (),
    ) -> tuple[list[MotionResult], list[ExecutionReport]]:
        """Plan and execute; envs start moving as soon as their own plan is ready."""
        requests = approach_requests(env, target, self.config, yaw, held, ignore)
        futures = self.pool.submit(requests)
        reports = execute_approaches(env, futures, self.config)
        return [f.result() for f in futures], reports

    def close(self) -> None:
        self.pool.close()
