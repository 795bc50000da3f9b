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
from collections.abc import Callable, Collection, Sequence
from typing import Any

import numpy as np
import torch

from league_ms.envs.control import resync_controller_targets, sub_controllers
from league_ms.motion.approach import ApproachConfig, ApproachRequest, PlanningPool
from league_ms.motion.ik import approach_pose, pose_error
from league_ms.motion.result import ExecutionReport, MotionError, MotionResult, MotionStatus
from league_ms.motion.robot_model import ARM_JOINTS
from league_ms.motion.scene_model import pose_to_matrix, snapshot_scene

# ----------------------------------------------------------------------------- targets


def entity_pose(env: Any, name: str, env_idx: int) -> np.ndarray:
    """[4, 4] env-frame pose of a named thing in env `env_idx`.

    `name` is an actor, an articulation link (`articulation/link`), or a symbolic object of a
    LEAGUE task (`LeagueTaskEnv.object_index`, e.g. a target region or a parking spot that has
    no body); actors and links win when names clash.
    """
    base = env.unwrapped
    scene = base.scene
    if name in scene.actors:
        struct = scene.actors[name]
    elif "/" not in name and name in getattr(base, "object_index", {}):
        raw = base._object_poses_world()[env_idx, base.object_index[name]]
        return pose_to_matrix(raw.detach().cpu().numpy())
    else:
        art_name, _, link_name = name.partition("/")
        art = scene.articulations.get(art_name)
        links = {link.name: link for link in art.links} if art is not None else {}
        if link_name not in links:
            raise MotionError(f"no actor, articulation link or task object named {name!r}")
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

    def advance(self, targets: np.ndarray, current: np.ndarray) -> None:
        """Write this env's next trajectory sample into `targets` (past the end: settle)."""
        assert self.samples is not None
        if not self.trace:
            self.trace.append(current[self.env_idx].copy())
        if self.cursor < len(self.samples):
            targets[self.env_idx] = self.samples[self.cursor]
            self.cursor += 1
        else:
            self.settle += 1

    def observe(self, current: np.ndarray, tcp: np.ndarray, cfg: ApproachConfig) -> None:
        """After a step: trace the joints; once the samples are out, done when settled."""
        assert self.result is not None and self.samples is not None
        self.trace.append(current[self.env_idx].copy())
        if self.cursor < len(self.samples):
            return
        dp, da = pose_error(pose_to_matrix(tcp[self.env_idx]), self.result.target_pose)
        close = dp < 0.2 * cfg.position_tolerance and da < 0.2 * cfg.angle_tolerance
        if close or self.settle >= cfg.settle_steps:
            self.done = True

    def report(self, current: np.ndarray, tcp: np.ndarray, cfg: ApproachConfig) -> ExecutionReport:
        res, i = self.result, self.env_idx
        if res is None or not res.ok:
            status = res.status if res is not None else MotionStatus.NO_PATH
            trace = np.asarray(self.trace or [current[i]])
            return ExecutionReport(i, status, False, np.nan, np.nan, 0, trace)
        dp, da = pose_error(pose_to_matrix(tcp[i]), res.target_pose)
        reached = dp <= cfg.position_tolerance and da <= cfg.angle_tolerance
        steps = max(0, len(self.trace) - 1)
        return ExecutionReport(i, res.status, reached, dp, da, steps, np.asarray(self.trace))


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
    prev_ctrls = sub_controllers(agent.controller)
    agent.set_control_mode(cfg.joint_control_mode)
    try:
        # A controller created on the fly has no targets yet; every target is overwritten below
        # with absolute joint positions (arm) or the previous mode's targets (gripper).
        agent.controller.reset()
        new_ctrls = sub_controllers(agent.controller)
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
            for r in (r for r in runs if r.moving):
                r.advance(targets, current)
            arm = torch.as_tensor(targets, dtype=torch.float32, device=base.device)
            parts = [arm if k not in extra else extra[k].to(base.device) for k in new_ctrls]
            # A dict action names its control mode: ManiSkill then applies it as is, and task
            # envs that translate their own (5-DoF) actions leave it alone.
            base.step({"control_mode": cfg.joint_control_mode, "action": torch.cat(parts, dim=1)})
            if on_step is not None:
                on_step()
            current = _arm_qpos(agent)
            tcp = agent.tcp.pose.raw_pose.detach().cpu().numpy()
            for r in (r for r in runs if r.moving):
                r.observe(current, tcp, cfg)
    finally:
        agent.set_control_mode(prev_mode)
        resync_controller_targets(agent.controller)
    tcp = agent.tcp.pose.raw_pose.detach().cpu().numpy()
    return [r.report(current, tcp, cfg) for r in runs]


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
